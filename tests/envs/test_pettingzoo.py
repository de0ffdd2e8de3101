"""PettingZoo integration: the adapter, the grid world as a ParallelEnv, and the round trip."""

from __future__ import annotations

import importlib
import sys
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

from tests import extras

extras.need("gymnasium")
extras.need("pettingzoo")

from gymnasium.spaces import Box, Discrete, Space
from hypothesis import given
from hypothesis import strategies as st
from pettingzoo import ParallelEnv  # type: ignore[import-untyped]
from pettingzoo.test import parallel_api_test  # type: ignore[import-untyped]

from asf.envs import GridWorld, MultiAgentEnv, StepResult, paper_world
from asf.envs.pettingzoo import GridWorldParallelEnv, ParallelEnvAdapter
from asf.experiments import make_agents, run_trials
from tests import hyp


class CounterEnv(ParallelEnv):  # type: ignore[misc]
    """Agents "a" and "b" each count up by their action; terminated at ``limit``.

    The spaces are configurable, so bad spaces and non-zero ``start`` offsets can be tested; the
    observation is ``obs_start + count`` (or a float array with ``box_obs``).
    """

    metadata = {"name": "counter_v0"}  # noqa: RUF012

    def __init__(
        self,
        *,
        limit: int = 3,
        action_space: Space[Any] | None = None,
        obs_start: int = 0,
        box_obs: bool = False,
        late_agent: bool = False,
    ) -> None:
        self.possible_agents = ["a", "b"]
        self.agents: list[str] = []
        self.limit = limit
        self.obs_start = obs_start
        self.box_obs = box_obs
        self.late_agent = late_agent
        act = action_space if action_space is not None else Discrete(2)
        self._act = {a: act for a in self.possible_agents}
        obs: Space[Any] = (
            Box(0.0, float(limit), shape=(1,)) if box_obs else Discrete(limit + 1, start=obs_start)
        )
        self._obs = {a: obs for a in self.possible_agents}
        self.seeds: list[int | None] = []
        self.received: list[dict[str, Any]] = []

    def observation_space(self, agent: str) -> Space[Any]:
        return self._obs[agent]

    def action_space(self, agent: str) -> Space[Any]:
        return self._act[agent]

    def _ob(self, agent: str) -> Any:
        c = self.count[agent]
        return np.array([c], dtype=np.float32) if self.box_obs else self.obs_start + c

    def reset(self, seed: int | None = None, options: Any = None) -> Any:
        self.seeds.append(seed)
        self.agents = ["a"] if self.late_agent else list(self.possible_agents)
        self.count = dict.fromkeys(self.possible_agents, 0)
        return {a: self._ob(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> Any:
        self.received.append(dict(actions))
        obs: dict[str, Any] = {}
        rew: dict[str, float] = {}
        term: dict[str, bool] = {}
        trunc: dict[str, bool] = {}
        info: dict[str, Any] = {}
        for a in self.agents:
            self.count[a] = min(self.limit, self.count[a] + int(actions[a]))
            obs[a], rew[a] = self._ob(a), float(actions[a])
            term[a], trunc[a], info[a] = self.count[a] >= self.limit, False, {}
        self.agents = [a for a in self.agents if not term[a]]
        return obs, rew, term, trunc, info


class SeedDrawingGridWorld(MultiAgentEnv):
    """The grid world, drawing from the reset generator exactly as the adapter does."""

    def __init__(self, world: GridWorld) -> None:
        self.world = world
        self.n_agents, self.n_actions = world.n_agents, world.n_actions
        self.state_sizes = world.state_sizes

    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        assert rng is not None
        rng.integers(2**31)
        return self.world.reset()

    def step(self, actions: Sequence[int]) -> StepResult:
        return self.world.step(actions)

    @property
    def finished(self) -> list[bool]:
        return self.world.finished


# -- round trip ---------------------------------------------------------------------------------


@given(spec=hyp.layout_specs(), data=st.data())
def test_round_trip_gives_the_grid_worlds_trajectories(
    spec: hyp.LayoutSpec, data: st.DataObject
) -> None:
    direct = GridWorld(spec.text)
    adapted = ParallelEnvAdapter(GridWorldParallelEnv(GridWorld(spec.text)))
    assert (adapted.n_agents, adapted.n_actions, adapted.state_sizes) == (
        direct.n_agents,
        direct.n_actions,
        direct.state_sizes,
    )
    assert adapted.reset(np.random.default_rng(0)) == direct.reset()
    for actions in data.draw(hyp.action_sequences(spec.n_agents, max_size=80)):
        assert adapted.step(actions) == direct.step(actions)
        assert adapted.finished == direct.finished
        if direct.done:
            break


def test_run_trials_on_the_adapter_equals_the_grid_world_run() -> None:
    def run(env: MultiAgentEnv, seed: int) -> Any:
        return run_trials(env, make_agents(env, "single"), 8, np.random.default_rng(seed))

    adapted = ParallelEnvAdapter(GridWorldParallelEnv(paper_world("a")))
    first = run(adapted, 3)
    assert run(adapted, 3) == first  # deterministic for a seed
    # ... and exactly the grid world's run, given the one draw per reset that seeds PettingZoo.
    assert run(SeedDrawingGridWorld(paper_world("a")), 3) == first
    assert len(first.steps_per_trial) == 8


# -- GridWorldParallelEnv -----------------------------------------------------------------------


@pytest.mark.parametrize("max_cycles", [None, 7])
def test_grid_world_passes_the_parallel_api_test(max_cycles: int | None) -> None:
    env = GridWorldParallelEnv(paper_world("b"), max_cycles=max_cycles)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test reports problems as warnings too
        parallel_api_test(env, num_cycles=max_cycles or 1000)


@given(spec=hyp.layout_specs())
def test_any_layout_passes_the_parallel_api_test(spec: hyp.LayoutSpec) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(GridWorldParallelEnv(spec.text), num_cycles=200)


def test_grid_world_spaces_agents_and_terminations() -> None:
    env = GridWorldParallelEnv("0.a\n1.b")
    assert env.possible_agents == ["agent_0", "agent_1"]
    assert env.action_space("agent_1") == Discrete(5)
    assert env.observation_space("agent_0") == Discrete(6)
    obs, _ = env.reset()
    assert obs == {"agent_0": 0, "agent_1": 3}
    env.step({"agent_0": 0, "agent_1": 4})  # agent_1 stays
    obs, rew, term, trunc, _ = env.step({"agent_0": 0, "agent_1": 0})
    assert (obs, rew, term) == (
        {"agent_0": 2, "agent_1": 4},
        {"agent_0": 10.0, "agent_1": -1.0},
        {"agent_0": True, "agent_1": False},
    )
    assert trunc == {"agent_0": False, "agent_1": False}
    assert env.agents == ["agent_1"]
    obs, rew, term, _, _ = env.step({"agent_1": 0, "agent_0": 3})  # agent_0's is ignored
    assert (obs, rew, term, env.agents) == (
        {"agent_1": 5},
        {"agent_1": 10.0},
        {"agent_1": True},
        [],
    )
    assert env.state().tolist() == [2, 5]


def test_grid_world_truncates_at_max_cycles() -> None:
    env = GridWorldParallelEnv("0..a", max_cycles=2)
    env.reset()
    assert env.step({"agent_0": 4})[3] == {"agent_0": False}
    assert env.step({"agent_0": 4})[3] == {"agent_0": True}
    assert env.agents == []


def test_grid_world_rejects_bad_actions_and_arguments() -> None:
    env = GridWorldParallelEnv("0.a\n1.b", render_mode="ansi")
    env.reset()
    assert env.render() == "0.a\n1.b"
    with pytest.raises(ValueError, match=r"no action for live agent\(s\) \['agent_1'\]"):
        env.step({"agent_0": 0})
    with pytest.raises(ValueError, match=r"unknown agent.*'bob'"):
        env.step({"agent_0": 0, "agent_1": 0, "bob": 1})
    with pytest.raises(ValueError, match="render_mode must be None or one of 'ansi'"):
        GridWorldParallelEnv("0a", render_mode="window")
    with pytest.raises(ValueError, match="max_cycles must be an int >= 1"):
        GridWorldParallelEnv("0a", max_cycles=0)


# -- ParallelEnvAdapter -------------------------------------------------------------------------


def test_terminated_agents_arrive_and_truncated_ones_only_finish() -> None:
    env = ParallelEnvAdapter(GridWorldParallelEnv("0.a.\n1..b", max_cycles=2))
    assert env.reset(np.random.default_rng(1)) == (0, 4)
    assert env.step([0, 0]) == ((1, 5), [-1.0, -1.0], [False, False])
    # Step 2: agent 0 reaches its goal (terminated), agent 1 is cut off (truncated).
    assert env.step([0, 0]) == ((2, 6), [10.0, -1.0], [True, False])
    assert env.finished == [True, True] and env.done
    # Once everyone has finished, stepping changes nothing and does not call PettingZoo.
    assert env.step([0, 0]) == ((2, 6), [0.0, 0.0], [False, False])


def test_reset_seeds_pettingzoo_from_the_generator() -> None:
    inner = CounterEnv()
    env = ParallelEnvAdapter(inner)
    env.reset(np.random.default_rng(42))
    env.reset(np.random.default_rng(42))
    env.reset()
    expected = int(np.random.default_rng(42).integers(2**31))
    assert inner.seeds == [expected, expected, None]


def test_discrete_offsets_map_to_zero_based_actions_and_states() -> None:
    inner = CounterEnv(action_space=Discrete(3, start=-1), obs_start=10, limit=2)
    env = ParallelEnvAdapter(inner)
    assert env.n_actions == (3, 3) and env.state_sizes == (3, 3)
    assert env.reset() == (0, 0)
    assert env.step([2, 1]) == ((1, 0), [1.0, 0.0], [False, False])
    assert inner.received[-1] == {"a": 1, "b": 0}  # asf action a is PettingZoo's start + a
    assert env.step([2, 2]) == ((2, 1), [1.0, 1.0], [True, False])
    assert inner.received[-1] == {"a": 1, "b": 1}
    assert env.step([0, 2]) == ((2, 2), [0.0, 1.0], [False, True])
    assert inner.received[-1] == {"b": 1}  # finished agents send no action


def test_state_of_discretises_observations() -> None:
    env = ParallelEnvAdapter(
        CounterEnv(box_obs=True, limit=3),
        state_of=lambda agent, obs: int(obs[0]),
        state_sizes={"a": 4, "b": 4},
    )
    assert env.state_sizes == (4, 4)
    env.reset()
    assert env.step([1, 0]) == ((1, 0), [1.0, 0.0], [False, False])
    bad = ParallelEnvAdapter(
        CounterEnv(box_obs=True), state_of=lambda agent, obs: 7, state_sizes=[4, 4]
    )
    with pytest.raises(ValueError, match=r"local state of agent 'a' must be in range\(4\), got 7"):
        bad.reset()


def test_bad_spaces_raise_naming_agent_and_space() -> None:
    with pytest.raises(TypeError, match=r"agent 'a' has action space Box.*needs .*Discrete action"):
        ParallelEnvAdapter(CounterEnv(action_space=Box(-1.0, 1.0, shape=(2,))))
    with pytest.raises(TypeError, match=r"agent 'a' has observation space Box.*state_of"):
        ParallelEnvAdapter(CounterEnv(box_obs=True))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"state_of": lambda a, o: 0}, "give state_of and state_sizes together"),
        ({"state_sizes": [3, 3]}, "give state_of and state_sizes together"),
        ({"state_of": lambda a, o: 0, "state_sizes": [3]}, "one size per possible agent"),
        ({"state_of": lambda a, o: 0, "state_sizes": {"a": 3}}, r"no entry for agent\(s\) \['b'\]"),
        ({"state_of": lambda a, o: 0, "state_sizes": [3, 0]}, "state_sizes of agent 'b'"),
    ],
)
def test_bad_state_arguments_raise(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ParallelEnvAdapter(CounterEnv(box_obs=True), **kwargs)


def test_bad_actions_and_absent_agents_raise() -> None:
    env = ParallelEnvAdapter(CounterEnv())
    env.reset()
    with pytest.raises(ValueError, match="expected 2 actions, got 1"):
        env.step([0])
    with pytest.raises(ValueError, match=r"action of agent 'b' must be in range\(2\), got 2"):
        env.step([0, 2])
    with pytest.raises(ValueError, match=r"no observation for agent\(s\) \['b'\]"):
        ParallelEnvAdapter(CounterEnv(late_agent=True)).reset()
    with pytest.raises(ValueError, match="has no possible_agents"):
        ParallelEnvAdapter(object())


def test_missing_pettingzoo_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pettingzoo", None)  # makes `import pettingzoo` fail
    monkeypatch.delitem(sys.modules, "asf.envs.pettingzoo")
    with pytest.raises(ImportError, match=r"pip install 'asf-marl\[pettingzoo\]'"):
        importlib.import_module("asf.envs.pettingzoo")
    monkeypatch.undo()
    import asf.envs.pettingzoo as module  # restored: the original module object is back

    assert module.ParallelEnvAdapter is ParallelEnvAdapter


def test_importing_asf_does_not_import_pettingzoo() -> None:
    import subprocess

    code = "import sys, asf, asf.envs, asf.experiments; print('pettingzoo' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
