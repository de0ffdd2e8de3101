"""The one mechanism behind every built-in focus: per local state, a set of other components.

The focus of agent ``i`` is a map from its own local state ``s_i`` to the tuple of other state
components it looks at there (``seen[s_i]``). The key of a joint state ``s`` is then a mixed-radix
number: an offset for ``s_i`` plus the values of the seen components. Every built-in strategy is
an instance:

================  =============================================================
single agent      every ``s_i`` -> ``()``
full state        every ``s_i`` -> all other components
one leap          single agent, then full state (the paper)
region-limited    ``s_i`` in a region -> all others, elsewhere ``()``
per-agent         every ``s_i`` -> a growing set of agents
================  =============================================================

A refinement from one map to another that sees a superset of components in every local state is
exact: every new key has exactly one parent, and copying the parent's row preserves every value.
"""

from __future__ import annotations

import bisect
import math
import numbers
import reprlib
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from asf._plain import as_ints, as_list, fields
from asf.qtable import Refinement
from asf.stats import Verdict
from asf.strategies.base import JointState, StateFocus

__all__ = ["MAX_JOINT_STATES", "MAX_LOCAL_STATES", "ComponentFocus", "FocusMap", "MapRefinement"]

#: Most local states of any one component a focus map takes: 1,000,000 (a 1000 x 1000 grid, the
#: grid world's cell limit). A map builds Python structures per own local state (about 150 bytes
#: each, 300 for a full-state map; 10**7 states measured 1.3 GB), so larger sizes are refused
#: before anything is allocated. Assign a larger value to
#: ``asf.strategies.component.MAX_LOCAL_STATES`` to lift it.
MAX_LOCAL_STATES = 1_000_000
#: Largest joint space (product of ``sizes``) whose keys a focus map computes: ``2**62``, so that
#: every key, and every key times a number of actions, fits int64.
MAX_JOINT_STATES = 2**62

Seen = tuple[tuple[int, ...], ...]
_Plan = tuple[int, tuple[tuple[int, int], ...]]


class FocusMap:
    """An immutable focus: for each own local state, the other components seen there.

    Parameters
    ----------
    agent : int
        The own component.
    sizes : sequence of int
        Number of local states of every component.
    seen : sequence of iterables of int, optional
        ``seen[s]`` lists the other components looked at when the own component is ``s``. Default:
        none anywhere (the single-agent focus).

    Examples
    --------
    >>> m = FocusMap(0, (25, 25), seen=[(1,)] * 25)
    >>> m.n_keys, m.key((3, 7))
    (625, 82)
    >>> m.decode(82)
    (3, {1: 7})
    """

    __slots__ = ("agent", "n_keys", "offsets", "plans", "seen", "sizes")

    def __init__(
        self, agent: int, sizes: Sequence[int], seen: Sequence[Iterable[int]] | None = None
    ) -> None:
        sizes = _check_sizes(sizes)
        _check_agent(agent, len(sizes))
        n_own = sizes[agent]
        if seen is None:
            norm: Seen = ((),) * n_own
        else:
            if len(seen) != n_own:
                raise ValueError(
                    f"seen must give one entry per local state of component {agent} "
                    f"({n_own}), got {len(seen)}"
                )
            norm = tuple(_check_components(c, agent, len(sizes), s) for s, c in enumerate(seen))
        self.agent = int(agent)
        self.sizes = sizes
        self.seen = norm
        offsets = []
        plans: list[_Plan] = []
        total = 0
        for comps in norm:
            offsets.append(total)
            stride = 1
            terms = []
            for j in reversed(comps):
                terms.append((j, stride))
                stride *= sizes[j]
            plans.append((total, tuple(reversed(terms))))
            total += stride
        self.offsets = tuple(offsets)
        self.plans = tuple(plans)
        self.n_keys = total

    def key(self, joint: JointState) -> int:
        """Key of joint state ``joint``."""
        off, terms = self.plans[joint[self.agent]]
        for j, stride in terms:
            off += joint[j] * stride
        return off

    def local_state(self, key: int) -> int:
        """Own local state of ``key``."""
        if not 0 <= key < self.n_keys:
            raise ValueError(f"key must be in range({self.n_keys}), got {key}")
        return bisect.bisect_right(self.offsets, key) - 1

    def decode(self, key: int) -> tuple[int, dict[int, int]]:
        """Own local state and the values of the seen components of ``key``."""
        s = self.local_state(key)
        off, terms = self.plans[s]
        rest = key - off
        values = {}
        for j, stride in terms:
            values[j], rest = divmod(rest, stride)
        return s, values

    def sees(self, state: int) -> tuple[int, ...]:
        """Components seen in own local state ``state``."""
        return self.seen[state]

    def is_refined_by(self, other: FocusMap) -> bool:
        """Whether ``other`` sees at least the components of ``self`` in every local state."""
        return (
            other.agent == self.agent
            and other.sizes == self.sizes
            and all(set(a) <= set(b) for a, b in zip(self.seen, other.seen, strict=True))
        )

    def with_seen(self, states: Iterable[int] | None, components: Iterable[int]) -> FocusMap:
        """A map that also sees ``components`` in ``states`` (``None``: every local state)."""
        comps = set(components)
        chosen = range(len(self.seen)) if states is None else set(states)
        bad = sorted(s for s in chosen if not 0 <= s < len(self.seen))
        if bad:
            raise ValueError(
                f"states must be own local states in range({len(self.seen)}), got {bad}"
            )
        new = [tuple(sorted(set(c) | comps)) if s in chosen else c for s, c in enumerate(self.seen)]
        return FocusMap(self.agent, self.sizes, new)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FocusMap):
            return NotImplemented
        return (self.agent, self.sizes, self.seen) == (other.agent, other.sizes, other.seen)

    def __hash__(self) -> int:
        return hash((self.agent, self.sizes, self.seen))

    def __repr__(self) -> str:
        kinds = sorted({c for c in self.seen})
        return f"FocusMap(agent={self.agent}, n_keys={self.n_keys}, seen-sets={kinds})"


class MapRefinement(Refinement):
    """Refinement between two :class:`FocusMap` s, the new one seeing a superset everywhere."""

    def __init__(self, old: FocusMap, new: FocusMap) -> None:
        if not old.is_refined_by(new):
            raise ValueError(
                "the new focus must see at least the components of the old one in every local "
                "state (same agent and sizes)"
            )
        self.old = old
        self.new = new
        self.n_keys_before = old.n_keys
        self.n_keys_after = new.n_keys

    def parent(self, key: int) -> int:
        s, values = self.new.decode(key)
        off, terms = self.old.plans[s]
        for j, stride in terms:
            off += values[j] * stride
        return off

    def parents(self) -> npt.NDArray[np.int64]:
        out = np.empty(self.n_keys_after, dtype=np.int64)
        for s in range(len(self.new.seen)):
            new_off, new_terms = self.new.plans[s]
            old_off, old_terms = self.old.plans[s]
            block = (
                self.new.offsets[s + 1] if s + 1 < len(self.new.offsets) else self.new.n_keys
            ) - new_off
            b = np.arange(block, dtype=np.int64)
            acc = np.full(block, old_off, dtype=np.int64)
            old_strides = dict(old_terms)
            for j, stride in new_terms:
                if j in old_strides:
                    acc += ((b // stride) % self.new.sizes[j]) * old_strides[j]
            out[new_off : new_off + block] = acc
        return out

    def describe(self) -> dict[str, Any]:
        states = [
            s for s, (a, b) in enumerate(zip(self.old.seen, self.new.seen, strict=True)) if a != b
        ]
        comps = sorted({j for s in states for j in set(self.new.seen[s]) - set(self.old.seen[s])})
        return {
            "n_keys_before": self.n_keys_before,
            "n_keys_after": self.n_keys_after,
            "states": "all" if len(states) == len(self.new.seen) else states,
            "components": comps,
        }


class ComponentFocus(StateFocus):
    """A focus defined by a :class:`FocusMap`; subclasses decide how it grows.

    Override :meth:`propose` to turn a verdict into the next map (return ``None`` to decline), and
    :attr:`exhausted` if the strategy knows when it can no longer grow. The key computation,
    refinement and bookkeeping are done here, and the refinement invariant holds by
    construction as long as :meth:`propose` returns a map that sees a superset of the current one
    (use :meth:`FocusMap.with_seen`).

    Parameters
    ----------
    agent : int
        Own component.
    sizes : sequence of int
        Number of local states of every component of the joint state.
    seen : sequence of iterables of int, optional
        Initial map (default: own state only).
    """

    def __init__(
        self, agent: int, sizes: Sequence[int], seen: Sequence[Iterable[int]] | None = None
    ) -> None:
        self._set_map(FocusMap(agent, sizes, seen))

    def _set_map(self, focus_map: FocusMap) -> None:
        self.map = focus_map
        self.agent = focus_map.agent
        self.sizes = focus_map.sizes
        self._plans = focus_map.plans

    def key(self, joint: JointState) -> int:
        off, terms = self._plans[joint[self.agent]]
        for j, stride in terms:
            off += joint[j] * stride
        return off

    @property
    def n_keys(self) -> int:
        return self.map.n_keys

    def local_state(self, key: int) -> int:
        return self.map.local_state(key)

    def propose(self, verdict: Verdict) -> FocusMap | None:
        """Return the map to switch to in answer to ``verdict`` (default: decline)."""
        return None

    def expand(self, verdict: Verdict) -> Refinement | None:
        new = self.propose(verdict)
        if new is None or new == self.map:
            return None
        refinement = MapRefinement(self.map, new)
        self._set_map(new)
        return refinement

    def contract(self, new_map: FocusMap) -> MapRefinement:
        """Switch to a coarser map; return the refinement from ``new_map`` to the current one.

        ``new_map`` must see a subset of the current components in every local state.
        """
        refinement = MapRefinement(new_map, self.map)
        self._set_map(new_map)
        return refinement

    def state_dict(self) -> dict[str, Any]:
        """The current map: ``{"seen": [components seen in own local state s, for every s]}``."""
        return {"seen": [list(c) for c in self.map.seen]}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Switch to the saved map (``ValueError``/``TypeError`` if it does not fit)."""
        st = fields(state, type(self).__name__, ("seen",))
        self._set_map(_map_from_state(self.agent, self.sizes, st["seen"]))

    def others(self) -> tuple[int, ...]:
        """Every component but the agent's own."""
        return tuple(j for j in range(len(self.sizes)) if j != self.agent)

    def describe(self) -> dict[str, object]:
        expanded = [s for s, c in enumerate(self.map.seen) if c]
        return {
            "type": type(self).__name__,
            "n_keys": self.n_keys,
            "expanded_states": len(expanded),
            "components": sorted({j for c in self.map.seen for j in c}),
        }


def _map_from_state(agent: int, sizes: Sequence[int], seen: object) -> FocusMap:
    """The :class:`FocusMap` of a saved ``seen`` list (checked: lists of component indices)."""
    n = len(sizes)
    rows = as_list(seen, "seen", sizes[agent])
    return FocusMap(
        agent, sizes, [as_ints(c, f"seen[{s}]", None, 0, n - 1, n) for s, c in enumerate(rows)]
    )


def _check_sizes(sizes: Sequence[int]) -> tuple[int, ...]:
    """``sizes`` as a tuple of ints, refused unless a non-empty sequence of integers in range.

    A string (``"55"``), a mapping, a set or a scalar is a ``TypeError``; elements that are not
    integers (floats such as ``2.5`` or ``5.0``, bools) or are below 1, and joint spaces or
    components beyond :data:`MAX_JOINT_STATES` / :data:`MAX_LOCAL_STATES`, a ``ValueError``.
    """
    given: object = sizes  # from the outside: any type at all
    if isinstance(given, (str, bytes, bytearray)) or not isinstance(given, (Sequence, np.ndarray)):
        raise TypeError(
            f"sizes must be a sequence of positive integers (one per component), got "
            f"{reprlib.repr(sizes)} "
            f"({type(sizes).__name__})"
        )
    if isinstance(given, np.ndarray) and given.ndim != 1:
        raise TypeError(f"sizes must be one-dimensional, got an array of shape {given.shape}")
    items: list[Any] = list(given)
    bad = [
        x
        for x in items
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Integral) or x < 1
    ]
    if not items or bad:
        what = f"; {bad[0]!r} is not" if bad else ""
        raise ValueError(
            f"sizes must be a non-empty sequence of positive integers{what}, got "
            f"{reprlib.repr(sizes)}"
        )
    out = tuple(int(x) for x in items)
    if math.prod(out) > MAX_JOINT_STATES:
        raise ValueError(
            f"the joint space of sizes {out} is too large for integer keys: "
            f"{math.prod(out):.3g} joint states, at most 2**62 (MAX_JOINT_STATES)"
        )
    big = [(j, x) for j, x in enumerate(out) if x > MAX_LOCAL_STATES]
    if big:
        j, x = big[0]
        raise ValueError(
            f"sizes[{j}] = {x:,} local states is too large: a focus allows at most "
            f"{MAX_LOCAL_STATES:,} per component (asf.strategies.component.MAX_LOCAL_STATES, "
            f"which may be raised if the memory is there)"
        )
    return out


def _check_agent(agent: object, n: int) -> None:
    if isinstance(agent, (bool, np.bool_)) or not isinstance(agent, numbers.Integral):
        raise TypeError(f"agent must be an integer, got {agent!r} ({type(agent).__name__})")
    if not 0 <= int(agent) < n:
        raise ValueError(f"agent must be in range({n}), got {agent}")


def _check_components(comps: Iterable[int], agent: int, n: int, state: int) -> tuple[int, ...]:
    out = tuple(sorted(set(int(j) for j in comps)))
    for j in out:
        if not 0 <= j < n or j == agent:
            raise ValueError(
                f"seen[{state}] may only name other components in range({n}) except {agent}, "
                f"got {j}"
            )
    return out
