"""QLambda at the edges mutation testing found unpinned (tests/MUTANTS.md): the dense-size
refusal's name, from_context without a detector, load_state_dict's checks and what it resets,
and the visit counts of a lazy table across a refinement."""

from __future__ import annotations

import attrs
import pytest

from asf.components import BuildContext
from asf.envs import world
from asf.learners import QLambda
from asf.qtable import DENSE_LIMIT, DenseTable, LazyTable
from asf.strategies import FocusMap, MapRefinement, SingleAgentFocus


def test_a_dense_table_too_large_is_refused_by_the_learners_name() -> None:
    with pytest.raises(ValueError, match=r"^QLambda\(storage='dense'\)"):
        QLambda(DENSE_LIMIT // 2 + 1, 2)
    QLambda(DENSE_LIMIT // 2, 2, storage="lazy")  # lazy storage takes it


def test_a_learner_built_without_a_detector_records_no_per_state_statistics() -> None:
    ctx = BuildContext(world("b"), 0)
    focus = SingleAgentFocus(0, ctx.sizes)
    learner = QLambda.from_context(attrs.evolve(ctx, focus=focus))  # ctx.detector is None
    assert learner.record_by_state is False and learner.state_of_key is None


def _table(n_keys: int, n_actions: int) -> DenseTable:
    return DenseTable.from_array(
        [[float(k + a) for a in range(n_actions)] for k in range(n_keys)]  # type: ignore[arg-type]
    )


def test_load_state_dict_refuses_a_table_of_the_other_storage_or_other_actions() -> None:
    q = QLambda(3, 2)
    with pytest.raises(ValueError, match="cannot take a LazyTable of 2 actions"):
        q.load_state_dict({"visits": []}, LazyTable(3, 2))  # same actions, other storage
    with pytest.raises(ValueError, match="cannot take a DenseTable of 3 actions"):
        q.load_state_dict({"visits": []}, _table(3, 3))  # same storage, other actions


def test_load_state_dict_refuses_visit_rows_by_their_index() -> None:
    q = QLambda(3, 2, count_visits=True)
    table = _table(4, 2)
    cases = [
        ([[0, 1, 1], [1, 2]], r"visits\[1\]"),  # a count missing
        ([[0, 1, 1], [1, 2, 3, 4]], r"visits\[1\]"),  # a count too many
        ([[4, 1, 1]], r"visits\[0\]: key 4 is out of range"),  # == n_keys, the first key beyond
        ([[3, 0, 1], [3, 1, 0]], r"visits\[1\]: key 3 is out of range or repeated"),  # repeated
    ]
    for rows, match in cases:
        with pytest.raises(ValueError, match=match):
            q.load_state_dict({"visits": rows}, table)
        assert q.table.n_keys == 3 and q.visits == {}  # nothing taken from a refused state
    q.load_state_dict({"visits": [[3, 0, 1], [0, 2, 0]]}, table)  # the last key is in range
    assert q.visits == {3: [0, 1], 0: [2, 0]}


def test_load_state_dict_takes_the_table_s_key_count_and_restarts_the_trial() -> None:
    q = QLambda(3, 2, lam=0.0)
    q.update(0, 0, 1.0, 1, 0, True, False)
    q.update(1, 0, 1.0, 2, 0, True, False)
    table = _table(5, 2)
    q.load_state_dict({"visits": []}, table)
    assert q.n_keys == 5 and q.table is table and q._traces == {}
    stats = q.update(4, 1, 0.0, 0, 0, True, True)
    assert stats.step == 1  # the first update since the load
    assert q.values(4) == [4.0, 5.0 + 0.3 * (0.0 - 5.0)]


def test_a_lazy_learner_forgets_its_visit_counts_at_a_refinement() -> None:
    # A refinement that only renumbers key 0 (own state 0 is not split): a dense learner keeps
    # its counts, a lazy one drops them all (its key space may be too large to map).
    old = FocusMap(0, (3, 2))
    new = old.with_seen([1], [1])
    for storage, expected in (("dense", {0: [2, 0]}), ("lazy", {})):
        q = QLambda(old.n_keys, 2, storage=storage, count_visits=True)  # type: ignore[arg-type]
        q.update(0, 0, 0.0, 0, 0, True, False)
        q.update(0, 0, 0.0, 1, 0, True, False)
        q.update(1, 0, 0.0, 0, 0, True, True)
        assert q.visits == {0: [2, 0], 1: [1, 0]}
        q.refine(MapRefinement(old, new))
        assert q.visits == expected, storage
