"""RegionFocus's checks of verdicts, neighbourhoods and saved state, and ``grow=False``.

Pinned where mutation testing found them loose. The focus is agent 0 of three components with
sizes ``(4, 2, 2)`` (own states 0..3; the others are 1 and 2), the neighbourhood a line:
``s - 1`` and ``s + 1`` where those are own states.
"""

from __future__ import annotations

from typing import Any

import pytest

from asf.stats import Verdict
from asf.strategies.region import RegionFocus


def line(s: int) -> tuple[int, ...]:
    return tuple(t for t in (s - 1, s + 1) if 0 <= t < 4)


def focus(**kw: Any) -> RegionFocus:
    return RegionFocus(0, (4, 2, 2), neighbours=line, **kw)


# -- verdicts and neighbourhoods ----------------------------------------------------------------


@pytest.mark.parametrize("bad", [True, 1.5, 4])
def test_verdict_states_must_be_integer_own_states(bad: Any) -> None:
    # a bool is not a state (True == 1 would pass the range check), nor a float; 4 is out of range
    f = focus()
    with pytest.raises(ValueError, match="verdict states"):
        f.targets(Verdict(frozenset({bad})))
    assert f.targets(Verdict(frozenset({3}))) == frozenset({2, 3})


@pytest.mark.parametrize("bad", [4, True, 2.0])
def test_neighbours_must_give_integer_own_states(bad: Any) -> None:
    f = RegionFocus(0, (4, 2, 2), neighbours=lambda s: (bad,))
    with pytest.raises(ValueError, match=r"neighbours\(0\)"):
        f.targets(Verdict(frozenset({0})))
    g = RegionFocus(0, (4, 2, 2), neighbours=lambda s: (3,))
    assert g.targets(Verdict(frozenset({0}))) == frozenset({0, 3})


def test_without_grow_an_expanded_named_state_is_no_target() -> None:
    f = focus(grow=False)
    assert f.targets(Verdict(frozenset({1}))) == frozenset({0, 1, 2})
    f.expand(Verdict(frozenset({1})))
    assert f.region == frozenset({0, 1, 2})
    # state 1 sees the others already: neither it nor its neighbourhood is a target
    assert f.targets(Verdict(frozenset({1}))) == frozenset()
    assert f.targets(Verdict(frozenset({1, 3}))) == frozenset({2, 3})
    # with grow (the default) it still names itself and its neighbours
    g = focus()
    g.expand(Verdict(frozenset({1})))
    assert g.targets(Verdict(frozenset({1}))) == frozenset({0, 1, 2})


# -- the saved state ----------------------------------------------------------------------------


def saved(**changes: Any) -> dict[str, Any]:
    st = focus().state_dict()
    assert st["components"] == [1, 2]
    assert st["neighbours"] == [[1], [0, 2], [1, 3], [2]]
    return {**st, **changes}


@pytest.mark.parametrize("comps", [[], [2, 1], [1, 1], [0], [0, 1], [3]])
def test_load_refuses_components_not_sorted_other_components(comps: list[int]) -> None:
    # empty, unsorted, repeated, the own component 0, or no component at all (3)
    f = focus()
    with pytest.raises(ValueError, match="components"):
        f.load_state_dict(saved(components=comps))


def test_load_takes_a_subset_of_components() -> None:
    f = focus()
    f.load_state_dict(saved(components=[2]))
    assert f.components == (2,)
    f.expand(Verdict(frozenset({0})))
    assert f.map.seen == ((2,), (2,), (), ())
    assert f.region == frozenset({0, 1})


@pytest.mark.parametrize(
    "table",
    [
        [[1], [0, 2], [1, 3]],  # a row short
        [[1], [0, 2], [1, 3], [2], [3]],  # a row too many
    ],
)
def test_load_refuses_a_neighbour_table_with_other_than_one_row_per_state(
    table: list[list[int]],
) -> None:
    f = focus()
    with pytest.raises(ValueError, match="neighbours"):
        f.load_state_dict(saved(neighbours=table))


def test_load_refuses_neighbours_outside_the_own_states() -> None:
    f = focus()
    with pytest.raises(ValueError, match=r"neighbours\[0\]"):
        f.load_state_dict(saved(neighbours=[[4], [0, 2], [1, 3], [2]]))
    # the largest own state is fine
    f.load_state_dict(saved(neighbours=[[3], [0, 2], [1, 3], [2]]))
    assert f.targets(Verdict(frozenset({0}))) == frozenset({0, 3})
