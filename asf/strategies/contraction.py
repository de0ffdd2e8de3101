"""Contraction: drop dimensions again where they stopped mattering.

The paper (section 3.2): "it might even be useful to discard dimensions of the state space. One
such situation is when the problem has been solved and will not reappear". :class:`ContractingFocus`
wraps any :class:`~asf.strategies.ComponentFocus` strategy and, between trials, returns a local
state to the agent's own state only when the extra components no longer change the decision
there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import attrs

from asf._plain import as_int, fields, resolve_class
from asf._validate import positive_int
from asf.components import BuildContext, param
from asf.qtable import QTable, Refinement
from asf.stats import UpdateStats, Verdict
from asf.strategies.base import JointState, StateFocus
from asf.strategies.component import ComponentFocus, FocusMap

__all__ = ["ContractingFocus"]


class ContractingFocus(StateFocus):
    """Any component focus, plus contraction of the local states whose extra detail is idle.

    Rule (checked between trials, every ``every`` trials): an own local state ``s`` that sees
    other components is returned to the own state only when

    * at least ``min_children`` of its keys were each updated at least ``min_visits`` times
      since they came to be (evidence, not first impressions), and
    * all those keys share a greedy action: the other components' states do not change what the
      agent does in ``s``.

    The merged row of ``s`` is the visit-weighted mean of its keys' rows
    (:meth:`asf.qtable.DenseTable.coarsen`), so the shared greedy action stays greedy there and
    every value stays within the range of the values it merges. Values of keys that disagreed are
    not preserved: that detail is what contraction gives up. If learning later fails to settle
    again, the wrapped strategy may expand the state once more, starting from the merged values.

    Contraction needs the learner's visit counts (``QLambda(count_visits=True)``) and a dense
    table; the agent checks both when it is built.

    Parameters
    ----------
    inner : ComponentFocus
        The strategy that expands (e.g. :class:`~asf.strategies.OneLeapFocus`).
    min_visits : int, default 10
        Updates a key needs before it counts as evidence.
    min_children : int, default 2
        Keys of a state that must count as evidence before the state may contract.
    every : int, default 1
        Check every this many trials.

    Examples
    --------
    >>> from asf.strategies import OneLeapFocus
    >>> f = ContractingFocus(OneLeapFocus(0, (4, 4)), min_visits=1)
    >>> _ = f.expand(Verdict())
    >>> f.n_keys
    16
    """

    contracts = True

    @attrs.frozen
    class Params:
        """The parameters a method exposes (:mod:`asf.components`)."""

        min_visits: int = param(
            10,
            validator=positive_int("min_visits"),
            help="updates a key needs to count as evidence",
        )
        min_children: int = param(
            2,
            validator=positive_int("min_children"),
            help="keys of a state that must count as evidence before it may contract",
        )
        every: int = param(1, validator=positive_int("every"), help="check every this many trials")

    @classmethod
    def from_context(
        cls,
        ctx: BuildContext,
        *,
        inner: type | str = "asf.strategies.paper:OneLeapFocus",
        **params: Any,
    ) -> ContractingFocus:
        """Wrap the focus ``inner`` (a :class:`ComponentFocus` class, or its ``"module:Name"``),
        built from the same context with its own defaults."""
        if isinstance(inner, str):
            # checked before anything of it is called: the name may come from a saved file
            inner = resolve_class(inner, ComponentFocus, "inner")
        if not (isinstance(inner, type) and issubclass(inner, ComponentFocus)):
            raise TypeError(f"inner must be a ComponentFocus subclass, got {inner!r}")
        built = inner.from_context(ctx)
        if not isinstance(built, ComponentFocus):
            raise TypeError(f"{inner.__name__}.from_context gave a {type(built).__name__}")
        return cls(built, **params)

    def __init__(
        self, inner: ComponentFocus, *, min_visits: int = 10, min_children: int = 2, every: int = 1
    ) -> None:
        if not isinstance(inner, ComponentFocus):
            raise TypeError(f"inner must be a ComponentFocus strategy, got {type(inner).__name__}")
        positive_int("min_visits")(None, None, min_visits)
        positive_int("min_children")(None, None, min_children)
        positive_int("every")(None, None, every)
        self.inner = inner
        self.agent = inner.agent
        self.sizes = inner.sizes
        self.observes = inner.observes
        self.min_visits = min_visits
        self.min_children = min_children
        self.every = every
        self._calls = 0

    def key(self, joint: JointState) -> int:
        return self.inner.key(joint)

    @property
    def n_keys(self) -> int:
        return self.inner.n_keys

    @property
    def map(self) -> FocusMap:
        """The wrapped strategy's current :class:`~asf.strategies.FocusMap`."""
        return self.inner.map

    def local_state(self, key: int) -> int:
        return self.inner.local_state(key)

    def expand(self, verdict: Verdict) -> Refinement | None:
        return self.inner.expand(verdict)

    def observe(self, joint: JointState, stats: UpdateStats) -> None:
        self.inner.observe(joint, stats)

    @property
    def exhausted(self) -> bool:
        return self.inner.exhausted

    def idle_states(self, table: QTable, visits: Mapping[int, Sequence[int]]) -> list[int]:
        """The own local states that the rule would contract now."""
        m = self.inner.map
        evidence: dict[int, list[int]] = {}
        for k, counts in visits.items():
            if sum(counts) >= self.min_visits:
                s = m.local_state(k)
                if m.seen[s]:
                    evidence.setdefault(s, []).append(k)
        rows = table.rows
        idle = []
        for s in sorted(evidence):
            keys = evidence[s]
            if len(keys) < self.min_children:
                continue
            shared: set[int] | None = None
            for k in keys:
                row = rows[k]
                best = max(row)
                greedy = {a for a, v in enumerate(row) if v == best}
                shared = greedy if shared is None else shared & greedy
                if not shared:
                    break
            if shared:
                idle.append(s)
        return idle

    def contraction(self, table: QTable, visits: Mapping[int, Sequence[int]]) -> Refinement | None:
        self._calls += 1
        if self._calls % self.every:
            return None
        idle = set(self.idle_states(table, visits))
        if not idle:
            return None
        m = self.inner.map
        coarse = FocusMap(m.agent, m.sizes, [() if s in idle else c for s, c in enumerate(m.seen)])
        return self.inner.contract(coarse)

    def describe(self) -> dict[str, object]:
        out = dict(self.inner.describe())
        out["type"] = f"ContractingFocus({out['type']})"
        return out

    def build_params(self) -> dict[str, Any]:
        """The keywords of :meth:`from_context` that rebuild this focus (:mod:`asf.saving`): the
        wrapped class's ``"module:Name"`` and the parameters."""
        inner = type(self.inner)
        return {
            "inner": f"{inner.__module__}:{inner.__qualname__}",
            "min_visits": self.min_visits,
            "min_children": self.min_children,
            "every": self.every,
        }

    def state_dict(self) -> dict[str, Any]:
        """The wrapped focus's state and the number of contraction checks so far."""
        inner = type(self.inner)
        return {
            "inner": f"{inner.__module__}:{inner.__qualname__}",
            "inner_state": self.inner.state_dict(),
            "calls": self._calls,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        st = fields(state, "ContractingFocus", ("inner", "inner_state", "calls"))
        inner = type(self.inner)
        if st["inner"] != f"{inner.__module__}:{inner.__qualname__}":
            raise ValueError(
                f"the saved focus wraps {st['inner']!r}, the rebuilt one {inner.__qualname__}"
            )
        self.inner.load_state_dict(st["inner_state"])
        self._calls = as_int(st["calls"], "calls")
