"""The Maestro emulator as other people's software sees it.

``StockMaestroClient`` is written from docs/devices.md §2 alone — it imports nothing of
mssr-drake — and does what the widely copied third-party ``maestro.py`` (MAE-py) and
Pololu's Arduino library (MAE-lib) do: the Pololu protocol ``AA 0C cmd&7F …`` (compact
with ``device=None``), setTarget, setSpeed, setAccel, getPosition, isMoving,
getMovingState, goHome, getErrors, and the script commands, with the CRC-7 byte when the
Maestro's CRC is on. Then one byte-level test per worked row of docs/devices.md §2: the client's own
bytes against the row's hex, and the emulator's answer to that hex. (Our codec's bytes
against the same rows: tests/hw/maestro/test_maestro_pty.py; its packing and framing properties:
tests/hw/maestro/test_maestro_protocol.py.)
"""

import time

import pytest
import serial

from mssr_drake.hw.maestro.emulator import MaestroEmulator
from polling import poll_until


def client_crc7(message: bytes) -> int:
    """[MAE-lib]: for each byte crc ^= b, then 8 times: if crc & 1: crc ^= 0x91; crc >>= 1."""
    crc = 0
    for b in message:
        crc ^= b
        for _ in range(8):
            if crc & 1:
                crc ^= 0x91
            crc >>= 1
    return crc


class StockMaestroClient:
    """A Maestro client as open-source code writes one (docs/devices.md §2)."""

    def __init__(self, port: str, device: int | None = 0x0C, *, crc: bool = False,
                 timeout: float = 2.0):
        self.usb = serial.Serial(port, baudrate=115200, timeout=timeout)
        self.device, self.crc = device, crc
        self.targets = [0] * 24
        self.sent = []                                 # every packet written, in order

    def close(self):
        self.usb.close()

    def send(self, command: int, *data: int) -> None:
        if self.device is None:
            packet = bytes([command, *data])
        else:
            packet = bytes([0xAA, self.device, command & 0x7F, *data])
        if self.crc:
            packet += bytes([client_crc7(packet)])
        self.sent.append(packet)
        self.usb.write(packet)

    def read(self, n: int) -> bytes:
        return self.usb.read(n)

    def setTarget(self, chan: int, target: int) -> None:
        self.send(0x84, chan, target & 0x7F, (target >> 7) & 0x7F)
        self.targets[chan] = target

    def setMultipleTargets(self, first: int, targets) -> None:
        data = [b for t in targets for b in (t & 0x7F, (t >> 7) & 0x7F)]
        self.send(0x9F, len(targets), first, *data)

    def setSpeed(self, chan: int, speed: int) -> None:
        self.send(0x87, chan, speed & 0x7F, (speed >> 7) & 0x7F)

    def setAccel(self, chan: int, accel: int) -> None:
        self.send(0x89, chan, accel & 0x7F, (accel >> 7) & 0x7F)

    def getPosition(self, chan: int) -> int:
        self.send(0x90, chan)
        reply = self.read(2)
        assert len(reply) == 2, f"no position answer: {reply!r}"
        return reply[0] | (reply[1] << 8)

    def isMoving(self, chan: int) -> bool:
        return self.targets[chan] > 0 and self.getPosition(chan) != self.targets[chan]

    def getMovingState(self) -> bool:
        self.send(0x93)
        reply = self.read(1)
        assert len(reply) == 1
        return reply != b"\x00"

    def getErrors(self) -> int:
        self.send(0xA1)
        reply = self.read(2)
        assert len(reply) == 2, f"no error register: {reply!r}"
        return reply[0] | (reply[1] << 8)

    def goHome(self) -> None:
        self.send(0xA2)

    def stopScript(self) -> None:
        self.send(0xA4)

    def runScriptSub(self, sub: int) -> None:
        self.send(0xA7, sub)

    def scriptRunning(self) -> bool:
        self.send(0xAE)
        reply = self.read(1)
        assert len(reply) == 1
        return reply == b"\x00"


@pytest.fixture
def emulated(started):
    """``emulated(**options)``: a started emulator and a stock client on it."""
    opened = []

    def make(client_device=0x0C, client_crc=False, **options):
        device = started(MaestroEmulator(**options))
        client = StockMaestroClient(device.path, client_device, crc=client_crc)
        opened.append(client)
        return device, client

    yield make
    for client in opened:
        client.close()


# --- the stock client


def test_a_factory_maestro_as_a_stock_client_finds_it(emulated):
    _, m = emulated()
    assert m.getErrors() == 0
    assert m.getPosition(0) == 0                       # "Off" from power-on: no pulses
    assert not m.scriptRunning()                       # the script is empty
    m.setTarget(0, 6000)
    assert m.getPosition(0) == 6000                    # no speed limit: the target at once
    assert not m.getMovingState() and not m.isMoving(0)
    m.setTarget(0, 0)                                  # 0 stops the pulses
    assert m.getPosition(0) == 0
    assert m.getErrors() == 0


def test_a_speed_limit_moves_the_servo_at_that_speed(emulated):
    device, m = emulated()
    m.setSpeed(1, 14)             # 0.35 µs/ms (140 is the guide's 3.5 µs/ms [MAE §5.e])
    m.setTarget(1, 4000)                               # from "Off": at once
    assert m.getPosition(1) == 4000
    sent = time.monotonic()
    m.setTarget(1, 5400)                               # 1000 -> 1350 µs: 1 s
    assert m.getMovingState() and m.isMoving(1)
    assert 4000 <= m.getPosition(1) < 5400
    assert poll_until(lambda: not m.isMoving(1))
    assert time.monotonic() - sent >= 0.999
    assert not m.getMovingState()
    assert device.speed[1] == 14


def test_an_acceleration_limit_ramps_the_speed(emulated):
    _, m = emulated()
    m.setAccel(2, 20)                                  # 20 × 312.5 µs/s², no speed limit
    m.setTarget(2, 4000)
    sent = time.monotonic()
    m.setTarget(2, 6000)                               # 500 µs: 2·√(500/6250) = 0.57 s
    a = 20 * 1250.0                                    # ¼ µs / s²
    samples = []
    while m.isMoving(2) and time.monotonic() - sent < 5.0:
        moved = m.getPosition(2) - 4000
        samples.append((time.monotonic() - sent, moved))   # (t: after the answer came)
    assert not m.isMoving(2)
    assert time.monotonic() - sent >= 0.5
    # the device started later than the client sent: it has moved no more than a t² / 2
    assert all(d <= 0.5 * a * t * t + 1 for t, d in samples)
    assert any(0 < d < 2000 for _, d in samples)


def test_go_home_sends_the_servos_home(emulated):
    _, m = emulated(start_us=1500)                     # "On startup or error": go to 1500 µs
    assert m.getPosition(3) == 6000
    m.setTarget(3, 7000)
    assert m.getPosition(3) == 7000
    m.goHome()
    assert m.getPosition(3) == 6000
    _, off = emulated()                                # factory: Off
    off.setTarget(3, 7000)
    off.goHome()
    assert off.getPosition(3) == 0


def test_only_the_addressed_device_number_obeys(emulated):
    device, other = emulated(client_device=13)
    ours = StockMaestroClient(device.path, 12)
    try:
        ours.setTarget(0, 6000)
        other.setTarget(0, 7000)                       # for device 13: ignored
        other.send(0x90, 0)                            # Get Position for 13: no answer
        assert ours.getErrors() == 0                   # the first bytes back are this answer
        assert ours.getPosition(0) == 6000 and device.target == {0: 6000}
    finally:
        ours.close()
    chained, m13 = emulated(client_device=13, device_number=13)
    m13.setTarget(5, 5000)
    assert m13.getPosition(5) == 5000 and chained.target == {5: 5000}
    compact = StockMaestroClient(chained.path, None)   # compact: always obeyed
    try:
        assert compact.getPosition(5) == 5000
    finally:
        compact.close()


def test_an_error_homes_the_servos_and_reading_it_clears_it(emulated):
    device, m = emulated(start_us=1500, client_device=None)
    m.setTarget(0, 7000)
    assert m.getPosition(0) == 7000
    m.usb.write(b"\x80")                               # no such command
    assert m.getErrors() == 1 << 4                     # serial protocol error
    assert m.getPosition(0) == 6000                    # homed
    assert m.getErrors() == 0                          # read: cleared
    m.setTarget(0, 7000)
    m.usb.write(b"\x84\x00\x70")                       # a packet cut by the next command
    assert m.getPosition(0) == 6000                    # (which is obeyed, after the homing)
    assert m.getErrors() == 1 << 4
    m.usb.write(b"\x41\x54\x0d")                       # data bytes outside any packet
    assert m.getErrors() == 1 << 4
    assert device.faults == 3


def test_the_crc_mode(emulated):
    device, m = emulated(crc=True, client_crc=True)
    m.setTarget(0, 6000)
    assert m.getPosition(0) == 6000 and m.getErrors() == 0
    m.usb.write(bytes([0xAA, 0x0C, 0x04, 0x00, 0x20, 0x1F, 0x00]))   # a wrong CRC byte
    assert m.getPosition(0) == 0                       # ignored (and homed: Off)
    assert m.getErrors() == 1 << 3                     # serial CRC error
    plain = StockMaestroClient(device.path, 0x0C, crc=False)
    try:
        plain.send(0x84, 0, 0x70, 0x2E)                # no CRC byte: the next command cuts it
        assert m.getErrors() == 1 << 4
    finally:
        plain.close()


def test_mini_ssc_targets_map_onto_neutral_and_range(emulated):
    device, m = emulated()
    for value, target in ((127, 6000), (254, 7905), (0, 4095)):
        m.usb.write(bytes([0xFF, 0x00, value]))        # 1500 µs ± 476.25 µs [MAE defaults]
        assert m.getPosition(0) == target
    m.usb.write(bytes([0xFF, 0x00, 0xA1]))             # any byte but FF is Mini SSC data
    assert m.getPosition(0) == int(round(4 * (1500 + (0xA1 - 127) / 127 * 476.25)))
    _, shifted = emulated(mini_ssc_offset=12)
    shifted.usb.write(bytes([0xFF, 0x00, 127]))        # another controller's address
    shifted.usb.write(bytes([0xFF, 12 + 4, 127]))      # channel 4 here
    assert shifted.getPosition(0) == 0 and shifted.getPosition(4) == 6000
    assert shifted.getErrors() == 0


def test_targets_are_held_within_the_channel_limits(emulated):
    _, m = emulated()
    m.setTarget(0, 2000)                               # 500 µs, below Min 992 µs
    assert m.getPosition(0) == 3968
    m.setTarget(0, 9000)                               # 2250 µs, above Max 2000 µs
    assert m.getPosition(0) == 8000


def test_the_serial_timeout_homes_the_servos(emulated):
    device, m = emulated(start_us=1500, serial_timeout_s=0.2)
    m.setTarget(0, 7000)
    assert poll_until(lambda: device.errors & (1 << 5))
    assert poll_until(lambda: device.position.get(0) == 6000)
    assert m.getErrors() & (1 << 5)


def test_the_script_commands(emulated):
    _, m = emulated(script=True)                       # a looping script, run at power-on
    assert m.scriptRunning()
    m.stopScript()
    assert not m.scriptRunning()
    m.runScriptSub(0)
    assert m.scriptRunning()


def test_a_micro_maestro_has_six_channels_and_no_multiple_targets(emulated):
    _, m = emulated(channels=6, client_device=None)
    m.setMultipleTargets(0, [6000])
    assert m.getErrors() == 1 << 4
    m.send(0x90, 6)                                    # no channel 6: an error, no answer
    assert m.getErrors() == 1 << 4


def test_the_command_port_of_a_uart_mode_maestro_is_not_read(emulated):
    device, m = emulated(serial_mode="uart", client_device=None)
    m.usb.timeout = 0.3
    m.setTarget(0, 6000)
    m.send(0xA1)
    assert m.read(2) == b"" and device.target == {}


# --- docs/devices.md §2, "Worked bytes", row by row: the client's bytes and the emulator's answer


def _exchange(device, request: bytes, n: int) -> bytes:
    with serial.Serial(device.path, timeout=2.0) as port:
        port.write(request)
        return port.read(n)


def test_worked_set_target_1500_us_compact_and_pololu(emulated):
    for client_device, request in ((None, "84 00 70 2E"), (12, "AA 0C 04 00 70 2E")):
        device, m = emulated(client_device=client_device)
        m.setTarget(0, 6000)
        assert m.sent[-1] == bytes.fromhex(request)
        assert m.getPosition(0) == 6000 and device.target == {0: 6000}
        # the row's bytes as they stand, and the answer's bytes
        _exchange(device, bytes.fromhex("84 00 00 00"), 0)          # (off again)
        assert _exchange(device, bytes.fromhex(request + " 90 00"), 2) == bytes.fromhex("70 17")


def test_worked_set_target_1000_and_2000_us(emulated):
    device, m = emulated(client_device=None)
    for target, request in ((4000, "84 00 20 1F"), (8000, "84 00 40 3E")):
        m.setTarget(0, target)
        assert m.sent[-1] == bytes.fromhex(request)
        assert m.getPosition(0) == target
        assert _exchange(device, bytes.fromhex(request + " 90 00"), 2) \
            == target.to_bytes(2, "little")


def test_worked_get_position(emulated):
    device, m = emulated(client_device=None)
    device.inject(bytes.fromhex("84 00 70 2E"))
    assert _exchange(device, bytes.fromhex("90 00"), 2) == bytes.fromhex("70 17")
    assert m.getPosition(0) == 6000 and m.sent[-1] == bytes.fromhex("90 00")


def test_worked_set_speed(emulated):
    device, m = emulated(client_device=None)
    m.setSpeed(5, 140)
    assert m.sent[-1] == bytes.fromhex("87 05 0C 01")
    assert poll_until(lambda: device.speed[5] == 140)
    raw, _ = emulated()
    _exchange(raw, bytes.fromhex("87 05 0C 01"), 0)                # the row's bytes as they stand
    assert poll_until(lambda: raw.speed[5] == 140)


def test_worked_set_multiple_targets(emulated):
    device, m = emulated(client_device=None)
    m.setMultipleTargets(3, [0, 6000])
    assert m.sent[-1] == bytes.fromhex("9F 02 03 00 00 70 2E")
    assert m.getPosition(3) == 0 and m.getPosition(4) == 6000
    assert _exchange(device, bytes.fromhex("9F 02 03 00 00 70 2E 90 03 90 04"), 4) \
        == bytes.fromhex("00 00 70 17")


def test_worked_get_errors(emulated):
    device, m = emulated(client_device=None)
    assert _exchange(device, bytes.fromhex("A1"), 2) == bytes.fromhex("00 00")
    assert m.getErrors() == 0 and m.sent[-1] == bytes.fromhex("A1")
    m.usb.write(b"\x80")                               # no such command: bit 4
    assert _exchange(device, bytes.fromhex("A1"), 2) == bytes.fromhex("10 00")


def test_worked_crc7(emulated):
    assert client_crc7(bytes.fromhex("84 00 70 2E")) == 0x2B
    # Pololu's forum: the CRC covers the whole Pololu packet; AA 01 10 00 -> 6B
    assert client_crc7(bytes.fromhex("AA 01 10 00")) == 0x6B
    device, m = emulated(crc=True, client_crc=True, client_device=None)
    m.setTarget(0, 6000)
    assert m.sent[-1] == bytes.fromhex("84 00 70 2E 2B")
    assert m.getPosition(0) == 6000
    _exchange(device, bytes.fromhex("84 00 00 00") + bytes([client_crc7(b"\x84\0\0\0")]), 0)
    get_position = bytes.fromhex("90 00") + bytes([client_crc7(bytes.fromhex("90 00"))])
    assert _exchange(device, bytes.fromhex("84 00 70 2E 2B") + get_position, 2) \
        == bytes.fromhex("70 17")
    _, dn1 = emulated(crc=True, client_crc=True, client_device=1, device_number=1)
    dn1.send(0x90, 0)
    assert dn1.sent[-1] == bytes.fromhex("AA 01 10 00 6B") and dn1.read(2) == b"\x00\x00"
