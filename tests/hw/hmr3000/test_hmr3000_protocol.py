"""The HMR3000's codec (NMEA 0183): round trips, and random bytes never raise."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.hw import hmr3000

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


def test_a_non_finite_heading_is_not_a_reading():
    with pytest.raises(hmr3000.NmeaError):
        hmr3000.decode_reading(["HCHDT", "inf", "T"])
    stream = hmr3000.CompassStream()
    assert stream.feed(hmr3000.encode_sentence(["HCHDT", "nan", "T"])) == []
    assert stream.errors == 1
