"""The Roboteq motor controller's ASCII command set (docs/devices.md §3): bytes ⇄ values,
no I/O.

Lines end in ``\\r`` (``_`` counts as one). Commands ``!…`` are answered ``+`` (done) or
``-`` (refused); queries such as ``?C`` (encoder counts) and ``?S`` (speeds, RPM) are
answered ``C=a:b`` / ``S=a:b`` (``?C 2``: ``C=b``); ``^RWD n`` sets the serial watchdog
[ms], which stops the motors when commands stop coming. From power-on the controller
echoes every character it takes (``^ECHOF 1`` stops it); the codec reads its lines echo
on or off. Channel 1 is the right wheel, 2 the left.
"""

from mssr_drake.errors import MssrError
from mssr_drake.hw.lines import LineStream


class RoboteqError(MssrError, ValueError):
    """A line that is not a Roboteq reply, or a command it cannot carry, or a controller
    set up for another operating mode than the driver needs."""


SPEED_LIMIT_RPM = 32767        # [RQ V1.8 "S"]: signed 16-bit; V2.1 allows ±65535, V1.8 limits
WATCHDOG_MAX_MS = 65000        # [RQ "RWD"]: 0 (off) … 65000 ms
CLOSED_LOOP_SPEED = 1          # [RQ "MMOD"]: 1 = closed-loop speed (ROS drivers: ^MMOD 1)
PREFIXES = "!?^~%#"            # [RQ; RQ-py]: runtime, query, set, read, maintenance, history
TEXT_ANSWERS = ("FID", "$1E", "TRN")   # answers whose value is text [RQ "FID"; RQ-api]
_INT32 = 2**32


class Echo(str):
    """A segment of a line that is the controller's echo of a command (echo on)."""


def speed_command(rpm_right: int, rpm_left: int) -> bytes:
    """Both motors' speeds [RPM] in one line (``!S 1 r_!S 2 l``)."""
    for v in (rpm_right, rpm_left):
        if not -SPEED_LIMIT_RPM - 1 <= int(v) <= SPEED_LIMIT_RPM:
            raise RoboteqError(f"Roboteq: speed {v} RPM out of range")
    return f"!S 1 {int(rpm_right)}_!S 2 {int(rpm_left)}\r".encode()


def query(name: str, channel: int | None = None) -> bytes:
    """``?C`` (all channels) or ``?C 2`` (one) [RQ V2.1 "Runtime Queries"]."""
    if name not in ("C", "S", "A", "V", "FF", "FID"):
        raise RoboteqError(f"Roboteq: no query ?{name} here")
    if channel is None:
        return f"?{name}\r".encode()
    if name in ("FF", "FID") or not 1 <= int(channel) <= (3 if name == "V" else 2):
        raise RoboteqError(f"Roboteq: ?{name} has no channel {channel}")
    return f"?{name} {int(channel)}\r".encode()


def watchdog_command(milliseconds: int) -> bytes:
    if not 0 <= milliseconds <= WATCHDOG_MAX_MS:
        raise RoboteqError(f"Roboteq: watchdog {milliseconds} ms (0–{WATCHDOG_MAX_MS})")
    return f"^RWD {int(milliseconds)}\r".encode()


def echo_command(on: bool) -> bytes:
    """``^ECHOF 1`` turns the echo off, ``^ECHOF 0`` on [RQ V2.0 "ECHOF", HexCode 09]."""
    return b"^ECHOF 0\r" if on else b"^ECHOF 1\r"


def counter_delta(counts: int, before: int) -> int:
    """How far a signed 32-bit counter moved from ``before`` to ``counts``, across a wrap
    at ±2³¹ [RQ "C"] (``before`` may be unwrapped: only its value mod 2³² matters)."""
    return (int(counts) - int(before) + 2**31) % _INT32 - 2**31


def decode_reply(line: bytes):
    """One reply: ``+``/``-`` -> True/False; ``C=a:b`` -> ("C", [a, b]); ``FID=text`` ->
    ("FID", "text"); an echoed command -> None."""
    text = bytes(line).strip(b"\r\n ")
    try:
        text = text.decode("ascii")
    except UnicodeDecodeError:
        raise RoboteqError(f"Roboteq: {bytes(line)[:20]!r} is not ASCII") from None
    if text in ("+", "-"):
        return text == "+"
    if text[:1] in PREFIXES:
        return None                      # the controller echoes what it was sent
    name, sep, values = text.partition("=")
    if not sep or not name or not (name.isalpha() or name[:1] == "$" and name[1:].isalnum()):
        raise RoboteqError(f"Roboteq: {text[:30]!r} is not a reply")
    if name.upper() in TEXT_ANSWERS:
        return name.upper(), values
    try:
        return name.upper(), [int(v) for v in values.split(":")]
    except ValueError:
        raise RoboteqError(f"Roboteq: {text[:30]!r}: not integers") from None


def decode_segment(segment: str) -> list:
    """The replies and echoes in one ``_``-separated piece of a line. A ``+`` / ``-`` may
    share it with an echo: before it (the controller sent no CR after it) or after it
    (the echo stopped at the error); our commands never begin or end with either."""
    segment = segment.strip(" ")
    head = []
    while segment[:1] in ("+", "-") and (len(segment) == 1 or segment[1] in "+-" + PREFIXES):
        head.append(segment[0] == "+")
        segment = segment[1:].lstrip(" ")
    if not segment:
        return head
    if segment[0] in PREFIXES:
        tail = []
        while segment[-1:] in ("+", "-"):
            tail.insert(0, segment[-1] == "+")
            segment = segment[:-1].rstrip(" ")
        return head + [Echo(segment)] + tail
    return head + [decode_reply(segment.encode("ascii"))]


def decode_line(line: bytes) -> tuple[list, int]:
    """Everything in one CR-terminated line, echo on or off: (items, bad pieces), each item
    True / False / (name, values) / :class:`Echo`. ``_`` parts a line the way it parts
    commands: the echo of ``?C_`` runs on into its answer, ``?C_C=1:2``."""
    try:
        text = bytes(line).decode("ascii")
    except UnicodeDecodeError:
        return [], 1
    items, bad = [], 0
    for segment in text.split("_"):
        try:
            items += decode_segment(segment)
        except RoboteqError:
            bad += 1
    return items, bad


def encode_reply(name: str, values) -> bytes:
    return (f"{name}=" + ":".join(str(int(v)) for v in values) + "\r").encode()


class ReplyStream:
    """Replies from the controller's bytes, echo on or off; pieces that are none are
    counted (``errors``), echoes too (``echoes``), and 0x06 present-check answers
    (``present``) [RQ "Controller Present Check"]."""

    def __init__(self):
        self.lines = LineStream(terminator=b"\r", max_length=128)
        self.errors = 0
        self.echoes = 0
        self.present = 0

    def items(self, data: bytes) -> list:
        """Replies and :class:`Echo` pieces, in the order they came."""
        data = bytes(data)
        if b"\x06" in data or b"\n" in data:
            self.present += data.count(b"\x06")
            data = data.replace(b"\x06", b"").replace(b"\n", b"")
        out = []
        for line in self.lines.feed(data):
            items, bad = decode_line(line)
            self.errors += bad
            for item in items:
                if isinstance(item, Echo):
                    self.echoes += 1
                if item is not None:
                    out.append(item)
        return out

    def feed(self, data: bytes) -> list:
        """The replies only: True / False / (name, values)."""
        return [item for item in self.items(data) if not isinstance(item, Echo)]
