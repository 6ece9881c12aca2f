"""The Pixy (CMUcam5) camera's UART block output (docs/devices.md): the codec, no I/O.

16-bit little-endian words. A frame starts with two sync words 0xAA55 in a row
(the second is its first block's); each block is ``sync, checksum, signature,
x, y, width, height`` with checksum = the sum of the five fields (mod 2¹⁶). The
bearing of a blob comes from its x: the image is 320 px over the lens's 75°.
"""

import dataclasses as dc
import math
import struct

import numpy as np

from mssr_drake.errors import MssrError
from mssr_drake.hw.device_system import MeasurementDevice
from mssr_drake.hw.probe import DeviceProbe, ProbeSession

SYNC = 0xAA55
WIDTH_PX, HEIGHT_PX = 320, 200
HORIZONTAL_FOV_DEG = 75.0
#: The colour signatures a Pixy is taught (1–7).
SIGNATURES = range(1, 8)
#: Zero words alone for this long [s] (two of its 50 Hz frames) mean nothing is in view.
NOTHING_IN_VIEW = 0.04


class PixyError(MssrError, ValueError):
    """Values that a Pixy block cannot carry."""


@dc.dataclass(frozen=True)
class Block:
    signature: int
    x: int
    y: int
    width: int
    height: int

    def fields(self):
        return (self.signature, self.x, self.y, self.width, self.height)

    def plausible(self) -> bool:
        """Inside the 320 × 200 image, of a size it can have, with a taught signature."""
        return (self.signature in SIGNATURES and 0 <= self.x < WIDTH_PX
                and 0 <= self.y < HEIGHT_PX and 1 <= self.width <= WIDTH_PX
                and 1 <= self.height <= HEIGHT_PX)


def encode_frame(blocks) -> bytes:
    """A frame: its extra sync word, then each block with its own sync and checksum. A frame
    without blocks is not sent (the camera sends nothing then)."""
    blocks = list(blocks)
    if not blocks:
        return b""
    out = struct.pack("<H", SYNC)
    for b in blocks:
        fields = b.fields()
        if any(not 0 <= f <= 0xFFFF for f in fields):
            raise PixyError(f"Pixy: a block field out of 16 bits: {fields}")
        out += struct.pack("<7H", SYNC, sum(fields) & 0xFFFF, *fields)
    return out


def bearing_from_x(x: float, *, width_px: int = WIDTH_PX,
                   fov_deg: float = HORIZONTAL_FOV_DEG) -> float:
    """The bearing φ [rad] of a blob at column ``x`` (left of centre is positive)."""
    f = (width_px / 2) / math.tan(math.radians(fov_deg) / 2)
    return math.atan2(width_px / 2 - x, f)


class PixyStream:
    """Frames of blocks from the camera's bytes. ``feed`` returns each complete frame as a
    list of :class:`Block` (a frame ends where the next one starts, or at a zero word: the
    camera sends 0x0000 when it has nothing to send); blocks whose checksum fails are
    dropped and counted; it resynchronises on the sync words. ``zero_words``: how many zero
    words came, in all (the camera is there, with nothing in view between its frames)."""

    def __init__(self):
        self.buffer = bytearray()
        self.current: list[Block] | None = None
        self.bad_checksum = 0
        self.bytes_skipped = 0
        self.zero_words = 0

    def _word(self, i):
        return self.buffer[i] | (self.buffer[i + 1] << 8)

    def feed(self, data: bytes) -> list[list[Block]]:
        self.buffer += data
        frames = []
        while len(self.buffer) >= 2:
            if self._word(0) == 0:                 # nothing to send: the frame has ended
                if self.current is not None:
                    frames.append(self.current)
                    self.current = None
                self.zero_words += 1
                del self.buffer[:2]
                continue
            if self._word(0) != SYNC:
                self.bytes_skipped += 1
                del self.buffer[0]
                continue
            if len(self.buffer) < 4:
                break
            if self._word(2) == SYNC:          # two syncs: a new frame begins
                if self.current is not None:
                    frames.append(self.current)
                self.current = []
                del self.buffer[:2]             # the second sync is the first block's
                continue
            if len(self.buffer) < 14:
                break
            words = struct.unpack_from("<7H", self.buffer, 0)
            if (sum(words[2:]) & 0xFFFF) != words[1]:
                self.bad_checksum += 1
                self.bytes_skipped += 2
                del self.buffer[:2]
                continue
            if self.current is not None:
                self.current.append(Block(*words[2:]))
            del self.buffer[:14]
        return frames


# --- the driver and the LeafSystem (host side)

class PixyDriver:
    """The camera's frames over a SerialLink; ``poll()`` returns the frames since."""

    def __init__(self, link):
        self.link = link
        self.stream = PixyStream()

    def poll(self) -> list[list[Block]]:
        return self.stream.feed(self.link.read_available())


class PixyCamera(MeasurementDevice):
    """The Pixy on a serial port, behind the simulated camera's port.

    .. pydrake_system::

        name: PixyCamera
        output_ports:
        - bearings
        - age

    Every ``period`` it latches the newest frame: ``bearings`` is a ``Measurement`` of
    each blob's bearing φ [rad] from its x (rows), with the landmark id its colour
    signature stands for (signature k is landmark k − 1, as the simulated camera's ids);
    ``age`` is how old it is [s]. A block outside the image, of a size the image cannot
    hold, or with a signature the camera cannot have (not 1–7) is left out and counted in
    ``implausible``. When the camera sends only zero words for :data:`NOTHING_IN_VIEW`
    seconds, nothing is in view: the reading is an empty one (as the simulated camera's),
    not the last bearings held; a camera that sends nothing at all gives no reading.
    """

    def __init__(self, *, driver: PixyDriver, period: float = 0.02,
                 width_px: int = WIDTH_PX, fov_deg: float = HORIZONTAL_FOV_DEG):
        MeasurementDevice.__init__(self, name="bearings", period=period)
        self.driver, self.width_px, self.fov_deg = driver, width_px, fov_deg
        self.implausible = 0
        self._zero_words = 0
        self._last_reading = -math.inf          # the diagram's time of the last reading

    def counters(self) -> dict:
        return {"implausible": self.implausible,
                "bad_checksums": self.driver.stream.bad_checksum}

    def read(self, context):
        frames = self.driver.poll()
        idle = self.driver.stream.zero_words != self._zero_words
        self._zero_words = self.driver.stream.zero_words
        now = context.get_time()
        if not frames:
            if not idle or now - self._last_reading < NOTHING_IN_VIEW:
                return None
            frames = [[]]                        # zero words only, for a while: nothing seen
        self._last_reading = now
        blocks = [b for b in frames[-1] if b.plausible()]
        self.implausible += len(frames[-1]) - len(blocks)
        values = np.array([[bearing_from_x(b.x, width_px=self.width_px, fov_deg=self.fov_deg)]
                           for b in blocks]).reshape(-1, 1)
        return values, np.array([b.signature - 1 for b in blocks], dtype=np.int64)


# --- mssr hw probe

def _probe(link, now) -> ProbeSession:
    driver = PixyDriver(link)
    return ProbeSession(
        poll=lambda: [{"t": now(), **dc.asdict(b)} for frame in driver.poll() for b in frame],
        summary=lambda: {"bad_checksums": driver.stream.bad_checksum})


PROBE = DeviceProbe("camera", baud=lambda hw: hw.camera_baud, open=_probe)
