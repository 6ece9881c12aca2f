"""The LMS emulator as another program's driver sees it.

The client below is written from SICK's telegram listing as docs/devices.md §1 restates it —
its own CRC, framing and requests, nothing of ``mssr_drake.hw.lms2xx`` — and does what a
stock LMS 2xx driver does at start-up (sicktoolbox, LMS-py): status, type, variant,
configuration read and write in installation mode, baud change, monitoring-mode streaming,
then the error memory, a reset, and the scanner's silence and NAK where the listing has them.
"""

import math
import time

import pytest
import serial

from mssr_drake.hw.lms2xx.emulator import Lms2xxEmulator
from polling import DEADLINE

ACK, NAK = 0x06, 0x15
#: The reply codes a stream sends unasked (B0, B6, B7, BE, BF, F5).
STREAMED = (0xB0, 0xB6, 0xB7, 0xBE, 0xBF, 0xF5)


def crc(data: bytes) -> int:
    """The listing's CRC as docs/devices.md §1 restates it [SICK §9]."""
    value = prev = 0
    for b in data:
        value = (((value & 0x7FFF) << 1) ^ 0x8005) if value & 0x8000 else (value << 1) & 0xFFFF
        value ^= (prev << 8) | b
        prev = b
    return value


def telegram(body: bytes, address: int = 0) -> bytes:
    head = bytes([0x02, address, len(body) & 0xFF, len(body) >> 8]) + body
    c = crc(head)
    return head + bytes([c & 0xFF, c >> 8])


class Client:
    def __init__(self, path: str):
        self.port = serial.Serial(path, 9600, timeout=0.01)
        self.pending = bytearray()

    def baud(self, rate: int) -> None:
        self.port.baudrate = rate

    def read_item(self, timeout: float = DEADLINE):
        """The next lone ACK/NAK byte (an int) or whole reply telegram (bytes), or None."""
        deadline = time.monotonic() + timeout
        while True:
            buf = self.pending
            while buf and buf[0] not in (0x02, ACK, NAK):
                del buf[0]
            if buf and buf[0] in (ACK, NAK):
                b = buf[0]
                del buf[0]
                return b
            if len(buf) >= 4:
                end = 4 + (buf[2] | buf[3] << 8) + 2
                if len(buf) >= end:
                    frame = bytes(buf[:end])
                    if crc(frame[:-2]) == frame[-2] | frame[-1] << 8:
                        del buf[:end]
                        return frame
                    del buf[0]
                    continue
            if time.monotonic() > deadline:
                return None
            self.pending += self.port.read(4096)

    def request(self, body: bytes, address: int = 0, timeout: float = DEADLINE,
                reply: int | None = None) -> bytes:
        """Sends a request; expects ACK, then returns the reply telegram (streamed B0
        telegrams meanwhile are skipped, as drivers do; ``reply``: the first telegram
        with that code, a 92 included). A streamed telegram that was on its way when the
        request went out may come before the ACK: skipped too."""
        self.port.reset_input_buffer()
        self.pending.clear()
        self.port.write(telegram(body, address))
        item = self.read_item(timeout)
        while isinstance(item, bytes) and item[4] in STREAMED:
            item = self.read_item(timeout)
        assert item == ACK
        while True:
            item = self.read_item(timeout)
            assert item is not None, f"no reply to {body.hex()}"
            if isinstance(item, bytes) and (item[4] in (reply, 0x92) if reply is not None
                                            else item[4] != 0xB0):
                return item

    def silence(self, seconds: float = 0.3) -> bytes:
        time.sleep(seconds)
        return self.port.read(4096)


@pytest.fixture
def scanner():
    with Lms2xxEmulator() as device:
        client = Client(device.path)
        yield device, client
        client.port.close()


def test_a_stock_start_up_sequence(scanner):
    device, c = scanner
    status = c.request(b"\x31")
    assert status[2:4] == bytes([0x9A, 0x00]) and status[4] == 0xB1       # 152 data bytes
    data = status[5:-3]
    assert data[0:7] == b"V02.10 " and data[7] == 0x25                     # version, mode
    assert int.from_bytes(data[106:108], "little") == 180                  # factory variant
    assert int.from_bytes(data[108:110], "little") == 50                   # 180°/0.5°
    assert int.from_bytes(data[115:117], "little") == 0x8067               # 9600 baud
    assert data[121] == 0x00                                               # an LMS-211: cm
    assert status[-3] == 0x10                                              # healthy

    assert c.request(b"\x20\x25") == bytes.fromhex("02800300A0001016 0A")
    kind = c.request(b"\x3A")
    assert kind[4] == 0xBA and kind[5:-3] == b"LMS211;30106;V02.10 "
    # docs/devices.md §1, "Worked telegrams": variant 180°/0.5°, its reply byte for byte
    assert c.request(bytes.fromhex("3BB4003200")) == bytes.fromhex("028007 00BB01B4003200 10039D")
    assert c.request(bytes.fromhex("3BB4006400")) == bytes.fromhex("028007 00BB01B4006400 105B30")
    refused = c.request(bytes.fromhex("3BB4001900"))                        # 0.25° needs 100°
    assert refused[5:10] == bytes.fromhex("00B4006400")                    # kept: 180°/1°

    config = c.request(b"\x74")
    assert config[2:4] == bytes([0x24, 0x00]) and config[4] == 0xF4
    block = bytearray(config[5:-3])
    assert len(block) == 34 and block[5] == 0x00 and block[6] == 0x00 and block[9] == 2
    block[5], block[6] = 0x01, 0x01                  # reflector levels, mm
    assert c.request(b"\x77" + block)[4] == 0x92     # not in installation mode: refused
    assert c.request(b"\x20\x00SICK_LMS") == bytes.fromhex("028003 00A000 10160A")
    written = c.request(b"\x77" + block)
    assert written[4] == 0xF7 and written[5] == 0x01 and written[6:-3] == block
    assert c.request(b"\x20\x25")[5] == 0x00
    assert c.request(b"\x74")[5:-3] == block and device.eeprom_writes == 1

    assert c.request(b"\x20\x40") == bytes.fromhex("028003 00A000 10160A")   # at 9600 still
    c.baud(38400)
    status = c.request(b"\x31")
    assert int.from_bytes(status[5 + 115:5 + 117], "little") == 0x8019       # 38400 now
    assert status[5 + 101] == 0x01 and status[5 + 121] == 0x01

    assert c.request(b"\x20\x24")[5] == 0x00                                # stream
    scans = []
    deadline = time.monotonic() + DEADLINE
    while len(scans) < 3 and time.monotonic() < deadline:
        item = c.read_item(0.5)
        if isinstance(item, bytes) and item[4] == 0xB0:
            scans.append(item)
    assert len(scans) == 3
    for s in scans:
        info = s[5] | s[6] << 8
        assert info & 0x3FF == 181 and info >> 14 == 0b01                     # 181 values, mm
        assert len(s) == 4 + 1 + 2 + 2 * 181 + 1 + 2
    assert c.request(b"\x20\x25")[5] == 0x00                                # stream ends
    c.pending.clear()
    assert not [b for b in c.silence(0.3) if b == 0x02]                     # nothing more


def test_errors_refusals_and_silence(scanner):
    device, c = scanner
    assert c.request(b"\x32") == bytes.fromhex("02800200B2103F13")           # no errors
    assert c.request(b"\x99") == bytes.fromhex("0280020092107F33")           # unknown: 92
    assert c.request(b"\x20\x00SICK_LMT") == bytes.fromhex("028003 00A001 10140B")
    assert c.request(b"\x20\x30SICK_LMS")[5] == 0x00                         # password test
    counters = c.request(b"\x35")
    assert counters[4] == 0xB5 and int.from_bytes(counters[7:9], "little") >= 1

    c.port.write(telegram(b"\x31", address=0x05))                           # another scanner
    assert c.silence() == b"" and device.ignored == 1
    bad = bytearray(telegram(b"\x31"))
    bad[-1] ^= 0xFF
    c.port.write(bad)
    assert c.silence() == bytes([NAK])                                      # NAK only
    time.sleep(0.03)                                                        # ≥ 30 ms after NAK
    assert c.request(b"\x31")[4] == 0xB1

    half = telegram(b"\x31")
    c.port.write(half[:3])
    time.sleep(0.05)                                                        # a gap > 6 ms
    c.port.write(half[3:])
    assert c.silence() == b"" and device.dropped == 1


def test_reset_answers_91_then_the_power_on_telegram_at_9600(scanner):
    device, c = scanner
    assert c.request(b"\x20\x41")[5] == 0x00                                 # 19200
    c.baud(19200)
    assert c.request(b"\x10") == bytes.fromhex("0280020091107930")
    c.baud(9600)                                                            # back at 9600
    power_on = c.read_item()
    assert isinstance(power_on, bytes) and power_on[4] == 0x90
    assert power_on[5:-3] == b"LMS211;30106;V02.10 "
    status = c.request(b"\x31")
    assert status[5 + 7] == 0x25 and int.from_bytes(status[5 + 115:5 + 117], "little") == 0x8067


def test_an_addressed_scanner_answers_its_address_and_the_broadcast():
    with Lms2xxEmulator(scanner_address=3) as device:
        c = Client(device.path)
        reply = c.request(b"\x31", address=3)
        assert reply[1] == 0x83 and reply[5 + 119] == 3
        assert c.request(b"\x31", address=0)[1] == 0x83
        c.port.write(telegram(b"\x31", address=1))
        assert c.silence() == b""
        c.port.close()


# --- the other value formats, as a sicktoolbox-like client asks for them (the requests and
# the layouts as docs/devices.md §1 gives them, from sicktoolbox and the listing)

def u16(data: bytes, at: int) -> int:
    return data[at] | data[at + 1] << 8


def check_frame(frame: bytes, command: int, data_bytes: int) -> bytes:
    """LEN, reply address, command, status and CRC of a reply; its data."""
    assert frame[0] == 0x02 and frame[1] == 0x80 and frame[4] == command
    assert u16(frame, 2) == 1 + data_bytes + 1 and len(frame) == 4 + u16(frame, 2) + 2
    assert frame[-3] == 0x10 and u16(frame, len(frame) - 2) == crc(frame[:-2])
    return frame[5:-3]


def stream_frames(c: Client, command: int, count: int, timeout: float = DEADLINE) -> list:
    frames, deadline = [], time.monotonic() + timeout
    while len(frames) < count and time.monotonic() < deadline:
        item = c.read_item(0.5)
        if isinstance(item, bytes) and item[4] == command:
            frames.append(item)
    assert len(frames) == count, f"{len(frames)} of {count} {command:02X} telegrams"
    return frames


REFUSED = bytes.fromhex("0280020092107F33")


def wall_ahead(n: int, at_mm: int = 1500) -> list:
    """A wall 1.5 m ahead across a 180° field of n beams: d = 1500 / sin θ (mm), no echo
    (1FFF) beyond 8 m."""
    theta = [math.radians(180 * i / (n - 1)) for i in range(n)]
    return [round(at_mm / math.sin(t)) if math.sin(t) > at_mm / 8000 else 0x1FFF for t in theta]


def test_the_30h_value_requests():
    with Lms2xxEmulator(scan_words=lambda n: wall_ahead(n)) as device:   # 180°/0.5°, cm
        c = Client(device.path)
        # minimum vertical distance: one value, the wall's 150 cm
        data = check_frame(c.request(b"\x30\x02", reply=0xB0), 0xB0, 4)
        assert u16(data, 0) == 0x0001 and u16(data, 2) == 150
        # taught data of an LMS with no fields taught: the variant's count of zero words
        taught = check_frame(c.request(b"\x30\x03", reply=0xB0), 0xB0, 2 + 2 * 361)
        assert u16(taught, 0) == 361 and not any(taught[2:])
        every = {6: 181, 7: 19}                                  # every 2nd, every 20th
        whole = [round(w / 10) if w != 0x1FFF else 0x1FFF for w in wall_ahead(361)]
        for kind, n in every.items():
            data = check_frame(c.request(bytes([0x30, kind]), reply=0xB0), 0xB0, 2 + 2 * n)
            assert u16(data, 0) == n                              # cm, not a partial scan
            step = 2 if kind == 6 else 20
            assert [u16(data, 2 + 2 * i) for i in range(n)] == whole[::step]
        # the current partial scan: x.00 (181 values), then x.50 (180), bit 13 set
        for n, offset, first in ((181, 0, whole[0]), (180, 2, whole[1])):
            data = check_frame(c.request(b"\x30\x08", reply=0xB0), 0xB0, 2 + 2 * n)
            assert u16(data, 0) == n | offset << 11 | 1 << 13 and u16(data, 2) == first
        assert c.request(b"\x30\x04", reply=0xB0) == REFUSED      # not emulated: refused
        c.port.close()


def test_mean_sub_range_and_field_value_streams():
    calls = []

    def scans(n):                    # each scan 50 mm further; beam i 10·i mm further
        calls.append(len(calls))
        return [2000 + 50 * calls[-1] + 10 * i for i in range(n)]

    with Lms2xxEmulator(scan_words=scans, unit=1) as device:                  # mm
        c = Client(device.path)
        assert c.request(bytes.fromhex("3BB4006400"))[5] == 0x01   # 180°/1°: 181 values
        assert c.request(b"\x20\x40")[5] == 0x00
        c.baud(38400)
        # means of 5 scans (sicktoolbox: 2 to 250), B6: samples, info word, the means
        for n in (1, 251):
            assert c.request(bytes([0x20, 0x26, n])) == REFUSED
        calls.clear()
        assert c.request(b"\x20\x26\x05") == bytes.fromhex("028003 00A000 10160A")
        data = check_frame(stream_frames(c, 0xB6, 1)[0], 0xB6, 1 + 2 + 2 * 181)
        assert data[0] == 5 and u16(data, 1) == 181 | 1 << 14
        assert [u16(data, 3 + 2 * i) for i in (0, 180)] == [2100, 3900]   # calls 0–4: 2 on
        # a sub-range, 1-based (sicktoolbox's example: 1 to 22 of 0.5°); B7: start, stop
        for bad in ((0, 5), (6, 5), (1, 182)):
            assert c.request(b"\x20\x27" + bytes([bad[0], 0, bad[1], 0])) == REFUSED
        assert c.request(bytes.fromhex("2027 0100 1600"))[5] == 0x00
        data = check_frame(stream_frames(c, 0xB7, 1)[0], 0xB7, 4 + 2 + 2 * 22)
        assert (u16(data, 0), u16(data, 2), u16(data, 4)) == (1, 22, 22 | 1 << 14)
        assert u16(data, 6 + 2 * 21) - u16(data, 6) == 210                 # beams 1 … 22
        # means of a sub-range, BF: samples, start, stop, info word, the means
        assert c.request(bytes.fromhex("2028 02 0A00 0C00"))[5] == 0x00
        data = check_frame(stream_frames(c, 0xBF, 1)[0], 0xBF, 5 + 2 + 2 * 3)
        assert (data[0], u16(data, 1), u16(data, 3), u16(data, 5)) == (2, 10, 12, 3 | 1 << 14)
        # measured values with field values, BE as B7 (no fields configured: no field bits)
        assert c.request(bytes.fromhex("2029 B000 B500"))[5] == 0x00
        data = check_frame(stream_frames(c, 0xBE, 1)[0], 0xBE, 4 + 2 + 2 * 6)
        assert (u16(data, 0), u16(data, 2), u16(data, 4)) == (176, 181, 6 | 1 << 14)
        assert all(u16(data, 6 + 2 * i) >> 13 == 0 for i in range(6))
        # the minimum of each of 2 segments, B0 with 2 values
        assert c.request(bytes.fromhex("202C 0200 0100 0A00 0B00 1400"))[5] == 0x00
        data = check_frame(stream_frames(c, 0xB0, 1)[0], 0xB0, 2 + 4)
        assert u16(data, 0) == 2 | 1 << 14 and u16(data, 4) - u16(data, 2) == 100
        assert c.request(b"\x20\x25")[5] == 0x00
        c.pending.clear()
        assert not [b for b in c.silence(0.2) if b == 0x02]                # the stream ended
        c.port.close()


def test_reflectivity_as_carmen_streams_it_on_an_lms211_and_not_on_an_lms200():
    """CARMEN's sick.c, remission mode: the rate probe ``30 05 B4``; installation mode;
    500 000 baud; 180°/1° (laser_main.c: remission only at 1°); 74h, and 77h with
    measuring mode 0Dh (remission normalised) when it differs; ``20 2B 01 00 01 00 n 00``
    (k = 1, beams 1 … n, n the scan's count); then F5 telegrams read as
    sick_process_packet_remission reads them: k, a, b, the info word (count & 0x3FFF, unit
    bits 14–15), and per beam a u16 distance and a u16 reflectivity, interleaved."""
    def scan(n):                     # beam i (0-based) at 2 m + i cm, reflector level i % 8
        return [(2000 + 10 * i) | (i % 8) << 13 for i in range(n)]

    with Lms2xxEmulator(scan_words=scan) as device:                  # an LMS211, cm
        c = Client(device.path)
        assert c.request(b"\x30\x05\xB4") == REFUSED       # any telegram proves the rate
        assert c.request(b"\x20\x00SICK_LMS")[5] == 0x00
        assert c.request(b"\x20\x48")[5] == 0x00
        c.baud(500000)
        request = bytes.fromhex("202B 0100 0100 B500")          # k = 1, beams 1 … 181
        assert c.request(request) == REFUSED                   # 180°/0.5° still: not at 1°
        assert c.request(bytes.fromhex("3BB4006400"))[5] == 0x01
        config = bytearray(check_frame(c.request(b"\x74"), 0xF4, 34))
        assert (config[5], config[6]) == (0x00, 0x00)           # factory: mode 00, cm
        config[5] = 0x0D                                        # CARMEN's REMISSION_NORM
        written = check_frame(c.request(b"\x77" + config), 0xF7, 35)
        assert written == b"\x01" + config
        for bad in ("0000", "0600" + "01000100" * 6,            # 0 or 6 ranges
                    "0100 0100 B600", "0100 0000 0500",         # beam 182; beam 0
                    "0200 0100 B500 0100 B500"):                # 2 · 181 beams: > 812 bytes
            assert c.request(b"\x20\x2B" + bytes.fromhex(bad)) == REFUSED
        assert c.request(request) == bytes.fromhex("028003 00A000 10160A")
        for frame in stream_frames(c, 0xF5, 2):
            assert len(frame) == 4 + u16(frame, 2) + 2 == 8 + 8 + 4 * 181   # 740 ≤ 812
            data = check_frame(frame, 0xF5, 8 + 4 * 181)          # LEN, status 10, CRC
            assert (u16(data, 0), u16(data, 2), u16(data, 4)) == (1, 1, 181)    # k, a, b
            assert u16(data, 6) & 0x3FFF == 181 and u16(data, 6) >> 14 == 0     # cm
            assert u16(data, 6) & 0x2000 == 0                      # no partial-scan flag
            pairs = [(u16(data, 8 + 4 * i), u16(data, 10 + 4 * i)) for i in range(181)]
            assert pairs == [(200 + i, round((i % 8) * 255 / 7)) for i in range(181)]
        # two ranges (sicktoolbox: up to 5); each (a, b, info, pairs): this project's guess
        assert c.request(bytes.fromhex("202B 0200 0A00 0C00 6400 6500"))[5] == 0x00
        data = check_frame(stream_frames(c, 0xF5, 1)[0], 0xF5, 2 + 6 + 12 + 6 + 8)
        assert u16(data, 0) == 2
        assert (u16(data, 2), u16(data, 4), u16(data, 6) & 0x3FF) == (10, 12, 3)
        assert [u16(data, 8 + 4 * i) for i in range(3)] == [209, 210, 211]
        assert (u16(data, 20), u16(data, 22), u16(data, 24) & 0x3FF) == (100, 101, 2)
        assert [u16(data, 26 + 4 * i) for i in range(2)] == [299, 300]
        assert c.request(b"\x20\x25")[5] == 0x00
        c.pending.clear()
        assert not [b for b in c.silence(0.1) if b == 0x02]                # the stream ended
        c.port.close()
    with Lms2xxEmulator(type_string="LMS200;30106") as device:
        c = Client(device.path)
        assert c.request(bytes.fromhex("3BB4006400"))[5] == 0x01
        assert c.request(request) == REFUSED                   # no reflectivity
        c.port.close()


def test_a_refused_mode_change_01_is_the_password_02_a_fault(scanner):
    device, c = scanner
    device.fault = True
    assert c.request(b"\x31")[5 + 8] == 0x01                  # B1 offset 8: defective
    assert c.request(b"\x20\x00SICK_LMT") == bytes.fromhex("028003 00A001 10140B")
    assert c.request(b"\x20\x00SICK_LMS")[5] == 0x02          # the password is right
    for mode in (b"\x24", b"\x40", b"\x10"):                   # stream, baud, diagnostic
        assert c.request(b"\x20" + mode)[5] == 0x02
    assert c.request(b"\x31")[5 + 7] == 0x25 and device.baud == 9600   # nothing switched
    device.fault = False
    assert c.request(b"\x20\x00SICK_LMS")[5] == 0x00 and c.request(b"\x31")[5 + 8] == 0


def test_diagnostic_mode_and_configuration_part_2(scanner):
    device, c = scanner
    assert c.request(b"\x20\x10") == bytes.fromhex("028003 00A000 10160A")
    assert c.request(b"\x31")[5 + 7] == 0x10                                 # B1: diagnostic
    part2 = check_frame(c.request(b"\x7B"), 0xFB, 32)
    assert part2 == bytes(32)                                                # factory: zero
    block = bytes(range(1, 33))
    assert c.request(b"\x7C" + block) == REFUSED                  # not in installation mode
    assert c.request(b"\x20\x00SICK_LMS")[5] == 0x00
    assert c.request(b"\x7C" + block[:31]) == REFUSED              # not the block's length
    written = check_frame(c.request(b"\x7C" + block), 0xFC, 33)
    assert written == b"\x01" + block and device.eeprom_writes == 1
    assert c.request(b"\x20\x25")[5] == 0x00
    assert check_frame(c.request(b"\x7B"), 0xFB, 32) == block
