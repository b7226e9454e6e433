"""Validation of numbers and option types, the one helper every layer uses.

No dependencies beyond the standard library, so the theory (numpy only), the disturbances, the
lexicographic core, the algorithms and the experiments can all import it. Every message names
the argument, says what was expected and repeats the value:
``"eps must be a finite number > 0, got -1"``.

``bool`` is an ``int`` subclass; it is never accepted as a number (``True`` is not a radius).
numpy's scalars are (they register with :mod:`numbers`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any


def is_number(value: Any) -> bool:
    """A real number that is not a bool (finite or not)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def is_integer(value: Any) -> bool:
    """An integer that is not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def matches_type(value: Any, types: tuple[type, ...]) -> bool:
    """``isinstance(value, types)``, except that a bool matches only where ``bool`` is named."""
    if isinstance(value, bool) and bool not in types:
        return False
    return isinstance(value, types)


@dataclass(frozen=True)
class Bounds:
    """An allowed range of finite numbers; ``str(bounds)`` is its description in messages
    (``"a finite number in [0, 1]"``, ``"an integer >= 1"``)."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False

    def __str__(self) -> str:
        kind = "an integer" if self.integer else "a finite number"
        if self.low is not None and self.high is not None:
            left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
            return f"{kind} in {left}{self.low:g}, {self.high:g}{right}"
        if self.low is not None:
            return f"{kind} {'>' if self.low_open else '>='} {self.low:g}"
        if self.high is not None:
            return f"{kind} {'<' if self.high_open else '<='} {self.high:g}"
        return kind

    def contains(self, value: float) -> bool:
        """Whether the number ``value`` is finite and within the bounds (its type unchecked)."""
        if not math.isfinite(value):
            return False
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        if self.high is not None and (value >= self.high if self.high_open else value > self.high):
            return False
        return True


FINITE = Bounds()
POSITIVE = Bounds(low=0, low_open=True)
NONNEGATIVE = Bounds(low=0)
UNIT_INTERVAL = Bounds(low=0, high=1)


def check_number(name: str, value: Any, bounds: Bounds = FINITE, convert: bool = False) -> Any:
    """Return ``value`` (a float, or an int when ``bounds.integer``) or raise ``ValueError``
    ``"{name} must be {bounds}, got {value!r}"``.

    :param convert: accept anything ``float()`` converts (a 0-d tensor or array), not only numbers.
    """
    if bounds.integer:
        ok = is_integer(value)
    elif convert:
        try:
            ok = not isinstance(value, bool)
            number = float(value)
        except (TypeError, ValueError):
            ok = False
    else:
        ok = is_number(value)
    if ok:
        number = int(value) if bounds.integer else float(value)
        ok = bounds.contains(number)
    if not ok:
        raise ValueError(f"{name} must be {bounds}, got {value!r}")
    return number


def check_positive(name: str, value: Any) -> float:
    """``value`` as a float; ``ValueError`` unless it is finite and > 0 (converted by ``float()``)."""
    return check_number(name, value, POSITIVE, convert=True)


def check_positive_int(name: str, value: Any) -> int:
    """``value`` as an int; ``ValueError`` unless it is an integer >= 1."""
    return check_number(name, value, Bounds(low=1, integer=True))


def check_nonnegative_int(name: str, value: Any) -> int:
    """``value`` as an int; ``ValueError`` unless it is an integer >= 0 (a seed)."""
    return check_number(name, value, Bounds(low=0, integer=True))
