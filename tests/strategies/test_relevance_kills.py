"""The relevance measure's plain-data forms, pinned where mutation testing found them loose.

What this file pins, worked by hand: ``Anova.to_dict`` and ``Relevance.to_dict`` (their keys and
which values become ``None``); the counts of ``n_samples`` over a subset of own states; and
``GroupedStats.load_state_dict`` / ``RelevanceMeasure.load_state_dict``: a saved state round-trips,
and each malformed entry (a list of the wrong length, a count that is not finite, a cell or joint
state out of range, a window too small) is refused with an error that names it.

The small ``GroupedStats`` of :func:`grouped` (agent 0, sizes ``(2, 3, 2)``) holds three updates:
values 1 and 3 in cell 0 (own state 0; agents 1 and 2 in states 1, 0 and 2, 1) and value 2 in
cell 1 (own state 1; agents 1 and 2 in states 0, 1).
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from asf.strategies.relevance import Anova, GroupedStats, Relevance, RelevanceMeasure

SIZES = (2, 3, 2)


def grouped(window: int | None = 4) -> GroupedStats:
    st = GroupedStats(0, SIZES, window=window)
    st.add(0, (0, 1, 0), 1.0)
    st.add(0, (0, 2, 1), 3.0)
    st.add(1, (1, 0, 1), 2.0)
    return st


def saved(**changes: Any) -> dict[str, Any]:
    """The state of :func:`grouped`, with ``changes`` applied."""
    st = grouped().state_dict()
    st.update(changes)
    return st


def load(state: dict[str, Any]) -> GroupedStats:
    st = GroupedStats(0, SIZES, window=None)
    st.load_state_dict(state)
    return st


# -- the plain-data forms of the results ----------------------------------------------------------


def test_anova_to_dict_keeps_finite_values_and_drops_nan_and_inf() -> None:
    a = Anova(10, 0.5, 0.25, 3.0, 2, 7, 0.125)
    assert a.to_dict() == {
        "n": 10,
        "eta2": 0.5,
        "epsilon2": 0.25,
        "f": 3.0,
        "df_between": 2,
        "df_within": 7,
        "p_value": 0.125,
    }
    # only the non-finite floats become None; finite floats and ints stay
    assert Anova(4, 0.0, 0.0, math.nan, 0, 2, 1.0).to_dict() == {
        "n": 4,
        "eta2": 0.0,
        "epsilon2": 0.0,
        "f": None,
        "df_between": 0,
        "df_within": 2,
        "p_value": 1.0,
    }
    assert Anova(4, 1.0, 1.0, math.inf, 1, 2, 0.0).to_dict()["f"] is None


def test_relevance_to_dict_names_every_field() -> None:
    a = Anova(10, 0.5, 0.25, 3.0, 2, 7, 0.125)
    b = Anova(10, 0.75, 0.5, math.inf, 2, 7, 0.0)
    with_time = Relevance(1, 0.25, 0.125, False, a, b).to_dict()
    assert with_time == {
        "agent": 1,
        "score": 0.25,
        "p_value": 0.125,
        "evidence": False,
        "overall": a.to_dict(),
        "same_step": b.to_dict(),
    }
    assert with_time["same_step"]["eta2"] == 0.75  # the same-step analysis, not None
    without = Relevance(2, 0.25, 0.125, True, a, None).to_dict()
    assert without == {
        "agent": 2,
        "score": 0.25,
        "p_value": 0.125,
        "evidence": True,
        "overall": a.to_dict(),
        "same_step": None,
    }


# -- counts over a subset of own states -----------------------------------------------------------


def test_n_samples_counts_only_the_states_asked_for() -> None:
    st = grouped()
    # two updates in own state 0, one in own state 1
    assert (st.n_samples(), st.n_samples([0]), st.n_samples([1]), st.n_samples([])) == (3, 2, 1, 0)
    m = RelevanceMeasure(0, SIZES, window=None)
    m.add(0, (0, 1, 0), 1.0, action=0, step=1)
    m.add(1, (1, 0, 1), 2.0, action=0, step=1)
    m.add(1, (1, 2, 1), 2.0, action=1, step=2)
    assert (m.n_samples(), m.n_samples([0]), m.n_samples([1])) == (3, 1, 2)


# -- GroupedStats.load_state_dict -----------------------------------------------------------------


def test_grouped_state_round_trips() -> None:
    st = grouped().state_dict()
    # cell 0 holds 1 and 3 (n 2, sum 4), cell 1 holds 2; the groups key is cell * size_j + s_j;
    # in own state 0 the within-cell sum of squares is (1 - 2)^2 + (3 - 2)^2 = 2, and each other
    # agent puts 1 and 3 into groups of their own, so it explains all of it (SSB = 2)
    assert st == {
        "window": 4,
        "count": 3,
        "cells": [[0, 2.0, 4.0], [1, 1.0, 2.0]],
        "groups": [
            [[1, 1.0, 1.0], [2, 1.0, 3.0], [3, 1.0, 2.0]],
            [[0, 1.0, 1.0], [1, 1.0, 3.0], [3, 1.0, 2.0]],
        ],
        "n": [2, 1],
        "k": [1, 1],
        "sst": [2.0, 0.0],
        "ssb": [[2.0, 0.0], [2.0, 0.0]],
        "g": [[2, 1], [2, 1]],
        "recent": [[0, [0, 1, 0], 1.0], [0, [0, 2, 1], 3.0], [1, [1, 0, 1], 2.0]],
    }
    back = load(st)
    assert back.state_dict() == st
    assert back.window == 4 and back.n_samples([0]) == 2


@pytest.mark.parametrize("window", [None, 2])
def test_grouped_state_with_no_window_or_the_smallest_round_trips(window: int | None) -> None:
    st = grouped(window).state_dict()
    back = load(st)
    assert back.window == window
    assert back.state_dict() == st
    # window 2 keeps the last two updates: the value 1 of the first has left
    assert back.n_samples() == (3 if window is None else 2)


def test_grouped_state_with_a_cell_beyond_int64_round_trips() -> None:
    # cells are arbitrary Python integers (up to 2**200 when read back), not int64
    st = GroupedStats(0, SIZES, window=4)
    st.add(2**63, (0, 1, 0), 1.0)
    saved_state = st.state_dict()
    assert saved_state["cells"] == [[2**63, 1.0, 1.0]]
    assert load(saved_state).state_dict() == saved_state


@pytest.mark.parametrize(
    ("change", "what"),
    [
        ({"window": 1}, r"^window must be in \[2, "),
        ({"groups": [[]]}, r"^groups must have 2 items, got 1$"),
        ({"groups": [[], [], []]}, r"^groups must have 2 items, got 3$"),
        ({"n": [2, 1, 0]}, r"^n must have 2 items, got 3$"),
        ({"k": [1, 1, 0]}, r"^k must have 2 items, got 3$"),
        ({"sst": [2.0, 0.0, 0.0]}, r"^sst must have 2 items, got 3$"),
        ({"ssb": [[2.0, 0.0]]}, r"^ssb must have 2 items, got 1$"),
        ({"ssb": [[2.0, 0.0]] * 3}, r"^ssb must have 2 items, got 3$"),
        ({"ssb": [[2.0, 0.0, 0.0], [2.0, 0.0]]}, r"^ssb must have 2 items, got 3$"),
        ({"g": [[2, 1]]}, r"^g must have 2 items, got 1$"),
        ({"g": [[2, 1]] * 3}, r"^g must have 2 items, got 3$"),
        ({"g": [[2, 1, 0], [2, 1]]}, r"^g must have 2 items, got 3$"),
        ({"cells": [[0, 2.0]]}, r"^cells\[0\] must have 3 items, got 2$"),
        ({"cells": [[0, math.nan, 4.0]]}, r"^cells\[0\] must be finite, got nan$"),
        ({"cells": [[0, math.inf, 4.0]]}, r"^cells\[0\] must be finite, got inf$"),
        ({"cells": [[2**200 + 1, 1.0, 1.0]]}, r"^cells\[0\] must be in \[0, "),
        ({"recent": [[0, [0, 1, 0], 1.0]] * 5}, r"^recent may have at most 4 items, got 5$"),
        ({"recent": [[0, [0, 1, 0]]]}, r"^recent\[0\] must have 3 items, got 2$"),
        ({"recent": [[0, [0, 1], 1.0]]}, r"^recent\[0\] must have 3 items, got 2$"),
        ({"recent": [[0, [0, 1, 0, 0], 1.0]]}, r"^recent\[0\] must have 3 items, got 4$"),
        ({"recent": [[0, [0, 3, 0], 1.0]]}, r"^recent\[0\]: joint state \(0, 3, 0\) outside"),
        ({"recent": [[0, [2, 0, 0], 1.0]]}, r"^recent\[0\]: joint state \(2, 0, 0\) outside"),
        ({"recent": [[2**200 + 1, [0, 1, 0], 1.0]]}, r"^recent\[0\] must be in \[0, "),
    ],
)
def test_grouped_state_refuses_each_malformed_entry(change: dict[str, Any], what: str) -> None:
    # sizes (2, 3, 2), agent 0: two own states, two other agents, three components; window 4;
    # a state value equal to its component's size is already outside
    with pytest.raises(ValueError, match=what):
        load(saved(**change))


def test_grouped_state_cell_bounds_are_zero_and_two_to_the_200() -> None:
    # the bounds are checked on cells (and on recent updates, above); a recent update must also
    # be in the sums: cell 0 from joint (0, 1, 0) has group keys 0 * 3 + 1 = 1 (agent 1, three
    # states) and 0 * 2 + 0 = 0 (agent 2, two states)
    st = saved(
        cells=[[0, 1.0, 1.0], [2**200, 1.0, 1.0]],
        groups=[[[1, 1.0, 1.0]], [[0, 1.0, 1.0]]],
        recent=[[0, [0, 1, 0], 1.0]],
    )
    back = load(st)
    assert back.state_dict()["cells"] == [[0, 1.0, 1.0], [2**200, 1.0, 1.0]]
    assert [r[0] for r in back.state_dict()["recent"]] == [0]


@pytest.mark.parametrize(
    ("cells", "groups"),
    [
        ([[1, 1.0, 1.0]], [[[1, 1.0, 1.0]], [[0, 1.0, 1.0]]]),  # cell 0 not in cells
        ([[0, 1.0, 1.0]], [[[1, 1.0, 1.0]], [[1, 1.0, 1.0]]]),  # agent 2's group key 0 missing
        ([[0, 1.0, 1.0]], [[[2, 1.0, 1.0]], [[0, 1.0, 1.0]]]),  # agent 1's group key 1 missing
    ],
    ids=["cell", "group-2", "group-1"],
)
def test_grouped_state_refuses_a_recent_update_missing_from_the_sums(
    cells: list[Any], groups: list[Any]
) -> None:
    # the window would take it out of sums that never held it (a KeyError, steps later)
    st = saved(cells=cells, groups=groups, recent=[[0, [0, 1, 0], 1.0]])
    with pytest.raises(
        ValueError, match=r"^recent\[0\]: cell 0 with joint state \(0, 1, 0\) is not"
    ):
        load(st)


# -- RelevanceMeasure.load_state_dict and state_dict ----------------------------------------------


def test_measure_without_time_control_saves_and_restores_no_same_step() -> None:
    m = RelevanceMeasure(0, SIZES, window=4, control_time=False, min_df=1)
    m.add(0, (0, 1, 0), 1.0, action=0)
    st = m.state_dict()
    assert st["min_df"] == 1 and st["same_step"] is None
    # loaded into a measure with time control: the same-step analysis goes away
    back = RelevanceMeasure(0, SIZES, window=4)
    back.load_state_dict(st)
    assert back.min_df == 1 and back.same_step is None
    assert back.state_dict() == st
    sc = back.scores()
    assert set(sc) == {1, 2} and sc[1].same_step is None
    assert sc[1].overall.n == 1


def test_measure_with_time_control_restores_its_same_step_analysis() -> None:
    m = RelevanceMeasure(0, SIZES, window=3)
    m.add(0, (0, 1, 0), 1.0, action=0, step=1)
    st = m.state_dict()
    back = RelevanceMeasure(0, SIZES, window=None, control_time=False)
    back.load_state_dict(st)
    assert back.same_step is not None and back.same_step.window == 3
    assert back.state_dict() == st


def test_measure_state_refuses_min_df_below_one() -> None:
    m = RelevanceMeasure(0, SIZES)
    with pytest.raises(ValueError, match=r"^min_df must be in \[1, "):
        m.load_state_dict(m.state_dict() | {"min_df": 0})
