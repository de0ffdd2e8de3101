"""Running trials of a multi-agent environment with a list of agents.

:func:`run_trials` runs the learning trials of one run and, optionally, one greedy evaluation
trial. Per trial it records the steps, each agent's return (the sum of its rewards) and whether
it reached its goal, and the collisions where the environment reports them
(:meth:`asf.envs.MultiAgentEnv.trial_info`). Callbacks (:class:`Callback`) hear of every trial's
end and every expansion as it happens; :class:`CSVLogger` is one.
"""

from __future__ import annotations

import csv
import logging
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any

import attrs
import numpy as np

from asf._validate import positive_int
from asf.agent import Agent, ExpansionEvent
from asf.envs.base import MultiAgentEnv
from asf.rng import UniformStream
from asf.strategies.base import JointState

__all__ = ["CSVLogger", "Callback", "RunResult", "TrialRecord", "run_trials"]

log = logging.getLogger("asf")


@attrs.frozen
class TrialRecord:
    """What one trial produced.

    Attributes
    ----------
    trial : int
        Trial number, from 1; the greedy evaluation trial is ``n_trials + 1``.
    steps : int
        Steps until every agent finished, or the step cap.
    returns : list[float]
        Per agent, the sum of its rewards in the trial.
    reached : list[bool]
        Per agent, whether it reached its goal (an agent the environment stopped otherwise, or
        one still going at the cap, did not).
    collisions : int or None
        Steps at which agents collided, if the environment reports it
        (``trial_info()["collisions"]``).
    learning : bool
        ``False`` for the greedy evaluation trial (ε = 0, learning off).
    q_entries : list[int]
        Q-table entries of each agent at the end of the trial.
    """

    trial: int
    steps: int
    returns: list[float]
    reached: list[bool]
    collisions: int | None
    learning: bool
    q_entries: list[int]

    @property
    def success(self) -> bool:
        """Every agent reached its goal."""
        return all(self.reached)


@attrs.frozen
class RunResult:
    """What one run of trials produced.

    Attributes
    ----------
    steps_per_trial : list[int]
        Steps until every agent finished (or the cap), per learning trial.
    expansions : list[ExpansionEvent]
        Every expansion, in the order they happened.
    q_entries : list[int]
        Q-table entries held by each agent at the end.
    greedy_steps : int or None
        Steps of the final greedy trial (ε = 0, no learning) if every agent reached its goal in
        it within ``greedy_cap``; ``None`` otherwise or if no greedy trial was asked for.
    returns_per_trial : list[list[float]]
        ``[trial][agent]``: each agent's return in each learning trial.
    reached_per_trial : list[list[bool]]
        ``[trial][agent]``: whether each agent reached its goal in each learning trial.
    collisions_per_trial : list[int] or None
        Collisions per learning trial, ``None`` if the environment does not report them.
    greedy : TrialRecord or None
        The greedy evaluation trial, if one was run.
    """

    steps_per_trial: list[int]
    expansions: list[ExpansionEvent]
    q_entries: list[int]
    greedy_steps: int | None = None
    returns_per_trial: list[list[float]] = attrs.field(factory=list)
    reached_per_trial: list[list[bool]] = attrs.field(factory=list)
    collisions_per_trial: list[int] | None = None
    greedy: TrialRecord | None = None


class Callback:
    """Hooks into a run; subclass and override what you need (every hook does nothing here).

    Examples
    --------
    >>> import numpy as np
    >>> from asf.envs import paper_world
    >>> from asf.experiments import make_agents
    >>> class Count(Callback):
    ...     def __init__(self): self.trials = 0
    ...     def on_trial_end(self, record): self.trials += 1
    >>> env, count = paper_world("a"), Count()
    >>> _ = run_trials(env, make_agents(env, "single"), 3, np.random.default_rng(0),
    ...                callbacks=[count])
    >>> count.trials
    3
    """

    def on_run_start(self, env: MultiAgentEnv, agents: Sequence[Agent]) -> None:
        """Before the first trial."""

    def on_trial_end(self, record: TrialRecord) -> None:
        """After every trial, the greedy evaluation trial included (``record.learning``)."""

    def on_expansion(self, event: ExpansionEvent) -> None:
        """Right after an agent's focus expanded (or contracted: ``event.kind``)."""

    def on_run_end(self, result: RunResult | None) -> None:
        """After the last trial (also reached when the run fails: then ``result`` is None)."""


class CSVLogger(Callback):
    """Writes one CSV row per trial: trial, learning, steps, per-agent returns and goals,
    collisions, per-agent Q entries, expansions so far.

    Parameters
    ----------
    path : path-like
        The file (replaced at the start of the run; rows are flushed as they are written, so
        the file can be watched while the run goes on).

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> from asf.envs import paper_world
    >>> from asf.experiments import make_agents
    >>> env = paper_world("b")
    >>> with tempfile.TemporaryDirectory() as d:
    ...     path = pathlib.Path(d) / "log.csv"
    ...     _ = run_trials(env, make_agents(env, "asf"), 2, np.random.default_rng(0),
    ...                    callbacks=[CSVLogger(path)])
    ...     path.read_text().splitlines()[0]
    'trial,learning,steps,return_0,return_1,reached_0,reached_1,collisions,q_entries_0,q_entries_1,expansions'
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._file: IO[str] | None = None
        self._writer: Any = None
        self._expansions = 0

    def on_run_start(self, env: MultiAgentEnv, agents: Sequence[Agent]) -> None:
        n = env.n_agents
        self._file = open(self.path, "w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        self._expansions = 0
        self._writer.writerow(
            [
                "trial",
                "learning",
                "steps",
                *(f"return_{i}" for i in range(n)),
                *(f"reached_{i}" for i in range(n)),
                "collisions",
                *(f"q_entries_{i}" for i in range(n)),
                "expansions",
            ]
        )

    def on_expansion(self, event: ExpansionEvent) -> None:
        self._expansions += 1

    def on_trial_end(self, record: TrialRecord) -> None:
        if self._writer is None or self._file is None:
            return
        self._writer.writerow(
            [
                record.trial,
                int(record.learning),
                record.steps,
                *(repr(r) for r in record.returns),
                *(int(r) for r in record.reached),
                "" if record.collisions is None else record.collisions,
                *record.q_entries,
                self._expansions,
            ]
        )
        self._file.flush()

    def on_run_end(self, result: RunResult | None) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
            self._writer = None


def run_trials(
    env: MultiAgentEnv,
    agents: Sequence[Agent],
    n_trials: int,
    rng: np.random.Generator,
    *,
    max_steps: int = 1000,
    greedy_cap: int | None = None,
    callbacks: Sequence[Callback] = (),
) -> RunResult:
    """Run ``n_trials`` learning trials, then optionally one greedy trial.

    Parameters
    ----------
    env : MultiAgentEnv
        The environment; ``agents[i]`` acts for its agent ``i``.
    agents : sequence of Agent
        One per agent of ``env``, in order.
    n_trials : int
        Number of learning trials (>= 1).
    rng : numpy.random.Generator
        The run's only source of randomness.
    max_steps : int, default 1000
        Step cap of a trial (truncation: no terminal update, traces reset at the next trial).
    greedy_cap : int, optional
        If given, run one more trial with ε = 0 and learning off, capped at this many steps, and
        report it in :attr:`~asf.experiments.RunResult.greedy`; ``greedy_steps`` is its length
        if every agent reached its goal (an episode that ends otherwise is a failure).
    callbacks : sequence of Callback
        Told of the run's start, every trial's end, every expansion and the run's end. They
        observe only: a run with callbacks is the same run.

    Returns
    -------
    RunResult

    Examples
    --------
    >>> import numpy as np
    >>> from asf.envs import paper_world
    >>> from asf.experiments import make_agents
    >>> env = paper_world("a")
    >>> res = run_trials(env, make_agents(env, "single"), 5, np.random.default_rng(0))
    >>> len(res.steps_per_trial), res.q_entries, len(res.returns_per_trial[0])
    (5, [125, 125], 2)
    """
    positive_int("n_trials")(None, None, n_trials)
    positive_int("max_steps")(None, None, max_steps)
    if greedy_cap is not None:
        positive_int("greedy_cap")(None, None, greedy_cap)
    if len(agents) != env.n_agents:
        raise ValueError(f"the environment has {env.n_agents} agents, got {len(agents)} agents")
    for i, ag in enumerate(agents):
        if ag.index != i:
            raise ValueError(f"agents[{i}] has index {ag.index}; agents must be in index order")
    callbacks = list(callbacks)
    listeners = [cb.on_expansion for cb in callbacks]
    for ag in agents:
        ag.listeners.extend(listeners)
    result: RunResult | None = None
    try:
        for cb in callbacks:
            cb.on_run_start(env, agents)
        result = _run(env, agents, n_trials, rng, max_steps, greedy_cap, callbacks)
        return result
    finally:
        for ag in agents:
            for f in listeners:
                ag.listeners.remove(f)
        for cb in callbacks:
            cb.on_run_end(result)


def _run(
    env: MultiAgentEnv,
    agents: Sequence[Agent],
    n_trials: int,
    rng: np.random.Generator,
    max_steps: int,
    greedy_cap: int | None,
    callbacks: Sequence[Callback],
) -> RunResult:
    stream = UniformStream(rng)
    steps_per_trial = []
    returns = []
    reached = []
    collisions: list[int] | None = []
    for trial in range(1, n_trials + 1):
        rec = _trial(env, agents, trial, rng, stream, max_steps, True)
        steps_per_trial.append(rec.steps)
        returns.append(rec.returns)
        reached.append(rec.reached)
        if rec.collisions is None:
            collisions = None
        elif collisions is not None:
            collisions.append(rec.collisions)
        for cb in callbacks:
            cb.on_trial_end(rec)
    greedy: TrialRecord | None = None
    if greedy_cap is not None:
        greedy = _trial(env, agents, n_trials + 1, rng, stream, greedy_cap, False)
        for cb in callbacks:
            cb.on_trial_end(greedy)
    expansions = sorted(
        (e for ag in agents for e in ag.expansions), key=lambda e: (e.trial, e.step, e.agent)
    )
    return RunResult(
        steps_per_trial=steps_per_trial,
        expansions=expansions,
        q_entries=[ag.learner.table.n_entries for ag in agents],
        greedy_steps=greedy.steps if greedy is not None and greedy.success else None,
        returns_per_trial=returns,
        reached_per_trial=reached,
        collisions_per_trial=collisions,
        greedy=greedy,
    )


def _trial(
    env: MultiAgentEnv,
    agents: Sequence[Agent],
    trial: int,
    rng: np.random.Generator,
    stream: UniformStream,
    cap: int,
    learn: bool,
    on_step: Callable[[JointState, Sequence[float], Sequence[int]], None] | None = None,
) -> TrialRecord:
    """One trial; ``on_step(joint, rewards, active)``, if given, sees every step's outcome and
    the agents that acted in it (a replay records the trial through it)."""
    joint = env.reset(rng)
    if on_step is not None:
        on_step(joint, (), ())
    actions = [ag.start_trial(trial, joint, stream, learn) for ag in agents]
    n = len(agents)
    active = list(range(n))
    returns = [0.0] * n
    reached = [False] * n
    steps = 0
    while steps < cap:
        joint, rewards, arrived = env.step(actions)
        if on_step is not None:
            on_step(joint, rewards, active)
        steps += 1
        still = []
        finished = env.finished
        for i in active:
            r = rewards[i]
            returns[i] += r
            here = arrived[i]
            if finished[i] and not here:
                # Finished without arriving: the environment truncated this agent. Like the
                # trial cap, no terminal update; the agent just stops.
                actions[i] = 0
                continue
            a = agents[i].observe(r, joint, here, stream)
            if a >= 0:
                actions[i] = a
                still.append(i)
            else:  # observe returns -1 exactly when the agent arrived
                actions[i] = 0
                reached[i] = True
        if not still:
            break
        active = still
    info = env.trial_info()
    hits = info.get("collisions")
    return TrialRecord(
        trial,
        steps,
        returns,
        reached,
        None if hits is None else int(hits),
        learn,
        [ag.learner.table.n_entries for ag in agents],
    )
