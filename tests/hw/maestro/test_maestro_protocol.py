"""The small devices' codecs: round trips, and random bytes never raise."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.hw import hmr3000, maestro, pixy, roboteq, srf08
from mssr_drake.hw.lines import LineStream

# --- HMR3000 (NMEA 0183)


def test_nmea_examples_of_devices_md():
    assert hmr3000.checksum(b"HCHDT,128.0,T") == 0x22
    assert hmr3000.decode_sentence(b"$HCHDT,128.0,T*22\r\n") == ["HCHDT", "128.0", "T"]
    assert hmr3000.decode_sentence(b"$PTNTHPR,354.9,N,5.2,N,0.2,N*3A")[1] == "354.9"
    with pytest.raises(hmr3000.NmeaError):
        hmr3000.decode_sentence(b"$HCHDT,128.0,T*23")


@given(st.floats(0, 359.9), st.floats(-80, 80), st.floats(-80, 80), st.sampled_from("NOPCLM"))
def test_compass_round_trip(heading, pitch, roll, status):
    stream = hmr3000.CompassStream()
    (r1,) = stream.feed(hmr3000.heading_sentence(heading))
    (r2,) = stream.feed(hmr3000.thpr_sentence(heading, pitch, roll, status))
    assert math.isclose(r1.heading_deg, round(heading, 1) % 360, abs_tol=0.051)
    assert abs(r2.pitch_deg - pitch) <= 0.051 and abs(r2.roll_deg - roll) <= 0.051
    assert r2.alarm == (status != "N")


@given(st.floats(-1e6, 1e6))
def test_a_heading_prints_within_0_to_360(heading):
    """Rounded first, then reduced (docs/devices.md §4): never ``360.0``, and what is read back
    is a reading the compass system takes, within 0.05° of the heading (on the circle)."""
    (reading,) = hmr3000.CompassStream().feed(hmr3000.heading_sentence(heading))
    assert 0.0 <= reading.heading_deg < 360.0 and reading.plausible()
    off = (reading.heading_deg - heading) % 360.0
    assert min(off, 360.0 - off) <= 0.05 + 1e-6


@pytest.mark.parametrize("heading, text", [(359.96, "0.0"), (359.94, "359.9"), (360.0, "0.0"),
                                           (-0.04, "0.0"), (-0.06, "359.9"), (128.04, "128.0")])
def test_headings_near_north_print_as_the_compass_prints_them(heading, text):
    assert hmr3000.heading_text(heading) == text


def test_heading_to_theta():
    assert hmr3000.compass_heading_to_theta(90.0) == pytest.approx(0.0)        # east
    assert hmr3000.compass_heading_to_theta(0.0) == pytest.approx(math.pi / 2)  # north


@settings(max_examples=200)
@given(st.binary(max_size=600))
def test_compass_random_bytes_never_raise(data):
    stream = hmr3000.CompassStream()
    readings = stream.feed(data + b"\n" + hmr3000.heading_sentence(12.5))
    assert readings and readings[-1].heading_deg == 12.5      # the next line is read


def test_a_corrupt_sentence_is_counted_and_the_next_read():
    stream = hmr3000.CompassStream()
    bad = bytearray(hmr3000.heading_sentence(45.0))
    bad[8] ^= 0x01
    out = stream.feed(bytes(bad) + hmr3000.heading_sentence(46.0))
    assert [r.heading_deg for r in out] == [46.0] and stream.errors == 1


def test_line_stream_drops_overlong_garbage():
    lines = LineStream(max_length=10)
    assert lines.feed(b"x" * 50) == [] and lines.overlong == 1
    assert lines.feed(b"ok\n") == [b"ok"]


# --- Pololu Maestro


@given(st.integers(0, 23), st.integers(0, 0x3FFF))
def test_maestro_round_trip(channel, target):
    (cmd,) = maestro.CommandStream().feed(maestro.set_target(channel, target))
    assert cmd == ("target", channel, target)
    assert maestro.decode_position(bytes([target & 0xFF, target >> 8])) == target


@given(st.floats(-30, 30))
def test_servo_calibration_round_trip(pitch_deg):
    cal = maestro.ServoCalibration()
    t = cal.target(math.radians(pitch_deg))
    assert abs(math.degrees(cal.pitch(t)) - pitch_deg) <= 0.25 / 10 / 4 * 4


def test_servo_outside_its_range_is_refused():
    with pytest.raises(maestro.MaestroError):
        maestro.ServoCalibration().target(math.radians(80))


@settings(max_examples=200)
@given(st.binary(max_size=300))
def test_maestro_random_bytes_never_raise(data):
    out = maestro.CommandStream().feed(data + maestro.get_position(3))
    assert all(c[0] in ("target", "position?") for c in out)


# Maestro: properties of the packing and the framing (moved from test_hw_maestro_client.py)


@given(st.integers(0, 0x3FFF))
def test_14_bit_values_pack_into_two_7_bit_data_bytes(value):
    packed = maestro.pack14(value)
    assert len(packed) == 2 and all(b <= 0x7F for b in packed)
    assert packed == bytes([value & 0x7F, value >> 7])
    assert maestro.unpack14(*packed) == value


@given(st.integers().filter(lambda v: not 0 <= v <= 0x3FFF))
def test_values_beyond_14_bits_are_refused(value):
    with pytest.raises(maestro.MaestroError):
        maestro.pack14(value)


_maestro_commands = st.one_of(
    st.builds(lambda ch, t: ("set_target", ch, t), st.integers(0, 23), st.integers(0, 0x3FFF)),
    st.builds(lambda ch, s: ("set_speed", ch, s), st.integers(0, 23), st.integers(0, 0x3FFF)),
    st.builds(lambda ch, a: ("set_acceleration", ch, a), st.integers(0, 23),
              st.integers(0, 255)),
    st.builds(lambda ch: ("get_position", ch), st.integers(0, 23)),
    st.just(("get_errors",)), st.just(("get_moving_state",)), st.just(("go_home",)),
    st.builds(lambda first, ts: ("set_multiple_targets", first, ts[:24 - first]),
              st.integers(0, 23), st.lists(st.integers(0, 0x3FFF), min_size=1, max_size=4)))


@settings(max_examples=200)
@given(st.lists(st.tuples(_maestro_commands, st.sampled_from([None, 12])), max_size=12),
       st.booleans(), st.lists(st.integers(1, 8), max_size=30))
def test_every_packet_survives_the_framing_in_both_forms(commands, crc, cuts):
    """Any sequence of packets, compact or Pololu, with or without CRC, split anywhere,
    is read back as the same commands, and with no fault."""
    stream = b"".join(getattr(maestro, name)(*args, device_number=dn, crc=crc)
                      for (name, *args), dn in commands)
    parser = maestro.CommandParser(crc=crc)
    out, at = [], 0
    for n in cuts + [len(stream)]:
        out += parser.feed(stream[at:at + n])
        at += n
    assert not any(isinstance(item, maestro.Fault) for item in out)
    assert len(out) == len(commands)
    for item, ((name, *args), dn) in zip(out, commands):
        expected = bytes(getattr(maestro, name)(*args))
        assert bytes([item.code, *item.data]) == expected
        assert item.protocol == ("compact" if dn is None else "pololu")


@settings(max_examples=200)
@given(st.binary(max_size=200), st.booleans())
def test_the_parser_takes_any_bytes(data, crc):
    parser = maestro.CommandParser(crc=crc)
    out = parser.feed(data)
    assert all(isinstance(item, (maestro.Command, maestro.Fault)) for item in out)
    # after any garbage the parser is back in step by the second packet: the first may be
    # cut, or eaten by a Mini SSC packet the garbage began
    request = maestro.get_position(3, crc=crc)
    parser.feed(request)
    assert parser.feed(request) == [maestro.Command(maestro.GET_POSITION, (3,))]



# --- Pixy


blocks = st.lists(st.builds(pixy.Block, st.integers(1, 7), st.integers(0, 319),
                            st.integers(0, 199), st.integers(1, 320), st.integers(1, 200)),
                  min_size=1, max_size=5)
END = [pixy.Block(1, 0, 0, 1, 1)]


@given(st.lists(blocks, min_size=1, max_size=4), st.integers(1, 30))
def test_pixy_frames_round_trip_through_any_chunking(frames, chunk):
    """(A frame is known to have ended when the next begins: one more closes the last.)"""
    data = b"".join(pixy.encode_frame(f) for f in frames) + pixy.encode_frame(END)
    stream = pixy.PixyStream()
    got = []
    for i in range(0, len(data), chunk):
        got += stream.feed(data[i:i + chunk])
    expected = [f for f in frames]
    # a checksum that happens to equal the sync word would read as a frame start: rare
    if all(sum(b.fields()) & 0xFFFF != pixy.SYNC for f in frames for b in f):
        assert got == expected


def test_a_zero_word_ends_a_frame():
    """docs/devices.md §6: the camera sends 0x0000 when it has nothing to send; a frame ends there
    (not only at the next frame's double sync)."""
    stream = pixy.PixyStream()
    frame = [pixy.Block(1, 160, 100, 20, 10)]
    assert stream.feed(pixy.encode_frame(frame)) == []          # not known to be whole yet
    assert stream.feed(b"\x00\x00\x00\x00") == [frame] and stream.zero_words == 2
    assert stream.feed(b"\x00\x00") == [] and stream.zero_words == 3


def test_pixy_bearing():
    assert pixy.bearing_from_x(160) == 0.0
    assert pixy.bearing_from_x(0) == pytest.approx(math.radians(37.5))
    assert pixy.bearing_from_x(320) == pytest.approx(-math.radians(37.5))


@settings(max_examples=200)
@given(st.binary(max_size=600))
def test_pixy_random_bytes_never_raise(data):
    stream = pixy.PixyStream()
    for frame in stream.feed(data):
        assert all(isinstance(b, pixy.Block) for b in frame)


# --- SRF08 behind the USB-I2C adapter


@given(st.sampled_from(srf08.DEFAULT_ADDRESSES), st.floats(0.03, 6.0))
def test_srf08_round_trip(address, range_m):
    cmds = srf08.AdapterCommandStream().feed(srf08.start_ranging(address)
                                             + srf08.read_range(address))
    assert cmds == [("write", address, 0, bytes([srf08.RANGE_CM])), ("read", address, 2, 2)]
    # whole centimetres: at most half of one off (87.5 cm reads 88, by round-half-even)
    decoded = srf08.decode_range(srf08.encode_range(range_m))
    assert decoded == pytest.approx(range_m, abs=0.005 + 1e-12)
    assert math.isnan(srf08.decode_range(srf08.encode_range(float("nan"))))


@settings(max_examples=200)
@given(st.binary(max_size=300))
def test_adapter_random_bytes_never_raise(data):
    srf08.AdapterCommandStream().feed(data)


# --- Roboteq


@given(st.integers(-3000, 3000), st.integers(-3000, 3000))
def test_roboteq_commands_and_replies(right, left):
    assert roboteq.speed_command(right, left) == f"!S 1 {right}_!S 2 {left}\r".encode()
    stream = roboteq.ReplyStream()
    out = stream.feed(b"?C\r" + roboteq.encode_reply("C", [right, left]) + b"+\r-\r")
    assert out == [("C", [right, left]), True, False]


def test_roboteq_watchdog():
    assert roboteq.watchdog_command(200) == b"^RWD 200\r"
    with pytest.raises(roboteq.RoboteqError):
        roboteq.watchdog_command(-1)


def test_roboteq_modes_answered_late_stop_the_wheels_instead_of_raising_mid_run():
    """A controller that was off at start-up answers ~MMOD later, in open loop: no
    exception from the periodic update; the driver sends zero speeds from then on."""
    class Link:
        write_time = read_time = float("nan")       # no clock: start() reads once

        def __init__(self):
            self.sent, self.pending = [], b""

        def write(self, data, **options):
            self.sent.append(data)
            return True

        def read_available(self, wait=0.0):
            data, self.pending = self.pending, b""
            return data

    link = Link()
    driver = roboteq.RoboteqDriver(link)
    driver.start(200)                               # nothing came back: no refusal yet
    link.pending = b"RWD=200\rMMOD=0:0\r"
    driver.poll(0.0)                                # the late answer: kept, not raised
    assert "^MMOD 1 1" in driver.mode_error
    driver.command(5.0, 5.0)
    assert link.sent[-1].startswith(roboteq.speed_command(0, 0))


@settings(max_examples=200)
@given(st.binary(max_size=400))
def test_roboteq_random_bytes_never_raise(data):
    stream = roboteq.ReplyStream()
    for reply in stream.feed(data):
        assert reply in (True, False) or isinstance(reply, tuple)


class _FakeLink:
    def __init__(self, ok=True):
        self.ok, self.written, self.incoming = ok, [], b""
        self.read_time = self.write_time = float("nan")     # (no clock)

    def write(self, data):
        self.written.append(data)
        return self.ok

    def read_available(self, wait=0.0):
        data, self.incoming = self.incoming, b""
        return data


def test_sonar_answers_never_misalign_after_a_silent_adapter():
    link = _FakeLink(ok=False)
    driver = srf08.Srf08RingDriver(link)
    for _ in range(10):
        driver.step()                    # writes fail: nothing is waited for
    assert driver.pending == []
    link.ok = True
    driver.step()                        # fires ranger k (no read yet)
    fired = driver.fired
    link.incoming = b"\x01"
    driver.poll()
    driver.step()                        # reads ranger k, fires the next
    link.incoming = srf08.encode_range(1.23) + b"\x01"
    assert driver.poll() == [(fired, 1.23)]


def test_a_corrupt_servo_answer_is_dropped_and_a_far_pitch_clamped():
    link = _FakeLink()
    driver = maestro.MaestroDriver(link)
    link.incoming = bytes([0xFF, 0x7F])                 # 8191.75 µs: not a servo position
    assert driver.poll() is None and driver.bad_positions == 1
    driver.command_pitch(math.radians(80))              # beyond the 2000 µs end
    assert driver.clamped == 1
    assert link.written[-1][:4] == maestro.set_target(0, 4 * 2000)


def test_a_non_finite_heading_is_not_a_reading():
    with pytest.raises(hmr3000.NmeaError):
        hmr3000.decode_reading(["HCHDT", "inf", "T"])
    stream = hmr3000.CompassStream()
    assert stream.feed(hmr3000.encode_sentence(["HCHDT", "nan", "T"])) == []
    assert stream.errors == 1


def test_a_recording_holds_one_run(tmp_path):
    from mssr_drake.hw.record import Recorder, RecordError

    Recorder(tmp_path / "a.rec").close()
    with pytest.raises(RecordError, match="one run"):
        Recorder(tmp_path / "a.rec")


def test_a_link_failure_is_recorded_and_replayed_at_the_same_call(tmp_path):
    """The base re-arms its controller's watchdog after a link failure: the replay must
    see the failure at the same call, or its writes (and their times) fall out of step."""
    from mssr_drake.hw.record import Recorder, RecordingLink, ReplayLink, read_recording

    class FlakyLink:                 # a SerialLink's interface: its third write fails
        failures, read_time, write_time, writes = 0, 0.0, 0.0, 0

        def write(self, data, **options):
            self.writes += 1
            self.write_time = float(self.writes)
            if self.writes == 3:
                self.failures += 1
                return False
            return True

        def read_available(self, wait=0.0):
            self.read_time += 0.5
            return b"C=1:2\r"

    live = roboteq.RoboteqDriver(RecordingLink(FlakyLink(), Recorder(tmp_path / "r.rec"), 2))
    live.configure(200)
    for k in range(4):
        live.command(1.0, 1.0)
        live.poll(float(k))
    live.link.recorder.close()
    records = read_recording(tmp_path / "r.rec")
    replayed = roboteq.RoboteqDriver(ReplayLink(records, 2))
    replayed.configure(200)
    times = []
    for k in range(4):
        replayed.command(1.0, 1.0)
        times.append(replayed.poll(float(k)))
    # live: configure, then commands 1, 2 (fails), re-arm, 3, 4 -> six writes
    assert live.link.link.writes == 6 and replayed.link.write_index == 6
    assert replayed.link.failures == 1
    assert [t[3] for t in times] == [2.0, 3.0, 5.0, 6.0]   # each query's own write time


def test_late_answers_keep_their_own_query_times():
    """On a loaded machine two ?C answers can come in one read: each is the counts at its
    own query, not at the latest (a speed over the wrong interval was a 30x spike)."""
    class Link:
        write_time, read_time, pending = 0.0, 0.0, b""

        def write(self, data, **options):
            self.write_time += 0.02
            if b"?C" in data:
                counts = int(round(1000 * self.write_time))   # counts when asked
                self.pending += f"C={counts}:{counts}\r".encode()
            return True

        def read_available(self, wait=0.0):
            data, self.pending = self.pending, b""
            return data

    driver = roboteq.RoboteqDriver(Link())
    driver.command(1.0, 1.0)
    driver.command(1.0, 1.0)           # asked again before the first answer was read
    fresh = driver.poll(0.0)           # both answers in one read
    assert fresh[1:] == (40, 40, pytest.approx(0.04))     # the second answer, its own time
    driver.command(1.0, 1.0)
    driver.command(1.0, 1.0)           # two more asked; their answers come one at a time
    link = driver.link
    data = link.pending
    link.pending = data[:data.index(b"\r") + 1]
    late = driver.poll(1.0)
    assert late[1:] == (60, 60, pytest.approx(0.06))      # answers the query at 0.06 s
    link.pending = data[data.index(b"\r") + 1:]
    assert driver.poll(2.0)[1:] == (80, 80, pytest.approx(0.08))
