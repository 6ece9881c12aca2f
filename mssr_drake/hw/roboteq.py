"""The Roboteq motor controller's ASCII command set (DEVICES.md): the codec, no I/O.

Lines end in ``\\r``. Commands ``!…`` are answered ``+`` (done) or ``-`` (refused);
queries such as ``?C`` (encoder counts) and ``?S`` (speeds, RPM) are answered
``C=a:b`` / ``S=a:b``; ``^RWD n`` sets the serial watchdog [ms], which stops the
motors when commands stop coming. Channel 1 is the right wheel, 2 the left.
"""

from mssr_drake.hw.lines import LineStream


class RoboteqError(ValueError):
    """A line that is not a Roboteq reply, or a command it cannot carry."""


def speed_command(rpm_right: int, rpm_left: int) -> bytes:
    """Both motors' speeds [RPM] in one line (``!S 1 r_!S 2 l``)."""
    for v in (rpm_right, rpm_left):
        if not -32768 <= int(v) <= 32767:
            raise RoboteqError(f"Roboteq: speed {v} RPM out of range")
    return f"!S 1 {int(rpm_right)}_!S 2 {int(rpm_left)}\r".encode()


def query(name: str) -> bytes:
    if name not in ("C", "S", "A", "V", "FF"):
        raise RoboteqError(f"Roboteq: no query ?{name} here")
    return f"?{name}\r".encode()


def watchdog_command(milliseconds: int) -> bytes:
    if not 0 <= milliseconds <= 65000:
        raise RoboteqError(f"Roboteq: watchdog {milliseconds} ms (0–65000)")
    return f"^RWD {int(milliseconds)}\r".encode()


def decode_reply(line: bytes):
    """``+``/``-`` -> True/False; ``C=a:b`` -> ("C", [a, b]); an echoed command -> None."""
    text = bytes(line).strip(b"\r\n ")
    try:
        text = text.decode("ascii")
    except UnicodeDecodeError:
        raise RoboteqError(f"Roboteq: {bytes(line)[:20]!r} is not ASCII") from None
    if text in ("+", "-"):
        return text == "+"
    if text[:1] in ("!", "?", "^", "~", "%"):
        return None                      # the controller echoes what it was sent
    name, sep, values = text.partition("=")
    if not sep or not name.isalpha():
        raise RoboteqError(f"Roboteq: {text[:30]!r} is not a reply")
    try:
        return name, [int(v) for v in values.split(":")]
    except ValueError:
        raise RoboteqError(f"Roboteq: {text[:30]!r}: not integers") from None


def encode_reply(name: str, values) -> bytes:
    return (f"{name}=" + ":".join(str(int(v)) for v in values) + "\r").encode()


class ReplyStream:
    """Replies from the controller's bytes; lines that are none are counted."""

    def __init__(self):
        self.lines = LineStream(terminator=b"\r", max_length=128)
        self.errors = 0

    def feed(self, data: bytes) -> list:
        out = []
        for line in self.lines.feed(data):
            if not line:
                continue
            try:
                reply = decode_reply(line)
            except RoboteqError:
                self.errors += 1
                continue
            if reply is not None:
                out.append(reply)
        return out
