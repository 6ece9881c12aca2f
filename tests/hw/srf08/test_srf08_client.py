"""The USB-I2C adapter and SRF08 emulator as other people's software sees it: a client
written from docs/devices.md §5 (not from our driver, which it does not import), as typical
USB-I2C Python code does it — pyserial at 19200 8N2, one command in one write, wait for
the answer (0.5 s) — over the emulator's pty; and the worked bytes of docs/devices.md §5: the
client's own requests against the row's hex, and the emulator's answers to that hex. (Our
codec against the same rows: tests/hw/srf08/test_srf08_pty.py.)

Timing: a ranging's length is checked from below (it cannot end before its time), and the
busy window is made wide (``ranging_time``) where a check must fall inside it, so the
tests hold on a loaded machine."""

import time

import pytest
import serial

from mssr_drake.hw.srf08.emulator import Srf08Emulator

RANGING_S = 0.065                   # a ranging takes 65 ms by default [SRF]

# --- the client


class UsbI2c:
    def __init__(self, path):
        self.port = serial.Serial(path, baudrate=19200, bytesize=8, parity="N", stopbits=2,
                                  timeout=0.5)
        self.sent = []                  # every command written, in order

    def close(self):
        self.port.close()

    def transfer(self, data: bytes, answer: int) -> bytes:
        self.sent.append(bytes(data))
        self.port.write(data)
        self.port.flush()
        return self.port.read(answer)

    def write(self, address, register, data) -> int:
        """0x55 addr reg count data…: the status byte (0 = failed)."""
        (status,) = self.transfer(bytes([0x55, address, register, len(data), *data]), 1)
        return status

    def read(self, address, register, count) -> bytes:
        return self.transfer(bytes([0x55, address | 1, register, count]), count)

    def wait_ranged(self, address, timeout=2.0) -> float:
        """Polls register 0 until it is no longer 0xFF (the ranging done); the time that
        took. Fails after ``timeout`` s."""
        t0 = time.monotonic()
        while self.read(address, 0, 1) == b"\xff":
            assert time.monotonic() - t0 < timeout, "still ranging"
            time.sleep(0.002)
        return time.monotonic() - t0

    def range_cm(self, address, command=0x51, timeout=2.0):
        """Start a ranging, poll register 0 until it is no longer 0xFF, read registers
        2–3 (as the SRF08 page's "checking for completion of ranging")."""
        assert self.write(address, 0, [command]) != 0
        self.wait_ranged(address, timeout)
        hi, lo = self.read(address, 2, 2)
        return (hi << 8) | lo


@pytest.fixture
def bus():
    echoes = {0xE0: 3.0, 0xE2: 3.0, 0xE4: [0.5, 1.2, 2.0]}
    with Srf08Emulator(range_m=lambda a: echoes.get(a, 1.0), present=(0xE0, 0xE2, 0xE4),
                       light=lambda a: 0x42) as device:
        client = UsbI2c(device.path)
        yield device, client
        client.close()


def test_the_client_opens_the_adapter_at_8n2(bus):
    device, client = bus
    assert device.host_stopbits() == 2 and device.host_baud() == 19200


def test_revisions_of_the_sonars_and_of_the_adapter(bus):
    _, client = bus
    assert client.read(0xE0, 0, 1) == bytes([10])           # the software revision
    assert client.transfer(bytes([0x5A, 0x01, 0x00, 0x00]), 1) == bytes([7])   # REVISION
    assert client.transfer(bytes([0x5A, 0x12, 0x00, 0x00]), 4) == b"\x03\xff\x03\xff"
    assert client.transfer(bytes([0x5A, 0x10, 0x0E, 0x00]), 1) == b"\x0e"     # SETPINS
    assert client.transfer(bytes([0x5A, 0x11, 0x00, 0x00]), 1) == b"\x0e"     # GETPINS


def test_a_ranging_takes_65_ms_then_reads_in_cm_inches_and_us(bus):
    _, client = bus
    t0 = time.monotonic()                                   # (before: the ranging's start)
    assert client.write(0xE0, 0, [0x51]) == 0x01
    client.wait_ranged(0xE0)
    assert time.monotonic() - t0 >= RANGING_S - 0.001       # not done before its time
    assert client.read(0xE0, 2, 2) == bytes([0x01, 0x2C])  # 300 cm
    rev, light, hi, lo = client.read(0xE0, 0, 4)
    assert (rev, light, (hi << 8) | lo) == (10, 0x42, 300)
    assert client.range_cm(0xE0, 0x50) == 118               # 3 m in inches
    assert client.range_cm(0xE0, 0x52) == pytest.approx(2 * 3.0 / 343 * 1e6, abs=1)


def test_a_ranging_sonar_is_deaf_until_done():
    """A ranging made 1 s long (the emulator's ``ranging_time``) so that the reads right
    after the start fall inside it on a loaded machine too."""
    with Srf08Emulator(range_m=lambda a: 3.0, present=(0xE0,), ranging_time=1.0) as device:
        client = UsbI2c(device.path)
        t0 = time.monotonic()
        assert client.write(0xE0, 0, [0x51]) == 0x01
        assert client.read(0xE0, 0, 1) == b"\xff"               # deaf while ranging
        assert client.write(0xE0, 0, [0x51]) == 0x00            # (no acknowledge either)
        client.wait_ranged(0xE0, timeout=5.0)
        assert time.monotonic() - t0 >= 1.0 - 0.001
        assert client.read(0xE0, 2, 2) == bytes([0x01, 0x2C])
        assert device.rangings == 1                             # the second start: refused
        client.close()


def test_seventeen_echoes_and_ann_mode(bus):
    _, client = bus
    assert client.range_cm(0xE4) == 50
    data = client.read(0xE4, 2, 8)
    assert [(data[i] << 8) | data[i + 1] for i in range(0, 8, 2)] == [50, 120, 200, 0]
    assert client.range_cm(0xE4, 0x54) == 50                # ANN mode: nearest in 2–3
    slots = client.read(0xE4, 4, 32)
    hits = [k for k, v in enumerate(slots) if v]
    slot = lambda m: int(2 * m / 343 / 2048e-6)             # noqa: E731
    assert hits == [slot(0.5), slot(1.2), slot(2.0)]


def test_the_range_register_limits_the_range_and_the_ranging_time():
    """Rangings made 1 s long at range register 255 (``ranging_time``): at 24 one takes
    25/256 of that, far enough below the full time to tell on a loaded machine."""
    echoes = {0xE0: 3.0, 0xE4: 0.5}
    with Srf08Emulator(range_m=lambda a: echoes[a], present=(0xE0, 0xE4),
                       ranging_time=1.0) as device:
        client = UsbI2c(device.path)
        assert client.write(0xE0, 2, [24]) == 0x01          # (24 + 1) × 43 mm ≈ 1.1 m
        assert client.write(0xE0, 1, [8]) == 0x01           # and a lower gain
        t0 = time.monotonic()
        assert client.range_cm(0xE0, timeout=5.0) == 0      # 3 m: beyond its reach
        short = time.monotonic() - t0
        assert 25 / 256 - 0.001 <= short < 0.6              # (1 s × 25 / 256 ≈ 0.1 s)
        t0 = time.monotonic()
        assert client.range_cm(0xE4, timeout=5.0) == 50     # the others at power-up: 255
        assert time.monotonic() - t0 >= 1.0 - 0.001
        client.close()


def test_broadcast_ranging_and_reading_each_at_its_address(bus):
    device, client = bus
    before = device.rangings
    assert client.write(0x00, 0, [0x51]) == 0x01
    time.sleep(0.1)
    assert device.rangings == before + 3
    assert [client.read(a, 2, 2) for a in (0xE0, 0xE2)] == [b"\x01\x2c"] * 2
    assert client.read(0xE4, 2, 2) == b"\x00\x32"


def test_an_absent_address_is_not_acknowledged(bus):
    _, client = bus
    assert client.write(0xE8, 0, [0x51]) == 0x00
    assert client.read(0xE8, 0, 1) == b"\xff"


def test_changing_an_address_takes_four_writes_with_nothing_between():
    with Srf08Emulator(present=(0xE0,)) as device:
        client = UsbI2c(device.path)
        for b in (0xA0, 0xAA, 0xA5, 0xF2):
            assert client.write(0xE0, 0, [b]) == 0x01
        assert client.write(0xE0, 0, [0x51]) == 0x00            # no longer at E0
        assert client.read(0xF2, 0, 1) == bytes([10])
        assert device.present == {0xF2}
        # a read in the middle breaks the sequence
        for b in (0xA0, 0xAA):
            client.write(0xF2, 0, [b])
        client.read(0xF2, 0, 1)
        for b in (0xA5, 0xE6):
            client.write(0xF2, 0, [b])
        assert device.present == {0xF2}
        client.close()


def test_single_byte_multi_byte_and_two_byte_address_commands(bus):
    _, client = bus
    client.range_cm(0xE0)
    assert client.transfer(bytes([0x53, 0xE0, 0x02]), 1) == b"\x01"   # pointer to 2
    assert client.transfer(bytes([0x53, 0xE1]), 1) == b"\x01"         # reg 2: 0x01
    assert client.transfer(bytes([0x54, 0xE1, 0x01]), 1) == b"\x2c"   # then reg 3
    assert len(client.transfer(bytes([0x56, 0xE1, 0x00, 0x00, 0x02]), 2)) == 2
    assert client.transfer(bytes([0x56, 0xE8, 0x00, 0x00, 0x01, 0x00]), 1) == b"\x00"


def test_a_command_with_a_gap_is_dropped(bus):
    device, client = bus
    client.port.write(bytes([0x55, 0xE1, 0x00]))
    time.sleep(0.3)                                          # the adapter resynchronises
    client.port.write(bytes([0x01]))
    assert client.port.read(1) == b""
    assert client.read(0xE0, 0, 1) == bytes([10])            # and takes the next command
    assert device.commands.dropped >= 1


# --- docs/devices.md §5, "Worked bytes", byte for byte


def test_the_client_sends_the_worked_bytes_and_gets_their_answers():
    with Srf08Emulator(range_m=lambda a: 3.0, present=(0xE0, 0xE2),
                       light=lambda a: 0x42) as device:
        client = UsbI2c(device.path)
        assert client.write(0xE2, 0, [0x51]) == 0x01
        assert client.sent[-1] == bytes.fromhex("55 E2 00 01 51")
        client.wait_ranged(0xE2)
        assert client.read(0xE2, 2, 2) == bytes.fromhex("01 2C")
        assert client.sent[-1] == bytes.fromhex("55 E3 02 02")
        assert client.write(0x00, 0, [0x51]) == 0x01
        assert client.sent[-1] == bytes.fromhex("55 00 00 01 51")
        client.wait_ranged(0xE0)
        assert client.read(0xE0, 0, 4) == bytes([10, 0x42, 0x01, 0x2C])
        assert client.sent[-1] == bytes.fromhex("55 E1 00 04")
        assert client.write(0xE0, 2, [24]) == 0x01
        assert client.sent[-1] == bytes.fromhex("55 E0 02 01 18")
        for b in (0xA0, 0xAA, 0xA5, 0xF2):
            assert client.write(0xE0, 0, [b]) == 0x01
        assert client.sent[-4:] == [bytes.fromhex(f"55 E0 00 01 {b}")
                                    for b in ("A0", "AA", "A5", "F2")]
        assert device.present == {0xE2, 0xF2}
        client.close()


def test_the_emulator_answers_the_worked_bytes():
    with Srf08Emulator(range_m=lambda a: 3.0, present=(0xE0, 0xE2),
                       light=lambda a: 0x42) as device:
        client = UsbI2c(device.path)
        assert client.transfer(bytes.fromhex("55 E2 00 01 51"), 1) == b"\x01"
        time.sleep(0.08)
        assert client.transfer(bytes.fromhex("55 E3 02 02"), 2) == bytes.fromhex("01 2C")
        assert client.transfer(bytes.fromhex("55 00 00 01 51"), 1) == b"\x01"
        time.sleep(0.08)
        assert client.transfer(bytes.fromhex("55 E1 00 04"), 4) == bytes([10, 0x42, 1, 0x2C])
        assert client.transfer(bytes.fromhex("55 E0 02 01 18"), 1) == b"\x01"
        for b in ("A0", "AA", "A5", "F2"):
            assert client.transfer(bytes.fromhex(f"55 E0 00 01 {b}"), 1) == b"\x01"
        assert device.present == {0xE2, 0xF2}
        client.close()
