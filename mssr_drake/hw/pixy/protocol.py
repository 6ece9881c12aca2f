"""The Pixy (CMUcam5) camera's UART protocol (docs/devices.md §6): bytes ⇄ values, no I/O.

16-bit little-endian words [PXY "Object block format"]. A frame starts with one extra
sync word 0xAA55 before its first block, so it begins ``AA55 AA55`` (first block normal)
or ``AA55 AA56`` (first block a colour code) [PXY-fw getBlock/getCCBlock; PXY-lib
getStart]. A normal block is ``AA55, checksum, signature, x, y, width, height`` with
checksum = the sum of the five fields; a colour-code block is ``AA56, checksum, code, x,
y, width, height, angle`` with the checksum over the six (mod 2¹⁶) [PXY; PXY-fw blobs.cpp].
The firmware sends a frame's normal blocks first, then its colour codes, and zero words
when it has nothing to send [PXY-fw blobs.cpp getBlock, getCCBlock; uart.cpp update].
The bearing of a blob comes from its x: the image is 320 px over the lens's 75°.

Commands to the camera [PXY-lib setServos/setBrightness/setLED; PXY-fw progblobs.cpp
handleRecv]: ``00 FF`` and two servo positions (16-bit, low byte first, 0–1000),
``00 FE`` and a brightness byte, ``00 FD`` and the LED's r, g, b bytes.
"""

import dataclasses as dc
import math
import struct

from mssr_drake.errors import MssrError

SYNC = 0xAA55           # a normal block's sync; one more starts a frame [PXY-fw BL_BEGIN_MARKER]
SYNC_CC = 0xAA56        # a colour-code block's sync [PXY; PXY-fw BL_BEGIN_MARKER_CC]
SYNC_OUT_OF_STEP = 0x55AA   # a sync read one byte off: drop one byte [PXY-lib PIXY_START_WORDX]
BLOCK_BYTES = 14        # sync, checksum and five fields [PXY "Object block format"]
CC_BLOCK_BYTES = 16     # sync, checksum and six fields (the angle last) [PXY]
FRAME_START_BYTES = 2   # the extra sync word before a frame's first block [PXY-fw getBlock]
WIDTH_PX, HEIGHT_PX = 320, 200   # x 0–319, y 0–199 [PXY-lib PIXY_MIN/MAX_X/Y]
HORIZONTAL_FOV_DEG = 75.0
#: The colour signatures a Pixy is taught (1–7) [PXY; PXY-lib PIXY_MAX_SIGNATURE].
SIGNATURES = range(1, 8)
#: A colour code is 2 to 5 tags, its octal digits their signatures [PXY "Using Color Codes"].
COLOUR_CODE_TAGS = range(2, 6)
#: A colour code's angle [deg] [PXY; PXY-fw blobs.cpp angle(): atan2 in degrees].
ANGLE_RANGE_DEG = (-180, 180)
#: The servo positions setServos sends [PXY-lib; PIXY_RCS_MIN/MAX_POS].
SERVO_RANGE = (0, 1000)
SERVO_COMMAND = b"\x00\xff"       # [PXY-lib setServos; PXY-fw SYNC_SERVO 0x00ff]
BRIGHTNESS_COMMAND = b"\x00\xfe"  # [PXY-lib setBrightness; PXY-fw SYNC_CAM_BRIGHTNESS 0x00fe]
LED_COMMAND = b"\x00\xfd"         # [PXY-lib setLED; PXY-fw SYNC_SET_LED 0x00fd]
#: The UART's default rate [baud] [PXY-fw serial.cpp "UART baudrate"], 8N1 [PXY-fw uart.cpp].
DEFAULT_BAUD = 19200
BITS_PER_BYTE = 10      # 8N1: a start bit, 8 data bits, a stop bit [PXY-fw uart.cpp]
FRAME_RATE_HZ = 50      # [PXY]


class PixyError(MssrError, ValueError):
    """Values that a Pixy block or command cannot carry."""


def colour_code(*signatures: int) -> int:
    """The colour code of tags with these signatures, left to right: their octal digits
    [PXY "Using Color Codes"] (``colour_code(3, 4, 3) == 0o343``)."""
    if len(signatures) not in COLOUR_CODE_TAGS or any(s not in SIGNATURES for s in signatures):
        raise PixyError(f"Pixy: a colour code is 2–5 signatures 1–7, not {signatures}")
    code = 0
    for s in signatures:
        code = code * 8 + s
    return code


def colour_code_tags(code: int) -> tuple[int, ...] | None:
    """The signatures of a colour code's tags (its octal digits), or None where ``code``
    is not one a Pixy can report (2–5 digits, each 1–7)."""
    tags = []
    while code > 0:
        tags.append(code % 8)
        code //= 8
    if len(tags) not in COLOUR_CODE_TAGS or any(t not in SIGNATURES for t in tags):
        return None
    return tuple(reversed(tags))


@dc.dataclass(frozen=True)
class Block:
    """A normal block: a blob of one colour signature, its centre and size [px]."""

    signature: int
    x: int
    y: int
    width: int
    height: int

    def fields(self) -> tuple[int, ...]:
        """The data words the checksum adds up."""
        return (self.signature, self.x, self.y, self.width, self.height)

    def _in_image(self) -> bool:
        return (0 <= self.x < WIDTH_PX and 0 <= self.y < HEIGHT_PX
                and 1 <= self.width <= WIDTH_PX and 1 <= self.height <= HEIGHT_PX)

    def plausible(self) -> bool:
        """Inside the 320 × 200 image, of a size it can have, with a taught signature."""
        return self.signature in SIGNATURES and self._in_image()


@dc.dataclass(frozen=True)
class ColourCodeBlock(Block):
    """A colour-code block: ``signature`` is the code (octal digits = the tags'
    signatures, see :func:`colour_code`), ``angle`` the code's angle [deg, signed]."""

    angle: int

    @property
    def code(self) -> int:
        return self.signature

    def fields(self) -> tuple[int, ...]:
        return (self.signature, self.x, self.y, self.width, self.height, self.angle & 0xFFFF)

    def plausible(self) -> bool:
        """A code of 2–5 tags 1–7, an angle within ±180°, and as a normal block's."""
        return (colour_code_tags(self.signature) is not None
                and ANGLE_RANGE_DEG[0] <= self.angle <= ANGLE_RANGE_DEG[1] and self._in_image())


def encode_block(block: Block) -> bytes:
    """One block with its own sync and checksum (14 bytes, or 16 for a colour code)."""
    words = (block.signature, block.x, block.y, block.width, block.height)
    if any(not 0 <= f <= 0xFFFF for f in words):
        raise PixyError(f"Pixy: a block field out of 16 bits: {words}")
    if isinstance(block, ColourCodeBlock):
        if not -0x8000 <= block.angle <= 0x7FFF:
            raise PixyError(f"Pixy: a colour code's angle out of 16 bits: {block.angle}")
        return struct.pack("<7Hh", SYNC_CC, sum(block.fields()) & 0xFFFF, *words, block.angle)
    return struct.pack("<7H", SYNC, sum(words) & 0xFFFF, *words)


def frame_order(blocks) -> list[Block]:
    """A frame's blocks in the order the camera sends them: the normal blocks, then the
    colour codes [PXY-fw blobs.cpp getBlock → getCCBlock], each kind in its given order."""
    blocks = list(blocks)
    return ([b for b in blocks if not isinstance(b, ColourCodeBlock)]
            + [b for b in blocks if isinstance(b, ColourCodeBlock)])


def encode_frame(blocks) -> bytes:
    """A frame: its extra sync word, then each block (normal ones first). A frame without
    blocks is not sent (the camera sends zero words then)."""
    blocks = frame_order(blocks)
    if not blocks:
        return b""
    return struct.pack("<H", SYNC) + b"".join(encode_block(b) for b in blocks)


def encode_servos(s0: int, s1: int) -> bytes:
    """Set the two RC servos' positions (0–1000) [PXY-lib setServos]."""
    if not all(SERVO_RANGE[0] <= s <= SERVO_RANGE[1] for s in (s0, s1)):
        raise PixyError(f"Pixy: servo positions are 0–1000, not {s0}, {s1}")
    return SERVO_COMMAND + struct.pack("<2H", s0, s1)


def encode_brightness(brightness: int) -> bytes:
    """Set the camera's brightness (exposure), one byte [PXY-lib setBrightness]."""
    if not 0 <= brightness <= 0xFF:
        raise PixyError(f"Pixy: the brightness is one byte, not {brightness}")
    return BRIGHTNESS_COMMAND + bytes([brightness])


def encode_led(r: int, g: int, b: int) -> bytes:
    """Set the RGB LED, one byte a colour [PXY-lib setLED]."""
    if not all(0 <= c <= 0xFF for c in (r, g, b)):
        raise PixyError(f"Pixy: the LED's colours are one byte each, not {r}, {g}, {b}")
    return LED_COMMAND + bytes([r, g, b])


def bearing_from_x(x: float, *, width_px: int = WIDTH_PX,
                   fov_deg: float = HORIZONTAL_FOV_DEG) -> float:
    """The bearing φ [rad] of a blob at column ``x`` (left of centre is positive)."""
    f = (width_px / 2) / math.tan(math.radians(fov_deg) / 2)
    return math.atan2(width_px / 2 - x, f)


class PixyStream:
    """Frames of blocks from the camera's bytes, read as the maker's client reads them
    [PXY-lib getStart, getBlocks]. ``feed`` returns each complete frame as a list of
    :class:`Block` and :class:`ColourCodeBlock` (a frame ends where the next one starts —
    ``AA55 AA55`` or ``AA55 AA56`` — or at a zero word: the camera sends 0x0000 when it
    has nothing to send).

    Counted: ``bad_checksum`` (a block whose checksum fails: dropped, the frame goes on;
    where no sync or zero word follows it, it was cut short, and the next block is looked
    for within it), ``out_of_step`` (the word 0x55AA, a sync read one byte off: one byte
    dropped),
    ``bytes_skipped`` (bytes that were no sync, zero word or good block), ``before_frame``
    (good blocks before the first frame start seen: the end of a frame joined late),
    ``zero_words`` (in all: the camera there, with nothing to send)."""

    def __init__(self):
        self.buffer = bytearray()
        self.current: list[Block] | None = None
        self.bad_checksum = 0
        self.out_of_step = 0
        self.bytes_skipped = 0
        self.before_frame = 0
        self.zero_words = 0

    def _word(self, i):
        return self.buffer[i] | (self.buffer[i + 1] << 8)

    def _end_frame(self, frames):
        if self.current is not None:
            frames.append(self.current)
            self.current = None

    def _block(self, kind) -> bool:
        """Reads a block of ``kind`` at the buffer's start; False if it is not whole yet."""
        n = BLOCK_BYTES if kind is Block else CC_BLOCK_BYTES
        if len(self.buffer) < n:
            return False
        words = struct.unpack_from(f"<{n // 2}H", self.buffer, 0)
        if (sum(words[2:]) & 0xFFFF) != words[1]:
            # Dropped, and the frame goes on [PXY-lib getBlocks]: past the block where a
            # sync or a zero word follows it (its words were changed), else (bytes lost: it
            # was cut short) past its sync only, to find the next block within it.
            if len(self.buffer) < n + 2:
                return False
            skip = n if self._word(n) in (0, SYNC, SYNC_CC) else 2
            self.bad_checksum += 1
            self.bytes_skipped += skip
            del self.buffer[:skip]
            return True
        if kind is Block:
            block = Block(*words[2:])
        else:
            block = ColourCodeBlock(*words[2:7], struct.unpack_from("<h", self.buffer, 14)[0])
        if self.current is not None:
            self.current.append(block)
        else:
            self.before_frame += 1
        del self.buffer[:n]
        return True

    def feed(self, data: bytes) -> list[list[Block]]:
        self.buffer += data
        frames = []
        while len(self.buffer) >= 2:
            w = self._word(0)
            if w == 0:                          # nothing to send: the frame has ended
                self._end_frame(frames)
                self.zero_words += 1
                del self.buffer[:2]
            elif w == SYNC:
                if len(self.buffer) < 4:
                    break
                if self._word(2) in (SYNC, SYNC_CC):   # the extra sync: a new frame begins
                    self._end_frame(frames)
                    self.current = []
                    del self.buffer[:2]         # the second sync is the first block's
                elif not self._block(Block):
                    break
            elif w == SYNC_CC:
                if not self._block(ColourCodeBlock):
                    break
            else:
                if w == SYNC_OUT_OF_STEP:
                    self.out_of_step += 1
                self.bytes_skipped += 1
                del self.buffer[0]
        return frames
