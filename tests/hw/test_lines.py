"""The line splitter the NMEA and Roboteq streams share."""

from mssr_drake.hw.lines import LineStream


def test_line_stream_drops_overlong_garbage():
    lines = LineStream(max_length=10)
    assert lines.feed(b"x" * 50) == [] and lines.overlong == 1
    assert lines.feed(b"ok\n") == [b"ok"]
