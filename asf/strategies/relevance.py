"""Which other agent's state explains what an agent experiences: bias-corrected correlation ratios.

The measure behind :class:`~asf.strategies.AgentwiseFocus`. It answers: *which other
agent's state explains the variation of a per-update signal (the immediate reward, by default) that
the agent's current focus cannot explain?* -- from running sums, in O(agents) per update.

The statistic: a one-way analysis of variance inside cells
----------------------------------------------------------
:class:`GroupedStats` groups the signal values ``x`` twice: by a *cell* (what the agent already
distinguishes; see below) and by the cell together with the state of one other agent ``j``. For a
set of own local states it gives, per ``j``:

* ``SST`` -- the within-cell sum of squares of ``x`` (what the cells leave unexplained);
* ``SSB_j`` -- the part of ``SST`` explained by also grouping by ``s_j`` (between the groups
  ``(cell, s_j)`` inside each cell);
* ``η²_j = SSB_j / SST`` -- the correlation ratio: the share of the unexplained variance that agent
  ``j``'s state accounts for;
* ``ε²_j = (SSB_j - df_b · MSE_j) / SST`` -- the same share with Kelley's small-sample correction,
  ``df_b = Σ_cells (groups - 1)``, ``df_w = n - Σ_cells groups``, ``MSE_j = (SST - SSB_j) / df_w``.
  Grouping by a component that has nothing to do with ``x`` explains ``df_b · MSE`` by chance, so
  ``η²`` grows with the number of groups (agents with many states look relevant) while ``ε²``
  stays near zero -- this is the correction that makes agents with many and few states comparable;
* the F test of ``SSB_j`` against ``MSE_j`` with ``(df_b, df_w)`` degrees of freedom (p-value).

The relevance of agent j (:class:`RelevanceMeasure`)
----------------------------------------------------
Two such analyses run side by side. In both the signal is grouped by the current focus key and the
agent's own action (the reward of a move depends on the move); the second also by the *step within
the trial* of the update:

``overall``
    cells ``(key, action)``: does ``s_j`` explain the signal at all?
``same_step``
    cells ``(key, action, step)``: does ``s_j`` explain it *between trials, at the same step*?

The relevance of ``j`` is ``min(ε²_overall, ε²_same_step)``; ``j`` counts as significant when both
F tests are. An analysis with fewer than ``min_df`` within-group degrees of freedom is no
evidence yet (:attr:`Relevance.evidence` is false): in sparse cells -- many cells of one or two
updates, typical of the same-step analysis early on -- every grouping separates the values
perfectly by chance, and ``ε²`` cannot correct for that once the within-group sum of squares is 0.
Agents with few states reach the floor first, so a strategy should wait for the evidence on its
best candidate rather than take the next one that has it
(:class:`~asf.strategies.AgentwiseFocus` does).

The second analysis is there because of *clock agents*: every agent restarts from its start state
at each trial, so an agent that moves along the same path every trial -- typically one
that never meets the others -- has a state that is a function of the time within the trial. Many
things at a key vary with that time (whom one meets, how far the learner's values moved inside the
trial), so such an agent "explains" them in the overall analysis without having anything to do
with them. Inside a cell of one step, a clock agent's state is constant and explains nothing,
while an agent that really interferes still does, through the trials in which it was elsewhere.
On the research world of ``docs/agentwise.md`` the overall analysis alone lets the far agent in in
6 runs of 25, the combination in 1 (``studies/agentwise``).

Why the reward and not the TD error
-----------------------------------
Both are supported (``signal`` of :class:`~asf.strategies.AgentwiseFocus`). The
immediate reward of ``(s_i, a_i)`` is what CQ-learning tests (De Hauwere, Vrancx & Nowé 2010):
without other agents it has a fixed distribution, whatever the learner does, so every bit of
variance it shows inside a cell comes from the rest of the world -- and the test does not drift as
the values are learned. The TD error mixes that with the learner's own non-stationarity (values
still moving, within the trial too), which other agents' states then "explain" by coincidence of
timing; measured, it lets the far agent in more often. The grouping-and-testing scheme itself is
the variance-analysis form of the two relevance tests of the literature: CQ-learning's second test
(in which joint states do the samples of a flagged local state differ significantly) and Kok et
al.'s utile coordination (2005; add a dependency on another agent when the return, grouped by its
state, differs significantly and by a minimum amount).

Cost
----
:meth:`GroupedStats.add` is O(number of agents) dict and float operations per update, independent
of the table and of the number of steps: the running sums of the touched groups are updated in
place, and with them per-own-state aggregates of ``SST``, ``SSB_j`` and the group counts. Memory is
one record per visited ``(cell, s_j)`` pair; with a ``window`` only the last ``window`` updates
count (the oldest is subtracted when a new one arrives), which bounds memory by the window as well.
:meth:`GroupedStats.scores` costs O(own states × agents) plus one F tail per agent.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import attrs

from asf._plain import as_float, as_floats, as_int, as_ints, as_list, fields
from asf._special import betainc
from asf._validate import positive_int

__all__ = ["Anova", "GroupedStats", "Relevance", "RelevanceMeasure"]

#: Actions are encoded into cells as ``action + 1`` below this radix.
ACTION_RADIX = 1 << 16
#: Steps within a trial are encoded into cells below this radix; later steps share the last one.
STEP_RADIX = 1 << 20


@attrs.frozen
class Anova:
    """One-way analysis of variance of a signal by one other agent's state, inside cells.

    Attributes
    ----------
    n : int
        Updates covered (in the own states asked for).
    eta2 : float
        Correlation ratio ``SSB / SST`` in ``[0, 1]`` (0 when ``SST`` is 0).
    epsilon2 : float
        Bias-corrected share ``(SSB - df_b MSE) / SST``: about 0 by chance, may be negative;
        0 when there is nothing to explain or no degrees of freedom.
    f : float
        F statistic (``nan`` without degrees of freedom, ``inf`` when ``MSE`` is 0).
    df_between : int
        Degrees of freedom of the F test between groups.
    df_within : int
        Degrees of freedom of the F test within groups.
    p_value : float
        Upper-tail probability of ``f`` (1 without degrees of freedom or without variance to
        explain, 0 when ``MSE`` is 0 and ``SSB`` is not).
    """

    n: int
    eta2: float
    epsilon2: float
    f: float
    df_between: int
    df_within: int
    p_value: float

    def to_dict(self) -> dict[str, float | int | None]:
        """Plain-data form; a ``nan`` or infinite ``f`` becomes ``None``."""
        d = attrs.asdict(self)
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()
        }


@attrs.frozen
class Relevance:
    """The relevance of one other agent (see the module docs).

    Attributes
    ----------
    agent : int
        The other agent ``j``.
    score : float
        ``min(overall.epsilon2, same_step.epsilon2)`` (``overall.epsilon2`` without time control).
    p_value : float
        The larger of the two F-test p-values.
    evidence : bool
        Whether every analysis has at least ``min_df`` within-group degrees of freedom; without,
        ``score`` says nothing yet.
    overall : Anova
        The analysis by cells ``(key, action)``.
    same_step : Anova or None
        The analysis by cells ``(key, action, step)``; ``None`` without time control.
    """

    agent: int
    score: float
    p_value: float
    evidence: bool
    overall: Anova
    same_step: Anova | None

    def to_dict(self) -> dict[str, object]:
        """Plain-data form (for results files)."""
        return {
            "agent": self.agent,
            "score": self.score,
            "p_value": self.p_value,
            "evidence": self.evidence,
            "overall": self.overall.to_dict(),
            "same_step": None if self.same_step is None else self.same_step.to_dict(),
        }


class GroupedStats:
    """Running within-cell ANOVA statistics of a signal by each other agent's state.

    Parameters
    ----------
    agent : int
        Own component.
    sizes : sequence of int
        Number of local states of every component.
    window : int or None, default 4096
        Only the last ``window`` updates count; ``None`` keeps every update since the last
        :meth:`reset`.

    Examples
    --------
    Agent 1's state decides the signal at own state 0; agent 2's does not matter:

    >>> st = GroupedStats(0, (2, 3, 3), window=None)
    >>> for t in range(300):
    ...     s1, s2 = t % 3, (t // 3) % 3
    ...     st.add(0, (0, s1, s2), 1.0 if s1 == 0 else -0.5)
    >>> scores = st.scores()
    >>> scores[1].epsilon2, round(scores[2].epsilon2, 4)
    (1.0, -0.0067)
    """

    def __init__(self, agent: int, sizes: Sequence[int], *, window: int | None = 4096) -> None:
        self.sizes = tuple(int(s) for s in sizes)
        if isinstance(agent, bool) or not isinstance(agent, int):
            raise TypeError(f"agent must be an integer, got {agent!r}")
        if not 0 <= agent < len(self.sizes):
            raise ValueError(f"agent must be in range({len(self.sizes)}), got {agent}")
        if window is not None:
            positive_int("window", 2)(None, None, window)
        self.agent = agent
        self.window = window
        self.others = tuple(j for j in range(len(self.sizes)) if j != agent)
        self.reset()

    def reset(self) -> None:
        """Forget every update."""
        n_own = self.sizes[self.agent]
        n_j = len(self.others)
        #: cell -> [count, sum]
        self._cells: dict[int, list[float]] = {}
        #: per other agent (by position in self.others): cell * size_j + s_j -> [count, sum]
        self._groups: list[dict[int, list[float]]] = [{} for _ in range(n_j)]
        # per own state: updates, cells with data, within-cell sum of squares
        self._n = [0] * n_own
        self._k = [0] * n_own
        self._sst = [0.0] * n_own
        # per other agent and own state: between-group sum of squares inside cells, groups
        self._ssb = [[0.0] * n_own for _ in range(n_j)]
        self._g = [[0] * n_own for _ in range(n_j)]
        self._recent: deque[tuple[int, Sequence[int], float]] = deque()
        self.count = 0
        self._link()

    def _link(self) -> None:
        # what the per-update loop needs per other agent, looked up once
        self._parts = tuple(
            (j, self.sizes[j], self._groups[idx], self._ssb[idx], self._g[idx])
            for idx, j in enumerate(self.others)
        )

    def state_dict(self) -> dict[str, Any]:
        """Every running sum, as plain data (saved agents, :mod:`asf.saving`)."""
        return {
            "window": self.window,
            "count": self.count,
            "cells": [[c, *rec] for c, rec in self._cells.items()],
            "groups": [[[g, *rec] for g, rec in groups.items()] for groups in self._groups],
            "n": list(self._n),
            "k": list(self._k),
            "sst": list(self._sst),
            "ssb": [list(x) for x in self._ssb],
            "g": [list(x) for x in self._g],
            "recent": [[c, list(joint), x] for c, joint, x in self._recent],
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict`'s ``state`` (``ValueError``/``TypeError`` if it does not
        fit this agent and these sizes)."""
        keys = ("window", "count", "cells", "groups", "n", "k", "sst", "ssb", "g", "recent")
        st = fields(state, "GroupedStats", keys)
        window = st["window"]
        if window is not None:
            window = as_int(window, "window", 2)
        n_own = self.sizes[self.agent]
        n_j = len(self.others)
        self.window = window
        self.reset()

        def sums(rows: object, what: str) -> dict[int, list[float]]:
            out: dict[int, list[float]] = {}
            for i, row in enumerate(as_list(rows, what)):
                cell, n, t = as_list(row, f"{what}[{i}]", 3)
                count = as_float(n, f"{what}[{i}]", finite=True)
                if count < 1:
                    raise ValueError(f"{what}[{i}]: a count below 1")
                out[as_int(cell, f"{what}[{i}]", 0, 2**200)] = [count, as_float(t, f"{what}[{i}]")]
            return out

        self._cells = sums(st["cells"], "cells")
        self._groups = [
            sums(g, f"groups[{i}]") for i, g in enumerate(as_list(st["groups"], "groups", n_j))
        ]
        self._n = as_ints(st["n"], "n", n_own)
        self._k = as_ints(st["k"], "k", n_own)
        self._sst = as_floats(st["sst"], "sst", n_own)
        self._ssb = [as_floats(x, "ssb", n_own) for x in as_list(st["ssb"], "ssb", n_j)]
        self._g = [as_ints(x, "g", n_own) for x in as_list(st["g"], "g", n_j)]
        n_comp = len(self.sizes)
        recent = as_list(st["recent"], "recent", max_length=window)
        for i, item in enumerate(recent):
            cell, joint, x = as_list(item, f"recent[{i}]", 3)
            js = tuple(as_ints(joint, f"recent[{i}]", n_comp))
            if any(v >= size for v, size in zip(js, self.sizes, strict=True)):
                raise ValueError(f"recent[{i}]: joint state {js} outside sizes {self.sizes}")
            self._recent.append((as_int(cell, f"recent[{i}]", 0, 2**200), js, as_float(x, "x")))
        self.count = as_int(st["count"], "count")
        self._link()
        for i, (cell, joint, _x) in enumerate(self._recent):
            # an update still in the window is in the sums it will be taken out of
            if cell not in self._cells or any(
                cell * size + joint[j] not in groups for j, size, groups, _, _ in self._parts
            ):
                raise ValueError(
                    f"recent[{i}]: cell {cell} with joint state {joint} is not in cells and groups"
                )

    def add(self, cell: int, joint: Sequence[int], value: float) -> None:
        """Record ``value`` for an update in ``cell`` made from joint state ``joint``.

        A cell must always come with the same own local state ``joint[agent]`` (as a focus key
        does): the per-own-state aggregates are kept by it.
        """
        self._add(cell, joint, value)
        self.count += 1
        window = self.window
        if window is not None:
            recent = self._recent
            recent.append((cell, joint, value))
            if len(recent) > window:
                self._remove(*recent.popleft())

    def _add(self, cell: int, joint: Sequence[int], x: float) -> None:
        s = joint[self.agent]
        rec = self._cells.get(cell)
        if rec is None:
            self._cells[cell] = [1.0, x]
            self._k[s] += 1
            change = x * x  # new term S^2/n; old term 0
        else:
            n, t = rec[0], rec[1]
            old = t * t / n
            n += 1.0
            t += x
            rec[0], rec[1] = n, t
            change = t * t / n - old
        self._n[s] += 1
        self._sst[s] += x * x - change
        for j, size, groups, ssb, gs in self._parts:
            gk = cell * size + joint[j]
            g = groups.get(gk)
            if g is None:
                groups[gk] = [1.0, x]
                gs[s] += 1
                ssb[s] += x * x - change
            else:
                n, t = g[0], g[1]
                old = t * t / n
                n += 1.0
                t += x
                g[0], g[1] = n, t
                ssb[s] += t * t / n - old - change

    def _remove(self, cell: int, joint: Sequence[int], x: float) -> None:
        s = joint[self.agent]
        rec = self._cells[cell]
        n, t = rec[0], rec[1]
        old = t * t / n
        n -= 1.0
        if n:
            t -= x
            rec[0], rec[1] = n, t
            change = t * t / n - old
        else:
            del self._cells[cell]
            self._k[s] -= 1
            change = -old
        self._n[s] -= 1
        self._sst[s] += -x * x - change
        for j, size, groups, ssb, gs in self._parts:
            gk = cell * size + joint[j]
            g = groups[gk]
            gn, gt = g[0], g[1]
            g_old = gt * gt / gn
            gn -= 1.0
            if gn:
                gt -= x
                g[0], g[1] = gn, gt
                ssb[s] += gt * gt / gn - g_old - change
            else:
                del groups[gk]
                gs[s] -= 1
                ssb[s] += -g_old - change

    def n_samples(self, states: Iterable[int] | None = None) -> int:
        """Updates currently counted, in own local ``states`` (``None``: all)."""
        chosen = range(len(self._n)) if states is None else states
        return sum(self._n[s] for s in chosen)

    def n_groups(self) -> int:
        """Records held (cells plus ``(cell, s_j)`` groups): the memory in use."""
        return len(self._cells) + sum(len(g) for g in self._groups)

    def scores(self, states: Iterable[int] | None = None) -> dict[int, Anova]:
        """:class:`Anova` of every other agent over own local ``states`` (``None``: all)."""
        chosen = list(range(len(self._n))) if states is None else sorted(set(states))
        n = sum(self._n[s] for s in chosen)
        k = sum(self._k[s] for s in chosen)
        sst = max(0.0, sum(self._sst[s] for s in chosen))
        out = {}
        for idx, j in enumerate(self.others):
            ssb = min(sst, max(0.0, sum(self._ssb[idx][s] for s in chosen)))
            g = sum(self._g[idx][s] for s in chosen)
            out[j] = anova(n, k, g, sst, ssb)
        return out


def anova(n: int, k: int, g: int, sst: float, ssb: float) -> Anova:
    """The :class:`Anova` of ``n`` values in ``k`` cells and ``g`` groups, sums of squares given."""
    df_b = g - k
    df_w = n - g
    # The running sums carry ~1e-12 relative rounding noise; below this there is nothing to explain.
    if sst <= 1e-12 * max(1.0, float(n)):
        return Anova(n, 0.0, 0.0, math.nan, df_b, df_w, 1.0)
    eta2 = ssb / sst
    if df_b <= 0 or df_w <= 0:
        return Anova(n, eta2, 0.0, math.nan, df_b, df_w, 1.0)
    sse = max(0.0, sst - ssb)
    mse = sse / df_w
    eps2 = (ssb - df_b * mse) / sst
    if sse <= 1e-9 * sst:
        return Anova(n, eta2, eps2, math.inf, df_b, df_w, 0.0)
    f = (ssb / df_b) / mse
    return Anova(n, eta2, eps2, f, df_b, df_w, f_sf(f, df_b, df_w))


class RelevanceMeasure:
    """The relevance of every other agent for one agent's signal (module docs).

    Parameters
    ----------
    agent : int
        Own component.
    sizes : sequence of int
        Number of local states of every component.
    window : int or None, default 4096
        Updates each analysis covers (the most recent ones); ``None``: all since :meth:`reset`.
    control_time : bool, default True
        Also run the same-step analysis and score by the smaller share (see the module docs).
    min_df : int, default 30
        Analyses with fewer within-group degrees of freedom are no evidence yet
        (:attr:`Relevance.evidence`).

    Examples
    --------
    Agent 0 waits in own state 3 for four steps of every trial; at step 2 it collides with agent 1
    if agent 1 is in state 4 (one trial in five). Agent 2 is a clock: its state is the step.
    Overall, both explain part of the reward's variance; between trials at the same step only
    agent 1 does:

    >>> m = RelevanceMeasure(0, (5, 5, 5), window=None)
    >>> for trial in range(40):
    ...     s1 = trial % 5
    ...     for step in range(1, 5):
    ...         r = -2.0 if (s1 == 4 and step == 2) else -1.0
    ...         m.add(3, (3, s1, step), r, action=0, step=step)
    >>> sc = m.scores()
    >>> [round(sc[j].overall.epsilon2, 2) for j in (1, 2)]
    [0.19, 0.14]
    >>> [round(sc[j].same_step.epsilon2, 2) for j in (1, 2)]
    [1.0, 0.0]
    >>> [round(sc[j].score, 2) for j in (1, 2)]
    [0.19, 0.0]
    """

    def __init__(
        self,
        agent: int,
        sizes: Sequence[int],
        *,
        window: int | None = 4096,
        control_time: bool = True,
        min_df: int = 30,
    ) -> None:
        if not isinstance(control_time, bool):
            raise TypeError(f"control_time must be a bool, got {control_time!r}")
        positive_int("min_df", 1)(None, None, min_df)
        self.min_df = min_df
        self.overall = GroupedStats(agent, sizes, window=window)
        self.same_step = GroupedStats(agent, sizes, window=window) if control_time else None
        self.others = self.overall.others

    @property
    def count(self) -> int:
        """Updates recorded since the last :meth:`reset`."""
        return self.overall.count

    def reset(self) -> None:
        """Forget every update."""
        self.overall.reset()
        if self.same_step is not None:
            self.same_step.reset()

    def add(
        self, key: int, joint: Sequence[int], value: float, *, action: int = -1, step: int = 0
    ) -> None:
        """Record ``value`` for an update of ``(key, action)`` at ``step`` of its trial.

        ``action`` (``-1``: unknown) must be below ``ACTION_RADIX - 1``; steps from
        ``STEP_RADIX - 1`` on share one cell.
        """
        cell = key * ACTION_RADIX + action + 1
        self.overall.add(cell, joint, value)
        if self.same_step is not None:
            self.same_step.add(cell * STEP_RADIX + min(step, STEP_RADIX - 1), joint, value)

    def n_samples(self, states: Iterable[int] | None = None) -> int:
        """Updates currently counted in own local ``states`` (``None``: all)."""
        return self.overall.n_samples(states)

    def state_dict(self) -> dict[str, Any]:
        """Both analyses' running sums and the settings, as plain data (:mod:`asf.saving`)."""
        return {
            "min_df": self.min_df,
            "overall": self.overall.state_dict(),
            "same_step": None if self.same_step is None else self.same_step.state_dict(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict`'s ``state`` (its settings included)."""
        st = fields(state, "RelevanceMeasure", ("min_df", "overall", "same_step"))
        self.min_df = as_int(st["min_df"], "min_df", 1)
        agent, sizes = self.overall.agent, self.overall.sizes
        self.overall.load_state_dict(st["overall"])
        if st["same_step"] is None:
            self.same_step = None
        else:
            self.same_step = GroupedStats(agent, sizes, window=self.overall.window)
            self.same_step.load_state_dict(st["same_step"])

    def scores(self, states: Iterable[int] | None = None) -> dict[int, Relevance]:
        """:class:`Relevance` of every other agent over own local ``states`` (``None``: all)."""
        chosen = None if states is None else list(states)
        overall = self.overall.scores(chosen)
        same = self.same_step.scores(chosen) if self.same_step is not None else None
        out = {}
        floor = self.min_df
        for j in self.others:
            a = overall[j]
            if same is None:
                out[j] = Relevance(j, a.epsilon2, a.p_value, a.df_within >= floor, a, None)
            else:
                b = same[j]
                out[j] = Relevance(
                    j,
                    min(a.epsilon2, b.epsilon2),
                    max(a.p_value, b.p_value),
                    min(a.df_within, b.df_within) >= floor,
                    a,
                    b,
                )
        return out


def f_sf(f: float, d1: float, d2: float) -> float:
    """Upper tail ``P(F > f)`` of the F distribution with ``(d1, d2)`` degrees of freedom.

    Examples
    --------
    With ``d1 = 2`` the tail has the closed form ``(1 + 2 f / d2) ** (-d2 / 2)``:

    >>> round(f_sf(3.0, 2, 10), 6), round((1 + 0.6) ** -5, 6)
    (0.095367, 0.095367)
    """
    if f <= 0.0:
        return 1.0
    if math.isinf(f):
        return 0.0
    return betainc(d2 / 2.0, d1 / 2.0, d2 / (d2 + d1 * f))
