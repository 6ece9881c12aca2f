"""The recordings of a hardware run: one run a file; a link failure replayed at its call."""

import pytest

from mssr_drake.hw import roboteq


def test_a_recording_holds_one_run(tmp_path):
    from mssr_drake.hw.record import Recorder, RecordError

    Recorder(tmp_path / "a.rec").close()
    with pytest.raises(RecordError, match="one run"):
        Recorder(tmp_path / "a.rec")


def test_a_link_failure_is_recorded_and_replayed_at_the_same_call(tmp_path):
    """The base re-arms its controller's watchdog after a link failure: the replay must
    see the failure at the same call, or its writes (and their times) fall out of step."""
    from mssr_drake.hw.record import Recorder, RecordingLink, ReplayLink, read_recording

    class FlakyLink:                 # a SerialLink's interface: its third write fails
        failures, read_time, write_time, writes = 0, 0.0, 0.0, 0

        def write(self, data, **options):
            self.writes += 1
            self.write_time = float(self.writes)
            if self.writes == 3:
                self.failures += 1
                return False
            return True

        def read_available(self, wait=0.0):
            self.read_time += 0.5
            return b"C=1:2\r"

    live = roboteq.RoboteqDriver(RecordingLink(FlakyLink(), Recorder(tmp_path / "r.rec"), 2))
    live.configure(200)
    for k in range(4):
        live.command(1.0, 1.0)
        live.poll(float(k))
    live.link.recorder.close()
    records = read_recording(tmp_path / "r.rec")
    replayed = roboteq.RoboteqDriver(ReplayLink(records, 2))
    replayed.configure(200)
    times = []
    for k in range(4):
        replayed.command(1.0, 1.0)
        times.append(replayed.poll(float(k)))
    # live: configure, then commands 1, 2 (fails), re-arm, 3, 4 -> six writes
    assert live.link.link.writes == 6 and replayed.link.write_index == 6
    assert replayed.link.failures == 1
    assert [t[3] for t in times] == [2.0, 3.0, 5.0, 6.0]   # each query's own write time
