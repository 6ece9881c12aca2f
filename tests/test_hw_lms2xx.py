import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.hw import lms2xx as lms
from mssr_drake.lms import encode_ranges
from mssr_drake.scenario import LaserScannerParams


def test_crc_vectors_of_devices_md():
    assert lms.request_status()[-2:] == bytes([0x15, 0x12])
    frame = lms.set_variant(180, 100)
    assert frame[:-2] == bytes([0x02, 0x00, 0x05, 0x00, 0x3B, 0xB4, 0x00, 0x64, 0x00])
    assert frame[-2:] == bytes([0x97, 0x49])


def test_requests():
    assert lms.set_baud(38400)[4:6] == bytes([0x20, 0x40])
    assert lms.set_mode(lms.MODE_INSTALLATION, b"SICK_LMS")[5:-2] == b"\x00SICK_LMS"
    with pytest.raises(lms.LmsProtocolError):
        lms.set_variant(180, 25)          # 0.25° only with the 100° field
    with pytest.raises(lms.LmsProtocolError):
        lms.set_baud(115200)


commands = st.integers(0, 255)
payloads = st.binary(max_size=300)


@given(commands, payloads, st.integers(0, 255), st.one_of(st.none(), st.integers(0, 255)))
def test_telegram_round_trip(command, data, address, status):
    frame = lms.encode_telegram(command, data, address=address, status=status)
    t = lms.decode_telegram(frame, reply=status is not None)
    assert (t.address, t.command, t.data, t.status) == (address, command, data, status)


@given(st.lists(st.integers(0, 0xFFFF), min_size=1, max_size=401), st.sampled_from([0, 1]),
       st.integers(0, 255))
def test_measured_values_round_trip(words, unit, status):
    frame = lms.measured_values_reply(words, status=status, unit=unit)
    (t,) = lms.TelegramStream().feed(frame)
    values = lms.decode_measured_values(t)
    np.testing.assert_array_equal(values.words, words)
    assert values.unit == unit and values.status == status


def test_measured_values_are_the_simulated_scanners_words():
    """The scanner's words (8 m mm mode: flags in bits 13–15, error codes) decode back."""
    true = np.array([1.234, np.inf, 9.5, 0.5])
    reflective = np.array([False, False, False, True])
    words, ranges, level = encode_ranges(true, reflective, LaserScannerParams())
    (t,) = lms.TelegramStream().feed(lms.measured_values_reply(words))
    values = lms.decode_measured_values(t)
    np.testing.assert_array_equal(values.ranges_m(), ranges)
    np.testing.assert_array_equal(values.flags(), level)
    assert np.isnan(values.ranges_m()[1]) and np.isnan(values.ranges_m()[2])


_not_special = st.binary(max_size=40).map(
    lambda b: bytes(x for x in b if x not in (lms.STX, lms.ACK, lms.NAK)))


@settings(max_examples=200)
@given(st.lists(st.tuples(_not_special, commands, payloads, st.sampled_from(["", "A", "N"])),
                max_size=6), st.integers(1, 64))
def test_stream_finds_every_telegram_through_garbage_and_chunking(parts, chunk):
    """Garbage between frames, ACK/NAK bytes, any chunking: every telegram comes out, in order."""
    data, expected = b"", []
    for garbage, command, payload, lone in parts:
        frame = lms.encode_telegram(command, payload, address=0x80, status=0x10)
        marker = {"": b"", "A": bytes([lms.ACK]), "N": bytes([lms.NAK])}[lone]
        data += garbage + marker + frame
        expected += ([{"A": "ACK", "N": "NAK"}[lone]] if lone else []) + [(command, payload)]
    stream = lms.TelegramStream()
    got = []
    for i in range(0, len(data), chunk):
        got += stream.feed(data[i:i + chunk])
    got = [g if isinstance(g, str) else (g.command, g.data) for g in got]
    assert got == expected
    assert stream.counters.bytes_skipped == sum(len(p[0]) for p in parts)


@settings(max_examples=200)
@given(st.binary(max_size=2000))
def test_random_bytes_never_raise(data):
    stream = lms.TelegramStream()
    for t in stream.feed(data):
        assert isinstance(t, (str, lms.Telegram))
    try:
        lms.decode_telegram(data, reply=True)
    except lms.LmsProtocolError:
        pass


@settings(max_examples=200)
@given(st.lists(st.integers(0, 0xFFFF), min_size=1, max_size=50), st.data())
def test_a_corrupted_byte_costs_at_most_that_frame(words, data):
    """A byte flipped in one frame: that frame is dropped (CRC), the next one still decodes."""
    first = bytearray(lms.measured_values_reply(words))
    second = lms.measured_values_reply(words[::-1])
    i = data.draw(st.integers(0, len(first) - 1))
    first[i] ^= data.draw(st.integers(1, 255))
    out = [t for t in lms.TelegramStream().feed(bytes(first) + second)
           if isinstance(t, lms.Telegram)]
    assert out, "the second frame was lost"
    values = lms.decode_measured_values(out[-1])
    np.testing.assert_array_equal(values.words, words[::-1])
