"""Progress on stderr: what a command is doing while it runs.

The library is silent by default; the ``mssr`` command turns progress on for its run
(``--quiet`` keeps it off), as a script may::

    from mssr_drake.progress import show_progress
    with show_progress():
        run_fig12("out")

On a terminal the bar is one line that rewrites itself (at most ten times a second);
into a file or a pipe (a CI log) it writes a line at each tenth of the way, so a log
shows the run's pace without a flood of lines.
"""

import contextlib
import contextvars
import math
import sys
import time

_SHOWN = contextvars.ContextVar("mssr_progress_shown", default=False)

#: A stop asked for by a signal (Ctrl-C, SIGTERM): the exception type to raise, or None.
#: The signal handler raises at once; where that raise is swallowed (a KeyboardInterrupt
#: landing in a weakref callback is only printed), the long loops raise it again at their
#: next step (:func:`raise_if_stop_requested`), so a stop is never lost.
_STOP: list = [None]


def request_stop(exception_type) -> None:
    """Records a stop (``exception_type``: KeyboardInterrupt or a subclass; None: none)."""
    _STOP[0] = exception_type


#: Whether a signal handler records stops here (the ``mssr`` command's does).
_WATCHING: list = [False]


def stop_watched() -> bool:
    """Whether the long loops are to check for a recorded stop."""
    return _WATCHING[0] or _STOP[0] is not None


def watch_stops(on: bool) -> None:
    """Has the long loops check for a recorded stop at each step (on), or not."""
    _WATCHING[0] = bool(on)
    if not on:
        _STOP[0] = None


def raise_if_stop_requested() -> None:
    if _STOP[0] is not None:
        raise _STOP[0]()


def progress_shown() -> bool:
    """Whether progress bars are drawn here (see :func:`show_progress`)."""
    return _SHOWN.get()


@contextlib.contextmanager
def show_progress(on: bool = True):
    """Draws the progress bars of whatever runs inside the block (or not, ``on=False``)."""
    token = _SHOWN.set(bool(on))
    try:
        yield
    finally:
        _SHOWN.reset(token)


class ProgressBar:
    """One progress line on ``stream`` (stderr): ``label [====>   ] done/total unit``, the
    rate and the time left, and a note (a stage's name, a count of failures).

    ``update(done)`` takes the amount done so far (simulated seconds, samples, steps);
    ``close()`` ends the line. Drawing is rate-limited, so ``update`` is cheap enough to
    call after every simulator step; ``note_fn``, if given, is asked for the note only
    when the line is drawn."""

    def __init__(self, total: float, *, label: str, unit: str = "", stream=None,
                 width: int = 24, integer: bool = True, note_fn=None):
        self.total, self.label, self.unit, self.width = float(total), label, unit, width
        self.stream = stream if stream is not None else sys.stderr
        self.integer, self.note_fn = integer, note_fn
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done, self.note = 0.0, ""
        self.start = time.monotonic()
        self._next_draw = 0.0          # monotonic time of the next redraw (a terminal)
        self._next_tenth = 1           # the next tenth of the way to log (not a terminal)
        self._closed = False
        self._last = None              # (done, note) of the line drawn last

    def update(self, done: float, note: str | None = None) -> None:
        self.done = float(done)
        if note is not None:
            self.note = note
        if self.tty:
            now = time.monotonic()
            if now >= self._next_draw:
                self._next_draw = now + 0.1
                self._draw("\r", "")
        elif self.total > 0 and self.done >= self._next_tenth * self.total / 10:
            self._next_tenth = math.floor(10 * self.done / self.total) + 1
            self._draw("", "\n")

    def set_total(self, total: float) -> None:
        """A new whole way (a route's time limit that grew): the tenths still to log are
        counted on it (else a log would stay silent until the old total's tenth came)."""
        total = float(total)
        if total == self.total:
            return
        self.total = total
        if total > 0:
            self._next_tenth = math.floor(10 * self.done / total) + 1

    def close(self, note: str | None = None) -> None:
        """Draws the last state (with ``note``, if given: how it ended) and ends the line
        (once)."""
        if self._closed:
            return
        self._closed = True
        if note is not None:
            self.note, self.note_fn = note, None
        if not self.tty and self._last == (self.done, self.note) and self.done >= self.total:
            return                     # the whole way's line is already in the log
        self._draw("\r" if self.tty else "", "\n", final=True)

    def discard(self) -> None:
        """Ends the bar of something that failed, whose error is the line to read: on a
        terminal its line is erased (the error takes its place); in a log nothing more is
        written."""
        if self._closed:
            return
        self._closed = True
        if self.tty and self._last is not None:
            self.stream.write("\r\033[K")
            self.stream.flush()

    def _draw(self, before: str, after: str, final: bool = False) -> None:
        if self.note_fn is not None:
            self.note = self.note_fn()
        elapsed = time.monotonic() - self.start
        fraction = min(max(self.done / self.total, 0.0), 1.0) if self.total > 0 else 1.0
        filled = int(self.width * fraction)
        bar = ("=" * filled + (">" if filled < self.width else "")).ljust(self.width)
        number = (lambda v: f"{v:.0f}") if self.integer else (lambda v: f"{v:.1f}")
        left = elapsed * (1 - fraction) / fraction if fraction > 0 and not final else math.nan
        line = (f"{self.label} [{bar}] {number(self.done)}/{number(self.total)}"
                f"{' ' + self.unit if self.unit else ''}  "
                + (f"{elapsed:.1f} s" if elapsed < 10 else f"{elapsed:.0f} s")
                + (f", about {left:.0f} s left" if math.isfinite(left) and fraction < 1 else "")
                + (f"  {self.note}" if self.note else ""))
        self._last = (self.done, self.note)
        self.stream.write(before + line + ("\033[K" if self.tty else "") + after)
        self.stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
