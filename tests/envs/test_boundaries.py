"""The grid world's parsing and collision rules at their exact boundaries, worked by hand.

Cells are numbered row by row: in a grid of width ``W`` the cell at row ``r``, column ``c``
(from 0) is ``r * W + c``. Actions: 0 east, 1 south, 2 west, 3 north, 4 stay.
"""

from __future__ import annotations

import re

import pytest

from asf.envs import GridWorld, Layout
from asf.envs import gridworld as gw

E, S, W, N, STAY = range(5)


# -- parsing ------------------------------------------------------------------------------------


def test_a_blank_row_inside_the_layout_is_a_ragged_row_not_an_empty_layout() -> None:
    # rows "0a", "", "1b": the layout is not empty, its second row has no cell
    with pytest.raises(
        ValueError, match=r"^layout rows differ in length: row 2 has 0 cells, row 1 has 2$"
    ):
        Layout.parse("0a\n\n1b")


@pytest.mark.parametrize("text", ["", "\n\n", "   \n  ", "\ufeff\r\n"])
def test_only_blank_lines_is_an_empty_layout(text: str) -> None:
    with pytest.raises(ValueError, match=r"^layout is empty"):
        Layout.parse(text)


def test_width_limit_is_checked_on_the_widest_row(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(gw, "MAX_SIDE", 3)
    # exactly MAX_SIDE columns: accepted
    assert Layout.parse("0.a").width == 3
    # the first row within the limit, the second beyond it: the limit is reported (it is
    # checked before the rows are read), not the ragged row
    with pytest.raises(ValueError, match=r"^layout width is 4 cells, more than allowed \(3, "):
        Layout.parse("0a\n....")
    with pytest.raises(ValueError, match=r"^layout height is 4 cells, more than allowed \(3, "):
        Layout.parse("0\na\n.\n.")
    assert Layout.parse("0\n.\na").height == 3


def test_cell_limit_boundary(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(gw, "MAX_CELLS", 6)
    assert Layout.parse("0.a\n...").n_cells == 6  # 2 x 3 = 6 = MAX_CELLS: accepted
    with pytest.raises(ValueError, match=re.escape("layout is 2 x 4 = 8 cells, more than")):
        Layout.parse("0..a\n....")
    with pytest.raises(ValueError, match=re.escape("layout is 7 x 1 = 7 cells, more than")):
        Layout.parse("0\n.\n.\n.\n.\n.\na")


def test_gap_in_agent_numbers_names_the_first_missing_and_the_smallest_extra() -> None:
    # agents 0, 3, 4 (n = 3): 1 and 2 are missing; 3 and 4 are beyond 0..2, 3 is the smallest
    text = "0a3d4e"
    with pytest.raises(
        ValueError,
        match=re.escape(
            "agents must be numbered 0..2; agent 1 is missing (found [0, 3, 4]), "
            "and agent 3 is at row 1, column 3"
        ),
    ):
        Layout.parse(text)


def test_positions_and_goals_are_read_row_by_row() -> None:
    lay = Layout.parse(
        """
        1.b#
        ..#a
        0...
        """
    )
    # width 4: agent 0 at (2, 0) = 8, agent 1 at (0, 0) = 0; goals a at (1, 3) = 7, b at 2
    assert (lay.height, lay.width) == (3, 4)
    assert lay.starts == (8, 0)
    assert lay.goals == (7, 2)
    assert lay.obstacles == frozenset({3, 6})


# -- collisions (default rules, GridWorld.step) ------------------------------------------------


def world(text: str) -> GridWorld:
    """The default rules but ``block_other_goals=False``, so one-row layouts are solvable (the
    default rules' fast step, which that option does not change, resolves the collisions)."""
    env = GridWorld(Layout.parse(text), block_other_goals=False)
    assert "step" not in vars(env)  # GridWorld.step itself, not the general _step_rules
    return env


def test_moving_into_a_cell_being_vacated_is_not_a_collision() -> None:
    # row "01..ba": agent 0 at 0, agent 1 at 1; 1 steps east to 2 while 0 steps into 1
    env = world("01..ba")
    env.reset()
    pos, rewards, done = env.step([E, E])
    assert pos == (1, 2)
    assert rewards == [-1.0, -1.0] and done == [False, False]
    assert env.trial_info() == {"collisions": 0}


def test_two_agents_entering_one_cell_both_stay_and_collide() -> None:
    # row "0.1ab": 0 at 0 east -> 1, 1 at 2 west -> 1: both put back, both hit
    env = world("0.1ab")
    env.reset()
    pos, rewards, _ = env.step([E, W])
    assert pos == (0, 2)
    assert rewards == [env.collision_reward] * 2
    assert env.trial_info() == {"collisions": 1}


def test_swapping_cells_is_a_collision_but_a_stay_next_to_it_is_not() -> None:
    env = world("01.ab")
    env.reset()
    pos, rewards, _ = env.step([E, W])  # 0 -> 1 and 1 -> 0: a swap
    assert pos == (0, 1) and rewards == [env.collision_reward] * 2
    pos, rewards, _ = env.step([STAY, STAY])
    assert pos == (0, 1) and rewards == [-1.0, -1.0]
    assert env.trial_info() == {"collisions": 1}


def test_the_stayer_is_hit_when_another_agent_moves_into_it() -> None:
    env = world("01.ab")
    env.reset()
    pos, rewards, _ = env.step([E, STAY])
    assert pos == (0, 1)
    assert rewards == [env.collision_reward] * 2


def test_a_put_back_agent_collides_with_its_follower() -> None:
    # row "201..cab" (width 8): agent 2 at 0, agent 0 at 1, agent 1 at 2.
    # 0 -> 2 runs into 1, who stays: both hit, 0 put back to 1; 2 -> 1 then meets 0 back in
    # cell 1: 2 is put back and hit too.
    env = world("201..cab")
    env.reset()
    pos, rewards, _ = env.step([E, STAY, E])
    assert pos == (1, 2, 0)
    assert rewards == [env.collision_reward] * 3


def test_three_agents_chasing_round_a_square_is_not_a_collision() -> None:
    # width 2: 0 at 0, 1 at 1, 2 at 3 (cell 2 free); 0 -> 1, 1 -> 3, 2 -> 2: each moves into a
    # cell being vacated (or free), no two into one cell and no swap: all move
    env2 = world("01\n.2\nab\nc.")
    env2.reset()
    assert env2.positions == (0, 1, 3)
    pos, rewards, _ = env2.step([E, S, W])
    assert pos == (1, 3, 2)
    assert rewards == [-1.0, -1.0, -1.0]
    assert env2.trial_info() == {"collisions": 0}


def test_three_agents_two_of_which_swap() -> None:
    # row "012...abc": 0 <-> 1 swap and collide; 2 moves east freely
    env = world("012...abc")
    env.reset()
    pos, rewards, _ = env.step([E, W, E])
    assert pos == (0, 1, 3)
    assert rewards == [env.collision_reward, env.collision_reward, -1.0]


def test_reaching_the_goal_next_to_a_stayer() -> None:
    # row "0a1b": 0 -> 1 = its goal a; 1 stays in 2. No collision: goal reward, done
    env = world("0a1b")
    env.reset()
    pos, rewards, done = env.step([E, STAY])
    assert pos == (1, 2)
    assert rewards == [env.goal_reward, -1.0]
    assert done == [True, False]


# -- rules strings ------------------------------------------------------------------------------


def test_switches_read_true_and_false_in_any_case() -> None:
    assert gw.parse_rules("stay=true,swaps=TRUE,shared_goal=False") == {
        "stay": True,
        "swaps": True,
        "shared_goal": False,
    }


def test_a_value_may_not_hold_another_equals_sign() -> None:
    # split at the first "=": the key is "stay", the value "a=b", which is not true or false
    with pytest.raises(
        ValueError,
        match=re.escape("rule stay must be true or false, got 'a=b' in rules 'stay=a=b'"),
    ):
        gw.parse_rules("stay=a=b")


def test_none_is_a_value_of_bump_reward_only() -> None:
    assert gw.parse_rules("bump_reward=None") == {"bump_reward": None}
    with pytest.raises(
        ValueError,
        match=re.escape("rule step_reward must be a finite number, got 'none' in rules "),
    ):
        gw.parse_rules("step_reward=none")
