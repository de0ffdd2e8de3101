"""PettingZoo's conventions for asf's grid worlds: spaces, observations, state, render, seeding.

PettingZoo's own checks (``parallel_api_test``, ``api_test`` after ``parallel_to_aec``,
``render_test``, and the state and seed tests) run with warnings turned into errors, since they
report most problems as warnings.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
import pytest

from tests import extras

extras.need("gymnasium")
extras.need("pettingzoo")

from gymnasium.spaces import Box, Discrete
from hypothesis import given, settings
from pettingzoo import AECEnv  # type: ignore[import-untyped]
from pettingzoo.test import (  # type: ignore[import-untyped]
    api_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)
from pettingzoo.utils import parallel_to_aec  # type: ignore[import-untyped]

from asf.envs import GridWorld, StepResult, paper_world
from asf.envs.pettingzoo import GridWorldParallelEnv, ParallelEnvAdapter, env, parallel_env
from tests import hyp

PAPER = ["a", "b", "c"]


@pytest.fixture(autouse=True)
def _warnings_are_errors() -> Iterator[None]:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


class FreeCellWorld(GridWorld):
    """A grid world with other rules: no stay action, local states numbered over free cells.

    Stands for what a world file can ask for; the PettingZoo side must read its spaces from the
    world rather than assume the default rules.
    """

    def __init__(self, layout: str) -> None:
        super().__init__(layout)
        free = [c for c in range(self.layout.n_cells) if c not in self.layout.obstacles]
        self.number = {c: k for k, c in enumerate(free)}
        self.state_sizes = (len(free),) * self.n_agents
        self.n_actions = (4,) * self.n_agents
        self.rngs: list[np.random.Generator | None] = []

    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        self.rngs.append(rng)
        return tuple(self.number[c] for c in super().reset(rng))

    def step(self, actions: Sequence[int]) -> StepResult:
        assert all(0 <= a < 4 for a in actions)
        cells, rewards, arrived = super().step(actions)
        return tuple(self.number[c] for c in cells), rewards, arrived


def paper_layout(name: str) -> str:
    return paper_world(name).layout.render()


def ruled_world(layout: str, **rules: Any) -> GridWorld:
    """A grid world with the rule options of world files (skips where GridWorld lacks them)."""
    try:
        return GridWorld(layout, **rules)
    except TypeError as exc:  # pragma: no cover - only before GridWorld has these options
        pytest.skip(f"GridWorld does not take {sorted(rules)}: {exc}")


#: A world file no ASCII layout can say: agents 0 and 1 start on each other's goal, agents 1 and
#: 2 share a goal, and a thin wall closes the passage between cells (0, 2) and (1, 2).
WORLD_FILE = """
name = "swap-and-share"
grid = [
    ".....",
    ".#.#.",
    ".....",
]
walls = [[[0, 2], [1, 2]]]

[[agents]]
start = [0, 0]
goal = [2, 4]

[[agents]]
start = [2, 4]
goal = [0, 0]

[[agents]]
start = [0, 4]
goal = [0, 0]
"""


def world_file_world(preset: str | None = None) -> GridWorld:
    """The grid world of :data:`WORLD_FILE` (with a rule preset), through asf.envs.worldfile."""
    worldfile = pytest.importorskip("asf.envs.worldfile")
    text = WORLD_FILE if preset is None else f'preset = "{preset}"\n{WORLD_FILE}'
    world: GridWorld = worldfile.parse_world_file(text).make_env()
    return world


WORLDS: dict[str, Callable[[], GridWorld]] = {
    **{f"paper-{w}": (lambda w=w: paper_world(w)) for w in PAPER},
    "free-cells-no-stay": lambda: FreeCellWorld(paper_layout("b")),
    "goals-open": lambda: GridWorld(paper_layout("c"), block_other_goals=False, goal_reward=3),
    # The peer's rules: four moves, swaps, collisions -10 and stay, a shared goal reward, free
    # cells numbered only; and the shared goal alone (waiting agents stay live).
    "rules-cq": lambda: ruled_world(paper_layout("b"), rules="cq"),
    "shared-goal": lambda: ruled_world(paper_layout("a"), shared_goal=True, wait_reward=-0.5),
    "world-file": world_file_world,
    "world-file-cq": lambda: world_file_world("cq"),
}


# -- PettingZoo's own tests ---------------------------------------------------------------------


@pytest.mark.parametrize("name", list(WORLDS))
@pytest.mark.parametrize("max_cycles", [None, 9])
def test_parallel_api_test(name: str, max_cycles: int | None) -> None:
    parallel_api_test(
        GridWorldParallelEnv(WORLDS[name](), max_cycles=max_cycles), num_cycles=max_cycles or 500
    )


@pytest.mark.parametrize("name", list(WORLDS))
@pytest.mark.parametrize("max_cycles", [None, 9])
def test_api_test_after_parallel_to_aec(name: str, max_cycles: int | None) -> None:
    api_test(
        parallel_to_aec(GridWorldParallelEnv(WORLDS[name](), max_cycles=max_cycles)),
        num_cycles=500,
    )


@pytest.mark.parametrize("name", list(WORLDS))
def test_render_test(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    def make(render_mode: str | None = None) -> AECEnv:
        return env(WORLDS[name](), render_mode=render_mode)

    render_test(make)
    frame = WORLDS[name]().render()
    assert frame in capsys.readouterr().out  # "human" printed the start position


@pytest.mark.parametrize("name", list(WORLDS))
def test_state_and_seed_tests(name: str) -> None:
    state_test(env(WORLDS[name]()), parallel_env(WORLDS[name]()))
    parallel_seed_test(lambda: parallel_env(WORLDS[name]()))
    seed_test(lambda: env(WORLDS[name](), max_cycles=50))


@settings(max_examples=25)
@given(spec=hyp.layout_specs())
def test_any_layout_passes_the_aec_api_test(spec: hyp.LayoutSpec) -> None:
    api_test(env(spec.text, max_cycles=30), num_cycles=40)


# -- spaces, observations and state -------------------------------------------------------------


def test_spaces_are_read_from_the_world_and_cached() -> None:
    world = FreeCellWorld(paper_layout("b"))
    pz = GridWorldParallelEnv(world)
    n_free = 25 - 4
    for agent in pz.possible_agents:
        assert pz.observation_space(agent) is pz.observation_space(agent)
        assert pz.action_space(agent) is pz.action_space(agent)
        assert pz.observation_space(agent) == Discrete(n_free)
        assert pz.action_space(agent) == Discrete(4)
    assert pz.state_space == Box(0, n_free - 1, shape=(2,), dtype=np.int64)
    default = GridWorldParallelEnv(paper_world("b"))
    assert default.observation_space("agent_0") == Discrete(25)
    assert default.action_space("agent_1") == Discrete(5)
    assert default.state_space == Box(0, 24, shape=(2,), dtype=np.int64)


@pytest.mark.parametrize("name", list(WORLDS))
def test_observations_are_numpy_integers_matching_the_state(name: str) -> None:
    pz = GridWorldParallelEnv(WORLDS[name](), max_cycles=300)
    obs, infos = pz.reset(seed=5)
    assert infos == {agent: {} for agent in pz.possible_agents}
    while pz.agents:
        for agent, ob in obs.items():
            assert type(ob) is np.int64
            assert pz.observation_space(agent).contains(ob)
        state = pz.state()
        assert state.dtype == np.int64 and state.shape == (len(pz.possible_agents),)
        assert pz.state_space.contains(state)
        for agent, ob in obs.items():
            assert state[pz.possible_agents.index(agent)] == ob
        actions = {a: pz.action_space(a).sample() for a in pz.agents}
        obs, rewards, term, trunc, _ = pz.step(actions)
        assert all(type(r) is float for r in rewards.values())
        assert all(type(t) is bool for t in [*term.values(), *trunc.values()])


def test_free_cell_observations_are_the_worlds_local_states() -> None:
    world = FreeCellWorld(paper_layout("b"))
    pz = GridWorldParallelEnv(world)
    obs, _ = pz.reset()
    assert obs == {"agent_0": 0, "agent_1": world.number[20]}
    obs, *_ = pz.step({"agent_0": 1, "agent_1": 3})  # south, north
    assert obs == {"agent_0": world.number[5], "agent_1": world.number[15]}
    assert pz.state().tolist() == [world.number[5], world.number[15]]


def test_state_and_step_before_reset_raise() -> None:
    pz = GridWorldParallelEnv("0.a")
    with pytest.raises(RuntimeError, match=r"call reset\(\) before state\(\)"):
        pz.state()
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        pz.step({"agent_0": 0})


def test_metadata_and_bad_render_mode() -> None:
    assert GridWorldParallelEnv.metadata["name"] == "asf_gridworld_v0"
    assert GridWorldParallelEnv.metadata["render_modes"] == ["ansi", "rgb_array", "human"]
    assert GridWorldParallelEnv.metadata["is_parallelizable"] is True
    assert str(GridWorldParallelEnv("0a")) == "asf_gridworld_v0"
    with pytest.raises(ValueError, match="render_mode must be None or one of 'ansi', 'rgb_"):
        GridWorldParallelEnv("0a", render_mode="window")


# -- rendering ----------------------------------------------------------------------------------


def _cell(frame: np.ndarray[Any, Any], px: int, row: int, col: int) -> np.ndarray[Any, Any]:
    return frame[row * px : (row + 1) * px, col * px : (col + 1) * px]


def test_rgb_array_draws_cells_obstacles_goals_and_agents() -> None:
    pz = GridWorldParallelEnv(paper_world("b"), render_mode="rgb_array")
    pz.reset()
    frame = pz.render()
    assert isinstance(frame, np.ndarray)
    px = GridWorldParallelEnv.cell_pixels
    assert frame.shape == (5 * px, 5 * px, 3) and frame.dtype == np.uint8
    mid = (px - 2) // 2

    def centre(row: int, col: int) -> list[int]:
        return [int(v) for v in _cell(frame, px, row, col)[mid, mid]]

    free, obstacle = centre(1, 1), centre(2, 0)
    assert free == [236, 236, 236] and obstacle == [64, 64, 64]
    assert centre(2, 2) == free  # the passage
    agent_0, agent_1 = centre(0, 0), centre(4, 0)
    goal_0, goal_1 = centre(4, 4), centre(0, 4)  # goal 'a' is bottom right, 'b' top right
    assert len({tuple(c) for c in (free, obstacle, agent_0, agent_1, goal_0, goal_1)}) == 6
    # A goal is a pale tint of its agent's colour.
    assert all(g > a for g, a in zip(goal_0, agent_0, strict=True))
    corner = [int(v) for v in _cell(frame, px, 0, 0)[1, 1]]
    assert corner == free  # the agent is a disc, not a filled cell
    pz.step({"agent_0": 0, "agent_1": 4})  # agent 0 moves east
    moved = pz.render()
    assert isinstance(moved, np.ndarray)
    assert [int(v) for v in _cell(moved, px, 0, 1)[mid, mid]] == agent_0
    assert [int(v) for v in _cell(moved, px, 0, 0)[mid, mid]] == free


def test_rgb_array_shrinks_cells_on_large_grids() -> None:
    pz = GridWorldParallelEnv("0" + "." * 2998 + "a", render_mode="rgb_array")
    pz.reset()
    frame = pz.render()
    assert isinstance(frame, np.ndarray)
    assert frame.shape == (1, 3000, 3)  # one pixel a cell: 1024 // 3000 is 0
    smaller = GridWorldParallelEnv("0" + "." * 98 + "a", render_mode="rgb_array")
    smaller.reset()
    small = smaller.render()
    assert isinstance(small, np.ndarray) and small.shape == (10, 1000, 3)


def test_ansi_and_human_render(capsys: pytest.CaptureFixture[str]) -> None:
    ansi = GridWorldParallelEnv("0.a\n1.b", render_mode="ansi")
    ansi.reset()
    assert ansi.render() == "0.a\n1.b"
    human = GridWorldParallelEnv("0.a\n1.b", render_mode="human")
    human.reset()
    human.step({"agent_0": 0, "agent_1": 4})
    assert human.render() is None
    assert capsys.readouterr().out == ".0a\n1.b\n\n"
    assert GridWorldParallelEnv("0.a").render() is None  # no render mode
    human.close()


# -- seeding and the factories ------------------------------------------------------------------


def test_reset_seed_makes_a_numpy_generator_passed_to_the_world() -> None:
    world = FreeCellWorld(paper_layout("a"))
    pz = GridWorldParallelEnv(world)
    assert pz.np_random is None
    pz.reset(seed=7)
    first = pz.np_random
    assert isinstance(first, np.random.Generator) and pz.np_random_seed == 7
    draws = first.integers(1000, size=5).tolist()
    pz.reset()  # no seed: the generator goes on
    assert pz.np_random is first
    pz.reset(seed=7)  # the same seed: the same stream again
    assert pz.np_random is not None
    assert pz.np_random.integers(1000, size=5).tolist() == draws
    assert world.rngs == [first, first, pz.np_random]
    actions = [pz.action_space("agent_0").sample() for _ in range(10)]
    pz.reset(seed=7)
    assert [pz.action_space("agent_0").sample() for _ in range(10)] == actions


def test_factories_follow_pettingzoos_naming() -> None:
    par = parallel_env("0.a\n1.b", max_cycles=3, render_mode="ansi")
    assert isinstance(par, GridWorldParallelEnv)
    assert (par.max_cycles, par.render_mode) == (3, "ansi")
    aec = env("0.a\n1.b", render_mode="ansi")
    assert isinstance(aec, AECEnv)
    aec.reset(seed=0)
    assert aec.agent_selection == "agent_0"
    assert type(aec.observe("agent_1")) is np.int64
    assert aec.render() == "0.a\n1.b"
    assert aec.state().tolist() == [0, 3]
    aec.step(0)
    aec.step(0)  # the last live agent acted: the world moves both
    assert aec.state().tolist() == [1, 4]
    aec.close()


def test_the_adapter_reads_the_new_observations_back() -> None:
    adapted = ParallelEnvAdapter(GridWorldParallelEnv(FreeCellWorld(paper_layout("b"))))
    direct = FreeCellWorld(paper_layout("b"))
    assert (adapted.n_actions, adapted.state_sizes) == (direct.n_actions, direct.state_sizes)
    assert adapted.reset(np.random.default_rng(0)) == direct.reset()
    for actions in [(1, 3), (1, 3), (0, 0), (2, 2)]:
        assert adapted.step(actions) == direct.step(actions)


def test_rgb_array_draws_thin_walls() -> None:
    import attrs

    from asf.envs import Layout

    if "walls" not in attrs.fields_dict(Layout):
        pytest.skip("this Layout has no thin walls")
    # 0 . a     a wall between cells 0 and 1 (side by side) and between 1 and 4 (one above
    # . . .     the other); agent 0 goes round through the bottom row.
    layout = Layout(
        height=2,
        width=3,
        obstacles=frozenset(),
        starts=(0,),
        goals=(2,),
        walls=frozenset({(0, 1), (1, 4)}),
    )
    pz = GridWorldParallelEnv(GridWorld(layout), render_mode="rgb_array")
    pz.reset()
    frame = pz.render()
    assert isinstance(frame, np.ndarray)
    px = GridWorldParallelEnv.cell_pixels
    wall = [20, 20, 20]
    assert [int(v) for v in frame[px // 2, px]] == wall  # the edge between cells 0 and 1
    assert [int(v) for v in frame[px, px + px // 2]] == wall  # between cells 1 and 4
    assert [int(v) for v in frame[px, px // 2]] != wall  # no wall between cells 0 and 3
    parallel_api_test(GridWorldParallelEnv(GridWorld(layout)), num_cycles=200)


def test_shared_goal_agents_wait_live_until_everyone_is_home() -> None:
    world = ruled_world("0.a.\n1..b", shared_goal=True, stay=False, free_states=True)
    pz = GridWorldParallelEnv(world)
    assert pz.action_space("agent_0") == Discrete(4)
    assert pz.observation_space("agent_0") == Discrete(8)
    pz.reset()
    east = {"agent_0": 0, "agent_1": 0}
    pz.step(east)
    _, rewards, term, _, _ = pz.step(east)  # agent 0 reaches its goal and waits there
    assert term == {"agent_0": False, "agent_1": False} and pz.agents == ["agent_0", "agent_1"]
    obs, rewards, term, _, _ = pz.step(east)  # agent 1 arrives: success for both
    assert term == {"agent_0": True, "agent_1": True} and pz.agents == []
    assert rewards == {"agent_0": world.goal_reward, "agent_1": world.goal_reward}
    assert obs == {"agent_0": 2, "agent_1": 7}  # free-cell numbers
    assert pz.state().tolist() == [2, 7]


def test_a_world_file_read_from_disk_is_a_pettingzoo_environment(tmp_path: Any) -> None:
    worldfile = pytest.importorskip("asf.envs.worldfile")
    path = tmp_path / "swap.toml"
    path.write_text(WORLD_FILE, encoding="utf-8")
    world = worldfile.read_world_file(path).make_env()
    pz = GridWorldParallelEnv(world, render_mode="ansi")
    obs, _ = pz.reset(seed=0)
    assert obs == {"agent_0": 0, "agent_1": 14, "agent_2": 4}
    assert pz.render() == world.render()
    parallel_api_test(GridWorldParallelEnv(worldfile.read_world_file(path).make_env()))
