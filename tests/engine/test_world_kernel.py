"""The compiled general-rules step (:mod:`asf.engine._world`) equals ``GridWorld._step_rules``.

A grid world and the kernel are driven side by side with the same joint actions (random ones
mixed with moves towards the goals, so that agents meet, queue in passages and arrive); after
every step the positions, the rewards (bit for bit), the arrival and finish flags and the
collision count must agree.

Without numba these tests skip, unless ``ASF_REQUIRE_EXTRAS=1`` (CI, which installs the ``fast``
extra), where a missing numba is a failure.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asf.engine import _world
from asf.engine._world import rule_arrays, step_rules
from asf.envs import COLLISION_RULES, GridWorld, Layout, world
from tests import extras, hyp

extras.need("numba")

#: Named worlds: the paper's, passages, 3 and 4 agents, the peer's (shared goal cells, thin
#: walls, starts on goals).
NAMED = (
    "a",
    "b",
    "c",
    "passage-7x7",
    "passage-4x6-near",
    "passage-3agents-7x5",
    "distant-3",
    "passages-4",
    "crossing-4-10x10",
    "isr",
    "tunnel2goal",
    "tunnel2goal-3",
)


_layout = hyp.cell_layout


#: Small layouts with goal cells shared by several agents, starts on other agents' goals (and
#: one on its own, which only a Layout built in Python can say), thin walls.
LAYOUTS = (
    _layout(["...."] * 2, [(0, 0), (0, 3), (1, 3)], [(0, 3), (0, 0), (0, 0)]),
    _layout(["..."], [(0, 0), (0, 2)], [(0, 1), (0, 1)]),
    _layout(["...", "..."], [(0, 0), (0, 2), (1, 0), (1, 2)], [(0, 1), (0, 1), (1, 1), (1, 1)]),
    _layout(["...", ".#.", "..."], [(0, 0), (2, 2), (0, 2)], [(0, 1), (0, 1), (2, 0)]),
    _layout(
        ["...", "...", "..."],
        [(0, 0), (2, 2), (0, 2)],
        [(1, 1), (1, 1), (2, 0)],
        walls=[((0, 1), (1, 1)), ((1, 0), (1, 1))],
    ),
    _layout(["....."], [(0, 1), (0, 3)], [(0, 0), (0, 4)]),
    _layout(["...", "..."], [(0, 0), (0, 2), (1, 1)], [(0, 0), (1, 2), (1, 2)]),
)
#: Layouts of one agent (the Python step then resolves nothing).
ONE_AGENT = (
    _layout(["..."], [(0, 0)], [(0, 2)]),
    _layout(["..#", "..."], [(1, 2)], [(0, 0)]),
    _layout(["..."], [(0, 1)], [(0, 1)]),
)

REWARD_NAMES = ("step_reward", "bump_reward", "collision_reward", "goal_reward", "wait_reward")
REWARD_VALUES = st.one_of(
    st.sampled_from([-1.0, -2.0, -10.0, 0.0, 10.0, 0.5, -0.25, 100.0]),
    st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False),
)


class Kernel:
    """The environment state and every array of :func:`step_rules`, as a caller keeps them."""

    def __init__(self, env: GridWorld) -> None:
        n = env.n_agents
        self.arrays = rule_arrays(env)
        self.starts = np.array(env._starts, dtype=np.int64)
        self.pos = self.starts.copy()
        self.fin = np.zeros(n, dtype=np.bool_)
        self.actions = np.zeros(n, dtype=np.int64)
        self.prop = np.zeros(n, dtype=np.int64)
        self.rewards = np.zeros(n, dtype=np.float64)
        self.arrived = np.zeros(n, dtype=np.bool_)
        self.scratch = [np.zeros(n, dtype=np.bool_) for _ in range(4)]  # hit bumped waiting bad
        self.collisions = 0

    def reset(self) -> None:
        self.pos[:] = self.starts
        self.fin[:] = False
        self.collisions = 0

    def step(self, actions: Sequence[int]) -> None:
        self.actions[:] = actions
        # scratch contents on entry must not matter
        self.prop.fill(-7)
        for b in self.scratch:
            b.fill(True)
        self.rewards.fill(np.nan)
        self.arrived.fill(True)
        hit, bumped, waiting, bad = self.scratch
        if step_rules(
            self.pos, self.fin, self.actions, self.prop, self.rewards, self.arrived,
            hit, bumped, waiting, bad, *self.arrays,
        ):  # fmt: skip
            self.collisions += 1


def _distances(env: GridWorld) -> np.ndarray[Any, np.dtype[np.float64]]:
    """``d[i, s]``: fewest moves from state ``s`` to agent ``i``'s goal (other agents aside)."""
    moves = np.array(env._moves, dtype=np.int64)[:, :, : env._n_act]
    n, n_states, _ = moves.shape
    d = np.full((n, n_states), np.inf)
    for i in range(n):
        d[i, env._goals[i]] = 0.0
        while True:
            new = np.minimum(d[i], d[i][moves[i]].min(axis=1) + 1.0)
            new[env._goals[i]] = 0.0
            if np.array_equal(new, d[i]):
                break
            d[i] = new
    return d


def _actions(
    env: GridWorld, dist: np.ndarray[Any, np.dtype[np.float64]], rng: np.random.Generator, p: float
) -> list[int]:
    """Each agent's action: with probability ``p`` one towards its goal, else a random one."""
    n_act = env._n_act
    out = []
    for i, s in enumerate(env._pos):
        if rng.random() < p:
            after = dist[i][np.array(env._moves[i][s][:n_act])]
            best = np.flatnonzero(after == after.min())
            out.append(int(rng.choice(best)))
        else:
            out.append(int(rng.integers(n_act)))
    return out


def drive(env: GridWorld, seed: int, n_steps: int = 300, cap: int = 40, p: float = 0.6) -> None:
    """Step ``env`` and the kernel side by side; reset both when all finished or at ``cap``."""
    rng = np.random.default_rng(seed)
    dist = _distances(env)
    k = Kernel(env)
    env.reset()
    t = 0
    for _ in range(n_steps):
        actions = _actions(env, dist, rng, p)
        state, rewards, arrived = env.step(actions)
        k.step(actions)
        assert tuple(k.pos.tolist()) == state == tuple(env._pos)
        assert [r.hex() for r in k.rewards.tolist()] == [float(r).hex() for r in rewards]
        assert k.arrived.tolist() == arrived
        assert k.fin.tolist() == env._finished
        assert k.collisions == env._collisions
        assert k.prop.tolist() == k.pos.tolist()
        t += 1
        if all(env._finished) or t >= cap:
            env.reset()
            k.reset()
            t = 0


def make_env(where: str | Layout, opts: dict[str, Any]) -> GridWorld:
    """The world under ``opts``; if a goal cannot be reached with other goals closed, open them."""
    try:
        if isinstance(where, Layout):
            return GridWorld(where, **opts)
        return world(where, **opts)
    except ValueError as e:
        if "cannot reach" not in str(e):
            raise
        opts = {**opts, "block_other_goals": False}
        return GridWorld(where, **opts) if isinstance(where, Layout) else world(where, **opts)


@st.composite
def shared_layouts(draw: st.DrawFn) -> Layout:
    """A small random layout, some goals merged into shared ones, some starts on others' goals."""
    spec = draw(hyp.layout_specs(min_agents=2, max_agents=4, max_height=3, max_width=4))
    lay = Layout.parse(spec.text)
    goals = list(lay.goals)
    starts = list(lay.starts)
    n = len(goals)
    for i in range(1, n):
        if draw(st.integers(0, 2)) == 0:
            goals[i] = goals[draw(st.integers(0, i - 1))]
    for i in range(n):
        if draw(st.integers(0, 3)) == 0:
            g = goals[draw(st.integers(0, n - 1))]
            if g != goals[i] and g not in starts:
                starts[i] = g
    return Layout(lay.height, lay.width, lay.obstacles, tuple(starts), tuple(goals))


@st.composite
def rule_options(draw: st.DrawFn) -> dict[str, Any]:
    """Keyword options of GridWorld: maybe the ``cq`` preset, random switches and rewards."""
    opts: dict[str, Any] = {}
    if draw(st.booleans()):
        opts["rules"] = "cq"
    for name in ("stay", "swaps", "shared_goal", "block_other_goals", "free_states"):
        if draw(st.integers(0, 3)) > 0:
            opts[name] = draw(st.booleans())
    if draw(st.integers(0, 3)) > 0:
        opts["collision"] = draw(st.sampled_from(COLLISION_RULES))
    if draw(st.integers(0, 4)) > 0:  # distinct rewards: a wrong branch pays a wrong reward
        values = draw(st.lists(REWARD_VALUES, min_size=5, max_size=5, unique=True))
        opts.update(zip(REWARD_NAMES, values, strict=True))
        if draw(st.integers(0, 5)) == 0:
            opts["bump_reward"] = None
    return opts


WHERE = st.one_of(st.sampled_from(NAMED), st.sampled_from(LAYOUTS + ONE_AGENT), shared_layouts())


def test_kernels_are_compiled() -> None:
    assert hasattr(step_rules, "py_func")
    assert hasattr(_world._resolve_rules, "py_func")


def test_rule_arrays() -> None:
    env = world("tunnel2goal-3", free_states=False, collision="revert", wait_reward=0.5)
    moves, goals, shared, rew, flags = rule_arrays(env)
    n_states = env.state_sizes[0]
    assert moves.dtype == np.int64 and moves.shape == (3, n_states, 5)
    assert moves.tolist() == [[list(row) for row in table] for table in env._moves]
    assert goals.dtype == np.int64 and goals.tolist() == list(env._goals)
    assert shared.dtype == np.bool_ and shared.shape == (n_states,)
    assert np.flatnonzero(shared).tolist() == [env._goals[0]] == sorted(env._shared_cells)
    assert rew.dtype == np.float64 and rew.tolist() == [-1.0, -1.0, -10.0, 0.0, 0.5]
    assert flags.dtype == np.int64 and flags.tolist() == [4, 1, 0, 1]
    env = world("b", collision="stay", step_reward=-3.0)
    _, _, shared, rew, flags = rule_arrays(env)
    assert not shared.any() and rew.tolist() == [-3.0, -3.0, -2.0, 10.0, 0.0]
    assert flags.tolist() == [5, 0, 1, 0]


@settings(max_examples=150)
@given(
    where=WHERE,
    opts=rule_options(),
    seed=st.integers(0, 2**32 - 1),
    cap=st.integers(8, 60),
    p=st.sampled_from([0.0, 0.5, 0.8, 1.0]),
)
def test_general_rules(
    where: str | Layout, opts: dict[str, Any], seed: int, cap: int, p: float
) -> None:
    env = make_env(where, opts)
    drive(env, seed, n_steps=300, cap=cap, p=p)


OPTIONS = (
    {"rules": "cq"},
    {"rules": "cq", "swaps": False, "stay": True},
    {"collision": "stay", "step_reward": -1.5, "bump_reward": -4.0, "collision_reward": -8.0,
     "goal_reward": 7.0, "wait_reward": 0.25, "shared_goal": True},
    {"swaps": True, "bump_reward": -4.0, "goal_reward": 3.0, "block_other_goals": False},
)  # fmt: skip


@pytest.mark.parametrize("opts", OPTIONS)
@pytest.mark.parametrize("where", NAMED + LAYOUTS)
def test_named_worlds(where: str | Layout, opts: dict[str, Any]) -> None:
    env = make_env(where, opts)
    drive(env, 12345, n_steps=300, cap=30, p=0.8)


@settings(max_examples=80)
@given(
    where=st.one_of(st.sampled_from(NAMED[:9]), hyp.layouts(max_height=3, max_width=4)),
    rewards=st.lists(REWARD_VALUES, min_size=3, max_size=3, unique=True),
    seed=st.integers(0, 2**32 - 1),
    p=st.sampled_from([0.0, 0.5, 0.8]),
)
def test_default_rules_match_step(
    where: str | Layout, rewards: list[float], seed: int, p: float
) -> None:
    step, coll, goal = rewards
    env = make_env(where, {"step_reward": step, "collision_reward": coll, "goal_reward": goal})
    assert "step" not in vars(env)  # the fast default-rules step, not _step_rules
    drive(env, seed, n_steps=300, cap=40, p=p)


def test_one_agent() -> None:
    for opts in ({}, {"rules": "cq"}, {"shared_goal": True, "wait_reward": 2.0}):
        for lay in ONE_AGENT:
            env = make_env(lay, opts)
            assert env.n_agents == 1
            drive(env, 7, n_steps=200, cap=10, p=0.5)


def test_plain_python() -> None:
    """Without numba the kernel is plain Python, and gives the same steps."""
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import numpy as np\n"
        "from asf.engine._world import rule_arrays, step_rules\n"
        "from asf.envs import world\n"
        "assert not hasattr(step_rules, 'py_func')\n"
        "for name, opts in (('tunnel2goal-3', {}), ('b', {'collision': 'stay'})):\n"
        "    env = world(name, **opts)\n"
        "    arrays = rule_arrays(env)\n"
        "    n = env.n_agents\n"
        "    rng = np.random.default_rng(0)\n"
        "    pos, fin = np.array(env.reset(), dtype=np.int64), np.zeros(n, dtype=np.bool_)\n"
        "    prop, rew = np.zeros(n, dtype=np.int64), np.zeros(n)\n"
        "    b = [np.zeros(n, dtype=np.bool_) for _ in range(5)]\n"
        "    coll = 0\n"
        "    for t in range(200):\n"
        "        acts = rng.integers(env._n_act, size=n)\n"
        "        state, rewards, arrived = env.step(acts.tolist())\n"
        "        coll += step_rules(pos, fin, acts, prop, rew, *b, *arrays)\n"
        "        assert tuple(pos.tolist()) == state and rew.tolist() == rewards\n"
        "        assert b[0].tolist() == arrived and coll == env._collisions\n"
        "        if all(env._finished) or t % 25 == 24:\n"
        "            pos[:] = env.reset(); fin[:] = False; coll = 0\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "ok"
