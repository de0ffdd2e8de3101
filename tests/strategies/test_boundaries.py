"""The one-leap focus's exhaustion at its boundaries, worked by hand.

``OneLeapFocus`` is exhausted when *every* own local state sees *every* other component:
then no verdict can make it expand. A map restored from a saved state may see all others in some
own states only (a map of another focus, or a hand-edited file); it is not exhausted, and its
leap completes it.

The contracting focus, the region focus's neighbourhoods and the bookkeeping of the relevance
statistics are pinned below the same way.
"""

from __future__ import annotations

import pytest

from asf.envs import GridWorld, Layout, paper_world
from asf.qtable import DenseTable
from asf.stats import Verdict
from asf.strategies import AgentwiseFocus, OneLeapFocus, RegionFocus, SingleAgentFocus
from asf.strategies.contraction import ContractingFocus
from asf.strategies.region import _NeighbourTable, grid_neighbours
from asf.strategies.relevance import GroupedStats


def test_before_and_after_the_leap() -> None:
    f = OneLeapFocus(0, (3, 4))
    assert f.n_keys == 3 and not f.exhausted
    r = f.expand(Verdict())
    assert r is not None and (r.n_keys_before, r.n_keys_after) == (3, 12)
    assert f.exhausted
    assert f.expand(Verdict()) is None and f.n_keys == 12


def test_all_others_in_some_own_states_only_is_not_exhausted() -> None:
    # own states 0, 1, 2 of agent 0 in (3, 4): state 0 sees agent 1, states 1 and 2 see nothing:
    # 4 + 1 + 1 = 6 keys. One state short of the full map: not exhausted.
    f = OneLeapFocus(0, (3, 4))
    f.load_state_dict({"seen": [[1], [], []]})
    assert f.n_keys == 6 and not f.exhausted
    f.load_state_dict({"seen": [[1], [1], []]})
    assert f.n_keys == 9 and not f.exhausted
    r = f.expand(Verdict())
    assert r is not None and (r.n_keys_before, r.n_keys_after) == (9, 12)
    assert f.exhausted


def test_some_others_in_every_own_state_is_not_exhausted() -> None:
    # three agents (2, 2, 2): agent 1 sees only agent 0 in both own states (2 + 2 = 4 keys);
    # exhausted needs both others (0 and 2) in both states (4 + 4 = 8 keys)
    f = OneLeapFocus(1, (2, 2, 2))
    f.load_state_dict({"seen": [[0], [0]]})
    assert f.n_keys == 4 and not f.exhausted
    f.load_state_dict({"seen": [[0, 2], [0]]})
    assert f.n_keys == 6 and not f.exhausted
    f.load_state_dict({"seen": [[0, 2], [0, 2]]})
    assert f.n_keys == 8 and f.exhausted
    assert f.expand(Verdict()) is None


def test_a_single_component_is_exhausted_from_the_start() -> None:
    # no other component: the own state is already the full state (len(sizes) - 1 == 0)
    f = OneLeapFocus(0, (5,))
    assert f.exhausted and f.n_keys == 5
    assert f.expand(Verdict()) is None
    assert SingleAgentFocus(0, (5, 5)).exhausted


# -- contraction ------------------------------------------------------------------------------


def test_contracting_focus_defaults_and_what_it_takes_from_the_inner_focus() -> None:
    inner = OneLeapFocus(1, (3, 4))
    f = ContractingFocus(inner)
    assert (f.min_visits, f.min_children, f.every) == (10, 2, 1)
    assert (f.agent, f.sizes, f.observes) == (1, (3, 4), inner.observes)
    assert f.state_dict()["calls"] == 0


def test_contraction_is_checked_every_so_many_calls() -> None:
    # agent 0 of (2, 2) after the leap: keys 2 s + o. Both keys of state 0 prefer action 0 and
    # have min_visits updates: state 0 is idle. With every=2, only the 2nd, 4th, ... call acts.
    f = ContractingFocus(OneLeapFocus(0, (2, 2)), min_visits=1, every=2)
    assert f.expand(Verdict()) is not None and f.n_keys == 4
    table = DenseTable.from_array([[1.0, 0.0], [2.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    visits = {0: [1, 0], 1: [1, 0], 2: [0, 1], 3: [1, 0]}
    assert f.contraction(table, visits) is None  # call 1: not checked
    assert f.state_dict()["calls"] == 1 and f.n_keys == 4
    r = f.contraction(table, visits)  # call 2: state 0 contracts
    assert r is not None and (r.n_keys_before, r.n_keys_after) == (3, 4)
    assert f.map.seen == ((), (1,)) and f.state_dict()["calls"] == 2


def test_a_state_is_idle_only_if_its_keys_share_a_greedy_action() -> None:
    # three actions; state 0: keys 0, 1 greedy on 0 and on 1 (they share only the non-greedy 2)
    # -> not idle; state 1: keys 2, 3 both greedy on 2 -> idle; ties count as greedy.
    f = ContractingFocus(OneLeapFocus(0, (2, 2)), min_visits=1)
    f.expand(Verdict())
    rows = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 3.0], [2.0, 0.0, 2.0]]
    visits = {k: [1, 0, 0] for k in range(4)}
    assert f.idle_states(DenseTable.from_array(rows), visits) == [1]
    # fewer updates than min_visits: no evidence, nothing idle
    f2 = ContractingFocus(OneLeapFocus(0, (2, 2)), min_visits=2)
    f2.expand(Verdict())
    assert f2.idle_states(DenseTable.from_array(rows), visits) == []


def test_contracting_focus_passes_the_verdict_on() -> None:
    # a region focus expands where the verdict says: state 1 of agent 0 in (4, 4) -> 3 + 4 keys
    f = ContractingFocus(RegionFocus(0, (4, 4)))
    r = f.expand(Verdict(frozenset({1})))
    assert r is not None and f.n_keys == 7
    assert f.map.seen == ((), (1,), (), ())


def test_contracting_focus_from_context_refuses_a_non_class() -> None:
    # refused before the context is read (the name may come from a saved file)
    with pytest.raises(TypeError, match=r"^inner must be a ComponentFocus subclass, got 5$"):
        ContractingFocus.from_context(None, inner=5)  # type: ignore[arg-type]


# -- region -----------------------------------------------------------------------------------


def test_neighbour_table_range_is_half_open() -> None:
    table = _NeighbourTable(((1,), (0, 2), (1,)))
    assert table(2) == (1,)
    with pytest.raises(ValueError, match=r"^state must be in range\(3\), got 3$"):
        table(3)
    with pytest.raises(ValueError, match=r"^state must be in range\(3\), got -1$"):
        table(-1)


def test_grid_neighbours_refuses_a_non_integer_agent() -> None:
    with pytest.raises(TypeError, match=r"^agent must be an integer, got '0'$"):
        grid_neighbours(paper_world("b"), 1, agent="0")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^agent must be an integer, got True$"):
        grid_neighbours(paper_world("b"), 1, agent=True)


def test_grid_neighbours_of_a_single_agent_world_numbering_free_cells() -> None:
    # "0#." / "..a": free cells 0, 2, 3, 4, 5 are local states 0, 1, 2, 3, 4
    env = GridWorld(Layout.parse("0#.\n..a"), free_states=True)
    nb = grid_neighbours(env, 1)
    assert nb(0) == (2,)  # cell 0: only cell 3 below (cell 1 is an obstacle)
    assert nb(1) == (4,)  # cell 2: only cell 5 below
    assert nb(3) == (2, 4)  # cell 4: cells 3 and 5 (1 above is an obstacle)


# -- relevance, agentwise ---------------------------------------------------------------------


def test_grouped_stats_counts_cells_and_groups() -> None:
    st = GroupedStats(0, (2, 3, 2), window=None)
    assert st.n_groups() == 0
    st.add(0, (0, 1, 0), 1.0)  # cell 0: one cell record, groups (0, s1=1) and (0, s2=0)
    assert st.n_groups() == 3
    st.add(0, (0, 2, 0), 1.0)  # adds the group (0, s1=2)
    assert st.n_groups() == 4
    st.add(1, (0, 2, 0), 1.0)  # a second cell: 1 + 2 more
    assert st.n_groups() == 7


def test_agentwise_describe_counts_the_states_of_each_component_set() -> None:
    f = AgentwiseFocus(0, (4, 2, 2))
    f.load_state_dict(f.state_dict() | {"seen": [[1, 2], [], [1, 2], [1]]})
    d = f.describe()
    assert d["agent_sets"] == {"1,2": 2, "-": 1, "1": 1}
    assert d["expanded_states"] == 3 and d["components"] == [1, 2]
