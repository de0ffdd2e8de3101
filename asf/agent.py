"""One learning agent: learner + focus + detector + exploration, wired together."""

from __future__ import annotations

import numbers
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import attrs

from asf.detectors.base import ConvergenceDetector
from asf.exploration import EpsilonGreedy, greedy_action
from asf.learners.base import TabularLearner
from asf.qtable import QTable
from asf.rng import UniformStream
from asf.stats import Verdict
from asf.strategies.base import JointState, StateFocus

__all__ = ["Agent", "ExpansionEvent"]


@attrs.frozen
class ExpansionEvent:
    """A focus expansion that took place.

    Attributes
    ----------
    agent : int
        Index of the agent.
    trial : int
        Trial (from 1) during which it happened.
    step : int
        Step within that trial (from 1).
    agent_step : int
        Learning steps of this agent since the start of the run.
    n_keys_before : int
        Size of the key space before the expansion.
    n_keys_after : int
        Size of the key space after it.
    added : dict
        What the strategy added (its refinement's ``describe()``); for a contraction, what it
        dropped.
    reason : str
        The detector's account.
    kind : {"expand", "contract"}
        An expansion, or a contraction (which takes place between trials: ``step`` is 0).
    """

    agent: int
    trial: int
    step: int
    agent_step: int
    n_keys_before: int
    n_keys_after: int
    added: dict[str, Any] = attrs.field(factory=dict)
    reason: str = ""
    kind: str = "expand"

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form for results files."""
        return attrs.asdict(self)


@attrs.define(eq=False)
class Agent:
    """One agent of a multi-agent run.

    Each learning step: the focus maps the new joint state to a key, exploration picks the next
    action on that key's values, the learner updates and reports :class:`~asf.stats.UpdateStats`,
    the detector judges them, and on a verdict the focus may expand; the learner's table is then
    refined (values preserved, eq. 3.3) and the detector reset.

    Parameters
    ----------
    index : int
        The agent's index in the environment.
    learner : TabularLearner
        Built over ``focus.n_keys`` keys.
    focus : StateFocus
    detector : ConvergenceDetector
    exploration : EpsilonGreedy
        Or any object with ``select(values, stream)`` and ``start_trial(trial)``.

    Raises
    ------
    TypeError
        If ``index`` is not an integer or a part is not of its interface (the focus a
        :class:`~asf.strategies.StateFocus`, the detector a
        :class:`~asf.detectors.ConvergenceDetector`, the learner a
        :class:`~asf.learners.TabularLearner`).
    ValueError
        If ``index`` is negative or the parts do not fit together (key counts, contraction).
    """

    index: int
    learner: TabularLearner
    focus: StateFocus
    detector: ConvergenceDetector
    exploration: EpsilonGreedy = attrs.field(factory=EpsilonGreedy)
    expansions: list[ExpansionEvent] = attrs.field(init=False, factory=list)
    #: Called with every :class:`ExpansionEvent` as it happens (the runner's callbacks).
    listeners: list[Callable[[ExpansionEvent], None]] = attrs.field(
        init=False, factory=list, repr=False
    )
    agent_steps: int = attrs.field(init=False, default=0)
    trial: int = attrs.field(init=False, default=0)
    step: int = attrs.field(init=False, default=0)
    _key: int = attrs.field(init=False, default=0)
    _joint: JointState = attrs.field(init=False, default=())
    _action: int = attrs.field(init=False, default=0)
    _learn: bool = attrs.field(init=False, default=True)

    def __attrs_post_init__(self) -> None:
        index: object = self.index  # from the outside: any type at all
        if isinstance(index, bool) or not isinstance(index, numbers.Integral):
            raise TypeError(
                f"index must be an integer >= 0, got {index!r} ({type(index).__name__})"
            )
        if int(index) < 0:
            raise ValueError(f"index must be an integer >= 0, got {index!r}")
        for part, value, interface in (
            ("focus", self.focus, StateFocus),
            ("detector", self.detector, ConvergenceDetector),
            ("learner", self.learner, TabularLearner),
        ):
            if not isinstance(value, interface):
                raise TypeError(
                    f"{part} must be a {interface.__module__}.{interface.__name__} (a subclass "
                    f"instance), got {value!r} ({type(value).__name__})"
                )
        missing = [
            m for m in ("select", "start_trial") if not callable(getattr(self.exploration, m, None))
        ]
        if missing:
            raise TypeError(
                f"exploration must have methods select(values, stream) and start_trial(trial) "
                f"(like asf.EpsilonGreedy); {type(self.exploration).__name__} lacks "
                f"{', '.join(missing)}"
            )
        if self.learner.table.n_keys != self.focus.n_keys:
            raise ValueError(
                f"learner has {self.learner.table.n_keys} keys but the focus has "
                f"{self.focus.n_keys}"
            )
        if self.focus.contracts:
            if not getattr(self.learner, "count_visits", False):
                raise ValueError(
                    "a contracting focus needs visit counts: build the learner with "
                    "count_visits=True"
                )
            if type(self.learner.table).coarsen is QTable.coarsen:
                raise ValueError(
                    f"a contracting focus needs a table that can merge rows; "
                    f"{type(self.learner.table).__name__} cannot (use storage='dense')"
                )

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write this agent into the file ``path`` (:func:`asf.saving.save_agents`); read it back
        with :func:`asf.load_agent`. Save between trials.

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        from asf.saving import save_agents  # asf.saving imports this module

        return save_agents(path, [self])

    def start_trial(
        self, trial: int, joint: JointState, stream: UniformStream, learn: bool = True
    ) -> int:
        """Begin trial ``trial`` in joint state ``joint``; return the first action.

        With ``learn=False`` the agent acts greedily (ε = 0) and does not update.
        """
        self.trial = trial
        self.step = 0
        self._learn = learn
        if learn and self.focus.contracts and trial > 1:
            self._contract()
        self.learner.start_trial()
        if learn:
            self.exploration.start_trial(trial)
        key = self.focus.key(joint)
        self._key = key
        self._joint = joint
        values = self.learner.values(key)
        if learn:
            self._action = self.exploration.select(values, stream)[0]
        else:
            self._action = greedy_action(values, max(values), stream)
        return self._action

    def observe(
        self, reward: float, joint: JointState, finished: bool, stream: UniformStream
    ) -> int:
        """Learn from the last transition; return the next action (``-1`` once finished)."""
        self.step += 1
        if not self._learn:
            if finished:
                return -1
            values = self.learner.values(self.focus.key(joint))
            self._action = greedy_action(values, max(values), stream)
            return self._action
        self.agent_steps += 1
        learner = self.learner
        focus = self.focus
        if finished:
            stats = learner.update(self._key, self._action, reward, self._key, 0, False, True)
            if focus.observes:
                focus.observe(self._joint, stats)
            verdict = self.detector.observe(stats)
            if verdict is not None:
                self._expand(verdict, None)
            return -1
        key = focus.key(joint)
        action, greedy = self.exploration.select(learner.values(key), stream)
        stats = learner.update(self._key, self._action, reward, key, action, greedy, False)
        if focus.observes:
            focus.observe(self._joint, stats)
        verdict = self.detector.observe(stats)
        if verdict is not None:
            new_key = self._expand(verdict, joint)
            if new_key is not None:
                key = new_key
        self._key = key
        self._joint = joint
        self._action = action
        return action

    def _record(self, event: ExpansionEvent) -> None:
        self.expansions.append(event)
        for listener in self.listeners:
            listener(event)

    def _contract(self) -> None:
        learner = self.learner
        before = self.focus.n_keys
        refinement = self.focus.contraction(learner.table, getattr(learner, "visits", {}))
        if refinement is None:
            return
        learner.coarsen(refinement)
        self.detector.reset()
        self._record(
            ExpansionEvent(
                self.index,
                self.trial,
                0,
                self.agent_steps,
                before,
                self.focus.n_keys,
                {k: v for k, v in refinement.describe().items() if not k.startswith("n_keys")},
                "the extra components no longer change the greedy action there",
                "contract",
            )
        )

    def _expand(self, verdict: Verdict, joint: JointState | None) -> int | None:
        focus = self.focus
        if focus.exhausted:
            return None
        before = focus.n_keys
        refinement = focus.expand(verdict)
        if refinement is None:
            return None
        self.learner.refine(refinement)
        self.detector.reset()
        self._record(
            ExpansionEvent(
                self.index,
                self.trial,
                self.step,
                self.agent_steps,
                before,
                focus.n_keys,
                refinement.describe(),
                verdict.reason,
            )
        )
        # Values are preserved, so the action chosen on the old key is still valid on the new one.
        return focus.key(joint) if joint is not None else None
