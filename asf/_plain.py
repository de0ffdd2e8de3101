"""Checking plain data read back from a saved-agents file (the components' ``load_state_dict``).

Every function takes the value, what it is (for the message) and returns it converted, or raises
``ValueError`` / ``TypeError`` naming it. :mod:`asf.saving` turns those into one
:class:`~asf.saving.AgentFileError`.
"""

from __future__ import annotations

import importlib
import math
import re
import sys
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

__all__ = [
    "as_bool",
    "as_float",
    "as_floats",
    "as_int",
    "as_ints",
    "as_list",
    "fields",
    "resolve_class",
]

#: Largest integer a saved state may hold where an int64 is expected.
INT64_MAX = 2**63 - 1


def fields(
    state: object, owner: str, required: Iterable[str], optional: Iterable[str] = ()
) -> Mapping[str, Any]:
    """``state`` as a mapping with exactly the keys ``required`` (and maybe ``optional``)."""
    if not isinstance(state, Mapping):
        raise TypeError(f"the state of {owner} must be an object, got {type(state).__name__}")
    req = set(required)
    allowed = req | set(optional)
    missing = sorted(req - set(state))
    extra = sorted(str(k) for k in set(state) - allowed)
    if missing:
        raise ValueError(f"the state of {owner} lacks {', '.join(missing)}")
    if extra:
        raise ValueError(f"the state of {owner} has unknown entries {', '.join(extra)}")
    return state


def as_int(value: object, what: str, lo: int = 0, hi: int = INT64_MAX) -> int:
    """An integer (not a bool, not a float) in ``[lo, hi]``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{what} must be an integer, got {type(value).__name__}")
    if not lo <= value <= hi:
        raise ValueError(f"{what} must be in [{lo}, {hi}], got {value if value < 10**30 else '…'}")
    return int(value)


def as_float(value: object, what: str, *, finite: bool = False) -> float:
    """A number (int or float, not a bool) as a float; ``finite`` refuses nan and infinities."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{what} must be a number, got {type(value).__name__}")
    try:
        out = float(value)
    except OverflowError:
        raise ValueError(f"{what} is too large") from None
    if finite and not math.isfinite(out):
        raise ValueError(f"{what} must be finite, got {out}")
    return out


def as_bool(value: object, what: str) -> bool:
    """``True`` or ``False``."""
    if not isinstance(value, bool):
        raise TypeError(f"{what} must be true or false, got {type(value).__name__}")
    return value


def as_list(
    value: object, what: str, length: int | None = None, max_length: int | None = None
) -> list[Any]:
    """A list, of ``length`` items or at most ``max_length``."""
    if not isinstance(value, list):
        raise TypeError(f"{what} must be a list, got {type(value).__name__}")
    if length is not None and len(value) != length:
        raise ValueError(f"{what} must have {length} items, got {len(value)}")
    if max_length is not None and len(value) > max_length:
        raise ValueError(f"{what} may have at most {max_length} items, got {len(value)}")
    return value


def as_floats(
    value: object, what: str, length: int | None = None, max_length: int | None = None
) -> list[float]:
    """A list of numbers, as floats."""
    items = as_list(value, what, length, max_length)
    return [as_float(x, f"{what}[{i}]") for i, x in enumerate(items)]


def as_ints(
    value: object,
    what: str,
    length: int | None = None,
    lo: int = 0,
    hi: int = INT64_MAX,
    max_length: int | None = None,
) -> list[int]:
    """A list of integers in ``[lo, hi]``."""
    items = as_list(value, what, length, max_length)
    return [as_int(x, f"{what}[{i}]", lo, hi) for i, x in enumerate(items)]


_CLASS_PATH = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")
_T = TypeVar("_T")


def resolve_class(path: object, base: type[_T], what: str = "class") -> type[_T]:
    """The class named ``"package.module:Class"`` read from a file, if it subclasses ``base``.

    Nothing of it is called. A module is imported only if it, or its top-level package, is
    imported already (``asf.*`` always is; ``import mypkg`` first for a class of ``mypkg``): a
    name in a file never makes asf import a package of its own accord.

    Raises
    ------
    ValueError
        If ``path`` is not such a path, its package is not imported, or there is no such class.
    TypeError
        If it is not a subclass of ``base`` (``os:system``, say).
    """
    if not isinstance(path, str) or not _CLASS_PATH.match(path):
        shown = path[:80] if isinstance(path, str) else type(path).__name__
        raise ValueError(f"{what} {shown!r} is not a 'module:Class' path")
    module_name, _, attr = path.partition(":")
    top = module_name.split(".")[0]
    if module_name not in sys.modules and top not in sys.modules:
        raise ValueError(
            f"{what} {path!r}: its package {top!r} is not imported, and asf imports no package "
            f"a file names by itself; import {top} first if you trust it"
        )
    try:
        obj: object = importlib.import_module(module_name)
    except Exception as exc:
        raise ValueError(f"{what} {path!r} cannot be imported ({type(exc).__name__})") from None
    for part in attr.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise ValueError(f"{what} {path!r} does not exist")
    if not isinstance(obj, type) or not issubclass(obj, base):
        raise TypeError(
            f"{what} {path!r} is not a subclass of {base.__module__}.{base.__qualname__}; refused"
        )
    return obj
