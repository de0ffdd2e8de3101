"""RegionFocus: expand only the named local states and their neighbourhood."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Sequence

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asf.agent import Agent
from asf.detectors.per_state import PerStateDeltaQDetector
from asf.envs import GridWorld, Layout, paper_world
from asf.experiments import run_trials
from asf.exploration import EpsilonGreedy
from asf.learners import QLambda
from asf.stats import Verdict
from asf.strategies import FocusMap, FullStateFocus
from asf.strategies.region import RegionFocus, grid_neighbours
from asf.testing import check_focus_strategy
from tests import hyp


@st.composite
def neighbour_maps(draw: st.DrawFn, n_own: int) -> Callable[[int], tuple[int, ...]] | None:
    """``None`` or a random map state -> a few states (not necessarily symmetric)."""
    if draw(st.booleans()):
        return None
    table = draw(
        st.lists(
            st.lists(st.integers(0, n_own - 1), max_size=3).map(tuple),
            min_size=n_own,
            max_size=n_own,
        )
    )
    return lambda s: table[s]


#: ``(agent, sizes, neighbours, verdict state sets)``
Problem = tuple[int, tuple[int, ...], Callable[[int], tuple[int, ...]] | None, list[frozenset[int]]]


@st.composite
def region_problems(draw: st.DrawFn) -> Problem:
    """``(agent, sizes, neighbours, verdict state sets)``."""
    agent, sizes = draw(hyp.focus_problems(max_joint=512))
    n_own = sizes[agent]
    nb = draw(neighbour_maps(n_own))
    verdicts = draw(
        st.lists(
            st.frozensets(st.integers(0, n_own - 1), min_size=1, max_size=3), min_size=1, max_size=5
        )
    )
    return agent, sizes, nb, verdicts


# -- which states expand -------------------------------------------------------------------------


@settings(max_examples=120, deadline=None)
@given(problem=region_problems(), grow=st.booleans())
def test_expands_exactly_the_named_states_and_their_neighbours(
    problem: Problem,
    grow: bool,
) -> None:
    agent, sizes, nb, verdicts = problem
    focus = RegionFocus(agent, sizes, neighbours=nb, grow=grow)
    others = tuple(j for j in range(len(sizes)) if j != agent)
    expected: set[int] = set()
    for states in verdicts:
        region_before = frozenset(expected)
        for s in states:
            if grow or s not in region_before:
                expected |= set(nb(s)) if nb is not None else set()
            expected.add(s)
        assert focus.region == region_before
        refinement = focus.expand(Verdict(states))
        assert focus.region == frozenset(expected)
        for s in range(sizes[agent]):
            assert focus.map.sees(s) == (others if s in expected else ())
        assert (refinement is None) == (focus.region == region_before)


@settings(max_examples=50, deadline=None)
@given(problem=region_problems(), data=st.data())
def test_refinement_and_values_preserved_over_expansion_sequences(
    problem: Problem,
    data: st.DataObject,
) -> None:
    """key(s) == parent(key'(s)) and every joint state reads the same values, dense and lazy."""
    agent, sizes, nb, verdicts = problem
    focus = RegionFocus(agent, sizes, neighbours=nb)
    dense, lazy = data.draw(hyp.table_pairs(focus.n_keys, 3))
    joints = hyp.all_joint_states(sizes)
    for states in verdicts:
        old_keys = {s: focus.key(s) for s in joints}
        old_values = {s: hyp.bits(dense.rows[old_keys[s]]) for s in joints}
        refinement = focus.expand(Verdict(states))
        if refinement is None:
            assert all(focus.key(s) == old_keys[s] for s in joints)
            continue
        dense, lazy = dense.refine(refinement), lazy.refine(refinement)
        for s in joints:
            new = focus.key(s)
            assert refinement.parent(new) == old_keys[s]
            assert hyp.bits(dense.rows[new]) == old_values[s]
            assert hyp.bits(lazy.rows[new]) == old_values[s]
        assert dense.n_keys == focus.n_keys


@settings(max_examples=60, deadline=None)
@given(problem=hyp.focus_problems(max_joint=512), states=st.data())
def test_outside_the_region_keys_are_the_single_agent_keys(
    problem: tuple[int, tuple[int, ...]], states: st.DataObject
) -> None:
    agent, sizes = problem
    named = states.draw(st.frozensets(st.integers(0, sizes[agent] - 1), min_size=1))
    focus = RegionFocus(agent, sizes)
    focus.expand(Verdict(named))
    by_own: dict[int, set[int]] = {}
    for s in hyp.all_joint_states(sizes):
        by_own.setdefault(s[agent], set()).add(focus.key(s))
    n_others = int(np.prod([n for j, n in enumerate(sizes) if j != agent]))
    for own, keys in by_own.items():
        assert len(keys) == (n_others if own in named else 1)


def test_unlocalised_verdicts() -> None:
    sizes = (6, 6)
    full = FullStateFocus(0, sizes)
    focus = RegionFocus(0, sizes)
    focus.expand(Verdict(None))
    assert focus.map == full.map and focus.exhausted
    assert focus.expand(Verdict(frozenset({1}))) is None
    declining = RegionFocus(0, sizes, unlocalised="decline")
    assert declining.expand(Verdict(None)) is None and declining.n_keys == 6
    assert not declining.exhausted


def test_components_option_adds_only_those() -> None:
    focus = RegionFocus(1, (3, 4, 5), components=[2])
    focus.expand(Verdict(frozenset({0, 3})))
    assert [focus.map.sees(s) for s in range(4)] == [(2,), (), (), (2,)]
    assert focus.region == frozenset({0, 3})
    assert focus.expand(Verdict(frozenset({0}))) is None  # already sees component 2 there


def test_grow_false_does_not_grow_around_expanded_states() -> None:
    chain = lambda s: [t for t in (s - 1, s + 1) if 0 <= t < 10]  # noqa: E731
    growing = RegionFocus(0, (10, 2), neighbours=chain)
    fixed = RegionFocus(0, (10, 2), neighbours=chain, grow=False)
    for f in (growing, fixed):
        f.expand(Verdict(frozenset({5})))
        assert f.region == frozenset({4, 5, 6})
    assert growing.expand(Verdict(frozenset({5}))) is None  # neighbours already in the region
    growing.expand(Verdict(frozenset({6})))
    assert growing.region == frozenset({4, 5, 6, 7})
    assert fixed.expand(Verdict(frozenset({6}))) is None
    assert fixed.region == frozenset({4, 5, 6})


def test_describe() -> None:
    focus = RegionFocus(0, (5, 5), neighbours=lambda s: [(s + 1) % 5])
    r = focus.expand(Verdict(frozenset({4})))
    assert r is not None and r.describe()["states"] == [0, 4]
    assert r.describe()["components"] == [1]
    d = focus.describe()
    assert d["region"] == [0, 4] and d["n_keys"] == 3 + 2 * 5 and d["expanded_states"] == 2


# -- grid neighbourhoods -------------------------------------------------------------------------


def bfs_distances(layout: Layout, start: int, closed: set[int]) -> dict[int, int]:
    """Move distances from ``start`` through open cells (a reference implementation)."""
    dist = {start: 0}
    todo = deque([start])
    while todo:
        cell = todo.popleft()
        r, c = layout.coords(cell)
        for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            nxt = rr * layout.width + cc
            if 0 <= rr < layout.height and 0 <= cc < layout.width and nxt not in closed:
                if nxt not in dist:
                    dist[nxt] = dist[cell] + 1
                    todo.append(nxt)
    return dist


@settings(max_examples=60, deadline=None)
@given(layout=hyp.layouts(max_height=5, max_width=6), radius=st.integers(0, 4), data=st.data())
def test_grid_neighbours_are_the_cells_within_radius_moves(
    layout: Layout, radius: int, data: st.DataObject
) -> None:
    agent = data.draw(st.none() | st.integers(0, layout.n_agents - 1))
    nb = grid_neighbours(layout, radius, agent=agent)
    closed = set(layout.obstacles)
    if agent is not None:
        closed |= {g for j, g in enumerate(layout.goals) if j != agent}
    for cell in range(layout.n_cells):
        got = nb(cell)
        assert list(got) == sorted(got)
        dist = bfs_distances(layout, cell, closed)
        assert set(got) == {t for t, d in dist.items() if 0 < d <= radius}
        assert not set(got) & closed
        if radius:
            assert set(got) >= set(grid_neighbours(layout, radius - 1, agent=agent)(cell))
        for t in got:  # symmetric between open cells
            if cell not in closed:
                assert cell in nb(t)


def test_grid_neighbourhood_of_the_passage_grows_with_the_radius() -> None:
    env = paper_world("b")  # the passage is cell 12 (row 3, column 3)
    assert grid_neighbours(env, 0)(12) == ()
    assert grid_neighbours(env, 1)(12) == (7, 17)
    assert grid_neighbours(env, 2)(12) == (2, 6, 7, 8, 16, 17, 18, 22)
    # agent 0 cannot enter agent 1's goal (cell 4) but agent 1 can enter nothing of agent 0's
    assert 4 in grid_neighbours(env, 1)(3)
    assert 4 not in grid_neighbours(env, 1, agent=0)(3)


def test_region_focus_with_grid_neighbours() -> None:
    env = paper_world("b")
    focus = RegionFocus(0, env.state_sizes, neighbours=grid_neighbours(env, 1, agent=0))
    focus.expand(Verdict(frozenset({12})))
    assert focus.region == frozenset({7, 12, 17})
    assert focus.n_keys == 22 + 3 * 25


# -- learning with it ----------------------------------------------------------------------------


def _agents(env: GridWorld, radius: int) -> list[Agent]:
    agents = []
    for i in range(env.n_agents):
        focus = RegionFocus(i, env.state_sizes, neighbours=grid_neighbours(env, radius, agent=i))
        learner = QLambda(focus.n_keys, 5, record_by_state=True, state_of_key=focus.local_state)
        detector = PerStateDeltaQDetector(w=32, sigma=8)
        agents.append(Agent(i, learner, focus, detector, EpsilonGreedy(0.3)))
    return agents


def test_learning_on_world_b_expands_a_small_region() -> None:
    env = paper_world("b")
    agents = _agents(env, 1)
    res = run_trials(env, agents, 30, np.random.default_rng(3))
    assert res.expansions, "a conflict world must make the region grow"
    for ag in agents:
        focus = ag.focus
        assert isinstance(focus, RegionFocus)
        assert ag.learner.table.n_keys == focus.n_keys
        region = focus.region
        assert region and len(region) < 25
        assert not region & env.layout.obstacles
        full = 25 * 25
        assert focus.n_keys == (25 - len(region)) + len(region) * 25 < full
    for e in res.expansions:
        assert e.added["components"] == [1 - e.agent]
        assert isinstance(e.added["states"], list) and e.added["states"]


def test_expansion_in_an_agent_preserves_every_joint_states_values() -> None:
    env = paper_world("b")
    [ag0, ag1] = _agents(env, 1)
    rng = np.random.default_rng(0)
    run_trials(env, [ag0, ag1], 3, rng)
    joints = hyp.all_joint_states(env.state_sizes)
    focus = ag0.focus
    values = {s: list(ag0.learner.values(focus.key(s))) for s in joints}
    refinement = focus.expand(Verdict(frozenset({12, 7})))  # what Agent does on a verdict
    assert refinement is not None
    ag0.learner.refine(refinement)
    for s in joints:
        assert list(ag0.learner.values(focus.key(s))) == values[s]


# -- conformance and validation ------------------------------------------------------------------


def _ring(sizes: Sequence[int], agent: int) -> Callable[[int], Iterable[int]]:
    n = sizes[agent]
    return lambda s: [(s + 1) % n, (s - 1) % n]


@pytest.mark.parametrize(
    "make",
    [
        lambda a, s: RegionFocus(a, s),
        lambda a, s: RegionFocus(a, s, neighbours=_ring(s, a)),
        lambda a, s: RegionFocus(a, s, neighbours=_ring(s, a), grow=False, unlocalised="decline"),
        lambda a, s: RegionFocus(a, s, components=[j for j in range(len(s)) if j != a][:1]),
    ],
    ids=["plain", "ring", "ring-fixed-decline", "one-component"],
)
def test_conformance(make: Callable[[int, Sequence[int]], RegionFocus]) -> None:
    check_focus_strategy(make)


def test_conformance_with_grid_neighbours() -> None:
    # The suite's own components have 2-5 states: fold them onto a 3x3 grid's cells.
    layout = Layout.parse("0.a\n.#.\n1.b")
    nb = grid_neighbours(layout, 1)

    def make(agent: int, sizes: Sequence[int]) -> RegionFocus:
        n = sizes[agent]
        return RegionFocus(agent, sizes, neighbours=lambda s: [t for t in nb(s % 9) if t < n])

    check_focus_strategy(make)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"neighbours": 3}, TypeError, "neighbours must be a callable"),
        ({"components": [0]}, ValueError, r"components must be a non-empty set of other"),
        ({"components": [5]}, ValueError, r"components must be a non-empty set of other"),
        ({"components": []}, ValueError, r"components must be a non-empty set of other"),
        ({"components": "x"}, TypeError, "components must be an iterable"),
        ({"unlocalised": "some"}, ValueError, "unlocalised must be 'all' or 'decline'"),
        ({"grow": 1}, TypeError, "grow must be True or False"),
    ],
)
def test_validation(kwargs: dict[str, object], error: type[Exception], match: str) -> None:
    with pytest.raises(error, match=match):
        RegionFocus(0, (4, 4, 4), **kwargs)  # type: ignore[arg-type]


def test_bad_verdict_states_and_neighbours() -> None:
    focus = RegionFocus(0, (4, 4))
    with pytest.raises(ValueError, match=r"verdict states must be own local states in range\(4\)"):
        focus.expand(Verdict(frozenset({4})))
    bad = RegionFocus(0, (4, 4), neighbours=lambda s: [s + 10])
    with pytest.raises(ValueError, match=r"neighbours\(1\) must give own local states"):
        bad.expand(Verdict(frozenset({1})))
    assert bad.n_keys == 4  # nothing changed


@pytest.mark.parametrize(
    ("args", "error", "match"),
    [
        (("world", 1), TypeError, "world must be a GridWorld or a Layout"),
        ((None, -1), ValueError, "radius must be an integer >= 0"),
        ((None, 1.5), ValueError, "radius must be an integer >= 0"),
    ],
)
def test_grid_neighbours_validation(
    args: tuple[object, object], error: type[Exception], match: str
) -> None:
    world = args[0] if args[0] is not None else paper_world("a")
    with pytest.raises(error, match=match):
        grid_neighbours(world, args[1])  # type: ignore[arg-type]


def test_grid_neighbours_agent_and_cell_validation() -> None:
    env = paper_world("a")
    with pytest.raises(ValueError, match=r"agent must be in range\(2\)"):
        grid_neighbours(env, 1, agent=2)
    with pytest.raises(ValueError, match=r"cell must be in range\(25\)"):
        grid_neighbours(env, 1)(25)


def test_focus_map_is_the_general_mechanism() -> None:
    focus = RegionFocus(0, (4, 3))
    focus.expand(Verdict(frozenset({2})))
    assert focus.map == FocusMap(0, (4, 3), [(), (), (1,), ()])
    assert focus.n_keys == 6


def test_grid_neighbours_cross_no_thin_wall_and_number_free_cells_as_the_world_does() -> None:
    from asf.envs import world

    env = world("tunnel2goal")  # free cells numbered, thin walls around the tunnel (row 2)
    assert env.free_states and env.layout.walls
    nb = grid_neighbours(env, 1)
    state = {env.cell_of(k): k for k in range(env.state_sizes[0])}

    def cells(cell: int) -> list[int]:
        return sorted(env.cell_of(t) for t in nb(state[cell]))

    assert cells(5) == [0, 6]  # (1, 0): the wall below it closes (2, 0)
    assert cells(10) == [11]  # the goal (2, 0): walls above and below
    assert cells(14) == [9, 13, 19]  # (2, 4): the tunnel's open end
    isr = world("isr")  # obstacles are not states: neighbours are states of free cells
    nb_isr = grid_neighbours(isr, 2)
    for k in range(isr.state_sizes[0]):
        assert all(0 <= t < isr.state_sizes[0] for t in nb_isr(k))
    with pytest.raises(ValueError, match=r"range\(43\)"):
        nb_isr(43)
