"""Text-line framing shared by the ASCII devices (the HMR3000's NMEA, the Roboteq's commands)."""


class LineStream:
    """Splits a byte stream into lines at ``terminator``; a line longer than ``max_length``
    (no terminator in sight) is dropped and counted, so garbage cannot grow the buffer.
    ``feed(data)`` returns the complete lines, without their terminators (and ``\\r``)."""

    def __init__(self, *, terminator: bytes = b"\n", max_length: int = 256):
        self.terminator, self.max_length = terminator, max_length
        self.buffer = bytearray()
        self.overlong = 0

    def feed(self, data: bytes) -> list[bytes]:
        self.buffer += data
        lines = []
        while True:
            i = self.buffer.find(self.terminator)
            if i < 0:
                if len(self.buffer) > self.max_length:
                    self.overlong += 1
                    del self.buffer[:]
                return lines
            line = bytes(self.buffer[:i]).strip(b"\r\n")
            del self.buffer[:i + len(self.terminator)]
            if len(line) > self.max_length:
                self.overlong += 1
                continue
            lines.append(line)
