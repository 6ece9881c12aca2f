"""Cheap deep copies for the Python objects held in Drake abstract state and ports.

Drake copies an abstract value (``Value[object]``) with ``copy.deepcopy`` every
time it clones it — twice per unrestricted update of a system's state — and the
generic deepcopy walks every field through Python's memo machinery. The systems'
states are dataclasses of numpy arrays, numbers, strings and small containers;
:class:`CheapCopy` copies those directly (arrays by ``ndarray.copy``) and leaves
anything else to ``copy.deepcopy``, so a copy is still a deep one.

A read-only array that owns its data cannot change, so a copy shares it: a
system whose state holds big arrays (the projector's map and point cloud)
freezes them with :func:`freeze` when it makes them, and a copy of its state
costs nothing for them. Changing a frozen array raises; ``.copy()`` it first.
A message that is never changed once made — a frozen dataclass whose arrays are
frozen (:class:`Shared`) — is not copied at all: its copies are itself.
"""

import copy

import numpy as np

_IMMUTABLE = (int, float, bool, str, bytes, complex, type(None))
_IMMUTABLE_TYPES = frozenset(_IMMUTABLE)


def copy_value(value):
    """A deep copy of ``value`` (arrays, scalars and containers of them fast)."""
    kind = type(value)
    if kind in _IMMUTABLE_TYPES:
        return value
    if kind is np.ndarray:
        flags = value.flags
        if not flags.writeable and flags.owndata:
            return value                 # frozen: it cannot change, so it is shared
        return value.copy()
    if isinstance(value, _IMMUTABLE):    # (numpy scalars, and other subclasses of those)
        return value
    if isinstance(value, np.ndarray):
        return value if not value.flags.writeable and value.flags.owndata else value.copy()
    if isinstance(value, tuple):
        return tuple(copy_value(v) for v in value)
    if isinstance(value, list):
        return [copy_value(v) for v in value]
    if isinstance(value, dict):
        return {k: copy_value(v) for k, v in value.items()}
    return copy.deepcopy(value)


def freeze(*arrays: np.ndarray) -> None:
    """Makes ``arrays`` read-only (see the module's note: copies then share them)."""
    for a in arrays:
        a.flags.writeable = False


class CheapCopy:
    """A mixin for the dataclasses in abstract state: ``copy.deepcopy`` field by field
    with :func:`copy_value` (no memo: fields that share an object get copies each)."""

    def __deepcopy__(self, memo):
        new = object.__new__(type(self))
        immutable = _IMMUTABLE_TYPES            # (numbers and strings inline: no call)
        new.__dict__.update({k: v if type(v) in immutable else copy_value(v)
                             for k, v in self.__dict__.items()})
        return new


class Shared:
    """A mixin for an immutable value (a frozen dataclass whose arrays are frozen): nothing
    of it can change, so a copy — shallow or deep — is the object itself."""

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self
