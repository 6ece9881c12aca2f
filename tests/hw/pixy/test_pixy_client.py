"""The Pixy as other people's software reads it.

``TPixyClient`` is written from docs/devices.md §6, not from our parser: it reads words as the
maker's Arduino library does (PXY-lib ``TPixy.h``: ``getStart`` waits for two sync words,
takes two zero words for "no data" and drops a byte on 0x55AA; ``getBlocks`` reads blocks
up to the next frame's start, a zero word or any other word, and drops a block whose
checksum fails) and sends ``setServos`` / ``setBrightness`` / ``setLED`` as it does. It
runs against the emulator over its pty, and against the worked frames of docs/devices.md §6
byte for byte, with its own block encoder (§6's block table) checked against the same hex; the
emulator is checked to send those frames. Our codec against the same bytes, and its round
trips: tests/hw/pixy/test_pixy_pty.py.

What the camera sees is given to the emulator as ``Block`` / ``ColourCodeBlock`` (the
emulator's input type, imported for that alone): nothing of our codec makes or reads a byte
here, and what the client should read is written out as plain values.
"""

import struct
import time

import pytest
import serial

# the emulated camera, and the scene it sees (its input): the blocks are never used to
# make or read bytes here
from mssr_drake.hw.pixy import Block, ColourCodeBlock
from mssr_drake.hw.pixy.emulator import PixyEmulator
from pixy_worked import FORUM, ROW1, ROW2, ROW4, WORKED, ZEROS
from polling import DEADLINE, poll_until

# --- the client (docs/devices.md §6; the maker's library's logic, PXY-lib)

START_WORD, START_WORD_CC, START_WORDX = 0xAA55, 0xAA56, 0x55AA
MAX_SIGNATURE = 7
DEFAULT_BAUD = 19200                                   # [PXY-fw serial.cpp]


def colour_code(*signatures: int) -> int:
    """A colour code's octal digits are its tags' signatures."""
    return int("".join(str(s) for s in signatures), 8)


def encode_block(signature, x, y, width, height, angle=None) -> bytes:
    """Sync, checksum (sum of the data words mod 2¹⁶), the data words, low byte
    first; a colour-code block (``angle`` given) has sync 0xAA56 and a signed angle."""
    words = [signature, x, y, width, height] + ([] if angle is None else [angle & 0xFFFF])
    sync = START_WORD if angle is None else START_WORD_CC
    return struct.pack(f"<{2 + len(words)}H", sync, sum(words) & 0xFFFF, *words)


def encode_frame(*blocks) -> bytes:
    """One extra 0xAA55 word, then the blocks (each a tuple for ``encode_block``)."""
    return struct.pack("<H", START_WORD) + b"".join(encode_block(*b) for b in blocks)


class TPixyClient:
    """getStart / getBlocks / setServos / setBrightness / setLED over ``port`` (anything
    with pyserial's ``read(n)`` and ``write``). A read that gets nothing by ``deadline``
    seconds from the call raises TimeoutError (the library itself would wait forever)."""

    def __init__(self, port, *, timeout: float = 5.0):
        self.port, self.timeout = port, timeout
        self.skip_start = False
        self.cc = False
        self.checksum_errors = 0
        self.reorders = 0
        self._deadline = None

    def get_byte(self) -> int:
        while True:
            b = self.port.read(1)
            if b:
                return b[0]
            if time.monotonic() > self._deadline:
                raise TimeoutError("the camera sent nothing")

    def get_word(self) -> int:
        lo = self.get_byte()
        return (self.get_byte() << 8) | lo             # low byte first [PXY-lib]

    def get_start(self) -> bool:
        lastw = 0xFFFF
        while True:
            w = self.get_word()
            if w == 0 and lastw == 0:
                return False                           # two zero words: no data
            if w == START_WORD and lastw == START_WORD:
                self.cc = False
                return True
            if w == START_WORD_CC and lastw == START_WORD:
                self.cc = True
                return True
            if w == START_WORDX:                       # out of step: drop a byte
                self.reorders += 1
                self.get_byte()
            lastw = w

    def get_blocks(self, max_blocks: int = 1000) -> list[dict] | None:
        """One frame's blocks; None where get_start saw "no data"."""
        self._deadline = time.monotonic() + self.timeout
        if not self.skip_start:
            if not self.get_start():
                return None
        else:
            self.skip_start = False
        blocks = []
        while len(blocks) < max_blocks:
            checksum = self.get_word()
            if checksum == START_WORD:                 # the next frame's start
                self.skip_start, self.cc = True, False
                return blocks
            if checksum == START_WORD_CC:
                self.skip_start, self.cc = True, True
                return blocks
            if checksum == 0:
                return blocks
            words = [self.get_word() for _ in range(6 if self.cc else 5)]
            if sum(words) & 0xFFFF == checksum:
                block = dict(zip(("signature", "x", "y", "width", "height"), words))
                block["angle"] = (words[5] - 0x10000 if words[5] & 0x8000 else words[5]) \
                    if self.cc else 0
                blocks.append(block)
            else:
                self.checksum_errors += 1
            w = self.get_word()
            if w == START_WORD:
                self.cc = False
            elif w == START_WORD_CC:
                self.cc = True
            else:
                return blocks
        return blocks

    def set_servos(self, s0: int, s1: int) -> None:
        self.port.write(bytes([0x00, 0xFF]) + struct.pack("<HH", s0, s1))

    def set_brightness(self, brightness: int) -> None:
        self.port.write(bytes([0x00, 0xFE, brightness]))

    def set_led(self, r: int, g: int, b: int) -> None:
        self.port.write(bytes([0x00, 0xFD, r, g, b]))


class BytesPort:
    """Bytes as a port that has nothing more once they are read."""

    def __init__(self, data: bytes):
        self.data, self.i = bytes(data), 0

    def read(self, n):
        out = self.data[self.i:self.i + n]
        self.i += len(out)
        return out


def _client(data: bytes) -> TPixyClient:
    return TPixyClient(BytesPort(data), timeout=0.0)


def _as_dict(b: Block) -> dict:
    """What the client should read for a block the camera sees."""
    return {"signature": b.signature, "x": b.x, "y": b.y, "width": b.width,
            "height": b.height, "angle": getattr(b, "angle", 0)}


def _frames_until(client, predicate, seconds=DEADLINE):
    """get_blocks until ``predicate(result)`` holds (the first frame read may be cut)."""
    deadline = time.monotonic() + seconds
    seen = []
    while time.monotonic() < deadline:
        result = client.get_blocks()
        seen.append(result)
        if predicate(result):
            return result, seen
    raise AssertionError(f"not within {seconds} s; read {seen[-5:]}")


def _open(device, baud=DEFAULT_BAUD):
    return serial.Serial(device.path, baud, timeout=0.05)


# --- against the emulator over its pty

NORMAL = [Block(1, 100, 90, 12, 10), Block(3, 250, 95, 8, 8)]


def test_the_client_reads_normal_blocks():
    with PixyEmulator(blocks=lambda: NORMAL) as device:
        port = _open(device)
        client = TPixyClient(port)
        blocks, _ = _frames_until(client, lambda r: r)
        assert blocks == [_as_dict(b) for b in NORMAL]
        for _ in range(5):          # frame after frame, the same (between them: "no data")
            assert _frames_until(client, lambda r: r)[0] == [_as_dict(b) for b in NORMAL]
        assert client.checksum_errors == 0
        port.close()


def test_the_client_reads_colour_codes_first_and_after_normal_blocks():
    """A colour-coded landmark (the emulator's option) and a block given as a colour code:
    a frame of colour codes only starts ``AA55 AA56``; after a normal block they follow it."""
    code = colour_code(1, 2)
    assert code == 0o12 and colour_code(3, 4, 3) == 0o343
    shown = {"blocks": [Block(5, 60, 100, 10, 10),          # landmark 4 → code 0o12
                        ColourCodeBlock(0o343, 273, 170, 25, 8, -146)]}
    with PixyEmulator(blocks=lambda: shown["blocks"], colour_code_of_landmark={4: code}) as device:
        port = _open(device)
        client = TPixyClient(port)
        expected = [{"signature": 0o12, "x": 60, "y": 100, "width": 10, "height": 10, "angle": 0},
                    {"signature": 0o343, "x": 273, "y": 170, "width": 25, "height": 8,
                     "angle": -146}]
        blocks, _ = _frames_until(client, lambda r: r == expected)
        assert all(b["signature"] > MAX_SIGNATURE for b in blocks)
        shown["blocks"] = [ColourCodeBlock(0o21, 10, 20, 4, 4, 45), Block(2, 5, 6, 7, 8)]
        blocks, _ = _frames_until(client, lambda r: r and r[0]["signature"] == 2)
        assert blocks == [{"signature": 2, "x": 5, "y": 6, "width": 7, "height": 8, "angle": 0},
                          {"signature": 0o21, "x": 10, "y": 20, "width": 4, "height": 4,
                           "angle": 45}]
        assert client.checksum_errors == 0
        port.close()


def test_the_client_sees_no_data_when_nothing_is_in_view():
    """Nothing in view: zero words only, and getStart says "no data" (it does not block);
    blocks coming into view are read after that."""
    shown = {"blocks": []}
    with PixyEmulator(blocks=lambda: shown["blocks"]) as device:
        port = _open(device)
        client = TPixyClient(port)
        for _ in range(10):
            assert client.get_blocks() is None
        shown["blocks"] = NORMAL[:1]
        blocks, _ = _frames_until(client, lambda r: r)
        assert blocks == [_as_dict(NORMAL[0])]
        shown["blocks"] = []
        _frames_until(client, lambda r: r is None)
        port.close()


def test_at_19200_baud_a_frame_carries_what_the_line_can():
    """docs/devices.md §6: 2 + 14 n bytes a frame, ≈ 38 bytes a 20 ms frame at 19200 baud. Of
    six blocks a frame only the first two or three come (one begun is finished), the rest
    of the frame is tossed for the next one; at 115200 baud all six come."""
    six = [Block(k, 20 * k, 50, 6, 6) for k in range(1, 7)]
    with PixyEmulator(blocks=lambda: six) as device:
        port = _open(device)
        client = TPixyClient(port)
        _frames_until(client, lambda r: r)
        frames = [client.get_blocks() for _ in range(25)]
        assert all(f and 2 <= len(f) <= 3 for f in frames)
        assert all(f == [_as_dict(b) for b in six[:len(f)]] for f in frames)
        assert 2 <= device.blocks_sent / device.frames <= 3
        assert device.blocks_dropped >= 3 * (device.frames - 1)
        port.close()
    with PixyEmulator(blocks=lambda: six, baudrate=115200) as device:
        port = _open(device, 115200)
        client = TPixyClient(port)
        blocks, _ = _frames_until(client, lambda r: r and len(r) == 6)
        assert blocks == [_as_dict(b) for b in six]
        assert _frames_until(client, lambda r: r)[0] == blocks
        port.close()


def test_servo_brightness_and_led_commands_are_taken_and_frames_go_on():
    with PixyEmulator(blocks=lambda: NORMAL) as device:
        port = _open(device)
        client = TPixyClient(port)
        client.set_servos(500, 1000)
        port.write(b"\x12")                             # a stray byte: skipped
        client.set_brightness(80)
        client.set_led(255, 0, 16)
        client.set_servos(0, 250)
        poll_until(lambda: len(device.commands) >= 4)
        assert device.commands == [("servos", 500, 1000), ("brightness", 80),
                                   ("led", 255, 0, 16), ("servos", 0, 250)]
        assert device.servos == (0, 250) and device.brightness == 80
        assert device.led == (255, 0, 16) and device.ignored_bytes == 1
        for _ in range(3):
            assert _frames_until(client, lambda r: r)[0] == [_as_dict(b) for b in NORMAL]
        port.close()


# --- docs/devices.md §6, "Worked frames", byte for byte (pixy_worked.py, beside this file):
# the client's encoder, the client, the emulator

def _block(signature, x, y, width, height, angle=0) -> dict:
    return {"signature": signature, "x": x, "y": y, "width": width, "height": height,
            "angle": angle}


@pytest.mark.parametrize("data, blocks, checksum", WORKED)
def test_worked_frames_byte_for_byte(data, blocks, checksum):
    assert encode_frame(*blocks) == data
    last = encode_block(*blocks[-1])
    assert data.endswith(last) and struct.unpack_from("<H", last, 2)[0] == checksum
    client = _client(data + ZEROS)
    assert client.get_blocks() == [_block(*b) for b in blocks]
    assert client.checksum_errors == client.reorders == 0


@pytest.mark.parametrize("data, blocks, checksum", WORKED[:4])
def test_the_emulator_sends_the_worked_frames(data, blocks, checksum):
    """The camera seeing a row's blocks sends the row's bytes, then zero words; the client
    reads them. (FORUM2 is a forum dump, not a row of the page.)"""
    scene = [Block(*b) if len(b) == 5 else ColourCodeBlock(*b) for b in blocks]
    with PixyEmulator(blocks=lambda: scene) as device:
        port = _open(device)
        raw, deadline = b"", time.monotonic() + DEADLINE
        while raw.count(data + b"\x00\x00") < 2 and time.monotonic() < deadline:
            raw += port.read(64)
        assert raw.count(data + b"\x00\x00") >= 2          # frame after frame, whole
        client = TPixyClient(port)
        assert _frames_until(client, lambda r: r)[0] == [_block(*b) for b in blocks]
        assert client.checksum_errors == 0
        port.close()


def test_a_frame_that_starts_with_a_colour_code_is_its_own():
    assert _client(FORUM + ROW2 + ZEROS).get_blocks() == [_block(0o343, 273, 170, 25, 8, 146),
                                                          _block(2, 40, 150, 8, 6)]
    client = _client(ROW1 + FORUM + ROW2 + ZEROS)
    assert client.get_blocks() == [_block(1, 160, 100, 20, 10)]
    assert client.get_blocks() == [_block(0o343, 273, 170, 25, 8, 146), _block(2, 40, 150, 8, 6)]


def test_a_bad_checksum_drops_the_block_and_the_frame_goes_on():
    for first, later, left in ((ROW4, ROW2, _block(2, 40, 150, 8, 6)),
                               (ROW1, FORUM[2:], _block(0o343, 273, 170, 25, 8, 146))):
        bad = bytearray(first)
        bad[6] ^= 0x01                                  # the first block's first field
        client = _client(bytes(bad) + later + ZEROS)
        assert client.get_blocks() == [left]
        assert client.checksum_errors == 1


def test_bytes_out_of_step_resynchronise_by_one_byte():
    """A byte lost or added puts the reader a byte off: it reads the sync as 0x55AA and
    drops one byte. The maker's client loses that frame and reads the next."""
    client = _client(b"\xAA" + ROW1 + ROW4 + ZEROS)
    assert client.get_blocks() == [_block(0o12, 200, 80, 30, 12, -45)]
    assert client.reorders == 1
