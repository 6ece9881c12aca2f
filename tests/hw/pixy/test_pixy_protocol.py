"""The Pixy's codec: frames round trip through any chunking; random bytes never raise."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.hw import pixy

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
