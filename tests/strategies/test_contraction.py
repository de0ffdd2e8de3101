"""Contraction: merging keys again (DenseTable.coarsen, QLambda.coarsen, ContractingFocus)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from asf import Agent, EpsilonGreedy, NeverDetector, OneLeapFocus, QLambda, Verdict
from asf.envs import paper_world
from asf.experiments import make_agents, run_trials
from asf.qtable import DenseTable
from asf.strategies.component import FocusMap, MapRefinement
from asf.strategies.contraction import ContractingFocus
from asf.testing import check_focus_strategy
from tests import hyp


@st.composite
def coarse_fine(draw: st.DrawFn) -> tuple[FocusMap, FocusMap]:
    """A focus map and a refinement of it by a random expansion sequence."""
    agent, sizes = draw(hyp.focus_problems())
    coarse = draw(hyp.focus_maps(agent, sizes))
    fine = coarse
    for states, comps in draw(hyp.expansion_sequences(agent, sizes)):
        fine = fine.with_seen(states, comps)
    return coarse, fine


@st.composite
def coarsening_cases(draw: st.DrawFn):  # type: ignore[no-untyped-def]
    coarse, fine = draw(coarse_fine())
    q = draw(hyp.q_arrays(fine.n_keys, 3))
    visited = draw(st.lists(st.integers(0, fine.n_keys - 1), unique=True, max_size=fine.n_keys))
    counts = draw(
        st.lists(
            st.lists(st.integers(0, 20), min_size=3, max_size=3),
            min_size=len(visited),
            max_size=len(visited),
        )
    )
    return coarse, fine, q, dict(zip(visited, counts, strict=True))


def _groups(coarse: FocusMap, fine: FocusMap) -> dict[int, list[int]]:
    r = MapRefinement(coarse, fine)
    out: dict[int, list[int]] = {}
    for k in range(fine.n_keys):
        out.setdefault(r.parent(k), []).append(k)
    return out


@given(coarse_fine(), st.data())
def test_refining_then_coarsening_back_is_the_identity(maps, data) -> None:  # type: ignore[no-untyped-def]
    coarse, fine = maps
    q = data.draw(hyp.q_arrays(coarse.n_keys, 3))
    table = DenseTable.from_array(q)
    r = MapRefinement(coarse, fine)
    back = table.refine(r).coarsen(r).to_numpy()
    assert hyp.bits(back.ravel()) == hyp.bits(q.ravel())


@given(coarsening_cases())
def test_merged_values_follow_the_documented_rule(case) -> None:  # type: ignore[no-untyped-def]
    coarse, fine, q, visits = case
    # Means of values of wildly different magnitude (±1e300) cancel catastrophically; the rule
    # is about Q-values, so keep magnitudes in a range where a mean is meaningful.
    q = np.clip(np.nan_to_num(q), -1e6, 1e6)
    r = MapRefinement(coarse, fine)
    merged = DenseTable.from_array(q).coarsen(r, visits).to_numpy()
    assert merged.shape == (coarse.n_keys, 3)
    w = np.zeros_like(q)
    for k, c in visits.items():
        w[k] = sum(c)  # one weight per key: its updates over all actions
    for c, children in _groups(coarse, fine).items():
        rows, weights = q[children], w[children]
        for a in range(3):
            col, wa, m = rows[:, a], weights[:, a], merged[c, a]
            assert col.min() <= m <= col.max()
            tol = 1e-9 * max(1.0, float(np.abs(col).max()))
            if col.min() == col.max():
                assert m == col[0]
            elif np.count_nonzero(wa) == 1:
                assert m == col[np.flatnonzero(wa)[0]]
            elif wa.sum() > 0:
                assert m == pytest.approx(np.average(col, weights=wa), abs=tol)
            else:
                assert m == pytest.approx(col.mean(), abs=tol)
        # an action greedy in every visited child stays greedy (up to rounding)
        visited = [i for i in range(len(children)) if weights[i].sum() > 0]
        shared = set(range(3))
        for i in visited:
            shared &= set(np.flatnonzero(rows[i] == rows[i].max()).tolist())
        tol = 1e-9 * max(1.0, float(np.abs(rows).max()))
        for a in shared if visited else ():
            assert merged[c, a] >= merged[c].max() - tol


def _coarsen_whole_table(q: np.ndarray, r: MapRefinement, visits: dict) -> np.ndarray:  # type: ignore[type-arg]
    """DenseTable.coarsen as it was written before it merged only the groups of several
    children: the rule applied to the whole table through numpy (the reference)."""
    n_coarse, n_actions = r.n_keys_before, q.shape[1]
    parents = r.parents()
    per_key = np.zeros(len(q))
    if visits:
        keys = np.fromiter(visits.keys(), np.int64, len(visits))
        per_key[keys] = [float(sum(v)) for v in visits.values()]
    w = np.repeat(per_key[:, None], n_actions, axis=1)
    shape = (n_coarse, n_actions)

    def group_sum(values):  # type: ignore[no-untyped-def]
        out = np.zeros(shape)
        np.add.at(out, parents, values)
        return out

    wsum = group_sum(w)
    counts = np.bincount(parents, minlength=n_coarse).astype(np.float64)[:, None]
    weighted = group_sum(w * q) / np.where(wsum > 0, wsum, 1.0)
    plain = group_sum(q) / counts
    merged = np.where(wsum > 0, weighted, plain)
    lo = np.full(shape, np.inf)
    hi = np.full(shape, -np.inf)
    np.minimum.at(lo, parents, q)
    np.maximum.at(hi, parents, q)
    merged = np.clip(merged, lo, hi)
    merged = np.where(lo == hi, lo, merged)
    n_visited = group_sum((w > 0).astype(np.float64))
    only = group_sum(np.where(w > 0, q, 0.0))
    return np.asarray(DenseTable.from_array(np.where(n_visited == 1, only, merged)).to_numpy())


@given(coarsening_cases())
def test_coarsening_gives_the_whole_table_computation_bit_for_bit(case) -> None:  # type: ignore[no-untyped-def]
    coarse, fine, q, visits = case
    r = MapRefinement(coarse, fine)
    table = DenseTable.from_array(q)
    before = hyp.bits(table.to_numpy().ravel())
    merged = table.coarsen(r, visits)
    expected = _coarsen_whole_table(q, r, visits)
    assert merged.n_keys == coarse.n_keys and merged.n_actions == 3
    assert len({id(row) for row in merged.rows}) == merged.n_keys  # a list of its own per key
    assert not {id(row) for row in merged.rows} & {id(row) for row in table.rows}
    got = merged.to_numpy()
    # NaN payloads aside, every value has the reference's bit pattern (-0.0 and 0.0 differ)
    nan = np.isnan(expected)
    assert np.array_equal(np.isnan(got), nan)
    assert hyp.bits(got[~nan]) == hyp.bits(expected[~nan])
    assert hyp.bits(table.to_numpy().ravel()) == before  # the coarsened table is left alone


def test_coarsening_keeps_the_reference_signs_of_zero() -> None:
    # state 1 splits in two keys; states 0 and 2 only renumber. A visited only child's -0.0
    # becomes 0.0 in the whole-table rule (0.0 + x), an unvisited one's stays -0.0.
    coarse = FocusMap(0, (3, 2))
    fine = coarse.with_seen([1], (1,))
    r = MapRefinement(coarse, fine)
    q = np.array([[-0.0, 1.0], [-0.0, -0.0], [-0.0, 2.0], [-0.0, -1.0]])
    for visits in ({0: [1, 0], 1: [0, 2]}, {3: [0, 1], 2: [1, 1]}, {}):
        got = DenseTable.from_array(q).coarsen(r, visits).to_numpy()
        assert hyp.bits(got.ravel()) == hyp.bits(_coarsen_whole_table(q, r, visits).ravel())


def test_qlambda_coarsen_adds_visit_counts_and_refine_keeps_renumbered_ones() -> None:
    coarse = FocusMap(0, (3, 2))
    fine = coarse.with_seen([1], (1,))
    r = MapRefinement(coarse, fine)
    q = QLambda(coarse.n_keys, 2, lam=0.0, count_visits=True)
    for key, action in [(0, 0), (0, 0), (1, 1), (2, 0)]:
        q.update(key, action, -1.0, key, 0, True, False)
    assert q.visits == {0: [2, 0], 1: [0, 1], 2: [1, 0]}
    q.refine(r)
    # state 0 and 2 are only renumbered (keys 0 and 3); state 1 split into keys 1 and 2
    assert q.visits == {0: [2, 0], 3: [1, 0]}
    q.update(1, 0, -1.0, 1, 0, True, False)
    q.update(2, 0, -1.0, 2, 0, True, False)
    q.coarsen(r)
    assert q.table.n_keys == coarse.n_keys
    assert q.visits == {0: [2, 0], 1: [2, 0], 2: [1, 0]}


def test_lazy_tables_cannot_contract_and_say_so() -> None:
    env = paper_world("b")
    focus = ContractingFocus(OneLeapFocus(0, env.state_sizes))
    with pytest.raises(ValueError, match="count_visits=True"):
        Agent(0, QLambda(focus.n_keys, 5), focus, NeverDetector())
    with pytest.raises(ValueError, match="storage='dense'"):
        Agent(
            0, QLambda(focus.n_keys, 5, storage="lazy", count_visits=True), focus, NeverDetector()
        )


def test_contracting_focus_validates_its_parameters() -> None:
    with pytest.raises(TypeError, match="ComponentFocus"):
        ContractingFocus("one-leap")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="min_visits"):
        ContractingFocus(OneLeapFocus(0, (4, 4)), min_visits=0)


def test_contraction_drops_states_whose_keys_agree_on_the_greedy_action() -> None:
    sizes = (3, 2)
    focus = ContractingFocus(OneLeapFocus(0, sizes), min_visits=2)
    assert focus.expand(Verdict()) is not None
    # keys: state s, other agent at o -> 2 * s + o
    q = np.array([[1.0, 0.0], [2.0, 0.0], [0.0, 1.0], [1.0, 0.0], [5.0, 0.0], [4.0, 1.0]])
    visits = {k: [3, 0] for k in range(6)}
    table = DenseTable.from_array(q)
    assert focus.idle_states(table, visits) == [0, 2]
    r = focus.contraction(table, visits)
    assert r is not None
    assert focus.map.seen == ((), (1,), ())
    merged = table.coarsen(r, visits).to_numpy()
    assert merged.tolist() == [[1.5, 0.0], [0.0, 1.0], [1.0, 0.0], [4.5, 0.5]]


def test_built_in_contracting_focus_passes_the_conformance_suite() -> None:
    check_focus_strategy(lambda a, s: ContractingFocus(OneLeapFocus(a, s), min_visits=1))


def _contracting_agents(env, seed_detector_from="asf"):  # type: ignore[no-untyped-def]
    base = make_agents(env, seed_detector_from)
    agents = []
    for i in range(env.n_agents):
        focus = ContractingFocus(OneLeapFocus(i, env.state_sizes), min_visits=5)
        learner = QLambda(focus.n_keys, 5, count_visits=True)
        agents.append(Agent(i, learner, focus, base[i].detector, EpsilonGreedy(0.3)))
    return agents


def test_a_run_with_contraction_is_deterministic_and_records_contractions() -> None:
    runs = []
    for _ in range(2):
        env = paper_world("b")
        res = run_trials(env, _contracting_agents(env), 60, np.random.default_rng(3))
        runs.append(res)
    assert runs[0] == runs[1]
    kinds = [e.kind for e in runs[0].expansions]
    assert "expand" in kinds and "contract" in kinds
    for e in runs[0].expansions:
        if e.kind == "contract":
            assert e.step == 0 and e.n_keys_after < e.n_keys_before
            assert e.added["components"] and e.added["states"]
