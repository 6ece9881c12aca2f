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


# docs/devices.md §1, "Worked telegrams", every one: built by our codec, byte for byte.
WORKED_REQUESTS = [
    (lms.request_status(), "02 00 01 00 31 15 12"),
    (lms.set_variant(180, 50), "02 00 05 00 3B B4 00 32 00 3B 1F"),
    (lms.set_variant(180, 100), "02 00 05 00 3B B4 00 64 00 97 49"),
    (lms.set_variant(100, 25), "02 00 05 00 3B 64 00 19 00 E7 72"),
    (lms.set_mode(lms.MODE_STREAM), "02 00 02 00 20 24 34 08"),
    (lms.set_mode(lms.MODE_ON_REQUEST), "02 00 02 00 20 25 35 08"),
    (lms.request_scan(), "02 00 02 00 30 01 31 18"),
    (lms.set_baud(38400), "02 00 02 00 20 40 50 08"),
    (lms.set_baud(19200), "02 00 02 00 20 41 51 08"),
    (lms.set_baud(9600), "02 00 02 00 20 42 52 08"),
    (lms.set_baud(500000), "02 00 02 00 20 48 58 08"),
    (lms.set_mode(lms.MODE_INSTALLATION, lms.PASSWORD),
     "02 00 0A 00 20 00 53 49 43 4B 5F 4C 4D 53 BE C5"),
    (lms.request_type(), "02 00 01 00 3A 1E 12"),
    (lms.encode_telegram(lms.CMD_READ_CONFIG), "02 00 01 00 74 50 12"),
    (lms.encode_telegram(0x32), "02 00 01 00 32 16 12"),
    (lms.encode_telegram(0x10), "02 00 01 00 10 34 12"),
]
WORKED_REPLIES = [
    ((lms.REPLY_VARIANT, bytes.fromhex("01 B4 00 32 00")),
     "02 80 07 00 BB 01 B4 00 32 00 10 03 9D"),
    ((lms.REPLY_VARIANT, bytes.fromhex("01 B4 00 64 00")),
     "02 80 07 00 BB 01 B4 00 64 00 10 5B 30"),
    ((lms.REPLY_MODE, b"\x00"), "02 80 03 00 A0 00 10 16 0A"),
    ((lms.REPLY_MODE, b"\x01"), "02 80 03 00 A0 01 10 14 0B"),
    ((lms.REPLY_RESET, b""), "02 80 02 00 91 10 79 30"),
    ((lms.REPLY_REFUSED, b""), "02 80 02 00 92 10 7F 33"),
    ((lms.REPLY_MEASURED, bytes.fromhex("03 40 FF 1F DC 45 F7 1F")),
     "02 80 0A 00 B0 03 40 FF 1F DC 45 F7 1F 10 A9 6D"),
]


@pytest.mark.parametrize("frame, listed", WORKED_REQUESTS, ids=[w[1] for w in WORKED_REQUESTS])
def test_worked_requests(frame, listed):
    assert frame == bytes.fromhex(listed)


@pytest.mark.parametrize("reply, listed", WORKED_REPLIES, ids=[w[1] for w in WORKED_REPLIES])
def test_worked_replies(reply, listed):
    frame = bytes.fromhex(listed)
    assert lms.encode_telegram(*reply, address=0x80, status=0x10) == frame
    (t,) = lms.TelegramStream().feed(frame)
    assert (t.command, t.data, t.status) == (reply[0], reply[1], 0x10)


def test_worked_scans():
    """The three B0 examples: values, unit and flags, and the two long frames' CRCs."""
    (t,) = lms.TelegramStream().feed(bytes.fromhex("02 80 0A 00 B0 03 40 FF "
                                                   "1F DC 45 F7 1F 10 A9 6D"))
    values = lms.decode_measured_values(t)
    assert values.unit == lms.UNIT_MM
    np.testing.assert_array_equal(values.ranges_m(), [np.nan, 1.5, np.nan])
    np.testing.assert_array_equal(values.flags(), [0, 2, 0])
    long_mm = lms.measured_values_reply(np.full(181, 2000))
    assert long_mm[:7] == bytes.fromhex("02 80 6E 01 B0 B5 40") and len(long_mm) == 372
    assert long_mm[-3:] == bytes.fromhex("10 95 9D")
    long_cm = lms.measured_values_reply(np.full(361, 200), unit=lms.UNIT_CM)
    assert long_cm[:7] == bytes.fromhex("02 80 D6 02 B0 69 01") and len(long_cm) == 732
    assert long_cm[-3:] == bytes.fromhex("10 D7 38")
    assert lms.decode_measured_values(lms.TelegramStream().feed(long_cm)[0]).ranges_m()[0] == 2.0


@given(st.binary(max_size=lms.MAX_LENGTH + 6))
def test_the_table_crc_is_the_listings(data):
    assert lms.crc16(data) == lms.crc16_listing(data)


def test_status_block_decodes():
    from mssr_drake.hw.lms2xx.emulator import Lms2xxEmulator

    device = Lms2xxEmulator(scanner_address=5)
    try:
        device.variant, device.baud = (100, 25), 38400
        block = device.status_block()
    finally:
        device.close()
    status = lms.decode_status(lms.Telegram(0x85, lms.REPLY_STATUS, block, 0x10))
    assert (status.version, status.operating_mode, status.angle, status.resolution,
            status.baud, status.address, status.unit, status.measuring_mode) == \
        ("V02.10", 0x25, 100, 25, 38400, 5, lms.UNIT_CM, 0)
    with pytest.raises(lms.LmsProtocolError, match="152"):
        lms.decode_status(lms.Telegram(0x80, lms.REPLY_STATUS, block[:15], 0x10))


# --- the other value formats (B6, B7, BE, BF, F5): the codec both ways

_FORMATS = [lms.REPLY_MEASURED, lms.REPLY_MEAN, lms.REPLY_SUBRANGE, lms.REPLY_FIELDS,
            lms.REPLY_MEAN_SUBRANGE, lms.REPLY_REFLECTIVITY]


@st.composite
def scan_replies(draw):
    command = draw(st.sampled_from(_FORMATS))
    words = draw(st.lists(st.integers(0, 0xFFFF), min_size=1, max_size=120))
    fields = {"partial": draw(st.one_of(st.none(), st.integers(0, 3)))}
    names = [name for name, _ in lms.VALUE_HEADERS[command]]
    if "samples" in names:
        fields["samples"] = draw(st.integers(2, 250))
    if "start" in names:
        fields["start"] = draw(st.integers(1, 361 - len(words) + 1))
        fields["stop"] = fields["start"] + len(words) - 1
    if command == lms.REPLY_REFLECTIVITY:
        # F5 as CARMEN's sick.c reads it: k, then per part a, b, info, (distance,
        # reflectivity) u16 pairs; the words are the parts' distances one after the other
        parts, words = [], []
        for _ in range(draw(st.integers(1, lms.MAX_REFLECTIVITY_RANGES))):
            n = draw(st.integers(1, 30))            # 5 parts of 30: 632 bytes ≤ 804
            a = draw(st.integers(1, 401 - n + 1))
            values = draw(st.lists(st.integers(0, 0xFFFF), min_size=2 * n, max_size=2 * n))
            words += values[:n]
            parts.append((a, a + n - 1, values[n:]))
        fields["reflectivity"] = parts
    return command, words, draw(st.sampled_from([lms.UNIT_CM, lms.UNIT_MM])), fields


@given(scan_replies(), st.integers(0, 255))
def test_value_formats_round_trip(reply, status):
    command, words, unit, fields = reply
    frame = lms.scan_reply(command, words, unit=unit, status=status, **fields)
    (t,) = lms.TelegramStream().feed(frame)
    got = lms.decode_scan_reply(t)
    np.testing.assert_array_equal(got.words, words)
    assert (got.command, got.unit, got.status, got.partial) == \
        (command, unit, status, fields["partial"])
    assert (got.samples, got.start, got.stop) == \
        (fields.get("samples"), fields.get("start"), fields.get("stop"))
    assert [(a, b, list(v)) for a, b, v in got.reflectivity] == \
        [(a, b, list(v)) for a, b, v in fields.get("reflectivity", ())]
    if command == lms.REPLY_REFLECTIVITY:          # each part: its own info word's count
        assert all((t.data[at + 4] | t.data[at + 5] << 8) & 0x3FF == b - a + 1
                   for at, (a, b, _) in zip(_part_offsets(fields["reflectivity"]),
                                            fields["reflectivity"]))


def _part_offsets(parts):
    """Where each F5 part (a, b, info, pairs) starts in the data, after k."""
    at = 2
    for a, b, _ in parts:
        yield at
        at += 6 + 4 * (b - a + 1)


@settings(max_examples=200)
@given(st.sampled_from(_FORMATS), st.binary(max_size=120))
def test_value_formats_refuse_any_other_bytes_with_a_typed_error(command, data):
    try:
        reply = lms.decode_scan_reply(lms.Telegram(0x80, command, data, 0x10))
    except lms.LmsProtocolError:
        return
    # what decodes encodes back to the same values (the info word's unused bits aside)
    fields = {"partial": reply.partial, "samples": reply.samples, "start": reply.start,
              "stop": reply.stop}
    if command == lms.REPLY_REFLECTIVITY:
        fields["reflectivity"] = reply.reflectivity
    data = lms.encode_scan_reply(command, reply.words, unit=reply.unit, **fields)
    again = lms.decode_scan_reply(lms.Telegram(0x80, command, data, 0x10))
    np.testing.assert_array_equal(again.words, reply.words)
    assert (again.unit, again.partial, again.samples, again.start, again.stop) == \
        (reply.unit, reply.partial, reply.samples, reply.start, reply.stop)
    assert [(a, b, list(v)) for a, b, v in again.reflectivity] == \
        [(a, b, list(v)) for a, b, v in reply.reflectivity]


# Worked telegrams of the new requests and replies (CRCs computed by the independent
# client CRC of tests/hw/lms2xx/test_lms2xx_client.py; the parameters as sicktoolbox sends them:
# its sub-range example, 180°/0.5° beams 1 … 22 for 0° … 10.5°).
WORKED_VALUE_REQUESTS = [
    (lms.set_mode(0x26, b"\x05"), "02 00 03 00 20 26 05 79 3E"),
    (lms.set_mode(0x27, bytes.fromhex("0100 1600")), "02 00 06 00 20 27 01 00 16 00 54 AB"),
    (lms.set_mode(0x28, bytes.fromhex("05 0100 1600")),
     "02 00 07 00 20 28 05 01 00 16 00 71 B8"),
    (lms.set_mode(0x10), "02 00 02 00 20 10 00 08"),
    (lms.encode_telegram(0x7B), "02 00 01 00 7B 5F 12"),
    (lms.encode_telegram(lms.CMD_SCAN, b"\x08"), "02 00 02 00 30 08 38 18"),
]


@pytest.mark.parametrize("frame, listed", WORKED_VALUE_REQUESTS,
                         ids=[w[1] for w in WORKED_VALUE_REQUESTS])
def test_worked_value_requests(frame, listed):
    assert frame == bytes.fromhex(listed)


def test_worked_value_replies():
    """B7 beams 1–3 of 2000 mm, B6 a mean of 5 scans over 2 beams: built and read back."""
    b7 = "02 80 0E 00 B7 01 00 03 00 03 40 D0 07 D0 07 D0 07 10 D1 13"
    assert lms.scan_reply(lms.REPLY_SUBRANGE, [2000] * 3, start=1, stop=3) == bytes.fromhex(b7)
    b6 = "02 80 09 00 B6 05 02 40 D0 07 DA 07 10 8F 14"
    (t,) = lms.TelegramStream().feed(bytes.fromhex(b6))
    mean = lms.decode_scan_reply(t)
    assert mean.samples == 5 and mean.partial is None
    np.testing.assert_array_equal(mean.measured().ranges_m(), [2.0, 2.01])
    with pytest.raises(lms.LmsProtocolError, match="beams 2…3 for 3 values"):
        lms.decode_scan_reply(lms.Telegram(0x80, lms.REPLY_SUBRANGE,
                                           bytes.fromhex(b7)[5:-3].replace(b"\x01", b"\x02", 1)))


def test_f5_is_laid_out_as_carmen_reads_it_and_fits_an_812_byte_reply():
    """CARMEN sick.c sick_process_packet_remission, ``packet`` from the command byte:
    [1:3] k, [3:5] a, [5:7] b, [7:9] info (count & 0x3FFF, unit bits 14–15), then beam i's
    distance at 9 + 4i and its reflectivity at 11 + 4i (u16 LE each)."""
    dist, refl = np.arange(181) * 10 + 500, np.arange(181) * 3
    frame = lms.scan_reply(lms.REPLY_REFLECTIVITY, dist, unit=lms.UNIT_CM,
                           reflectivity=[(1, 181, refl)])
    assert len(frame) == 8 + 8 + 4 * 181                           # 740 bytes
    packet = frame[4:]
    u16 = lambda at: packet[at] | packet[at + 1] << 8                # noqa: E731
    assert packet[0] == 0xF5 and (u16(1), u16(3), u16(5)) == (1, 1, 181)
    assert u16(7) & 0x3FFF == 181 and packet[8] & 0xC0 == 0x00     # cm
    assert [u16(9 + 4 * i) for i in range(181)] == dist.tolist()
    assert [u16(11 + 4 * i) for i in range(181)] == refl.tolist()
    (t,) = lms.TelegramStream().feed(frame)
    ((a, b, words, values),) = lms.decode_scan_reply(t).parts()
    assert (a, b, words.tolist(), values.tolist()) == (1, 181, dist.tolist(), refl.tolist())
    # 199 beams make the longest reply, 812 bytes; 200 do not fit
    assert len(lms.scan_reply(lms.REPLY_REFLECTIVITY, [1] * 199,
                              reflectivity=[(1, 199, [2] * 199)])) == lms.MAX_REPLY_BYTES
    with pytest.raises(lms.LmsProtocolError, match="812"):
        lms.encode_scan_reply(lms.REPLY_REFLECTIVITY, [1] * 200, reflectivity=[(1, 200, [2] * 200)])
    data = lms.encode_scan_reply(lms.REPLY_REFLECTIVITY, [7, 8], reflectivity=[(4, 5, [1, 2])])
    for bad, match in ((data[:-1], "bytes for 2 pairs"), (data + b"\0", "after the last part"),
                       (b"\x06\x00" + data[2:], "6 parts"),
                       (data[:4] + b"\x06" + data[5:], "beams 4…6 for 2 values")):
        with pytest.raises(lms.LmsProtocolError, match=match):
            lms.decode_scan_reply(lms.Telegram(0x80, lms.REPLY_REFLECTIVITY, bad, 0x10))
