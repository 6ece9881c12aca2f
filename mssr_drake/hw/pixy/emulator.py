"""The Pixy's side on a pseudo-terminal, as its firmware sends [PXY-fw blobs.cpp, uart.cpp,
progblobs.cpp].

Every 20 ms (50 frames/s [PXY]) a new frame: the blocks from ``blocks()`` (e.g. the
simulated camera's landmarks in view), normal blocks first, then colour codes. A UART
at ``baudrate`` (8N1, 10 bits a byte) sends them at the line's rate: at 19200 baud a
frame period holds ≈ 38 bytes, 2 blocks and the frame's extra sync (2 + 14 n bytes); when
the next frame comes, the unsent blocks of the previous one are tossed (counted in
``blocks_dropped``) and the new frame's are sent [PXY "Picking the right interface"]. A
block already begun is finished (the firmware's transmit queue holds it [PXY-fw
iserial.h TransmitQ]), so at 19200 baud frames carry 2 or 3 blocks. With nothing to send,
the line carries zero words [PXY-fw blobs.cpp getCCBlock; colour codes are enabled by
default, conncomp.cpp "Color code mode" 1]; ``zero_words=False``: nothing at all is sent
then (with ``blocks=[]``, a camera whose data out port is not the UART).

``colour_code_of_landmark`` ({landmark id: colour code}) shows those landmarks as
colour-code blocks (angle 0: the tags side by side, level) instead of the normal block of
signature id + 1 that ``blocks()`` gives for them (as the emulated robot makes them).

What the host sends is read as the firmware reads it [PXY-fw progblobs.cpp handleRecv]:
``00 FF`` + two 16-bit servo positions, ``00 FE`` + a brightness byte, ``00 FD`` + r, g, b;
anything else slides the search by a byte. Each command is kept in ``commands``, the last
values in ``servos``, ``brightness`` and ``led``; ``ignored_bytes`` counts the rest.
"""

import struct
import time

from mssr_drake.hw.emulators.pty import PtyDevice
from mssr_drake.hw.pixy import protocol as pixy

# The bytes each command's data takes after its two sync bytes [PXY-fw handleRecv].
_COMMANDS = {pixy.SERVO_COMMAND: ("servos", 4), pixy.BRIGHTNESS_COMMAND: ("brightness", 1),
             pixy.LED_COMMAND: ("led", 3)}


class PixyEmulator(PtyDevice):
    def __init__(self, *, blocks=lambda: [], frame_period: float = 1 / pixy.FRAME_RATE_HZ,
                 baudrate: int = pixy.DEFAULT_BAUD, zero_words: bool = True,
                 colour_code_of_landmark=()):
        super().__init__()
        self.blocks, self.frame_period, self.zero_words = blocks, frame_period, zero_words
        self.baudrate = baudrate
        self.colour_code_of_landmark = {int(k): int(v)
                                        for k, v in dict(colour_code_of_landmark).items()}
        for code in self.colour_code_of_landmark.values():
            if pixy.colour_code_tags(code) is None:
                raise pixy.PixyError(f"Pixy emulator: {code:o} (octal) is no colour code")
        now = time.monotonic()
        self.next_time = self._sent_until = self._last_tick = now
        self.frames = 0
        self.blocks_sent = 0
        self.blocks_dropped = 0
        self._frame: list[pixy.Block] = []
        self._index = 0
        self._pending = b""                 # the chunk in the transmit queue
        self._received = bytearray()
        self.commands: list[tuple] = []
        self.servos = self.brightness = self.led = None
        self.ignored_bytes = 0

    # --- what it sends

    def _shown(self, block: pixy.Block) -> pixy.Block:
        code = self.colour_code_of_landmark.get(block.signature - 1)
        if code is None or isinstance(block, pixy.ColourCodeBlock):
            return block
        return pixy.ColourCodeBlock(code, block.x, block.y, block.width, block.height, 0)

    def _new_frame(self) -> None:
        self.blocks_dropped += len(self._frame) - self._index
        self._frame = pixy.frame_order(self._shown(b) for b in self.blocks())
        self._index = 0
        self.frames += 1

    def _next_chunk(self) -> bytes:
        if self._index < len(self._frame):
            chunk = pixy.encode_block(self._frame[self._index])
            if self._index == 0:
                chunk = struct.pack("<H", pixy.SYNC) + chunk
            self._index += 1
            self.blocks_sent += 1
            return chunk
        return b"\x00\x00" if self.zero_words else b""

    def on_tick(self) -> None:
        now = time.monotonic()
        stalled = now - self._last_tick
        self._last_tick = now
        if stalled > 2 * self.frame_period:     # this thread was held up: the camera pauses
            self.next_time += stalled           # (it never stalls; what it sent stays whole)
            self._sent_until += stalled
        byte_time = pixy.BITS_PER_BYTE / self.baudrate
        out = bytearray()
        while True:
            if self._sent_until >= self.next_time:          # a new frame is ready
                self._new_frame()
                self.next_time += self.frame_period
            if self._sent_until + byte_time > now:          # the line is busy up to now
                break
            if not self._pending:
                self._pending = self._next_chunk()
            if not self._pending:                           # silent until the next frame
                self._sent_until = min(self.next_time, now)
                if self._sent_until < self.next_time:
                    break
                continue
            n = min(len(self._pending), max(1, int((now - self._sent_until) / byte_time)))
            out += self._pending[:n]
            self._pending = self._pending[n:]
            self._sent_until += n * byte_time
        if out:
            self.send(bytes(out))

    # --- what it receives

    def on_bytes(self, data: bytes) -> None:
        buf = self._received
        buf += data
        while len(buf) >= 2:
            command = _COMMANDS.get(bytes(buf[:2]))
            if command is None:
                self.ignored_bytes += 1
                del buf[0]                  # try another word, read only a byte on
                continue
            name, n = command
            if len(buf) < 2 + n:
                break
            args = bytes(buf[2:2 + n])
            del buf[:2 + n]
            if name == "servos":
                self.servos = tuple(struct.unpack("<2H", args))
                self.commands.append(("servos", *self.servos))
            elif name == "brightness":
                self.brightness = args[0]
                self.commands.append(("brightness", self.brightness))
            else:
                self.led = tuple(args)
                self.commands.append(("led", *self.led))
