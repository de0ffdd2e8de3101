"""GridWorld's construction, worked by hand (mutation kills).

Pins: the ``wait_reward`` keyword reaching the world and being validated with the default
``bump_reward`` (None), the state of a world stepped before any ``reset`` (no agent finished, no
collision counted), the error texts of an unreachable goal with thin walls and of a start on an
obstacle under ``free_states``, and trailing blanks of a layout row being ignored.

Cells are numbered row by row: in a grid of width ``W`` the cell at row ``r``, column ``c``
(from 0) is ``r * W + c``. Actions: 0 east, 1 south, 2 west, 3 north, 4 stay.
"""

from __future__ import annotations

import re

import pytest

from asf.envs import GridWorld, Layout

E, S, W, N, STAY = range(5)


def test_wait_reward_keyword_is_paid_to_a_waiting_agent() -> None:
    """``wait_reward=5`` given as a keyword is the world's rule and is paid while waiting."""
    # width 4: agent 0 at cell 0, goal 'a' at cell 1; agent 1 at cell 4, goal 'b' at cell 7
    env = GridWorld("0a..\n1..b", shared_goal=True, wait_reward=5.0)
    assert env.rules()["wait_reward"] == 5.0
    env.reset()
    # both east: agent 0 reaches its goal (an ordinary step under shared_goal), agent 1 to 5
    assert env.step([E, E]) == ((1, 5), [-1.0, -1.0], [False, False])
    # agent 0 waits on its goal (wait_reward 5), agent 1 east to 6 (not home yet: step -1)
    assert env.step([E, E]) == ((1, 6), [5.0, -1.0], [False, False])


def test_wait_reward_is_validated_with_the_default_bump_reward() -> None:
    """The default ``bump_reward`` (None) skips only its own check: ``wait_reward`` is still
    checked after it."""
    with pytest.raises(ValueError, match=r"^wait_reward must be a finite number, got nan$"):
        GridWorld("0a", wait_reward=float("nan"))


def test_a_world_steps_before_any_reset_from_its_starts() -> None:
    """A new world is at its starts, no agent finished, no collision counted yet."""
    env = GridWorld("0a")  # one row: agent 0 at cell 0, its goal at cell 1
    assert env.finished == [False]
    assert env.trial_info() == {"collisions": 0}
    # east onto the goal: goal_reward 10, finished
    assert env.step([E]) == ((1,), [10.0], [True])
    assert env.finished == [True]


def test_collisions_before_any_reset_count_from_zero() -> None:
    """The first collision of a new world (no reset) makes the count 1."""
    # "0.1" above "a.b": both move into cell 1 -> collision, both put back with -2
    env = GridWorld("0.1\na.b")
    assert env.step([E, W]) == ((0, 2), [-2.0, -2.0], [False, False])
    assert env.trial_info() == {"collisions": 1}


def _walled() -> Layout:
    # 2 x 3: agent 0 at cell 0 (row 1, column 1), goal cell 2 (row 1, column 3); agent 1 at cell
    # 3, goal cell 1. A thin wall between cells 4 and 5 cuts the way around below, so with
    # agent 1's goal (cell 1) closed agent 0 cannot reach cell 2; through cell 1 it can.
    return Layout(
        height=2, width=3, obstacles=frozenset(), starts=(0, 3), goals=(2, 1), walls={(4, 5)}
    )


def test_unreachable_goal_names_thin_walls_and_other_goals() -> None:
    """With thin walls and other goals closed, the error lists all four obstacles to a move."""
    msg = (
        "agent 0 cannot reach its goal 'a' at row 1, column 3 from its start at row 1, column 1: "
        "obstacles, thin walls, the grid's edges and the other agents' goals "
        "(closed to it with block_other_goals=True) are in the way"
    )
    with pytest.raises(ValueError, match="^" + re.escape(msg) + "$"):
        GridWorld(_walled())


def test_unreachable_goal_names_thin_walls() -> None:
    """With thin walls and other goals open, the error names obstacles, walls and edges."""
    # agent 0 at cell 0, goal cell 2 in a 1 x 3 row whose wall (1, 2) cuts it off
    lay = Layout(height=1, width=3, obstacles=frozenset(), starts=(0,), goals=(2,), walls={(1, 2)})
    msg = (
        "agent 0 cannot reach its goal 'a' at row 1, column 3 from its start at row 1, column 1: "
        "obstacles, thin walls and the grid's edges are in the way"
    )
    with pytest.raises(ValueError, match="^" + re.escape(msg) + "$"):
        GridWorld(lay, block_other_goals=False)
    assert _walled().unreachable(block_other_goals=False) == []  # through cell 1 it can


def test_free_states_refuses_a_start_on_an_obstacle() -> None:
    """A start on an obstacle (a Layout built in Python) has no free-state number."""
    # 1 x 3: agent 0 starts on the obstacle cell 0 (it can step off it), goal at cell 2
    lay = Layout(height=1, width=3, obstacles=frozenset({0}), starts=(0,), goals=(2,))
    assert GridWorld(lay).positions == (0,)  # accepted when all cells are numbered
    with pytest.raises(
        ValueError,
        match=r"^agent 0's start at row 1, column 1 is an obstacle: free_states numbers free "
        r"cells only$",
    ):
        GridWorld(lay, free_states=True)


def test_trailing_blanks_of_a_row_are_ignored() -> None:
    """Blanks after a row (an editor's trailing whitespace) are not cells."""
    assert Layout.parse("0.a   \n1.b\t") == Layout.parse("0.a\n1.b")
    # but a row's leading blanks beyond the common indentation are refused as cells
    with pytest.raises(ValueError, match=r"unknown character ' ' at row 2, column 1"):
        Layout.parse("0.a\n 1b")
