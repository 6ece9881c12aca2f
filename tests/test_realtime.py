"""The real-time loop's settings (mssr_drake.realtime): set for the run and undone after;
the priority asked for in a process of its own (it is not undone)."""

import gc
import re
import subprocess
import sys

import pytest


def test_the_real_time_loop_sets_up_the_run_and_undoes_it():
    from mssr_drake.realtime import SWITCH_INTERVAL, RealTimeLoop

    before = sys.getswitchinterval()
    with RealTimeLoop() as loop:
        assert sys.getswitchinterval() == pytest.approx(SWITCH_INTERVAL)
        assert gc.get_freeze_count() > 0          # the set-up's objects out of the collector
        assert loop.got == "not asked"
    assert sys.getswitchinterval() == pytest.approx(before)
    assert gc.get_freeze_count() == 0


def test_the_priority_is_what_the_process_may_have():
    out = subprocess.run([sys.executable, "-c", "from mssr_drake.realtime import "
                          "raise_priority; print(raise_priority())"], capture_output=True,
                         text=True, check=True).stdout.strip()
    assert re.fullmatch(r"SCHED_FIFO 20|nice -?\d+|none: .+", out), out
