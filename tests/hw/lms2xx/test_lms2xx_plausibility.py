"""Corrupted device data never reaches the estimate: every decoded value is checked before
a device system passes it on, and what is refused is counted (issue 12, part 5).

The LMS CRC-16's blind spot is checked against the CRC itself, not against our claim of it:
every pair of flipped bits it misses is found by brute force over a whole B0 telegram."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.hw import lms2xx as lms
from mssr_drake.lms import BLIND_CHANGES, blind_corruptions
from mssr_drake.scenario import LaserScannerParams

PARAMS = LaserScannerParams(field_of_view_deg=180.0)


@pytest.fixture(scope="module")
def real_frames(shipped_world, robot_geometry):
    from mssr_drake.systems.station.scanner_math import sample_frames

    rng = np.random.default_rng(0)
    return {w: sample_frames(shipped_world(w), PARAMS, robot_geometry, 54, rng)
            for w in ("lab", "arch_corridor", "table_room")}


def _telegram(words):
    return bytearray(lms.measured_values_reply(words))


def _blind_pairs(size):
    """Every pair of bit positions (byte·8 + bit) in a ``size``-byte frame whose flips the
    CRC does not see: the CRC is linear, so a pair is blind when both bits' syndromes agree."""
    syndromes = {}
    for i in range(size * 8):
        e = bytearray(size)
        e[i // 8] ^= 1 << (i % 8)
        syndromes.setdefault(lms.crc16(bytes(e)), []).append(i)
    return [(a, b) for group in syndromes.values() for k, a in enumerate(group)
            for b in group[k + 1:]]


def test_the_crc_misses_exactly_the_pairs_blind_changes_describes():
    """Brute force over a 181-value telegram (all 2960 × 2959 / 2 pairs by their syndromes):
    the blind pairs are bit p of a byte and p + k of the byte k later, k = 1 … 7."""
    pairs = _blind_pairs(len(_telegram(np.zeros(181, np.uint16))) - 2)
    assert pairs and all((b - a) % 9 == 0 and 9 <= b - a <= 63 for a, b in pairs)
    assert all((a % 8) + (b - a) // 9 == b % 8 for a, b in pairs)
    # what they do to one range word (the data words begin at byte 7): one bit, or p and p + 9
    changes = set()
    for a, b in pairs:
        wa, wb = (a // 8 - 7) // 2, (b // 8 - 7) // 2
        if a // 8 < 7 or b // 8 >= 7 + 2 * 181:
            continue
        bit = lambda i: (i // 8 - 7) % 2 * 8 + i % 8          # noqa: E731  (bit in its word)
        if wa == wb:
            changes.add((1 << bit(a)) | (1 << bit(b)))
        else:
            changes.update({1 << bit(a), 1 << bit(b)})
    distance = {c & 0x1FFF for c in changes} - {0}
    assert distance <= set(BLIND_CHANGES.tolist())


def test_real_scans_pass_the_check(real_frames):
    """Frames the simulated LMS makes driving about three worlds: none refused, few beams
    dropped (lone beams — the lab's table legs, floor hits near the 8 m limit — whose step
    happens to be one bit's worth; benchmarks/bench_lms_crc.py measures 0.4% over 3000)."""
    for world, frames in real_frames.items():
        check = lms.ScanCheck(PARAMS)
        for words in frames:
            ranges, _, refused = check.check(lms.MeasuredValues(words=words, unit=lms.UNIT_MM))
            assert refused is None
        assert check.beams_dropped <= 0.03 * frames.size, world
    # a smooth wall: not one beam
    wall = np.round(2000 / np.cos(np.radians(np.arange(181) - 90) * 0.6)).astype(np.uint16)
    assert not blind_corruptions(wall, isolation=0.025).any()


@settings(max_examples=200, deadline=None)
@given(beam=st.integers(3, 177), low_bit=st.integers(0, 3), distance=st.floats(0.5, 3.7),
       slope=st.floats(-0.2, 0.2))
def test_a_frame_the_crc_passes_with_a_blind_flip_fails_the_check(beam, low_bit, distance,
                                                                  slope):
    """Two bits 9 apart in one range word (bit p of its low byte, p + 1 of its high byte):
    the CRC passes the telegram, the range is off by 2^(p+9) ± 2^p mm, and the check drops
    exactly that beam. (The wall within the LMS's 7 m everywhere: a wall clipped to a flat
    7 m at its ends is not one the check's smoothness holds for, and a flip beside it made
    it drop two beams.)"""
    angles = np.radians(np.arange(181) - 90.0)
    wall = np.round(1000 * distance / np.cos(angles * 0.5) * (1 + slope * angles)) \
        .clip(200, 7000).astype(np.uint16)
    frame = _telegram(wall)
    first = 7 + 2 * beam                     # the beam's low byte in the telegram
    frame[first] ^= 1 << low_bit
    frame[first + 1] ^= 1 << (low_bit + 1)
    telegram = lms.decode_telegram(bytes(frame), reply=True)       # the CRC passes
    values = lms.decode_measured_values(telegram)
    assert abs(int(values.words[beam]) - int(wall[beam])) >= 511
    check = lms.ScanCheck(PARAMS)
    ranges, _, refused = check.check(values)
    assert refused is None
    assert np.isnan(ranges[beam]) and check.beams_dropped == 1
    np.testing.assert_array_equal(np.delete(ranges, beam), np.delete(wall, beam) / 1000.0)


def test_a_code_made_a_range_is_dropped():
    """No echo (0x1FFF) with one bit flipped reads 8.159 m among no-echo beams: dropped."""
    words = np.full(181, 0x1FFF, np.uint16)
    words[:60] = 3000
    words[100] ^= 32
    assert blind_corruptions(words, isolation=0.025).tolist() == [j == 100 for j in range(181)]


@pytest.mark.parametrize("change, reason", [
    (dict(words=np.full(180, 3000, np.uint16)), "count"),
    (dict(unit=lms.UNIT_CM), "unit"),
    (dict(info=181 | 1 << 13), "partial scan"),
    (dict(status=0x13), "status"),
    (dict(status=0x50), "status"),
])
def test_a_frame_whose_info_word_or_status_disagree_is_refused(change, reason):
    fields = dict(words=np.full(181, 3000, np.uint16), unit=lms.UNIT_MM, status=0x10,
                  info=181 | lms.UNIT_MM << 14)
    fields.update(change)
    check = lms.ScanCheck(PARAMS)
    assert check.check(lms.MeasuredValues(**fields))[2] == reason
    assert check.refused == {reason: 1}
    assert check.check(lms.MeasuredValues(words=np.full(181, 3000, np.uint16),
                                          unit=lms.UNIT_MM, status=0x10))[2] is None
