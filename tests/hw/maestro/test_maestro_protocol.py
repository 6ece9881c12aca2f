"""The Maestro's codec (the 7-bit packing, both framings, the optional CRC): round
trips, and random bytes never raise."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.hw import maestro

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


# Maestro: properties of the packing and the framing (moved from test_maestro_client.py)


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


def test_a_corrupt_servo_answer_is_dropped_and_a_far_pitch_clamped(fake_link):
    link = fake_link()
    driver = maestro.MaestroDriver(link)
    link.incoming = bytes([0xFF, 0x7F])                 # 8191.75 µs: not a servo position
    assert driver.poll() is None and driver.bad_positions == 1
    driver.command_pitch(math.radians(80))              # beyond the 2000 µs end
    assert driver.clamped == 1
    assert link.written[-1][:4] == maestro.set_target(0, 4 * 2000)
