"""The HMR3000 emulator as other people's software sees it: a client written from
docs/devices.md §4 (not from our driver, which it does not import), speaking NMEA 0183 and the
``#`` commands over the emulator's pty at 19200 8N1, against a factory-fresh compass; and
the worked lines of docs/devices.md §4, byte for byte: the client's own checksum and lines
against the row's text, and the emulator's lines. (Our codec against the same lines:
tests/hw/hmr3000/test_hmr3000_pty.py.)"""

import time

import pytest
import serial

from mssr_drake.hw.hmr3000.emulator import Hmr3000Emulator
from polling import DEADLINE, poll_until

# --- the client: what a typical NMEA / HMR3000 driver does


def xor(body: str) -> str:
    value = 0
    for c in body.encode("ascii"):
        value ^= c
    return f"{value:02X}"


def command(body: str) -> bytes:
    """A '#' command: '#' body '*hh' CR LF, hh the XOR of the body [HMR §4.4]."""
    return f"#{body}*{xor(body)}\r\n".encode()


def sentence(body: str) -> bytes:
    return f"${body}*{xor(body)}\r\n".encode()


class Client:
    def __init__(self, path, baud=19200):
        self.port = serial.Serial(path, baudrate=baud, bytesize=8, parity="N", stopbits=1,
                                  timeout=0.05)
        self.pending = b""

    def close(self):
        self.port.close()

    def lines(self, seconds):
        """Every line that comes within ``seconds``."""
        out, deadline = [], time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.pending += self.port.read(256)
            while b"\n" in self.pending:
                line, self.pending = self.pending.split(b"\n", 1)
                out.append(line.rstrip(b"\r").decode("ascii"))
        return out

    def lines_until(self, done, seconds=DEADLINE):
        """The lines that come until ``done(lines so far)`` holds (or ``seconds``)."""
        out = []
        poll_until(lambda: out.extend(self.lines(0.05)) or done(out), timeout=seconds,
                   step=0.0)
        return out

    def wait_for(self, prefix, seconds=DEADLINE):
        """The first line starting with ``prefix`` (checksum checked), or None."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            for line in self.lines(0.05):
                if line.startswith(prefix):
                    body, _, given = line[1:].rpartition("*")
                    assert given == xor(body), line
                    return line
        return None

    def ask(self, data, prefix, seconds=DEADLINE):
        self.port.reset_input_buffer()
        self.pending = b""
        self.port.write(data)
        return self.wait_for(prefix, seconds)


def fields(line):
    return line[1:line.rindex("*")].split(",")


@pytest.fixture
def compass():
    with Hmr3000Emulator(heading_deg=lambda: 123.4, pitch_deg=lambda: 2.5,
                         roll_deg=lambda: -1.0) as device:
        client = Client(device.path)
        yield device, client
        client.close()


def test_a_factory_fresh_compass_is_silent_until_asked(compass):
    _, client = compass
    assert client.lines(0.6) == []                              # every rate 0 [HMR defaults table]
    line = client.ask(b"$PTNT,HPR*78\r\n", "$PTNTHPR")         # one sentence back [HMR §3.9]
    assert fields(line) == ["PTNTHPR", "123.4", "N", "2.5", "N", "-1.0", "N"]
    assert client.lines(0.4) == []                              # and only one
    assert fields(client.ask(b"$TNHCQ,HDG*27\r\n", "$HCHDG")) == ["HCHDG", "123.4", "", "",
                                                                 "", ""]
    assert client.ask(b"$TNHCQ,XDR*22\r\n", "$HCXDR") is not None


def test_hdt_is_null_until_a_variation_is_programmed():
    with Hmr3000Emulator(heading_deg=lambda: 86.2) as device:
        client = Client(device.path)
        assert client.ask(b"$TNHCQ,HDT*34\r\n", "$HCHDT") == "$HCHDT,,T*07"
        client.close()
    with Hmr3000Emulator(heading_deg=lambda: 86.2, variation_deg=-2.0) as device:
        client = Client(device.path)
        assert client.ask(b"$TNHCQ,HDT*34\r\n", "$HCHDT") == "$HCHDT,86.2,T*15"
        hdg = fields(client.ask(b"$TNHCQ,HDG*27\r\n", "$HCHDG"))
        assert hdg == ["HCHDG", "88.2", "", "", "2.0", "W"]     # magnetic; var 2° W
        client.close()


def test_a_client_sets_the_rates_and_reads_them_back(compass):
    device, client = compass
    assert client.ask(command("BAD?"), "#") == f"#0*{xor('0')}"          # factory: 0
    client.port.write(command("BAD=13"))                                  # HPR
    client.port.write(command("BAB=8"))                                   # HDT
    assert client.ask(command("BAD?"), "#") == f"#13*{xor('13')}"
    assert client.ask(command("BAB?"), "#") == f"#8*{xor('8')}"
    t0 = time.monotonic()
    lines = client.lines_until(lambda lines: sum(line.startswith("$PTNTHPR")
                                                 for line in lines) >= 8)
    took = time.monotonic() - t0
    hpr = [line for line in lines if line.startswith("$PTNTHPR")]
    # 600 a minute: ~10 Hz (never faster; on a loaded machine it may come slower)
    assert 8 <= len(hpr) <= 20 and took >= 0.5
    assert all(xor(line[1:line.rindex("*")]) == line[-2:] for line in hpr)
    assert all(fields(line)[1] == "123.4" for line in hpr)
    # off again; then the ASCII display output alone (4 digits in 0.1°, CR) [HMR §3.10]
    client.port.write(command("BAD=0") + command("BAB=0"))
    client.lines(0.3)
    assert client.lines(0.5) == []
    client.port.write(command("BB0=13"))
    data = b""

    def three_lines():
        nonlocal data
        data += client.port.read(64)
        return data.count(b"\r") >= 3

    poll_until(three_lines, step=0.0)
    assert data.startswith(b"1234\r1234\r") and b"$" not in data
    client.port.write(command("BB0=0"))


def test_alarms_null_the_heading_and_warnings_keep_it(compass):
    device, client = compass
    device.magnetic_status = "P"
    assert fields(client.ask(b"$PTNT,HPR*78\r\n", "$PTNTHPR")) == [
        "PTNTHPR", "", "P", "2.5", "N", "-1.0", "N"]
    device.magnetic_status, device.pitch_status = "N", "P"
    assert fields(client.ask(b"$PTNT,HPR*78\r\n", "$PTNTHPR")) == [
        "PTNTHPR", "", "N", "", "P", "-1.0", "N"]
    device.pitch_status, device.roll_status = "N", "O"
    assert fields(client.ask(b"$PTNT,HPR*78\r\n", "$PTNTHPR")) == [
        "PTNTHPR", "123.4", "N", "2.5", "N", "-1.0", "O"]


def test_the_baud_rate_changes_after_a_power_cycle_and_the_rates_stay(compass):
    device, client = compass
    client.port.write(command("BAD=13"))
    assert client.ask(command("BA4H=16T"), "#", seconds=0.4) is None      # no answer
    assert client.ask(command("BA4H?"), "#") == f"#16*{xor('16')}"
    assert client.wait_for("$PTNTHPR") is not None            # still 19200 until a reset
    device.power_cycle()
    client.lines(0.2)
    assert not any(line.startswith("$PTNTHPR") for line in client.lines(0.5))
    client.close()
    client = Client(device.path, baud=9600)
    assert client.wait_for("$PTNTHPR") is not None            # 9600, and still streaming
    client.close()


def test_bad_input_is_not_answered(compass):
    _, client = compass
    assert client.ask(b"#BAD?*79\r\n", "#", seconds=0.4) is None           # bad checksum
    assert client.ask(command("ZZZ?"), "#", seconds=0.4) is None          # no parameter
    assert client.ask(command("BAD=99"), "#", seconds=0.4) is None        # no such index
    assert client.ask(sentence("PTNT,XYZ"), "$", seconds=0.4) is None     # no such query
    assert client.ask(command("BAD?"), "#") == f"#0*{xor('0')}"           # unchanged


# --- docs/devices.md §4, "Worked lines", byte for byte


@pytest.mark.parametrize("line", [
    "$HCHDT,128.0,T*22", "$HCHDT,86.2,T*15", "$HCHDT,,T*07",
    "$PTNTHPR,354.9,N,5.2,N,0.2,N*3A", "$PTNTHPR,90.0,N,-1.5,N,0.3,N*27",
    "$PTNTHPR,,P,12.0,N,-3.1,N*18", "$HCHDG,85.8,0.0,E,0.0,E*77",
    "$PTNT,HPR*78", "$TNHCQ,HDT*34", "#BAD?*78"])
def test_the_client_checksums_the_worked_lines_of_devices_md(line):
    body = line[1:line.rindex("*")]
    assert xor(body) == line[-2:]
    made = command(body) if line[0] == "#" else sentence(body)
    assert made == (line + "\r\n").encode("ascii")


def test_a_wrong_checksum_is_seen():
    for line in ("$HCHDT,128.0,T*23", "$PTNT,HPR*87", "#BAD?*79"):
        assert xor(line[1:line.rindex("*")]) != line[-2:]


def test_the_emulator_sends_the_worked_lines():
    """The same lines as the emulated compass sends them, over its pty."""
    heading = {"h": 354.9}
    with Hmr3000Emulator(heading_deg=lambda: heading["h"], pitch_deg=lambda: 5.2,
                         roll_deg=lambda: 0.2, variation_deg=0.0) as device:
        client = Client(device.path)
        assert client.ask(b"$PTNT,HPR*78\r\n", "$") == "$PTNTHPR,354.9,N,5.2,N,0.2,N*3A"
        heading["h"] = 128.0
        assert client.ask(b"$TNHCQ,HDT*34\r\n", "$") == "$HCHDT,128.0,T*22"
        client.close()
    with Hmr3000Emulator(heading_deg=lambda: 90.0, pitch_deg=lambda: -1.5,
                         roll_deg=lambda: 0.3) as device:
        client = Client(device.path)
        assert client.ask(b"$PTNT,HPR*78\r\n", "$") == "$PTNTHPR,90.0,N,-1.5,N,0.3,N*27"
        client.close()
    with Hmr3000Emulator(heading_deg=lambda: 86.2, variation_deg=0.0) as device:
        client = Client(device.path)
        assert client.ask(b"$TNHCQ,HDT*34\r\n", "$") == "$HCHDT,86.2,T*15"
        client.close()
    with Hmr3000Emulator(heading_deg=lambda: 85.8, deviation_deg=0.0,
                         variation_deg=0.0) as device:
        client = Client(device.path)
        assert client.ask(b"$TNHCQ,HDG*27\r\n", "$") == "$HCHDG,85.8,0.0,E,0.0,E*77"
        client.close()
    with Hmr3000Emulator(pitch_deg=lambda: 12.0, roll_deg=lambda: -3.1) as device:
        device.magnetic_status = "P"
        client = Client(device.path)
        assert client.ask(b"$PTNT,HPR*78\r\n", "$") == "$PTNTHPR,,P,12.0,N,-3.1,N*18"
        assert client.ask(b"#BAD?*78\r\n", "#") == "#0*30"
        client.close()
