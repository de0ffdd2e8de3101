"""run_trials: what a run records (steps, returns, goals, collisions, the greedy trial), truncation,
callbacks and the CSV logger."""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from asf.agent import Agent, ExpansionEvent
from asf.envs import GridWorld, paper_world
from asf.envs.base import MultiAgentEnv, StepResult
from asf.experiments import (
    Callback,
    CSVLogger,
    RunResult,
    TrialRecord,
    make_agents,
    run_trials,
)


class TruncatingWorld(GridWorld):
    """World (a), where agent 1 is finished (not arrived) after 3 steps of every trial."""

    def __init__(self) -> None:
        super().__init__(paper_world("a").layout)
        self.t = 0

    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        self.t = 0
        return super().reset(rng)

    def step(self, actions: Sequence[int]) -> StepResult:
        joint, rewards, arrived = super().step(actions)
        self.t += 1
        if self.t == 3 and not self._finished[1]:
            self._finished[1] = True
        return joint, rewards, arrived


def test_a_truncated_agent_stops_without_learning_from_later_steps() -> None:
    env = TruncatingWorld()
    agents = make_agents(env, "single")
    res = run_trials(env, agents, 5, np.random.default_rng(0))
    # agent 1 learns from its first 2 transitions of every trial; the 3rd ends it (truncation:
    # no update, as at the trial cap)
    assert agents[1].agent_steps == 5 * 2
    assert agents[0].agent_steps == sum(res.steps_per_trial)
    # a truncated agent did not reach its goal (world (a) needs more than 3 steps for agent 1)
    assert [r[1] for r in res.reached_per_trial] == [False] * 5


# -- what a run records, checked against a logging wrapper ----------------------------------------


class Logged(MultiAgentEnv):
    """Wraps an environment and logs, per trial (reset), every reward each agent received while
    it was still going, and the steps at which an agent got ``collision_reward``."""

    def __init__(self, inner: MultiAgentEnv, collision_reward: float | None = None) -> None:
        self.inner = inner
        self.n_agents = inner.n_agents
        self.n_actions = inner.n_actions
        self.state_sizes = inner.state_sizes
        self.collision_reward = collision_reward
        self.rewards: list[list[list[float]]] = []  # [trial][agent] -> rewards
        self.arrivals: list[list[bool]] = []
        self.collision_steps: list[int] = []

    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        self.rewards.append([[] for _ in range(self.n_agents)])
        self.arrivals.append([False] * self.n_agents)
        self.collision_steps.append(0)
        return self.inner.reset(rng)

    def step(self, actions: Sequence[int]) -> StepResult:
        going = [not f for f in self.inner.finished]
        joint, rewards, arrived = self.inner.step(actions)
        for i in range(self.n_agents):
            if going[i]:
                self.rewards[-1][i].append(rewards[i])
                self.arrivals[-1][i] |= arrived[i]
        if any(g and r == self.collision_reward for g, r in zip(going, rewards, strict=True)):
            self.collision_steps[-1] += 1
        return joint, rewards, arrived

    @property
    def finished(self) -> Sequence[bool]:
        return self.inner.finished


class Reporting(Logged):
    """A :class:`Logged` that passes the inner environment's trial info on."""

    def trial_info(self) -> Mapping[str, float]:
        return self.inner.trial_info()


def test_returns_goals_and_collisions_are_what_the_agents_got() -> None:
    grid = paper_world("b")
    env = Reporting(grid, grid.collision_reward)
    agents = make_agents(env, "asf", {"w": 64})
    n = 12
    res = run_trials(env, agents, n, np.random.default_rng(3), max_steps=300, greedy_cap=50)
    assert len(env.rewards) == n + 1  # the greedy trial too
    sums = [[float(sum(r)) for r in trial] for trial in env.rewards]
    assert res.returns_per_trial == sums[:n]
    assert res.reached_per_trial == env.arrivals[:n]
    assert res.collisions_per_trial == env.collision_steps[:n]
    assert res.steps_per_trial == [max(len(r) for r in trial) for trial in env.rewards[:n]]
    # not trivially zero: the run had collisions and a goal reached
    assert sum(env.collision_steps) > 0 and any(any(t) for t in env.arrivals)
    assert all(isinstance(v, float) for row in res.returns_per_trial for v in row)
    g = res.greedy
    assert g is not None and not g.learning and g.trial == n + 1
    assert g.returns == sums[n] and g.reached == env.arrivals[n]
    assert g.collisions == env.collision_steps[n]
    assert g.success == all(env.arrivals[n])
    assert res.greedy_steps == (g.steps if g.success else None)


def test_an_environment_without_trial_info_records_no_collisions() -> None:
    grid = paper_world("b")
    env = Logged(grid, grid.collision_reward)  # the default trial_info: nothing
    res = run_trials(env, make_agents(env, "single"), 4, np.random.default_rng(0), greedy_cap=20)
    assert res.collisions_per_trial is None
    assert res.greedy is not None and res.greedy.collisions is None
    assert sum(env.collision_steps) > 0  # collisions happened; they just were not reported
    assert len(res.returns_per_trial) == len(res.reached_per_trial) == 4


def test_a_grid_world_reports_its_collisions() -> None:
    env = paper_world("b")
    res = run_trials(env, make_agents(env, "single"), 6, np.random.default_rng(0))
    assert res.collisions_per_trial is not None and len(res.collisions_per_trial) == 6
    assert sum(res.collisions_per_trial) > 0
    assert res.greedy is None and res.greedy_steps is None  # no greedy trial asked for


class GreedyTruncation(GridWorld):
    """World (a); in trial ``at`` (counting resets), agent 1 is stopped after 3 steps."""

    def __init__(self, at: int) -> None:
        super().__init__(paper_world("a").layout)
        self.at = at
        self.resets = 0
        self.t = 0

    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        self.resets += 1
        self.t = 0
        return super().reset(rng)

    def step(self, actions: Sequence[int]) -> StepResult:
        joint, rewards, arrived = super().step(actions)
        self.t += 1
        if self.resets == self.at and self.t == 3 and not self._finished[1]:
            self._finished[1] = True
        return joint, rewards, arrived


def test_a_greedy_trial_that_ends_without_every_agent_arriving_is_a_failure() -> None:
    n = 30
    plain_env = paper_world("a")
    plain = run_trials(
        plain_env, make_agents(plain_env, "single"), n, np.random.default_rng(0), greedy_cap=100
    )
    assert plain.greedy is not None and plain.greedy.success and plain.greedy_steps == 6
    env = GreedyTruncation(at=n + 1)
    res = run_trials(env, make_agents(env, "single"), n, np.random.default_rng(0), greedy_cap=100)
    # the learning trials are the same run; only the greedy trial is cut short for agent 1
    assert res.steps_per_trial == plain.steps_per_trial
    assert res.returns_per_trial == plain.returns_per_trial
    g = res.greedy
    assert g is not None
    assert g.reached == [True, False]
    assert g.success is False
    assert res.greedy_steps is None  # was reported as a success before
    assert g.steps == plain.greedy.steps  # agent 0 still finished, at its own pace


# -- a fixed-length episode environment: steps say nothing, returns do ---------------------------


class FixedLength(MultiAgentEnv):
    """Every episode lasts ``length`` steps; an agent's state is the step; action 1 pays 1."""

    def __init__(self, n_agents: int = 2, length: int = 15) -> None:
        self.n_agents = n_agents
        self.n_actions = (2,) * n_agents
        self.state_sizes = (length,) * n_agents
        self.length = length
        self.t = 0

    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        self.t = 0
        return (0,) * self.n_agents

    def step(self, actions: Sequence[int]) -> StepResult:
        rewards = [1.0 if a == 1 else 0.0 for a in actions]
        self.t += 1
        s = min(self.t, self.length - 1)
        return (s,) * self.n_agents, rewards, [False] * self.n_agents

    @property
    def finished(self) -> list[bool]:
        return [self.t >= self.length] * self.n_agents


def test_on_fixed_length_episodes_the_returns_show_the_learning() -> None:
    env = FixedLength()
    n = 30
    # optimistic initial values: every action gets tried, so the agents learn to take action 1
    agents = make_agents(env, "single", {"initial": 20.0})
    res = run_trials(env, agents, n, np.random.default_rng(1), greedy_cap=50)
    assert res.steps_per_trial == [15] * n
    assert res.reached_per_trial == [[False, False]] * n  # truncated, never arrived
    assert res.collisions_per_trial is None
    per_trial = [sum(r) for r in res.returns_per_trial]
    assert max(per_trial) <= 30 and min(per_trial) >= 0
    assert np.mean(per_trial[-10:]) > np.mean(per_trial[:3]) + 5
    g = res.greedy
    assert g is not None and g.steps == 15 and sum(g.returns) > per_trial[0]
    assert not g.success and res.greedy_steps is None  # an episode that ends otherwise fails


# -- callbacks -----------------------------------------------------------------------------------


class Recorder(Callback):
    """Keeps every hook call in order."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, Any]] = []
        self.trials_ended = 0
        self.expansion_trials_ended: list[int] = []

    def on_run_start(self, env: MultiAgentEnv, agents: Sequence[Agent]) -> None:
        self.calls.append(("start", (env, list(agents))))

    def on_trial_end(self, record: TrialRecord) -> None:
        self.trials_ended += 1
        self.calls.append(("trial", record))

    def on_expansion(self, event: ExpansionEvent) -> None:
        self.expansion_trials_ended.append(self.trials_ended)
        self.calls.append(("expansion", event))

    def on_run_end(self, result: RunResult | None) -> None:
        self.calls.append(("end", result))

    def of(self, kind: str) -> list[Any]:
        return [x for k, x in self.calls if k == kind]


def _tables(agents: Sequence[Agent]) -> list[np.ndarray[Any, Any]]:
    return [ag.learner.table.to_numpy() for ag in agents]


@pytest.mark.parametrize("method", ["asf", "asf-contract"])
def test_callbacks_hear_every_trial_and_expansion_as_it_happens(method: str) -> None:
    env = paper_world("b")
    n = 30
    agents = make_agents(env, method, {"w": 64})
    rec = Recorder()
    rng = np.random.default_rng(2)
    res = run_trials(env, agents, n, rng, greedy_cap=40, callbacks=[rec])

    assert rec.calls[0] == ("start", (env, agents))
    assert rec.calls[-1][0] == "end" and rec.calls[-1][1] is res
    assert len(rec.of("start")) == len(rec.of("end")) == 1

    trials = rec.of("trial")
    assert [t.trial for t in trials] == list(range(1, n + 2))  # the greedy trial is n + 1
    assert [t.learning for t in trials] == [True] * n + [False]
    assert [t.steps for t in trials[:n]] == res.steps_per_trial
    assert [t.returns for t in trials[:n]] == res.returns_per_trial
    assert [t.reached for t in trials[:n]] == res.reached_per_trial
    assert [t.collisions for t in trials[:n]] == res.collisions_per_trial
    assert trials[-1] is res.greedy
    assert trials[n - 1].q_entries == res.q_entries

    events = rec.of("expansion")
    assert len(events) >= 2
    assert len(events) == len(res.expansions)
    assert all(a is b for a, b in zip(events, res.expansions, strict=True))  # same, in order
    # each one heard during its own trial: after trial - 1 trials had ended
    assert rec.expansion_trials_ended == [e.trial - 1 for e in events]
    if method == "asf-contract":
        assert {e.kind for e in events} == {"expand", "contract"}

    # the same run without callbacks is bit-identical
    agents2 = make_agents(env, method, {"w": 64})
    rng2 = np.random.default_rng(2)
    res2 = run_trials(env, agents2, n, rng2, greedy_cap=40)
    assert res2 == res
    assert rng2.bit_generator.state == rng.bit_generator.state
    for a, b in zip(_tables(agents), _tables(agents2), strict=True):
        np.testing.assert_array_equal(a, b)

    # listeners are gone after the run: reusing the agents tells the old callback nothing
    assert all(ag.listeners == [] for ag in agents)
    before = len(rec.calls)
    again = Recorder()
    run_trials(env, agents, 5, np.random.default_rng(9), callbacks=[again])
    assert len(rec.calls) == before
    assert len(again.of("trial")) == 5
    assert all(ag.listeners == [] for ag in agents)


class Boom(Callback):
    def __init__(self, at: int) -> None:
        self.at = at

    def on_trial_end(self, record: TrialRecord) -> None:
        if record.trial == self.at:
            raise RuntimeError("boom")


def test_on_run_end_is_called_when_the_run_fails() -> None:
    env = paper_world("b")
    agents = make_agents(env, "asf", {"w": 64})
    rec = Recorder()
    with pytest.raises(RuntimeError, match="boom"):
        run_trials(env, agents, 10, np.random.default_rng(0), callbacks=[rec, Boom(3)])
    assert rec.calls[-1] == ("end", None)
    assert len(rec.of("trial")) == 3
    assert all(ag.listeners == [] for ag in agents)


def test_bad_arguments_fail_before_any_callback() -> None:
    env = paper_world("a")
    rec = Recorder()
    with pytest.raises(ValueError, match="agents"):
        run_trials(
            env, make_agents(env, "single")[:1], 2, np.random.default_rng(0), callbacks=[rec]
        )
    assert rec.calls == []


# -- the CSV logger ------------------------------------------------------------------------------


def _read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        assert reader.fieldnames is not None
        return list(reader.fieldnames), rows


def test_the_csv_logger_writes_one_row_per_trial_with_the_run_s_values(tmp_path: Path) -> None:
    env = paper_world("b")
    n = 25
    path = tmp_path / "log.csv"
    path.write_text("old content\n", encoding="utf-8")  # replaced
    res = run_trials(
        env,
        make_agents(env, "asf", {"w": 64}),
        n,
        np.random.default_rng(2),
        greedy_cap=40,
        callbacks=[CSVLogger(path)],
    )
    header, rows = _read_csv(path)
    assert header == [
        "trial",
        "learning",
        "steps",
        "return_0",
        "return_1",
        "reached_0",
        "reached_1",
        "collisions",
        "q_entries_0",
        "q_entries_1",
        "expansions",
    ]
    assert len(rows) == n + 1
    assert res.greedy is not None and res.collisions_per_trial is not None
    assert res.expansions
    for t, row in enumerate(rows):
        greedy = t == n
        assert int(row["trial"]) == t + 1
        assert row["learning"] == ("0" if greedy else "1")
        steps = res.greedy.steps if greedy else res.steps_per_trial[t]
        returns = res.greedy.returns if greedy else res.returns_per_trial[t]
        reached = res.greedy.reached if greedy else res.reached_per_trial[t]
        hits = res.greedy.collisions if greedy else res.collisions_per_trial[t]
        assert int(row["steps"]) == steps
        assert [float(row[f"return_{i}"]) for i in range(2)] == returns  # exact (repr)
        assert [row[f"reached_{i}"] == "1" for i in range(2)] == reached
        assert int(row["collisions"]) == hits
        assert int(row["expansions"]) == sum(e.trial <= t + 1 for e in res.expansions)
    assert [int(rows[-1][f"q_entries_{i}"]) for i in range(2)] == res.q_entries


def test_the_csv_logger_leaves_collisions_empty_when_not_reported(tmp_path: Path) -> None:
    env = FixedLength(n_agents=3)
    path = tmp_path / "log.csv"
    res = run_trials(
        env, make_agents(env, "single"), 3, np.random.default_rng(0), callbacks=[CSVLogger(path)]
    )
    header, rows = _read_csv(path)
    assert [h for h in header if h.startswith("return_")] == ["return_0", "return_1", "return_2"]
    assert [r["collisions"] for r in rows] == ["", "", ""]
    assert [[float(r[f"return_{i}"]) for i in range(3)] for r in rows] == res.returns_per_trial
