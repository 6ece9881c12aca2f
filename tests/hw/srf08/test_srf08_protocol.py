"""The SRF08's codec behind the USB-I2C adapter: round trips, and random bytes never raise."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.hw import srf08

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


def test_sonar_answers_never_misalign_after_a_silent_adapter(fake_link):
    link = fake_link(ok=False)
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
