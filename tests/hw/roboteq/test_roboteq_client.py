"""The Roboteq emulator as other people's software sees it.

A client written from docs/devices.md §3 alone — not from our driver, which it does not
import — talks to the emulator over its pseudo-terminal the way the stock drivers do:
Roboteq's own sample API (RQ-api, ``RoboteqDevice.cpp``: it sends a command, reads what
came, takes the character before the last CR as ``+`` / ``-``, and finds a query's
answer by searching ``<name as sent>=``, echo on, ``?$1E`` to detect the device) and the
ROS drivers (RQ-py: the 0x05 probe, ``^ECHOF 1``, ``^RWD``, ``!G`` / ``!S``). Then a
byte-level test per worked line of docs/devices.md §3, echo on and off.
"""

import time

import pytest
import serial

from mssr_drake.hw.roboteq.emulator import RoboteqEmulator
from polling import DEADLINE

CR = b"\r"


def _read_until(port, done, timeout=DEADLINE) -> bytes:
    """Reads until ``done(bytes so far)`` (or ``timeout``): polls, no fixed waits."""
    data = b""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not done(data):
        data += port.read(max(1, port.in_waiting))
    return data


def _quiet(port, seconds=0.05) -> bytes:
    """What else comes within ``seconds`` (nothing, for a byte-exact answer)."""
    time.sleep(seconds)
    return port.read(port.in_waiting)


class StockClient:
    """A Roboteq client as RQ-api and the ROS drivers write it, from docs/devices.md §3:
    115200 8N1 [RQ-kb]; a command is ``<type><name>[ <args>]`` CR [RQ "Communication
    Protocol Description"; RQ-py]."""

    def __init__(self, path):
        self.port = serial.Serial(path, 115200, bytesize=8, parity="N", stopbits=1,
                                  timeout=0.02)
        self.echo = True                      # the controller's power-on state [RQ-kb]

    def close(self):
        self.port.close()

    def present(self) -> bool:
        """The controller-present check: 0x05 is answered 0x06 [RQ V1.8 "Controller Present
        Check"]."""
        self.port.write(b"\x05")
        return _read_until(self.port, lambda d: len(d) >= 1, timeout=2.0) == b"\x06"

    def send(self, line: str) -> bytes:
        self.port.write(line.encode() + CR)
        return line.encode() + CR

    def plus_minus(self, line: str) -> str:
        """A command with no answer: ``+`` or ``-`` after the echo [RQ "Communication Protocol
        Description"]; RQ-api takes the character before the last CR."""
        sent = self.send(line)
        echo = sent if self.echo else b""
        read = _read_until(self.port, lambda d: d.startswith(echo) and d.endswith(CR)
                           and len(d) >= len(echo) + 2)
        assert read.startswith(echo), (line, read)
        return read[-2:-1].decode()

    def get(self, command_type: str, name: str, args: str = "") -> str | None:
        """A query's value: ``read.rfind(name + "=")`` up to its CR, as RQ-api finds it;
        None on ``-``."""
        line = f"{command_type}{name}" + (f" {args}" if args else "")
        sent = self.send(line)
        echo = sent if self.echo else b""
        key = (name.upper() + "=").encode()

        def done(d):
            if d == echo + b"-" + CR:
                return True
            at = d.rfind(key)
            return at >= 0 and d.find(CR, at) >= 0

        read = _read_until(self.port, done)
        assert read.startswith(echo), (line, read)
        at = read.rfind(key)
        if at < 0:
            assert read == echo + b"-" + CR, (line, read)
            return None
        return read[at + len(key):read.find(CR, at)].decode()

    def values(self, name: str, args: str = "") -> list[int] | None:
        value = self.get("?", name, args)
        return None if value is None else [int(v) for v in value.split(":")]


@pytest.fixture
def controller():
    with RoboteqEmulator(counts_per_revolution=1024, max_rpm=1000) as device:
        client = StockClient(device.path)
        yield device, client
        client.close()


def test_a_stock_client_finds_queries_and_sets_up_the_controller(controller):
    device, client = controller
    assert client.present()
    # RQ-api's Connect: ?$1E, an answer of 12 characters at least [RQ-api]
    version = client.get("?", "$1E")
    assert version is not None and len(version) >= 12 and version.startswith("Roboteq v")
    assert client.get("?", "FID") == version
    # queries with and without channels, echo on [RQ V2.1 "Runtime Queries"]
    assert client.values("C") == [0, 0]
    assert client.values("C", "1") == [0] and client.values("C", "2") == [0]
    assert client.values("S") == [0, 0] and client.values("S", "2") == [0]
    assert client.values("A") == [0, 0]
    volts = client.values("V")
    assert len(volts) == 3 and volts[1] == 240             # battery, volts ×10
    assert client.values("V", "2") == [240]
    assert client.values("FF") == [0]
    assert client.get("~", "RWD") == "1000"                 # power-on watchdog [RQ "RWD"]
    assert client.get("~", "$08") == "1000"                 # the same by its hex code
    # echo off, as the ROS drivers do first
    assert client.plus_minus("^ECHOF 1") == "+"
    client.echo = False
    assert client.values("C") == [0, 0]                     # no echo before the answer now
    assert client.plus_minus("^RWD 300") == "+"
    assert client.get("~", "RWD") == "300"
    assert client.get("~", "ECHOF") == "1"
    # not case sensitive [RQ "Communication Protocol Description"]
    assert client.values("c", "2") == [0]
    assert client.plus_minus("!g 1 0") == "+"


def test_motor_commands_run_the_motors_and_the_counters(controller):
    device, client = controller
    assert client.plus_minus("^ECHOF 1") == "+"
    client.echo = False
    # !G: ‰ of the max RPM in closed-loop speed mode [RQ commands list]
    assert client.plus_minus("!G 1 500") == "+"
    assert client.plus_minus("!G 2 -250") == "+"
    assert client.values("S") == [500, -250]
    # !S: RPM [RQ-py]; two commands in one line with "_" [RQ "Communication Protocol Description"]
    client.send("!S 1 120_!S 2 -120")
    assert _read_until(client.port, lambda d: d == b"+\r+\r") == b"+\r+\r"
    assert client.values("S") == [120, -120]
    first = client.values("C")
    t0 = time.monotonic()
    assert _read_until(client.port, lambda d: time.monotonic() - t0 > 0.2, timeout=1.0) == b""
    client.plus_minus("!S 1 120")                           # keeps the watchdog fed
    second = client.values("C")
    assert second[0] > first[0] and second[1] < first[1]    # the wheels turn both ways
    assert second[0] - first[0] == pytest.approx(-(second[1] - first[1]), rel=0.2)
    # stop one channel; emergency stop and release [RQ-py]
    assert client.plus_minus("!MS 2") == "+"
    assert client.values("S") == [120, 0]
    assert client.plus_minus("!EX") == "+"
    assert client.values("S") == [0, 0]
    assert client.plus_minus("!S 1 100") == "+"             # taken, but stopped
    assert client.values("S") == [0, 0]
    assert client.plus_minus("!MG") == "+"
    assert client.plus_minus("!S 1 100") == "+"
    assert client.values("S") == [100, 0]


def test_refused_lines_get_a_minus(controller):
    device, client = controller
    for line in ("!G 1 5000", "!G 3 10", "!G 1", "!S 1 abc", "!XYZ", "^RWD 70000",
                 "^ECHOF 2", "%RESET 1", "%XYZ", "~XYZ"):
        assert client.plus_minus(line) == "-", line      # echo on: its echo, then "-"
    for name, args in (("C", "3"), ("S", "0"), ("XYZ", ""), ("FID", "1"), ("C", "1 2")):
        assert client.values(name, args) is None, (name, args)


def test_the_watchdog_stops_the_motors_and_the_next_command_resumes(controller):
    """Only ``!`` commands feed the watchdog; on expiry the motors stop, the controller
    answers on; the next command resumes at the speeds run before [RQ "Watchdog time-out",
    "RWD"]."""
    device, client = controller
    assert client.plus_minus("^ECHOF 1") == "+"
    client.echo = False
    assert client.plus_minus("^RWD 300") == "+"
    assert client.plus_minus("!S 1 200") == "+"
    last_command = time.monotonic()                          # (before the controller took it)
    assert client.plus_minus("!S 2 -200") == "+"
    speeds = [200, -200]
    deadline = last_command + DEADLINE
    while speeds != [0, 0] and time.monotonic() < deadline:
        speeds = client.values("S")                          # queries do not feed it
    assert speeds == [0, 0] and device.stopped_by_watchdog
    assert device.stop_time - last_command >= 0.3            # never before its time
    assert device.stop_time - last_command < 0.3 + 1.0
    assert client.values("C") is not None                    # it stays active
    assert client.plus_minus("!S 2 -150") == "+"             # resumes: channel 1 at 200
    assert client.values("S") == [200, -150]
    assert not device.stopped_by_watchdog
    assert client.plus_minus("^RWD 0") == "+"                # off: no stop any more
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.5:
        assert client.values("S") == [200, -150]


def test_reset_returns_to_the_power_on_state(controller):
    device, client = controller
    assert client.plus_minus("^ECHOF 1") == "+"
    client.echo = False
    assert client.plus_minus("^RWD 0") == "+"
    assert client.plus_minus("!S 1 100") == "+"
    client.send("%RESET 321654987")                          # no answer [RQ "RESET"]
    assert _quiet(client.port, 0.1) == b""
    client.echo = True                                       # as at power-on [RQ "Character Echo"]
    assert client.values("S") == [0, 0] and client.values("C") == [0, 0]
    assert client.get("~", "RWD") == "1000"


def test_the_query_history_repeats_the_last_queries(controller):
    device, client = controller
    assert client.plus_minus("^ECHOF 1") == "+"
    client.echo = False
    client.send("# C")                                       # no answer [RQ "# C"]
    assert client.values("V", "2") == [240]
    assert client.values("FF") == [0]
    client.send("# 10")
    data = _read_until(client.port, lambda d: d.count(b"\r") >= 6)
    assert data.startswith(b"V=240\rFF=0\rV=240\rFF=0\r")
    client.send("# C")
    _quiet(client.port, 0.05)
    assert _quiet(client.port, 0.1) == b""                   # stopped


def test_the_counters_wrap_as_signed_32_bit(controller):
    device, client = controller
    device.counts = [2**31 - 20000.0, -2**31 + 20000.0]      # 1.2 s before the wrap
    assert client.plus_minus("^ECHOF 1") == "+"
    client.echo = False
    assert client.values("C") == [2**31 - 20000, -2**31 + 20000]
    assert client.plus_minus("!S 1 1000") == "+"
    assert client.plus_minus("!S 2 -1000") == "+"            # 17 000 counts a second
    first = client.values("C")
    counts = first
    deadline = time.monotonic() + DEADLINE
    while (counts[0] > 0 or counts[1] < 0) and time.monotonic() < deadline:
        counts = client.values("C")
        client.plus_minus("!S 1 1000")
    assert first[0] > 0 and counts[0] < 0 and counts[1] > 0  # across ±2³¹
    assert -2**31 <= counts[0] < 0 < counts[1] < 2**31


# --- docs/devices.md §3, "Worked lines", byte for byte

WORKED = [
    # (sent, received with echo on, received with echo off)
    (b"^ECHOF 1\r", b"^ECHOF 1\r+\r", b"+\r"),
    (b"!S 1 100_!S 2 -100\r", b"!S 1 100_+\r!S 2 -100\r+\r", b"+\r+\r"),
    (b"?C\r", b"?C\rC=12000:-11750\r", b"C=12000:-11750\r"),
    (b"?C 2\r", b"?C 2\rC=-11750\r", b"C=-11750\r"),
    (b"^RWD 200\r", b"^RWD 200\r+\r", b"+\r"),
    (b"~RWD\r", b"~RWD\rRWD=200\r", b"RWD=200\r"),
    (b"!XYZ\r", b"!XYZ\r-\r", b"-\r"),
    (b"\x05", b"\x06", b"\x06"),
]


@pytest.mark.parametrize("echo", [True, False], ids=["echo on", "echo off"])
@pytest.mark.parametrize("sent, with_echo, without_echo", WORKED,
                         ids=[w[0].decode("ascii", "replace").strip() or "05" for w in WORKED])
def test_worked_lines(echo, sent, with_echo, without_echo):
    with RoboteqEmulator() as device:
        port = serial.Serial(device.path, 115200, timeout=0.02)
        if not echo:
            port.write(b"^ECHOF 1\r")
            assert _read_until(port, lambda d: d == b"^ECHOF 1\r+\r") == b"^ECHOF 1\r+\r"
        if sent == b"~RWD\r":                                # the row reads what ^RWD set
            port.write(b"^RWD 200\r")
            setup = b"^RWD 200\r+\r" if echo else b"+\r"
            assert _read_until(port, lambda d: d == setup) == setup
        device.counts = [12000.0, -11750.0]                  # motors stopped: they stay
        expected = with_echo if echo else without_echo
        port.write(sent)
        assert _read_until(port, lambda d: len(d) >= len(expected)) == expected
        assert _quiet(port) == b""
        port.close()
