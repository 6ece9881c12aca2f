"""What a Scenario field says of its values, beside the field, and the one walk that reads it.

Every number of the tree carries its bounds and unit in its ``dc.field(metadata=...)``
(:func:`within`); a value taken from a short list (a mode, a baud rate) carries the list
(:func:`one_of`). :func:`check_fields` walks a dataclass tree and refuses, naming the key,
every float that is not finite, every number outside its bounds and every choice not on
its list. The rules that relate two fields are not here: they are
:func:`mssr_drake.scenario.loading.validate_scenario`'s.
"""

import dataclasses as dc
import math

from mssr_drake.errors import MssrError


class ScenarioError(MssrError, ValueError):
    """A scenario file, name or override that cannot be used, with the key named."""


@dc.dataclass(frozen=True)
class Bounds:
    """The values a number may take: ``low`` … ``high`` in ``unit``, each end included unless
    open; ``either_sign``: the magnitude is bounded and the sign is free (0 is refused)."""

    low: float
    high: float
    unit: str
    low_open: bool = False
    high_open: bool = False
    either_sign: bool = False
    #: How a message states the bounds, where the plain form would not say it well.
    text: str | None = None

    def admits(self, value) -> bool:
        v = abs(value) if self.either_sign else value
        above = v > self.low if self.low_open else v >= self.low
        below = v < self.high if self.high_open else v <= self.high
        return above and below

    def describe(self) -> str:
        """The bounds as a message states them: ``within 0.0001 … 10 (s)``; a range from 0
        (or with an open end) as inequalities, ``> 0 and <= 100 (1/s)``."""
        if self.text is not None:
            return self.text
        if self.either_sign:
            return f"within ±{self.low:g} … ±{self.high:g} ({self.unit})"
        if self.low == 0 or self.low_open or self.high_open:
            return (f"{'>' if self.low_open else '>='} {self.low:g} and "
                    f"{'<' if self.high_open else '<='} {self.high:g} ({self.unit})")
        return f"within {self.low:g} … {self.high:g} ({self.unit})"


def within(low: float, high: float, unit: str, *, low_open: bool = False,
           high_open: bool = False, either_sign: bool = False, text: str | None = None) -> dict:
    """A field's metadata: its bounds (both ends included unless open) and its unit. On a
    list, the bounds of each item; on an optional field, of the value when there is one."""
    if not (math.isfinite(low) and math.isfinite(high) and low <= high):
        raise ValueError(f"bounds {low!r} … {high!r}")
    return {"bounds": Bounds(low, high, unit, low_open, high_open, either_sign, text)}


def one_of(choices, unit: str = "") -> dict:
    """A field's metadata: the values it may take (numbers or strings), with what they are."""
    return {"choices": tuple(choices), "unit": unit}


def bounds_of(metadata) -> Bounds | None:
    """The bounds a field's metadata states, its choices' range included."""
    if "bounds" in metadata:
        return metadata["bounds"]
    choices = metadata.get("choices", ())
    if choices and all(isinstance(c, (int, float)) for c in choices):
        return Bounds(min(choices), max(choices), metadata.get("unit", ""))
    return None


def check_value(value, metadata, *, key: str, where: str) -> None:
    """Refuses ``value`` of the field ``key`` if it is a float that is not finite, a number
    outside the field's bounds, or a choice not on its list."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError(f"{where}: {key} must be finite, not {value}")
    choices = metadata.get("choices")
    if choices is not None and value not in choices:
        unit = metadata.get("unit")
        raise ScenarioError(f"{where}: {key} must be one of {', '.join(map(str, choices))}"
                            f"{f' ({unit})' if unit else ''}, not {value!r}")
    bounds = metadata.get("bounds")
    if (bounds is not None and isinstance(value, (int, float)) and not isinstance(value, bool)
            and not bounds.admits(value)):
        raise ScenarioError(f"{where}: {key} must be {bounds.describe()}, not {value!r}")


def check_fields(obj, *, where: str, prefix: str = "", structs=None) -> None:
    """Walks the dataclass ``obj`` (nested dataclasses, lists of them, lists of numbers) and
    checks each value against its field's metadata (:func:`check_value`). ``structs`` gives
    the fields' metadata of the config structs that are not dataclasses (Drake's), by type."""
    structs = structs or {}
    if dc.is_dataclass(obj):
        specs = [(f.name, f.metadata) for f in dc.fields(obj)]
    else:
        specs = list(structs[type(obj)].items())
    for name, metadata in specs:
        value = getattr(obj, name)
        key = f"{prefix}{name}"
        if dc.is_dataclass(value) or type(value) in structs:
            check_fields(value, where=where, prefix=f"{key}.", structs=structs)
        elif isinstance(value, list):
            for i, item in enumerate(value):
                if dc.is_dataclass(item):
                    check_fields(item, where=where, prefix=f"{key}[{i}].", structs=structs)
                else:
                    check_value(item, metadata, key=f"{key}[{i}]", where=where)
        elif value is not None:
            check_value(value, metadata, key=key, where=where)
