"""Tabular Q(λ) with sparse eligibility traces."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import attrs
import numpy as np

from asf._plain import as_ints, as_list, fields
from asf._validate import in_closed, in_half_open, in_open_closed, one_of
from asf.components import BuildContext, param
from asf.learners.base import TabularLearner
from asf.qtable import (
    DenseTable,
    LazyTable,
    QTable,
    Refinement,
    Storage,
    check_dense_size,
    make_table,
)
from asf.stats import UpdateStats

__all__ = ["QLambda"]

_Trace = list[Any]  # [row, action, eligibility, key, own local state (None until recorded)]
_new_stats = tuple.__new__


def _initial_value(value: object) -> float:
    """Converter of ``initial``: a finite real number, as a float."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"initial must be a real number, got {value!r} ({type(value).__name__})")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"initial must be a finite number, got {value!r}")
    return v


@attrs.define(eq=False)
class QLambda(TabularLearner):
    """Tabular Q(λ) (Sutton & Barto 1998, sect. 7.6) over integer focus keys.

    The update for a transition ``(k, a, r, k')`` is::

        δ = r + γ max_b Q(k', b) - Q(k, a)          (δ = r - Q(k, a) when terminal)
        e(k, a) ← 1                                  (replacing) or e(k, a) + 1 (accumulating)
        Q(x, b) ← Q(x, b) + α δ e(x, b)              for every traced (x, b)
        e(x, b) ← γ λ e(x, b)                        (or 0, see ``watkins``)

    With ``lam=0`` this is exactly one-step Q-learning, the paper's eq. 3.1.

    Parameters
    ----------
    n_keys : int
        Size of the initial key space (``focus.n_keys``).
    n_actions : int
        Number of actions.
    alpha : float, default 0.3
        Learning rate, in ``(0, 1]``. Paper: 0.3, constant.
    gamma : float, default 0.95
        Discount factor, in ``[0, 1]``. Paper: 0.95.
    lam : float, default 0.5
        Trace decay λ, in ``[0, 1]``. Paper: 0.5.
    trace : {"replacing", "accumulating"}, default "replacing"
        Replacing traces (Singh & Sutton 1996) set the trace of the visited pair to 1 and clear the
        other actions of the same key; accumulating traces add 1.
    watkins : bool, default True
        Watkins's Q(λ): cut all traces after an exploratory (non-greedy) action. This is the
        default because Q-learning learns the greedy policy: a return that follows an exploratory
        action is not a sample of the greedy policy's return, so crediting earlier pairs with it
        biases them (the paper cites Sutton & Barto, whose Q(λ) is Watkins's). ``False`` gives
        "naive" Q(λ), which keeps traces through exploration.
    trace_cutoff : float, default 1e-4
        Traces below this are dropped, which keeps the trace set -- and the per-step cost --
        bounded by ``log(trace_cutoff) / log(γλ)`` entries, independent of the table size. In
        ``[0, 1)``; 0 keeps every trace until it is exactly zero.
    initial : float, default 0.0
        Initial Q-value.
    storage : {"dense", "lazy"}, default "dense"
        Table backend (:mod:`asf.qtable`). Dense storage refuses more than
        :data:`asf.qtable.DENSE_LIMIT` entries (``n_keys * n_actions``) before allocating
        anything; lazy storage takes key spaces up to :data:`asf.qtable.MAX_KEYS`.
    record_by_state : bool, default False
        Also report ``(abs_change, n_changed)`` per own local state in
        :attr:`~asf.stats.UpdateStats.by_state`; needs ``state_of_key``.
    state_of_key : callable, optional
        Maps a key to the agent's own local state (``focus.local_state``).
    count_visits : bool, default False
        Keep :attr:`visits`, how often each (key, action) pair was the one updated; contraction
        (:meth:`coarsen`) weights merged values by it. Costs one dictionary update per step.

    Examples
    --------
    >>> q = QLambda(n_keys=4, n_actions=2, alpha=0.5, gamma=0.9, lam=0.0)
    >>> stats = q.update(0, 1, reward=1.0, next_key=1, next_action=0, next_greedy=True,
    ...                  terminal=False)
    >>> stats.abs_change, stats.n_changed, stats.td_error
    (0.5, 1, 1.0)
    >>> q.values(0)
    [0.0, 0.5]
    """

    n_keys: int = attrs.field(kw_only=False)
    n_actions: int = attrs.field(kw_only=False)
    alpha: float = param(
        0.3, validator=in_open_closed("alpha", 0.0, 1.0), help="learning rate α, in (0, 1]"
    )
    gamma: float = param(
        0.95, validator=in_closed("gamma", 0.0, 1.0), help="discount factor γ, in [0, 1]"
    )
    lam: float = param(
        0.5, validator=in_closed("lam", 0.0, 1.0), help="eligibility-trace decay λ, in [0, 1]"
    )
    trace: Literal["replacing", "accumulating"] = param(
        "replacing",
        validator=one_of("trace", ("replacing", "accumulating")),
        help="eligibility traces: replacing or accumulating",
    )
    watkins: bool = param(
        True,
        validator=attrs.validators.instance_of(bool),
        help="Watkins's Q(λ): cut traces after an exploratory action",
    )
    trace_cutoff: float = param(
        1e-4,
        validator=in_half_open("trace_cutoff", 0.0, 1.0),
        help="eligibility traces below this are dropped, in [0, 1)",
    )
    initial: float = param(
        0.0, converter=_initial_value, help="initial Q-value of every entry (a finite number)"
    )
    storage: Storage = attrs.field(default="dense", validator=one_of("storage", ("dense", "lazy")))
    record_by_state: bool = attrs.field(default=False)
    state_of_key: object = attrs.field(default=None, repr=False)
    count_visits: bool = attrs.field(default=False, validator=attrs.validators.instance_of(bool))
    #: Per key, the number of updates of each action since the key came to be (``count_visits``).
    visits: dict[int, list[int]] = attrs.field(init=False, factory=dict, repr=False)
    table: QTable = attrs.field(init=False, repr=False)
    _rows: object = attrs.field(init=False, repr=False)
    _traces: dict[int, _Trace] = attrs.field(init=False, factory=dict, repr=False)
    # Updates since start_trial. A one-element list, not an int attribute: assigning attributes of
    # a validated attrs class goes through a Python-level __setattr__ (~0.35 us), too slow per step.
    _trial_step: list[int] = attrs.field(init=False, factory=lambda: [0], repr=False)

    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> QLambda:
        """The learner of ``ctx.agent`` over its focus's keys, with the run's storage.

        It records per-state statistics when the detector reads them
        (``ctx.detector.wants_state_stats``) and counts visits when the focus contracts.
        """
        focus = ctx.need_focus()
        by_state = bool(getattr(ctx.detector, "wants_state_stats", False))
        return cls(
            focus.n_keys,
            ctx.n_actions,
            storage=ctx.storage,  # type: ignore[arg-type]
            record_by_state=by_state,
            state_of_key=focus.local_state if by_state else None,
            count_visits=focus.contracts,
            **params,
        )

    def __attrs_post_init__(self) -> None:
        if self.record_by_state and not callable(self.state_of_key):
            raise ValueError("record_by_state=True needs state_of_key, a callable key -> state")
        if self.storage == "dense":
            check_dense_size(self.n_keys, self.n_actions, "QLambda(storage='dense')")
        self.table = make_table(self.storage, self.n_keys, self.n_actions, self.initial)
        self._rows = self.table.rows

    # -- TabularLearner ------------------------------------------------------------------------

    def values(self, key: int) -> Sequence[float]:
        return self._rows[key]  # type: ignore[index,no-any-return]

    def start_trial(self) -> None:
        self._traces.clear()
        self._trial_step[0] = 0

    def refine(self, refinement: Refinement) -> None:
        self.table = self.table.refine(refinement)
        self._rows = self.table.rows
        self.n_keys = self.table.n_keys
        # Traces refer to rows of the old table; eq. 3.3 says nothing of them. Dropping them is
        # the conservative choice: the next transitions rebuild them on the refined keys.
        self._traces.clear()
        if self.visits and self.storage == "lazy":
            self.visits = {}  # a lazy key space may be too large to map key by key
        elif self.visits:
            # A key that the refinement only renumbers keeps its counts; the children of a split
            # key start unvisited (the counts belonged to the parent, not to any one child).
            parents = refinement.parents()
            n_children = np.bincount(parents, minlength=refinement.n_keys_before)
            # the one child of every parent that has one; the visited parents are few, the keys
            # many (a loop over 91,125 keys took 20 ms a refinement), and the dict keeps the
            # order of the new keys, ascending
            only = np.flatnonzero(n_children[parents] == 1)
            child = np.full(refinement.n_keys_before, -1, dtype=np.int64)
            child[parents[only]] = only
            old = self.visits
            moved = ((int(child[p]), c) for p, c in old.items() if child[p] >= 0)
            self.visits = dict(sorted(moved))

    def coarsen(self, refinement: Refinement) -> None:
        """Merge keys again (contraction): rows by visit-weighted mean, see ``DenseTable.coarsen``.

        Visit counts of merged keys add up; traces are dropped.
        """
        self.table = self.table.coarsen(refinement, self.visits)
        self._rows = self.table.rows
        self.n_keys = self.table.n_keys
        self._traces.clear()
        merged: dict[int, list[int]] = {}
        for k, counts in self.visits.items():
            p = refinement.parent(k)
            acc = merged.setdefault(p, [0] * self.n_actions)
            for a, c in enumerate(counts):
                acc[a] += c
        self.visits = merged

    def state_dict(self) -> dict[str, Any]:
        """The visit counts (``count_visits``): ``{"visits": [[key, count, ...], ...]}``."""
        return {"visits": [[k, *counts] for k, counts in self.visits.items()]}

    def load_state_dict(self, state: Mapping[str, Any], table: QTable) -> None:
        """Take the saved ``table`` (of this learner's storage) and visit counts."""
        st = fields(state, "QLambda", ("visits",))
        expected = DenseTable if self.storage == "dense" else LazyTable
        if not isinstance(table, expected) or table.n_actions != self.n_actions:
            raise ValueError(
                f"QLambda(storage={self.storage!r}, n_actions={self.n_actions}) cannot take a "
                f"{type(table).__name__} of {table.n_actions} actions"
            )
        visits: dict[int, list[int]] = {}
        for i, row in enumerate(as_list(st["visits"], "visits")):
            what = f"visits[{i}]"
            key, *counts = as_ints(row, what, self.n_actions + 1)
            if key >= table.n_keys or key in visits:
                raise ValueError(f"{what}: key {key} is out of range or repeated")
            visits[key] = counts
        if visits and not self.count_visits:
            raise ValueError("visit counts saved for a learner that does not count them")
        self.table = table
        self._rows = table.rows
        self.n_keys = table.n_keys
        self.visits = visits
        self._traces.clear()
        self._trial_step[0] = 0

    def update(
        self,
        key: int,
        action: int,
        reward: float,
        next_key: int,
        next_action: int,
        next_greedy: bool,
        terminal: bool,
    ) -> UpdateStats:
        rows = self._rows
        row = rows[key]  # type: ignore[index]
        if self.count_visits:
            counts = self.visits.get(key)
            if counts is None:
                counts = self.visits[key] = [0] * self.n_actions
            counts[action] += 1
        if terminal:
            delta = reward - row[action]
        else:
            delta = reward + self.gamma * max(rows[next_key]) - row[action]  # type: ignore[index]
        traces = self._traces
        if self.trace == "replacing":
            traces[key] = [row, action, 1.0, key, None]
        else:
            eid = key * self.n_actions + action
            rec = traces.get(eid)
            if rec is None:
                traces[eid] = [row, action, 1.0, key, None]
            else:
                rec[2] += 1.0
        ad = self.alpha * delta
        # The traces end here (terminal, or Watkins's cut after an exploratory action): every
        # pair still gets its share of this update, then the trace set is emptied.
        keep = not (terminal or (self.watkins and not next_greedy))
        decay = self.gamma * self.lam
        cutoff = self.trace_cutoff
        by_state: dict[int, tuple[float, int]] | None = {} if self.record_by_state else None
        total = 0.0
        changed = 0
        dead = None
        for eid, rec in traces.items():
            r, a, e, _k, _s = rec
            old = r[a]
            new = old + ad * e
            r[a] = new
            if new != old:
                d = new - old if new > old else old - new
                total += d
                changed += 1
                if by_state is not None:
                    self._record_state(by_state, rec, d)
            if keep:
                e *= decay
                if e > cutoff:
                    rec[2] = e
                elif dead is None:
                    dead = [eid]
                else:
                    dead.append(eid)
        if not keep:
            traces.clear()
        elif dead is not None:
            for eid in dead:
                del traces[eid]
        counter = self._trial_step
        counter[0] += 1
        # tuple.__new__ skips the NamedTuple's Python-level __new__ (~0.2 us per step).
        return _new_stats(
            UpdateStats, (total, changed, by_state, delta, key, action, reward, counter[0])
        )

    def _record_state(self, sums: dict[int, tuple[float, int]], trace: _Trace, d: float) -> None:
        """Per-state recording, an observer of :meth:`update`'s one trace loop.

        Called for each entry the update changed, by ``d`` (its absolute change), in the loop's
        order; adds it to ``sums[s]`` for the own local state ``s`` of the trace's key (looked up
        once per trace, then kept in the trace).
        """
        s = trace[4]
        if s is None:
            s = trace[4] = self.state_of_key(trace[3])  # type: ignore[operator]
        prev = sums.get(s)
        sums[s] = (d, 1) if prev is None else (prev[0] + d, prev[1] + 1)
