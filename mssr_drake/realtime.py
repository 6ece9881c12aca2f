"""A live run's real-time loop (:class:`RealTimeLoop`): its compiled kernels loaded first, the
garbage collector and the interpreter's lock kept out of its periods, and a real-time
priority where the user may grant it.

The navigation diagram on the hardware station keeps a 50 Hz period against the wall clock
(Drake's real-time pacing). On a busy machine the kernel's fair scheduler gives the control
process no more than any other: a period now and then starts a time slice late. A
real-time policy (``SCHED_FIFO``) runs it the moment it wakes, ahead of every ordinary
process; that takes the right to set it (root, ``CAP_SYS_NICE``, or an ``rtprio`` limit in
``/etc/security/limits.conf`` — ``@realtime - rtprio 50`` and the user in that group). Where
it is not granted, a higher nice value (``RLIMIT_NICE``) is tried, and failing that the
process runs as it is: the result says which.
"""

import gc
import os
import sys

from mssr_drake.compiled import warm_up as warm_up_compiled

#: The real-time priority asked for (1–99; below the kernel's own threads at 50 and up).
REALTIME_PRIORITY = 20
#: The nice value tried where no real-time priority may be had.
NICE = -10


def raise_priority(priority: int = REALTIME_PRIORITY) -> str:
    """Gives this process (and the threads it starts after) the real-time policy
    ``SCHED_FIFO`` at ``priority``, or failing that nice ``NICE``; returns what it got, in
    words ("SCHED_FIFO 20", "nice -10", "none: …")."""
    if hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_FIFO"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            return f"SCHED_FIFO {priority}"
        except OSError:                      # (PermissionError: not granted)
            pass
    try:
        now = os.nice(0)
        if now > NICE:
            os.nice(NICE - now)
        return f"nice {os.nice(0)}"
    except OSError as e:
        return f"none: {e.strerror or e}"


#: The interpreter's switch interval in the control process [s] (Python's default: 5 ms): a
#: device's reader thread holding the interpreter lock when the period is due hands it over
#: within this.
SWITCH_INTERVAL = 0.0005


def quicken_threads(interval: float = SWITCH_INTERVAL) -> float:
    """The main thread gets the interpreter lock back from the devices' reader threads within
    ``interval`` (``sys.setswitchinterval``), not Python's 5 ms; returns the interval it was."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(interval)
    return before


class RealTimeLoop:
    """A ``with`` block round a real-time run: the compiled kernels loaded first
    (:func:`warm_up_compiled`), the set-up's garbage collected and frozen
    (:func:`settle_memory`), the switch interval quickened (:func:`quicken_threads`) — all
    undone after — and, with ``priority``, the process raised to a real-time priority
    (:func:`raise_priority`; kept: a process cannot always lower itself back). ``got``: what
    the priority became, in words."""

    def __init__(self, *, priority: bool = False):
        self.priority, self.got = priority, "not asked"

    def __enter__(self):
        warm_up_compiled()
        settle_memory()
        self._interval = quicken_threads()
        if self.priority:
            self.got = raise_priority()
        return self

    def __exit__(self, *exc):
        sys.setswitchinterval(self._interval)
        gc.unfreeze()


def settle_memory() -> None:
    """Collects the garbage of the set-up once and freezes what is left out of the
    collector's reach (``gc.freeze``): a full collection in the loop would walk every object
    the diagram made (pydrake, numpy, the maps) — milliseconds, in whichever period it falls."""
    gc.collect()
    gc.freeze()
