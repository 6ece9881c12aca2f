"""The Roboteq's codec: commands and replies, and random bytes never raise."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr_drake.hw import roboteq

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
