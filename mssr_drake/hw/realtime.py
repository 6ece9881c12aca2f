"""The control process's scheduling on the real robot: a real-time priority where the user
may grant it.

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
        except (PermissionError, OSError):
            pass
    try:
        now = os.nice(0)
        if now > NICE:
            os.nice(NICE - now)
        return f"nice {os.nice(0)}"
    except (PermissionError, OSError) as e:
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


def warm_up_compiled() -> None:
    """Loads (or, on a fresh install, compiles) the compiled kernels the navigation diagram
    calls in its loop — the EKF's step, the planner's search and its memory of points — with
    tiny inputs of the very types it passes: the first call of each, in a period, took tens of
    milliseconds (Numba loading its cache), two or three periods lost at the start. (The map
    localizer's kernels load when its field is made, before the loop.)"""
    import numpy as np

    from mssr_drake.messages import OccupancyGrid
    from mssr_drake.systems.navigation import ekf_math, planner_math

    x = np.zeros(ekf_math.STATE_SIZE)
    frozen = np.eye(len(x))
    frozen.flags.writeable = False          # (the EKF's state is frozen: another signature)
    for P in (np.eye(len(x)), frozen):
        ekf_math.predict(x, P, 1.0, 1.0, 0.02, R=0.1, L=0.4, delta=0.01)
        _, A, Q = ekf_math.process_model(x, 1.0, 1.0, 0.02, R=0.1, L=0.4, delta=0.01)
        ekf_math.propagate(P, A, Q)
    z_pred, H = ekf_math.heading(x)
    ekf_math.gated_update(x, np.eye(len(x)), [0.0], z_pred, H, np.eye(1), [0], 1.0)
    grid = OccupancyGrid.empty((0.0, 0.0), 0.1, 2.0, 2.0)
    plan = planner_math.plan_on_grid(grid, np.array([[1.0, 1.5]]), (0.5, 0.5), (1.5, 1.5, 0.0),
                                     robot_radius=0.2, margin=0.05)
    if plan is not None:
        planner_math.path_free_on_grid(grid, plan.points, robot_radius=0.2)
    planner_math.merge_points(np.zeros((1, 3)), np.ones((2, 2)), 1.0, 0.05)
