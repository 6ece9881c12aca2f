"""Recording a hardware run's bytes, and replaying them through the same diagram.

A recording is one append-only file: a header line, then one record per read or
write on any device's link — ``<d B B I``: the time on the link's clock (its
``read_time`` / ``write_time``; the wall time for the scenario), the device's index,
0 read / 1 write, the length — and the bytes. Each record is flushed as it is
written, so a run that is killed leaves a readable file (a torn last record is
ignored when it is read back).

Replay is by call order: the i-th ``read_available()`` of a device's link in the
replay returns what the i-th one returned live. The device systems poll at fixed
periods of the diagram's clock, so the i-th call falls at the same simulated time,
and the same bytes give the same estimates, exactly; the replay link gives back the
recorded read and write times too, for the drivers that stamp samples with them, and
the link's failures (a ``FAILURES`` record, the link's failure count, follows the read
or write it failed in): a driver that acts on a failure — the base re-arms its
controller's watchdog after one — acts on it at the same call in the replay.
"""

import struct
from pathlib import Path

from mssr_drake.errors import MssrError
from mssr_drake.scenario import DEVICE_NAMES as DEVICE_NAMES  # a record's device: its index

MAGIC = b"MSSRREC1\n"
_HEAD = struct.Struct("<dBBI")
READ, WRITE, SCENARIO, FAILURES = 0, 1, 2, 3
_COUNT = struct.Struct("<I")
SCENARIO_DEVICE = 255


class RecordError(MssrError, ValueError):
    """A file that is not a recording."""


class Recorder:
    """Appends records to a new file ``path`` (one run per file: an existing, non-empty
    file is refused, so that two runs are never mixed)."""

    def __init__(self, path: str | Path):
        import time

        self.path = Path(path)
        if self.path.exists() and self.path.stat().st_size > 0:
            raise RecordError(f"{self.path}: exists; a recording holds one run")
        self.file = open(self.path, "ab", buffering=0)
        self.file.write(MAGIC)
        self.clock = time.time

    def record(self, device: int, kind: int, data: bytes, t: float | None = None) -> None:
        """One record; ``t`` defaults to the wall time."""
        t = self.clock() if t is None else t
        self.file.write(_HEAD.pack(t, device, kind, len(data)) + bytes(data))

    def close(self) -> None:
        self.file.close()


def recorded_scenario(records) -> str:
    """The scenario YAML the run was recorded with."""
    for r in records:
        if r[1] == SCENARIO_DEVICE and r[2] == SCENARIO:
            try:
                return r[3].decode("utf-8")
            except UnicodeDecodeError as e:
                raise RecordError(f"the recording's scenario is not UTF-8 text (byte "
                                  f"{e.start}): the file is damaged") from None
    raise RecordError("the recording holds no scenario")


def read_recording(path: str | Path) -> list[tuple[float, int, int, bytes]]:
    """Every whole record of a recording (a torn last one is left out)."""
    from mssr_drake.inputs import InputError, read_bytes

    path = Path(path)
    try:                              # a folder, a device (/dev/zero reads without end), a FIFO
        data = read_bytes(path, what="recording", max_bytes=MAX_RECORDING_BYTES)
    except InputError as e:
        raise RecordError(str(e).replace("recording ", "", 1)) from None
    if data[:len(MAGIC)] != MAGIC:
        raise RecordError(f"{path}: not an mssr recording")
    out, i = [], len(MAGIC)
    while i + _HEAD.size <= len(data):
        t, device, kind, n = _HEAD.unpack_from(data, i)
        if i + _HEAD.size + n > len(data):
            break                     # a torn last record (a kill mid-write): left out
        body = data[i + _HEAD.size:i + _HEAD.size + n]
        problem = _record_problem(device, kind, body)
        if problem:
            raise RecordError(f"{path}: the record at byte {i} {problem}: the file is damaged")
        out.append((t, device, kind, body))
        i += _HEAD.size + n
    return out


#: The largest recording read [bytes] (an hour of all six devices is about 100 MB).
MAX_RECORDING_BYTES = 4 << 30


def _record_problem(device: int, kind: int, body: bytes) -> str | None:
    """Why a record cannot be one a Recorder wrote (None if it can)."""
    if kind not in (READ, WRITE, SCENARIO, FAILURES):
        return f"is of an unknown kind ({kind})"
    if (kind == SCENARIO) != (device == SCENARIO_DEVICE):
        return "mixes the scenario with a device's bytes"
    if device != SCENARIO_DEVICE and device >= len(DEVICE_NAMES):
        return f"names no device ({device})"
    if kind == FAILURES and len(body) != _COUNT.size:
        return f"holds a failure count of {len(body)} bytes, not {_COUNT.size}"
    return None


class RecordingLink:
    """A link that passes everything through and records it (its failures too)."""

    def __init__(self, link, recorder: Recorder, device: int):
        self.link, self.recorder, self.device = link, recorder, device
        self._failures = getattr(link, "failures", 0)

    def __getattr__(self, name):
        return getattr(self.link, name)

    def _record_failures(self, t: float) -> None:
        failures = getattr(self.link, "failures", 0)
        if failures != self._failures:
            self._failures = failures
            self.recorder.record(self.device, FAILURES, _COUNT.pack(failures), t)

    def read_available(self, wait: float = 0.0) -> bytes:
        data = self.link.read_available(wait)
        self.recorder.record(self.device, READ, data, self.link.read_time)
        self._record_failures(self.link.read_time)
        return data

    def write(self, data: bytes, **options) -> bool:
        written = self.link.write(data, **options)
        self.recorder.record(self.device, WRITE, data, self.link.write_time)
        self._record_failures(self.link.write_time)
        return written


class ReplayLink:
    """A link that gives back one device's recorded reads in order, with their times;
    writes go nowhere (the i-th one takes the i-th recorded write's time)."""

    def __init__(self, records, device: int, url: str = "replay"):
        # each read (time, bytes, failures after it) and write (time, failures after it)
        self.reads, self.writes = [], []
        failures, last = 0, None
        for t, d, kind, data in records:
            if d != device:
                continue
            if kind == READ:
                self.reads.append([t, data, failures])
                last = self.reads[-1]
            elif kind == WRITE:
                self.writes.append([t, failures])
                last = self.writes[-1]
            elif kind == FAILURES and last is not None:
                failures = last[-1] = _COUNT.unpack(data)[0]
        self.index = self.write_index = 0
        self.read_time = self.write_time = float("nan")
        self.url = url
        self.failures = 0

    @property
    def is_open(self) -> bool:
        return True

    def open(self) -> bool:
        return True

    def close(self) -> None:
        pass

    def set_baudrate(self, baudrate: int) -> None:
        pass

    def reset_input(self) -> None:
        pass

    def write(self, data: bytes, **options) -> bool:
        if self.write_index < len(self.writes):
            self.write_time, self.failures = self.writes[self.write_index]
            self.write_index += 1
        return True

    def read_available(self, wait: float = 0.0) -> bytes:
        if self.index >= len(self.reads):
            return b""
        self.read_time, data, self.failures = self.reads[self.index]
        self.index += 1
        return data
