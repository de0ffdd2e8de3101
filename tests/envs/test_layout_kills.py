"""``Layout``'s checks and ``Layout.unreachable`` pinned where the full mutation run found them
loose, each case worked by hand on a grid of one row (cells numbered left to right)."""

from __future__ import annotations

from typing import Any

import pytest

from asf.envs.gridworld import Layout


def row(width: int, starts: tuple[Any, ...], goals: tuple[Any, ...], **kw: Any) -> Layout:
    kw.setdefault("obstacles", frozenset())
    return Layout(height=1, width=width, starts=starts, goals=goals, **kw)


@pytest.mark.parametrize("value", [True, 2.5])
def test_a_bool_or_float_extent_is_refused(value: Any) -> None:
    with pytest.raises(
        ValueError, match=rf"^layout height must be a positive integer, got {value}$"
    ):
        Layout(height=value, width=3, obstacles=frozenset(), starts=(0,), goals=(2,))


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"starts": (True,), "goals": (2,)}, "layout starts must be cells in range(3), got True"),
        ({"starts": (0,), "goals": (9,)}, "layout goals must be cells in range(3), got 9"),
        ({"starts": (0,), "goals": (2,), "obstacles": frozenset({3})},
         "layout obstacles must be cells in range(3), got 3"),
    ],
)  # fmt: skip
def test_each_cell_group_is_checked_by_name(kw: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=f"^{message.replace('(', '[(]').replace(')', '[)]')}$"):
        row(3, **kw)


def test_walls_given_as_lists_are_pairs() -> None:
    # TOML and JSON give a wall as a list: it is kept as the tuple (0, 1)
    assert row(3, (0,), (2,), walls=[[1, 2]]).walls == frozenset({(1, 2)})


@pytest.mark.parametrize("wall", [5, (0, 1, 2), (0, 9), (2, 3)], ids=["int", "triple", "far", "n"])
def test_a_wall_that_is_not_a_pair_of_cells_is_refused_as_such(wall: Any) -> None:
    # 3 cells: 9 and 3 (= n) are outside; not "must join two adjacent cells", which comes after
    with pytest.raises(
        ValueError, match=r"^layout walls must be pairs of cells in range\(3\), got "
    ):
        row(3, (0,), (2,), walls=[wall])


def test_a_start_on_its_goal_is_reachable_even_with_goals_closed() -> None:
    # one cell, start = goal: with other goals closed that cell is closed too, and it has no
    # neighbour -- still reachable, the agent is there
    assert row(1, (0,), (0,)).unreachable(block_other_goals=True) == []


def test_a_goal_on_an_obstacle_next_to_the_start_is_unreachable() -> None:
    # (a Layout built by hand may put a goal on an obstacle): adjacency is not enough
    assert row(2, (0,), (1,), obstacles=frozenset({1})).unreachable() == [0]


def test_a_start_on_a_closed_cell_reaches_only_through_open_areas() -> None:
    # cells 0 1 2 3 4, obstacles 2 and 3; agent 1 goes 0 -> 1, so with other goals closed agent
    # 0 starts on a closed cell (1) whose open neighbour is area 0 (cell 0); its goal 4 has only
    # the closed neighbour 3: unreachable -- two closed cells are not a shared area
    lay = row(5, (1, 0), (4, 1), obstacles=frozenset({2, 3}))
    assert lay.unreachable(block_other_goals=True) == [0]
    # cells 0 1 2 3: agent 0 starts on agent 1's goal (1); open areas 0 (cell 0) and 1 (cell 2);
    # its goal 3 is next to cell 2, in area 1: reachable
    assert row(4, (1, 0), (3, 1)).unreachable(block_other_goals=True) == []
