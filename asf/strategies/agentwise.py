"""Per-agent incremental focus: add one other agent at a time, the one whose state matters.

:class:`AgentwiseFocus` starts from the agent's own state. On a verdict it adds *one* other agent --
the one whose state best explains what the current focus leaves unexplained
(:class:`~asf.strategies.RelevanceMeasure`) -- and only if that agent's relevance is
large enough and significant. A later verdict (learning still does not settle) may add another.
Combined with regions: when the verdict names local states, the agent is added only there, so the
focus becomes a map from own local state to a set of agents (:class:`~asf.strategies.FocusMap`).

Decision rule on a verdict that names states ``S`` (all own states if it names none):

1. *candidates*: the other agents not yet seen in every state of ``S``; none left: decline;
2. no update recorded at all since the focus was built or last expanded -- for instance when
   :meth:`~asf.strategies.StateFocus.expand` is called without any ``observe``, as the conformance
   suite does: fall back, ``fallback="first"`` adds the lowest-numbered candidate,
   ``fallback="decline"`` declines;
3. fewer than ``min_samples`` recorded updates in ``S``: decline (not enough evidence yet);
4. otherwise go through the candidates by decreasing overall share (the better-powered analysis;
   ties: lowest number). A candidate whose analyses lack evidence (fewer than ``min_df``
   within-group degrees of freedom) stops the search: decline and wait for more data rather than
   take a worse candidate that happens to have it (agents with few states get there first). A
   candidate with evidence is added in ``S`` if its relevance score is at least ``min_relevance``
   and its p-value at most ``significance``; otherwise the next is tried. None added: decline --
   no agent explains the trouble, so adding one would only cost memory. After a scored decline,
   verdicts are declined without scoring until ``recheck`` more updates were recorded (a detector
   keeps firing while its condition lasts);
5. after an expansion the statistics start afresh (the keys have changed meaning).

Statistics the focus reads
--------------------------
:meth:`AgentwiseFocus.observe` reads the signal from the update's statistics: with
``signal="reward"`` (default) the fields ``reward``, ``action`` and ``step`` (the update's step
within its trial, from 1), with ``signal="td"`` the ``td_error`` (and ``action`` and ``step`` when
present; without them the measure cannot condition on them). A learner that does not report
``reward`` makes the first ``observe`` raise ``TypeError`` with ``signal="reward"``.

Examples
--------
Without observations the focus falls back to the lowest-numbered other agent:

>>> from asf.stats import Verdict
>>> f = AgentwiseFocus(1, (4, 4, 4))
>>> f.n_keys
4
>>> r = f.expand(Verdict(frozenset({2})))
>>> r.describe()["components"], r.describe()["states"], r.describe()["choice"], f.n_keys
([0], [2], 'fallback', 7)
>>> f.agents_seen(2), f.agents_seen(0)
((0,), ())
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import attrs

from asf._plain import as_int, as_list, fields
from asf._validate import in_closed, in_open_closed, one_of, positive_int
from asf.components import param
from asf.stats import UpdateStats, Verdict
from asf.strategies.base import JointState
from asf.strategies.component import ComponentFocus, FocusMap, MapRefinement
from asf.strategies.region import verdict_states
from asf.strategies.relevance import Relevance, RelevanceMeasure

__all__ = ["AgentwiseFocus", "AgentwiseRefinement"]

Fallback = Literal["first", "decline"]
Signal = Literal["reward", "td"]


class AgentwiseRefinement(MapRefinement):
    """A :class:`MapRefinement` whose description also says why the agent was chosen.

    ``describe()`` adds ``"choice"`` (``"relevance"`` or ``"fallback"``) and, for a choice by
    relevance, ``"relevance"``: the chosen agent's :meth:`Relevance.to_dict`.
    """

    def __init__(self, old: FocusMap, new: FocusMap, why: dict[str, Any]) -> None:
        super().__init__(old, new)
        self.why = dict(why)

    def describe(self) -> dict[str, Any]:
        out = super().describe()
        out.update(self.why)
        return out


class AgentwiseFocus(ComponentFocus):
    """Add the most relevant other agent, one at a time, where the verdict says (module docs).

    Parameters
    ----------
    agent : int
        Own component.
    sizes : sequence of int
        Local-state counts of every component.
    signal : {"reward", "td"}, default "reward"
        What the relevance measure explains: the immediate reward or the TD error of each update.
    control_time : bool, default True
        Score by the smaller of the overall and the same-step shares
        (:class:`~asf.strategies.RelevanceMeasure`).
    min_df : int, default 30
        An analysis with fewer within-group degrees of freedom than this is no evidence: its share
        counts as at most 0 (sparse cells separate perfectly by chance).
    window : int or None, default 4096
        Updates the statistics cover (the most recent); ``None``: all since the last expansion.
    min_samples : int, default 32
        Fewer recorded updates than this in the verdict's states: decline. (The F tests account
        for small samples; this only spares scoring on next to nothing.)
    min_relevance : float, default 0.05
        Smallest relevance score, in ``[0, 1]``, for which an agent is added.
    significance : float, default 0.001
        Largest p-value, in ``(0, 1]``, for which an agent is added. Small because a detector asks
        again and again while learning does not settle, so many tests are made.
    fallback : {"first", "decline"}, default "first"
        What to do on a verdict when nothing was observed since the last expansion.
    localise : bool, default True
        Add the agent only in the verdict's states; ``False`` adds it everywhere.
    recheck : int, default 256
        After a decline, updates to record before scoring again.

    Attributes
    ----------
    relevance : RelevanceMeasure
        The running statistics.
    decisions : collections.deque of dict
        The last 100 decisions that scored candidates, plain data: ``{"step", "states",
        "choice", "agent", "scores": {j: Relevance.to_dict()}}``; ``choice`` is ``"relevance"``
        (``agent`` added), ``"waiting"`` (``agent``, the best candidate, lacks evidence yet) or
        ``"declined"`` (``agent``: the best candidate by overall share).
    """

    observes = True

    @attrs.frozen
    class Params:
        """The parameters a method exposes (:mod:`asf.components`); see the class's."""

        signal: str = param(
            "reward",
            validator=one_of("signal", ("reward", "td")),
            choices=("reward", "td"),
            help="what relevance explains: the immediate reward or the TD error of each update",
        )
        control_time: bool = param(
            True,
            validator=attrs.validators.instance_of(bool),
            help="score by the smaller of the overall and the same-step shares",
        )
        min_df: int = param(
            30,
            validator=positive_int("min_df", 1),
            help="an analysis with fewer within-group degrees of freedom is no evidence",
        )
        window: int | None = param(
            4096,
            validator=attrs.validators.optional(positive_int("window", 2)),
            help="updates the relevance statistics cover; none: all since the last expansion",
        )
        min_samples: int = param(
            32,
            validator=positive_int("min_samples", 1),
            help="fewer recorded updates in the verdict's states: decline",
        )
        min_relevance: float = param(
            0.05,
            validator=in_closed("min_relevance", 0.0, 1.0),
            help="smallest relevance score for which an agent is added, in [0, 1]",
        )
        significance: float = param(
            0.001,
            validator=in_open_closed("significance", 0.0, 1.0),
            help="largest p-value for which an agent is added, in (0, 1]",
        )
        fallback: str = param(
            "first",
            validator=one_of("fallback", ("first", "decline")),
            choices=("first", "decline"),
            help="on a verdict with nothing observed since the last expansion: add the first "
            "other agent, or decline",
        )
        localise: bool = param(
            True,
            validator=attrs.validators.instance_of(bool),
            help="add the agent only in the verdict's states (false: everywhere)",
        )
        recheck: int = param(
            256,
            validator=positive_int("recheck", 1),
            help="updates between re-scoring a declined verdict",
        )

    def __init__(
        self,
        agent: int,
        sizes: Sequence[int],
        *,
        signal: Signal = "reward",
        control_time: bool = True,
        min_df: int = 30,
        window: int | None = 4096,
        min_samples: int = 32,
        min_relevance: float = 0.05,
        significance: float = 0.001,
        fallback: Fallback = "first",
        localise: bool = True,
        recheck: int = 256,
    ) -> None:
        super().__init__(agent, sizes)
        if signal not in ("reward", "td"):
            raise ValueError(f"signal must be 'reward' or 'td', got {signal!r}")
        positive_int("min_samples", 1)(None, None, min_samples)
        in_closed("min_relevance", 0.0, 1.0)(None, None, min_relevance)
        in_open_closed("significance", 0.0, 1.0)(None, None, significance)
        positive_int("recheck", 1)(None, None, recheck)
        if fallback not in ("first", "decline"):
            raise ValueError(f"fallback must be 'first' or 'decline', got {fallback!r}")
        if not isinstance(localise, bool):
            raise TypeError(f"localise must be a bool, got {localise!r}")
        self.relevance = RelevanceMeasure(
            self.agent, self.sizes, window=window, control_time=control_time, min_df=min_df
        )
        self.signal: Signal = signal
        self.min_samples = min_samples
        self.min_relevance = float(min_relevance)
        self.significance = float(significance)
        self.fallback: Fallback = fallback
        self.localise = localise
        self.recheck = recheck
        self.decisions: deque[dict[str, Any]] = deque(maxlen=100)
        self._declined_at = -1
        self._why: dict[str, Any] = {}

    # -- per-step hook -------------------------------------------------------------------------

    def observe(self, joint: JointState, stats: UpdateStats) -> None:
        if self.signal == "reward":
            if stats.action < 0:
                raise TypeError(
                    "AgentwiseFocus(signal='reward') needs the reward, action and step of each "
                    "update in its UpdateStats (fields 'reward', 'action', 'step'); the learner "
                    f"did not report them (action=-1): {stats!r}. Use a learner that reports "
                    "them, such as QLambda, or signal='td'"
                )
            value = stats.reward
        else:
            value = stats.td_error
        self.relevance.add(
            self.key(joint),
            joint,
            value,
            action=stats.action,
            step=stats.step,
        )

    # -- expansion -----------------------------------------------------------------------------

    def agents_seen(self, state: int) -> tuple[int, ...]:
        """Other agents seen in own local ``state``."""
        return self.map.sees(state)

    def scores(self, states: Sequence[int] | None = None) -> dict[int, Relevance]:
        """Current relevance of every other agent over own local ``states`` (``None``: all)."""
        return self.relevance.scores(states)

    def propose(self, verdict: Verdict) -> FocusMap | None:
        n_own = self.sizes[self.agent]
        if self.localise and verdict.states is not None:
            states = sorted(verdict_states(verdict.states, n_own))
            if not states:
                return None
        else:
            states = list(range(n_own))
        seen = self.map.seen
        candidates = [j for j in self.others() if any(j not in seen[s] for s in states)]
        if not candidates:
            return None
        rel = self.relevance
        target = None if len(states) == n_own else states
        if rel.count == 0:
            if self.fallback == "decline":
                return None
            self._why = {"choice": "fallback"}
            return self.map.with_seen(target, (candidates[0],))
        if rel.n_samples(target) < self.min_samples:
            return None
        if self._declined_at >= 0 and rel.count - self._declined_at < self.recheck:
            return None
        scores = rel.scores(target)
        order = sorted(candidates, key=lambda j: (-scores[j].overall.epsilon2, j))
        choice: int | None = None
        outcome = "declined"
        for j in order:
            sc = scores[j]
            if not sc.evidence:
                outcome = "waiting"
                break
            if sc.score >= self.min_relevance and sc.p_value <= self.significance:
                choice, outcome = j, "relevance"
                break
        self.decisions.append(
            {
                "step": verdict.step,
                "states": "all" if target is None else states,
                "choice": outcome,
                "agent": order[0] if choice is None else choice,
                "scores": {j: scores[j].to_dict() for j in candidates},
            }
        )
        if choice is None:
            self._declined_at = rel.count
            return None
        self._why = {"choice": "relevance", "relevance": scores[choice].to_dict()}
        return self.map.with_seen(target, (choice,))

    def expand(self, verdict: Verdict) -> AgentwiseRefinement | None:
        new = self.propose(verdict)
        if new is None or new == self.map:
            return None
        refinement = AgentwiseRefinement(self.map, new, self._why)
        self._set_map(new)
        self.relevance.reset()
        self._declined_at = -1
        return refinement

    @property
    def exhausted(self) -> bool:
        full = len(self.sizes) - 1
        return all(len(c) == full for c in self.map.seen)

    def state_dict(self) -> dict[str, Any]:
        """The map, the relevance statistics (with their ``window``, ``control_time`` and
        ``min_df``), the pending decline and the recent decisions, as plain data."""
        out = super().state_dict()
        out["relevance"] = self.relevance.state_dict()
        out["declined_at"] = self._declined_at
        out["why"] = dict(self._why)
        # the scores of a decision are keyed by agent: [agent, score] pairs in plain data
        out["decisions"] = [
            {**d, "scores": [[j, v] for j, v in d["scores"].items()]} for d in self.decisions
        ]
        return out

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        keys = ("seen", "relevance", "declined_at", "why", "decisions")
        st = fields(state, "AgentwiseFocus", keys)
        super().load_state_dict({"seen": st["seen"]})
        self.relevance.load_state_dict(st["relevance"])
        self._declined_at = as_int(st["declined_at"], "declined_at", -1)
        if not isinstance(st["why"], dict):
            raise TypeError("why must be an object")
        self._why = dict(st["why"])
        decisions: deque[dict[str, Any]] = deque(maxlen=100)
        for i, d in enumerate(as_list(st["decisions"], "decisions", max_length=100)):
            dec = fields(d, f"decision {i}", ("step", "states", "choice", "agent", "scores"))
            scores = {}
            for pair in as_list(dec["scores"], f"decision {i} scores"):
                j, score = as_list(pair, f"decision {i} scores", 2)
                scores[as_int(j, f"decision {i} agent")] = score
            decisions.append({**dec, "scores": scores})
        self.decisions = decisions

    def describe(self) -> dict[str, object]:
        out = super().describe()
        sets: dict[str, int] = {}
        for c in self.map.seen:
            name = ",".join(str(j) for j in c) or "-"
            sets[name] = sets.get(name, 0) + 1
        out["agent_sets"] = sets
        return out
