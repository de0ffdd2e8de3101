"""QLambda at the edges the broader tests pass over: contraction, the trace cutoff, trace keys.

Each example is worked by hand; the mutants they were written against are in tests/MUTANTS.md.
"""

from __future__ import annotations

import pytest

from asf.learners import QLambda
from asf.strategies.component import FocusMap, MapRefinement

# Two own states, the other agent in 2 states: coarse keys s (2), fine keys 2 s + o (4).
COARSE = FocusMap(0, (2, 2))
FINE = COARSE.with_seen(None, (1,))
R = MapRefinement(COARSE, FINE)  # parent(k) = k // 2


def contracted() -> QLambda:
    """A learner refined to the 4 fine keys, trained by hand, with one live trace, coarsened.

    alpha 0.5, gamma 0.5, lam 1 (traces decay by 0.5 a step). Terminal updates
    (``delta = r - Q``, traces cleared after each):

    * key 0, action 0, r 4: Q(0, 0) = 0.5 * 4 = 2
    * key 1, action 0, r 8 twice: Q(1, 0) = 4, then 4 + 0.5 * (8 - 4) = 6
    * key 2, action 1, r 2: Q(2, 1) = 1

    then a non-terminal update of key 3, action 1, r 0, next key 3 (all zero): delta 0, nothing
    changes, the trace of (3, 1) lives on at 0.5.

    Visits: 0: [1, 0], 1: [2, 0], 2: [0, 1], 3: [0, 1]. Coarsening (visit-weighted means):

    * coarse 0 from keys 0 (weight 1) and 1 (weight 2): (1 * 2 + 2 * 6) / 3 = 14 / 3, and 0
    * coarse 1 from keys 2 and 3 (weight 1 each): 0, and (1 + 0) / 2 = 0.5
    """
    q = QLambda(2, 2, alpha=0.5, gamma=0.5, lam=1.0, count_visits=True)
    q.refine(R)
    for key, action, reward in [(0, 0, 4.0), (1, 0, 8.0), (1, 0, 8.0), (2, 1, 2.0)]:
        q.update(key, action, reward, key, 0, True, True)
    stats = q.update(3, 1, 0.0, 3, 0, True, False)
    assert stats.n_changed == 0 and len(q._traces) == 1
    assert q.values(1) == [6.0, 0.0]
    q.coarsen(R)
    return q


def test_coarsen_switches_to_the_merged_rows_and_key_count() -> None:
    q = contracted()
    assert q.n_keys == 2 and q.table.n_keys == 2
    assert q.values(0) == [14.0 / 3.0, 0.0]
    assert q.values(1) == [0.0, 0.5]
    assert q.visits == {0: [3, 0], 1: [0, 2]}


def test_learning_goes_on_in_the_merged_table_with_no_trace_left() -> None:
    q = contracted()
    # terminal update of coarse key 1, action 0, r 2: delta = 2 - 0, Q(1, 0) = 0.5 * 2 = 1.
    # Only that entry changes: the trace of fine key 3 was dropped with the fine table.
    stats = q.update(1, 0, 2.0, 1, 0, True, True)
    assert (stats.abs_change, stats.n_changed, stats.td_error) == (1.0, 1, 2.0)
    assert q.values(1) == [1.0, 0.5]
    assert q.table.to_numpy().tolist() == [[14.0 / 3.0, 0.0], [1.0, 0.5]]
    # non-terminal, coarse key 0, action 1 (still 0), next key 1: delta = 0 + 0.5 * max(1, 0.5)
    # - 0 = 0.5, Q(0, 1) = 0.5 * 0.5 = 0.25
    stats = q.update(0, 1, 0.0, 1, 0, True, False)
    assert stats.td_error == 0.5 and q.values(0) == [14.0 / 3.0, 0.25]
    assert q.visits == {0: [3, 1], 1: [1, 2]}


@pytest.mark.parametrize("cutoff", [0.25, 0.3])
def test_a_trace_decayed_to_the_cutoff_is_dropped(cutoff: float) -> None:
    # alpha 0.5, gamma 0.5, lam 0.5: a trace decays to 0.25 after its first update; 0.25 is not
    # above the cutoff 0.25 (nor 0.3), so it is dropped at once.
    q = QLambda(5, 1, alpha=0.5, gamma=0.5, lam=0.5, trace_cutoff=cutoff)
    s = q.update(0, 0, 1.0, 1, 0, True, False)  # delta 1: Q(0) = 0.5
    assert (s.abs_change, s.n_changed) == (0.5, 1)
    assert q._traces == {}
    s = q.update(1, 0, 1.0, 2, 0, True, False)  # delta 1: Q(1) = 0.5, Q(0) untouched
    assert (s.abs_change, s.n_changed) == (0.5, 1)
    assert [q.values(k)[0] for k in range(3)] == [0.5, 0.5, 0.0]


def test_a_trace_just_above_the_cutoff_is_kept() -> None:
    # the same with cutoff 0.2: the trace of key 0 (0.25 > 0.2) gets 0.5 * 1 * 0.25 = 0.125
    q = QLambda(5, 1, alpha=0.5, gamma=0.5, lam=0.5, trace_cutoff=0.2)
    q.update(0, 0, 1.0, 1, 0, True, False)
    s = q.update(1, 0, 1.0, 2, 0, True, False)
    assert (s.abs_change, s.n_changed) == (0.625, 2)
    assert [q.values(k)[0] for k in range(3)] == [0.625, 0.5, 0.0]
    # after the second decay key 0's trace is 0.0625 (dropped), key 1's 0.25 (kept)
    assert len(q._traces) == 1


def test_accumulating_traces_are_keyed_key_times_actions_plus_action() -> None:
    # The compiled engine hands a run's traces back to the learner keyed so
    # (asf/engine/_runner.py: eid = key * n_actions + action); a Python update after it must
    # find the same trace, so the key is part of the learner's contract.
    q = QLambda(4, 3, gamma=1.0, lam=1.0, trace="accumulating", trace_cutoff=0.0)
    for key, action in [(2, 1), (0, 2), (2, 1), (3, 0)]:
        q.update(key, action, 0.0, key, 0, True, False)
    assert sorted(q._traces) == [2, 7, 9]  # 0*3 + 2, 2*3 + 1, 3*3 + 0
    assert q._traces[7][2] == 2.0  # (2, 1) visited twice, no decay (gamma lam = 1)
