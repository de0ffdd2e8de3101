"""GridWorld's shared goal cells hold only the agents whose goal they are (mutation kill)."""

from __future__ import annotations

from asf.envs import GridWorld
from tests import hyp

E, S, W, N, STAY = range(5)


def test_shared_goal_does_not_admit_an_agent_with_another_goal() -> None:
    # agents 0 and 1 share the goal cell 1 (row 0, column 1); agent 2 (goal cell 5) walks north
    # into it as agent 0 walks east into it: a collision, both put back
    lay = hyp.cell_layout(["...", "..."], [(0, 0), (0, 2), (1, 1)], [(0, 1), (0, 1), (1, 2)])
    env = GridWorld(lay, block_other_goals=False)
    env.reset()
    assert env.positions == (0, 2, 4)
    _obs, rewards, done = env.step([E, STAY, N])
    assert env.positions == (0, 2, 4)
    assert rewards == [-2.0, -1.0, -2.0] and done == [False, False, False]
    # the agents whose goal it is may both stand on it
    _obs, rewards, done = env.step([E, W, STAY])
    assert env.positions == (1, 1, 4)
    assert rewards == [10.0, 10.0, -1.0] and done == [True, True, False]
