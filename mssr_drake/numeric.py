"""Angles and small numeric helpers, each written once for every scalar type.

The laws of the stages (eq. 2, 17–20 and 18) run on four kinds of number: Python
floats inside the running diagram (its hot paths, where a numpy call on one scalar
costs ten to thirty times a ``math`` one), numpy arrays in the vectorised analyses,
``AutoDiffXd`` when Drake's ``Linearize`` and AutoDiff Jacobians differentiate the very
systems that run, and symbolic ``Expression``s in the stability proofs. Each law is
written once, against a small namespace of elementary functions — ``xp``, as the
Python array API standard calls it — and :func:`namespace` picks the namespace its
arguments need:

- :data:`FLOAT`: Python floats, ``math`` (branches evaluate both sides, then choose; NaN
  where ``math`` would raise, as numpy gives);
- :data:`ARRAY`: numpy float arrays (``np.where``, broadcasting);
- :data:`AUTODIFF`: ``AutoDiffXd`` scalars (``pydrake.math``; decisions on the values);
- :data:`SYMBOLIC`: ``Expression`` / ``Variable`` scalars (``pydrake.symbolic``).

A caller on a hot path passes the namespace it knows (``xp=FLOAT``); the others let
the arguments decide. One property test per law pins FLOAT to ARRAY.
"""

import dataclasses as dc
import functools
import math
import operator
import typing

import numpy as np
import pydrake.math
import pydrake.symbolic

PI = math.pi
TWO_PI = 2 * math.pi


def _float_where(condition, if_true, if_false):
    return if_true if condition else if_false


def _not(condition):
    return not condition


# math's functions raise where IEEE arithmetic (and numpy) gives NaN: FLOAT gives NaN too.

def _float_cos(x):
    return math.cos(x) if -math.inf < x < math.inf else math.nan


def _float_sin(x):
    return math.sin(x) if -math.inf < x < math.inf else math.nan


def _float_sqrt(x):
    return math.sqrt(x) if x >= 0 else math.nan


def _float_floor(x):
    return math.floor(x) if -math.inf < x < math.inf else x


def _float_divide(a, b):
    """IEEE division of floats (±inf, or NaN for 0/0) where Python would raise."""
    if b != 0:
        return a / b
    if a != a or a == 0:
        return math.nan
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


def _scalar_divide(a, b):
    """a / b for AutoDiffXd or Expression scalars (and the floats among them): IEEE for
    floats, as :func:`_float_divide`."""
    try:
        return a / b
    except ZeroDivisionError:
        return _float_divide(a, b)


def _array_divide(a, b):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.divide(a, b)


def _array_unstack(v):
    return tuple(np.moveaxis(np.asarray(v, float), -1, 0))


def _autodiff_isfinite(x) -> bool:
    return math.isfinite(x.value() if hasattr(x, "value") else x)


def _scalar_maximum(a, b):
    """max(a, b) that, as numpy's, is NaN if either is (and keeps an AutoDiffXd's
    derivatives)."""
    return a if a >= b or a != a else b


def _scalar_minimum(a, b):
    return a if a <= b or a != a else b


@dc.dataclass(frozen=True)
class Ops:
    """The elementary functions a law is written against (see the module docstring)."""

    name: str
    cos: typing.Callable
    sin: typing.Callable
    sqrt: typing.Callable
    atan2: typing.Callable
    floor: typing.Callable
    mod: typing.Callable              # mod(a, b): a − b·floor(a/b), the sign of b (Python's %)
    isfinite: typing.Callable
    where: typing.Callable            # where(condition, if_true, if_false)
    maximum: typing.Callable
    minimum: typing.Callable
    logical_not: typing.Callable
    divide: typing.Callable           # IEEE: ±inf or NaN, never an exception (as all here)
    unstack: typing.Callable          # (..., n) -> n components
    stack: typing.Callable            # n components -> (..., n)
    as_float: typing.Callable         # a flag -> 1.0 or 0.0

    def clip(self, x, lo, hi):
        return self.minimum(self.maximum(x, lo), hi)

    def __repr__(self):
        return f"<numeric.{self.name}>"


FLOAT = Ops(
    name="FLOAT", cos=_float_cos, sin=_float_sin, sqrt=_float_sqrt, atan2=math.atan2,
    floor=_float_floor, mod=operator.mod, isfinite=math.isfinite, where=_float_where,
    maximum=_scalar_maximum, minimum=_scalar_minimum,
    logical_not=_not, divide=_float_divide, unstack=tuple,
    stack=lambda parts: np.array(parts, float), as_float=float)

ARRAY = Ops(
    name="ARRAY", cos=np.cos, sin=np.sin, sqrt=np.sqrt, atan2=np.arctan2, floor=np.floor,
    mod=np.mod, isfinite=np.isfinite, where=np.where, maximum=np.maximum, minimum=np.minimum,
    logical_not=np.logical_not, divide=_array_divide, unstack=_array_unstack,
    stack=lambda parts: np.stack(np.broadcast_arrays(*parts), axis=-1),
    as_float=lambda c: np.asarray(c, float))


def _autodiff_mod(a, b):
    """a mod b for an AutoDiffXd (or a float among them): a − b·floor(a/b), NaN where a is
    not finite (as Python's % gives)."""
    if isinstance(a, (float, int)):
        return a % b
    value = a.value()
    if not math.isfinite(value):
        return a * math.nan
    return a - b * math.floor(value / b)


def _symbolic_where(condition, if_true, if_false):
    if isinstance(condition, bool):
        return if_true if condition else if_false
    return pydrake.symbolic.if_then_else(condition, if_true, if_false)


def _symbolic_isfinite(x):
    raise TypeError("a symbolic expression has no value to be finite or not")


def _object_stack(parts):
    return np.array(parts, dtype=object)


AUTODIFF = Ops(
    name="AUTODIFF", cos=pydrake.math.cos, sin=pydrake.math.sin, sqrt=pydrake.math.sqrt,
    atan2=pydrake.math.atan2, floor=math.floor, mod=_autodiff_mod,
    isfinite=_autodiff_isfinite, where=_float_where, maximum=_scalar_maximum,
    minimum=_scalar_minimum, logical_not=_not, divide=_scalar_divide, unstack=tuple,
    stack=_object_stack, as_float=float)

SYMBOLIC = Ops(
    name="SYMBOLIC", cos=pydrake.symbolic.cos, sin=pydrake.symbolic.sin,
    sqrt=pydrake.symbolic.sqrt, atan2=pydrake.symbolic.atan2, floor=pydrake.symbolic.floor,
    mod=lambda a, b: a - b * pydrake.symbolic.floor(a / b), isfinite=_symbolic_isfinite,
    where=_symbolic_where, maximum=pydrake.math.max, minimum=pydrake.math.min,
    logical_not=_not, divide=_scalar_divide, unstack=tuple, stack=_object_stack,
    as_float=float)



def _kind(value) -> int:
    """0 float, 1 float array, 2 AutoDiffXd, 3 symbolic (the widest wins)."""
    t = type(value)
    if t is float or t is int or t is bool or isinstance(value, (float, int, np.number)):
        return 0
    if t is np.ndarray:
        if value.dtype != object:
            return 1
        if value.size == 0:
            return 1
        return _kind(value.flat[0])
    if isinstance(value, (list, tuple)):
        return max((_kind(v) for v in value), default=0)
    name = t.__name__
    if name == "AutoDiffXd":
        return 2
    if name in ("Expression", "Variable", "Formula"):
        return 3
    raise TypeError(f"numeric: no namespace for a {t.__name__}")


_BY_KIND = (FLOAT, ARRAY, AUTODIFF, SYMBOLIC)


def namespace(*values) -> Ops:
    """The namespace the values need: SYMBOLIC if any is symbolic, else AUTODIFF if any is
    an AutoDiffXd, else ARRAY if any is a float array, else FLOAT. A list, a tuple or an
    object array counts by its entries (a pose as three AutoDiffXd is AUTODIFF)."""
    return _BY_KIND[max((_kind(v) for v in values), default=0)]


# ---------------------------------------------------------------------------
# Angles


def wrap_angle(angle, xp: Ops | None = None):
    """The angle wrapped to (−π, π]: π − ((π − angle) mod 2π). An AutoDiffXd keeps its
    derivatives (the whole turns taken off are constants)."""
    xp = xp or namespace(angle)
    return PI - xp.mod(PI - angle, TWO_PI)


#: Below this |x| sin(x)/x is its Taylor series 1 − x²/6 + x⁴/120 (the next term,
#: x⁶/5040, is below a double's resolution there), so that a derivative through 0 is right.
SIN_OVER_X_SERIES_BELOW = 1e-4


def sin_over_x(x, xp: Ops | None = None):
    """sin(x)/x with its removable singularity at 0 removed (= 1 there).

    A symbol has no value to be near 0, so symbolically it is sin(x)/x itself (what
    the stability proofs expand).
    """
    xp = xp or namespace(x)
    if xp is SYMBOLIC:
        return xp.sin(x) / x
    series = abs(x) < SIN_OVER_X_SERIES_BELOW
    x2 = x * x
    return xp.where(series, 1 - x2 / 6 + x2 * x2 / 120,
                    xp.divide(xp.sin(x), xp.where(series, 1.0, x)))


def uniform_scale(*ratios, xp: Ops | None = None):
    """The one factor s = 1 / max(1, r₁, r₂, …) that brings every |x|/limit ratio to ≤ 1."""
    xp = xp or namespace(*ratios)
    largest = 1.0
    for ratio in ratios:
        largest = xp.maximum(largest, ratio)
    return 1.0 / largest


# ---------------------------------------------------------------------------
# Poses and paths


def as_points_xy(points) -> np.ndarray:
    """``points`` as a C-contiguous float64 array (n, 2), as the compiled kernels take them
    (no copy of one that already is)."""
    return np.ascontiguousarray(np.asarray(points, np.float64).reshape(-1, 2))


def interpolate_poses(t, times, poses):
    """Planar poses (x, y, θ) at times ``t`` (a float or an array) interpolated in samples
    (``times`` increasing, ``poses`` (n, 3)): linearly, the heading the short way round
    from one sample to the next; held before the first sample and after the last. The
    headings come back continuous from the first sample's (not wrapped). Returns (3,) for
    a float ``t``, (..., 3) for an array."""
    times = np.asarray(times, float)
    poses = np.asarray(poses, float).reshape(-1, 3)
    turns = wrap_angle(np.diff(poses[:, 2]), ARRAY)
    heading = np.concatenate((poses[:1, 2], poses[0, 2] + np.cumsum(turns)))
    columns = (np.interp(t, times, poses[:, 0]), np.interp(t, times, poses[:, 1]),
               np.interp(t, times, heading))
    return np.array(columns) if np.ndim(t) == 0 else np.stack(columns, axis=-1)


def path_length(points) -> float:
    """The length of the polyline through the (x, y) of ``points`` (n, ≥ 2); 0 for fewer
    than two points."""
    points = np.asarray(points, float)
    if points.ndim != 2 or len(points) < 2:
        return 0.0
    steps = np.diff(points[:, :2], axis=0)
    return float(np.sum(np.hypot(steps[:, 0], steps[:, 1])))


def rmse(errors) -> float:
    """The root mean square of ``errors``."""
    errors = np.asarray(errors, float)
    return float(np.sqrt(np.mean(errors * errors)))


def one_signature(signature, **options):
    """Decorates a kernel that Numba compiles for ``signature`` alone (with ``options``, as
    ``njit`` takes them), on its first call: arrays that differ only in layout or in being
    writable (a broadcast view, a frame's own array) run the same machine code, where a
    plain ``njit`` would compile (or load) one for each, and
    :func:`mssr_drake.compiled.warm_up` would have to call each. (``njit`` given signatures
    compiles them at import: loading four from the cache added 0.37 s to every import of
    :mod:`mssr_drake.world`.)"""

    def decorate(pyfunc):
        compiled = None

        @functools.wraps(pyfunc)
        def call(*args):
            nonlocal compiled
            if compiled is None:
                from numba import njit

                compiled = njit([signature], **options)(pyfunc)
            return compiled(*args)

        return call

    return decorate
