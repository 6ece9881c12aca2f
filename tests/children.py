"""Child processes the tests start and stop as a user's terminal would."""

import signal


def as_from_a_terminal():
    """In the child: Ctrl-C as a terminal delivers it (a shell's background job, as a CI runner
    may start this suite, has SIGINT ignored, and Python then keeps it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
