"""attrs validators that name the parameter, the value and the allowed range."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import Any

__all__ = [
    "MAX_INT",
    "as_int",
    "in_closed",
    "in_half_open",
    "in_open",
    "in_open_closed",
    "one_of",
    "positive_int",
]

Validator = Callable[[Any, Any, Any], None]

#: Largest integer :func:`positive_int` accepts: ``2**63 - 1``, the largest machine (int64)
#: integer. Larger values would overflow as soon as they reach numpy; no count, size or seed of
#: this package needs more.
MAX_INT = 2**63 - 1


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    v = float(value)
    if math.isnan(v):
        raise ValueError(f"{name} must be a number, got nan")
    return v


def _range(name: str, lo: float, hi: float, lo_open: bool, hi_open: bool) -> Validator:
    text = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"

    def check(_inst: Any, _attr: Any, value: Any) -> None:
        v = _number(name, value)
        ok_lo = v > lo if lo_open else v >= lo
        ok_hi = v < hi if hi_open else v <= hi
        if not (ok_lo and ok_hi):
            raise ValueError(f"{name} must be in {text}, got {value!r}")

    return check


def in_closed(name: str, lo: float, hi: float) -> Validator:
    """``lo <= value <= hi``."""
    return _range(name, lo, hi, False, False)


def in_open(name: str, lo: float, hi: float) -> Validator:
    """``lo < value < hi``."""
    return _range(name, lo, hi, True, True)


def in_open_closed(name: str, lo: float, hi: float) -> Validator:
    """``lo < value <= hi``."""
    return _range(name, lo, hi, True, False)


def in_half_open(name: str, lo: float, hi: float) -> Validator:
    """``lo <= value < hi``."""
    return _range(name, lo, hi, False, True)


def positive_int(name: str, minimum: int = 1, maximum: int = MAX_INT) -> Validator:
    """An ``int`` (not ``bool``) with ``minimum <= value <= maximum``.

    ``maximum`` defaults to :data:`MAX_INT` (``2**63 - 1``), so that no integer from the outside
    overflows when it reaches numpy.
    """

    def check(_inst: Any, _attr: Any, value: Any) -> None:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise TypeError(f"{name} must be an integer, got {value!r} ({type(value).__name__})")
        if value < minimum:
            raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
        if int(value) > maximum:
            limit = "2**63 - 1, the largest machine integer" if maximum == MAX_INT else maximum
            raise ValueError(f"{name} must be an integer <= {limit}, got {value!r}")

    return check


def one_of(name: str, options: tuple[Any, ...]) -> Validator:
    """``value in options``, with a message that lists the options."""
    allowed = ", ".join(repr(o) for o in options)

    def check(_inst: Any, _attr: Any, value: Any) -> None:
        if value not in options:
            raise ValueError(f"{name} must be one of {allowed}, got {value!r}")

    return check


def as_int(value: Any) -> Any:
    """An integer of any integral type (numpy's included) as a Python ``int``; anything else,
    ``bool`` included, unchanged for the validator to judge. A converter for attrs fields."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        return value
    return int(value)
