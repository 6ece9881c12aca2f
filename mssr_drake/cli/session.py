"""What surrounds a command's run: Ctrl-C and SIGTERM (:func:`_stops_handled`), and the
live view in Meshcat (:func:`_live_view`)."""

import contextlib
import signal
import sys

from mssr_drake.cli.common import UsageError


class Terminated(KeyboardInterrupt):
    """SIGTERM, which ends a command as Ctrl-C does (cleanly), with exit status 143."""


def _on_signal(signum, frame):
    """Ctrl-C and SIGTERM: recorded (so that a raise a callback swallows is raised again at
    the run's next step) and raised."""
    from mssr_drake.progress import request_stop

    stop = Terminated if signum == signal.SIGTERM else KeyboardInterrupt
    request_stop(stop)
    raise stop()


@contextlib.contextmanager
def _stops_handled():
    """For the run: Ctrl-C and SIGTERM raised (in the main thread, unless ignored) as
    KeyboardInterrupt and :class:`Terminated` and recorded, and a swallowed one not printed
    as unraisable; the handlers before are restored after."""
    import threading

    from mssr_drake.progress import watch_stops

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(signum) is not signal.SIG_IGN:   # (a background job's SIGINT)
                previous[signum] = signal.signal(signum, _on_signal)
        watch_stops(True)
    unraisable = sys.unraisablehook

    def quiet_interrupts(hook):            # a swallowed Ctrl-C: recorded, raised again soon
        if not isinstance(hook.exc_value, KeyboardInterrupt):
            unraisable(hook)

    sys.unraisablehook = quiet_interrupts
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        watch_stops(False)
        sys.unraisablehook = unraisable


@contextlib.contextmanager
def _live_view(args):
    """With ``--meshcat`` (or ``--meshcat-port``), a Meshcat on 127.0.0.1 for the run, its
    URL on stderr."""
    port = getattr(args, "meshcat_port", None)
    if not (getattr(args, "meshcat", False) or port is not None):
        yield None
        return
    from mssr_drake.live_view import live_meshcat

    with contextlib.ExitStack() as stack:
        try:
            meshcat = stack.enter_context(live_meshcat(port))
        except RuntimeError as e:    # the port is taken, or no socket can be had
            where = f"port {port}" if port is not None else "ports 7000-7099"
            raise UsageError(f"--meshcat: cannot start Meshcat on 127.0.0.1 {where}: "
                             f"{' '.join(str(e).split())[:160]}") from None
        print(f"mssr: watch the run live at {meshcat.web_url()}", file=sys.stderr, flush=True)
        yield meshcat
