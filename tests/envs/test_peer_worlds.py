"""The CQ-learning mazes as named worlds: their shape and breadth-first-search optima.

The optimum of a world is the fewest joint steps from the starts to the step at which the
trial ends (every agent on its goal), searched breadth-first over the joint positions, every step
moving all agents at once (``env.step`` under the world's own rules, so collisions, bumps,
swaps and waiting agents are exactly the environment's).
"""

from __future__ import annotations

import itertools
from collections import deque

import pytest

from asf.envs import PEER_WORLDS, RULE_PRESETS, GridWorld, world


def optimum(env: GridWorld) -> int | None:
    """Fewest joint steps to the end of a trial (None if it cannot end)."""
    start = env.reset()
    n = env.n_agents
    joint = list(itertools.product(range(env.n_actions[0]), repeat=n))
    depth = {start: 0}
    queue = deque([start])
    while queue:
        s = queue.popleft()
        for a in joint:
            env._pos = list(s)
            env._finished = [False] * n
            nxt, _, arrived = env.step(list(a))
            if all(arrived):
                return depth[s] + 1
            if nxt not in depth:
                depth[nxt] = depth[s] + 1
                queue.append(nxt)
    return None


@pytest.mark.parametrize(
    ("name", "shape", "free", "agents"),
    [
        ("isr", (10, 9), 43, 2),
        ("tunnel2goal", (5, 5), 25, 2),
        ("cmu", (7, 34), 133, 2),
        ("tunnel2goal-3", (5, 11), 55, 3),
    ],
)
def test_peer_world_shape(name: str, shape: tuple[int, int], free: int, agents: int) -> None:
    env = world(name)
    assert (env.layout.height, env.layout.width) == shape
    assert env.n_agents == agents
    assert env.state_sizes == (free,) * agents  # free cells only, as the peer counts them
    assert env.n_actions == (4,) * agents
    assert env.rules() == RULE_PRESETS["cq"]
    assert name in PEER_WORLDS


def test_isr_matches_the_peer_notes() -> None:
    env = world("isr")
    lay = env.layout
    rows = [
        "#.#.#.#.#",
        ".........",
        "#.#####.#",
        "..#####..",
        "#.#####.#",
        "..#####..",
        "#.#.###.#",
        ".........",
        "##..#.#.#",
        "##..#####",
    ]
    assert [
        "".join("#" if r * 9 + c in lay.obstacles else "." for c in range(9)) for r in range(10)
    ] == rows
    assert [lay.coords(c) for c in lay.starts] == [(6, 3), (7, 0)]
    assert [lay.coords(c) for c in lay.goals] == [(7, 0), (6, 3)]
    assert not lay.walls


def test_tunnel2goal_matches_the_peer_notes() -> None:
    lay = world("tunnel2goal").layout
    assert not lay.obstacles
    assert [lay.coords(c) for c in lay.starts] == [(0, 0), (4, 0)]
    assert [lay.coords(c) for c in lay.goals] == [(2, 0), (2, 0)]
    # thin walls below row 1 and below row 2, columns 0-3
    assert sorted((lay.coords(a), lay.coords(b)) for a, b in lay.walls) == sorted(
        [((1, c), (2, c)) for c in range(4)] + [((2, c), (3, c)) for c in range(4)]
    )


def test_bfs_optima_isr_and_tunnel2goal() -> None:
    # Tunnel2Goal: 11, as the peer's notes say
    assert optimum(world("tunnel2goal")) == 11
    # ISR: the peer's notes give 6, which is the optimum without swaps; the peer's rules (and
    # its code, which only checks for two agents in one cell) allow swaps, and then 5 steps do:
    # agent 1 bumps once, the two swap cells in the bottom corridor.
    assert optimum(world("isr", swaps=False)) == 6
    assert optimum(world("isr")) == 5
    assert optimum(world("tunnel2goal", swaps=False)) == 11


def test_isr_five_step_plan() -> None:
    E, S, W, N = range(4)
    env = world("isr")
    env.reset()
    plan = [(S, W), (W, E), (W, E), (W, E), (N, N)]
    # step 1: 0 down to (7, 3), 1 bumps into the west edge; steps 2-3: they swap on the way
    for k, actions in enumerate(plan):
        _, rewards, arrived = env.step(list(actions))
        if k < len(plan) - 1:
            assert not any(arrived)
    assert all(arrived) and rewards == [0.0, 0.0]
    assert env.positions == env.layout.goals


def test_bfs_optimum_cmu() -> None:
    assert optimum(world("cmu")) == 31
    assert optimum(world("cmu", swaps=False)) == 33


def test_tunnel2goal_3_optimum() -> None:
    """12 steps (a full search takes ~30 s, so the test replays its plan and proves the bound).

    Lower bound: each agent's own shortest path to the goal is 10 moves, and all three must pass
    the one-cell-wide tunnel cell (2, 1) next to the goal, which holds one agent per step; so the
    last one arrives at least two steps after the first, at step 12 or later.
    """
    env = world("tunnel2goal-3")
    env.reset()
    plan = [
        (0, 0, 0),
        (0, 0, 0),
        (0, 0, 2),
        (0, 0, 2),
        (1, 1, 2),
        (1, 3, 2),
        (2, 3, 2),
        (2, 2, 2),
        (2, 2, 2),
        (2, 2, 2),
        (0, 2, 2),
        (0, 0, 2),
    ]
    for actions in plan[:-1]:
        _, _, arrived = env.step(list(actions))
        assert not any(arrived)
    _, rewards, arrived = env.step(list(plan[-1]))
    assert all(arrived) and rewards == [0.0] * 3
    lay = env.layout
    for i in range(3):
        solo = GridWorld(
            type(lay)(
                lay.height, lay.width, lay.obstacles, (lay.starts[i],), (lay.goals[i],), lay.walls
            ),
            rules="cq",
        )
        assert optimum(solo) == 10
