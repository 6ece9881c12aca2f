"""Corrupted compass data never reaches the estimate: readings no compass gives are not
used (issue 12, part 5)."""

import pytest


@pytest.mark.parametrize("sentence, used", [
    (b"$HCHDT,128.0,T", True), (b"$HCHDT,360.0,T", False), (b"$HCHDT,-0.5,T", False),
    (b"$HCHDT,1280.0,T", False), (b"$PTNTHPR,10.0,N,95.0,N,0.0,N", False),
    (b"$PTNTHPR,10.0,N,5.0,N,-181.0,N", False), (b"$PTNTHPR,10.0,N,5.0,N,-1.0,N", True),
])
def test_compass_readings_no_compass_gives_are_not_used(sentence, used):
    from mssr_drake.hw.hmr3000 import CompassStream, checksum

    line = sentence + b"*" + f"{checksum(sentence[1:]):02X}".encode() + b"\r\n"
    reading = CompassStream().feed(line)[0]
    assert reading.plausible() == used
