"""The package's one error base class.

Every typed error of mssr-drake derives from :class:`MssrError` (and, where the
standard library has one that says the same, from it too: a bad value is also a
``ValueError``), so that a caller — the ``mssr`` command first — catches one type
and prints its one-line message. An error that is not an ``MssrError`` is a bug.
"""


class MssrError(Exception):
    """A mistake or a failure that mssr-drake names in one line: what, and where."""


class SignalError(MssrError, ValueError):
    """A signal a system cannot use (a pose or a command that is not finite), with the
    system, the port and the time."""


class MissingExtraError(MssrError, ImportError):
    """A feature whose optional dependencies are not installed, with the extra to install."""
