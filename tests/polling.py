"""Waiting for what a device does, in the tests: poll until it has happened.

The emulators run in threads on the link's clock (``time.monotonic``, a SerialLink's
``clock``): on a loaded machine they run late, so a test that counts what came within a
fixed window of wall time fails there. These wait for the condition itself (a count
reached, a flag set) with a generous deadline on that clock, and return as soon as it
holds: fast where the machine is idle, still right where it is loaded. A test that
checks a rate measures the time the count took on the same clock; one that checks that
nothing comes still waits a fixed time (a loaded machine only makes that easier).
"""

import time

#: How long a condition may take [s, on the clock]: a deadline for a broken device,
#: never a measure of a working one (on an idle machine each wait ends in milliseconds).
DEADLINE = 30.0


def poll_until(condition, *, timeout: float = DEADLINE, step: float = 0.01,
               clock=time.monotonic):
    """Calls ``condition()`` every ``step`` seconds until it returns something true, or
    ``timeout`` seconds have passed on ``clock``; returns its last value (false on a
    timeout: ``assert poll_until(...)``)."""
    deadline = clock() + timeout
    while True:
        value = condition()
        if value or clock() >= deadline:
            return value
        time.sleep(step)


def collect_until(poll, done, *, timeout: float = DEADLINE, step: float = 0.01,
                  clock=time.monotonic) -> list:
    """Calls ``poll()`` (a list each time: readings, scans, lines) every ``step`` seconds
    and gathers what it returns until ``done(gathered)`` holds, or ``timeout`` seconds
    have passed on ``clock``; returns what it gathered."""
    gathered: list = []

    def more():
        gathered.extend(poll())
        return done(gathered)

    poll_until(more, timeout=timeout, step=step, clock=clock)
    return gathered


def advance_until(simulator, condition, *, step: float = 0.02, timeout: float = DEADLINE,
                  clock=time.monotonic):
    """Advances ``simulator`` (a real-time one, on hardware) ``step`` seconds of its time
    at a time until ``condition(root context)`` holds, or ``timeout`` seconds have passed
    on ``clock``; returns the condition's last value."""
    context = simulator.get_context()

    def advanced():
        value = condition(context)
        if not value:
            simulator.AdvanceTo(context.get_time() + step)
            value = condition(context)
        return value

    return poll_until(advanced, timeout=timeout, step=0.0, clock=clock)
