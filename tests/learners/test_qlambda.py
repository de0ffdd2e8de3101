"""QLambda: one-step Q-learning at λ = 0, a dense-trace Q(λ) reference, exact update statistics,
bounded traces, refinement and parameter validation."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from asf.learners import QLambda
from asf.qtable import DenseTable, LazyTable
from asf.stats import Verdict
from asf.strategies import FocusMap, MapRefinement, OneLeapFocus
from tests import hyp

N_KEYS = 12
N_ACTIONS = 3

modes = hyp.qlambda_modes()
rates = hyp.qlambda_rates()


def _learner(values: npt.NDArray[np.float64], **kwargs: object) -> QLambda:
    """A QLambda whose table holds ``values`` (written through ``rows``, as a learner writes)."""
    n_keys, n_actions = values.shape
    q = QLambda(n_keys, n_actions, **kwargs)  # type: ignore[arg-type]
    rows = q.table.rows
    # a lazy table keeps some rows untouched (they read the initial value 0.0)
    for k in range(n_keys):
        if isinstance(q.table, DenseTable) or values[k].any():
            rows[k][:] = values[k].tolist()
    return q


def _values(q: QLambda) -> npt.NDArray[np.float64]:
    return q.table.snapshot()


def _initial(
    data: st.DataObject, n_keys: int = N_KEYS, n_actions: int = N_ACTIONS
) -> npt.NDArray[np.float64]:
    arr = data.draw(hyp.q_arrays(n_keys, n_actions), label="initial Q")
    # rows of zeros give the lazy backend untouched rows
    zero = data.draw(st.lists(st.booleans(), min_size=n_keys, max_size=n_keys), label="zero rows")
    arr[np.array(zero)] = 0.0
    return arr


# -- λ = 0 is one-step Q-learning ---------------------------------------------------------------


def one_step_q_learning(
    table: list[list[float]], transitions: Sequence[hyp.Transition], alpha: float, gamma: float
) -> None:
    """Eq. 3.1 of the paper, written out: Q(s,a) += α (r + γ max_b Q(s',b) - Q(s,a))."""
    for t in transitions:
        q = table[t.key][t.action]
        target = t.reward if t.terminal else t.reward + gamma * max(table[t.next_key])
        table[t.key][t.action] = q + alpha * (target - q)


@given(
    mode=modes,
    rate=rates,
    seq=hyp.transition_sequences(N_KEYS, N_ACTIONS, max_size=100),
    data=st.data(),
)
def test_lambda_zero_is_one_step_q_learning(
    mode: dict[str, object], rate: dict[str, float], seq: list[hyp.Transition], data: st.DataObject
) -> None:
    init = _initial(data)
    q = _learner(init, **mode, **{**rate, "lam": 0.0})
    ref = init.tolist()
    q.start_trial()
    for t in seq:
        stats = q.update(*t)
        before = [row[:] for row in ref]
        one_step_q_learning(ref, [t], rate["alpha"], rate["gamma"])
        assert stats.n_changed == int(ref[t.key][t.action] != before[t.key][t.action])
        assert q._traces == {}  # λ = 0 keeps no trace beyond the update
    assert _values(q).tolist() == ref


# -- a dense-trace reference of the documented update -------------------------------------------


class DenseTraceQLambda:
    """Q(λ) with a full eligibility matrix: the update of the QLambda docstring, applied to every
    entry, with the same trace rules (replacing clears the other actions of the key; traces at or
    below the cut-off are zeroed; Watkins's cut after a non-greedy next action; cut at the end)."""

    def __init__(
        self,
        values: npt.NDArray[np.float64],
        alpha: float,
        gamma: float,
        lam: float,
        trace: str,
        watkins: bool,
        trace_cutoff: float,
    ) -> None:
        self.q = values.copy()
        self.e = np.zeros_like(values)
        self.alpha, self.gamma, self.lam = alpha, gamma, lam
        self.trace, self.watkins, self.cutoff = trace, watkins, trace_cutoff

    def update(self, t: hyp.Transition) -> float:
        q, e = self.q, self.e
        if t.terminal:
            delta = t.reward - q[t.key, t.action]
        else:
            delta = t.reward + self.gamma * q[t.next_key].max() - q[t.key, t.action]
        if self.trace == "replacing":
            e[t.key, :] = 0.0
            e[t.key, t.action] = 1.0
        else:
            e[t.key, t.action] += 1.0
        traced = e > 0
        q[traced] = q[traced] + (self.alpha * delta) * e[traced]
        if t.terminal or (self.watkins and not t.next_greedy):
            e[:] = 0.0
        else:
            e *= self.gamma * self.lam
            e[e <= self.cutoff] = 0.0
        return float(delta)


@settings(max_examples=100)
@given(
    mode=modes,
    rate=rates,
    seq=hyp.transition_sequences(N_KEYS, N_ACTIONS, min_size=5, max_size=80),
    data=st.data(),
)
def test_qlambda_equals_a_dense_trace_reference(
    mode: dict[str, object], rate: dict[str, float], seq: list[hyp.Transition], data: st.DataObject
) -> None:
    init = _initial(data)
    q = _learner(init, **mode, **rate)
    ref = DenseTraceQLambda(init, trace=mode["trace"], watkins=mode["watkins"], **rate)  # type: ignore[arg-type]
    q.start_trial()
    for t in seq:
        stats = q.update(*t)
        delta = ref.update(t)
        assert stats.td_error == delta
        assert _values(q).tolist() == ref.q.tolist()
        live = ref.e > 0
        # one trace per key (replacing) or per key-action pair (accumulating)
        n_live = live.any(axis=1).sum() if mode["trace"] == "replacing" else live.sum()
        assert len(q._traces) == int(n_live)


# -- the update statistics are exact ------------------------------------------------------------


@settings(max_examples=100)
@given(
    mode=modes,
    rate=rates,
    seq=hyp.transition_sequences(N_KEYS, N_ACTIONS, min_size=5, max_size=80, terminal_weight=1),
    data=st.data(),
)
def test_update_stats_equal_a_brute_force_diff(
    mode: dict[str, object], rate: dict[str, float], seq: list[hyp.Transition], data: st.DataObject
) -> None:
    init = _initial(data)
    n_states = 4
    q = _learner(init, **mode, **rate, record_by_state=True, state_of_key=lambda k: k % n_states)
    q.start_trial()
    for t in seq:
        before = _values(q)
        stats = q.update(*t)
        after = _values(q)
        changed = after != before
        assert stats.n_changed == int(changed.sum())
        diff = np.abs(after - before)[changed]
        assert math.isclose(stats.abs_change, float(diff.sum()), rel_tol=1e-12, abs_tol=0.0)
        # per own local state (key % 4 here)
        assert stats.by_state is not None
        expected: dict[int, tuple[float, int]] = {}
        for k, a in zip(*np.nonzero(changed), strict=True):
            s = int(k) % n_states
            d = float(abs(after[k, a] - before[k, a]))
            prev = expected.get(s, (0.0, 0))
            expected[s] = (prev[0] + d, prev[1] + 1)
        assert set(stats.by_state) == set(expected)
        for s, (total, count) in expected.items():
            assert stats.by_state[s][1] == count
            assert math.isclose(stats.by_state[s][0], total, rel_tol=1e-12, abs_tol=0.0)
        # statistics say nothing changed exactly when ΔQ is undefined
        assert (stats.delta_q is None) == (stats.n_changed == 0)
        event(f"changed entries: {min(stats.n_changed, 2)}{'+' if stats.n_changed >= 2 else ''}")
        if t.terminal or (mode["watkins"] and not t.next_greedy):
            assert q._traces == {}
        if t.terminal:
            q.start_trial()


def _trace_view(q: QLambda) -> list[tuple[int, int, int, float]]:
    """The trace set as (id, key, action, eligibility), in its order (not the rows it points to)."""
    return [(eid, rec[3], rec[1], rec[2]) for eid, rec in q._traces.items()]


@settings(max_examples=100)
@given(
    mode=modes,
    rate=rates,
    seq=hyp.transition_sequences(N_KEYS, N_ACTIONS, min_size=5, max_size=80, terminal_weight=1),
    n_states=st.integers(1, N_KEYS),
    data=st.data(),
)
def test_recording_by_state_only_observes_the_update(
    mode: dict[str, object],
    rate: dict[str, float],
    seq: list[hyp.Transition],
    n_states: int,
    data: st.DataObject,
) -> None:
    """One update path: per-state recording changes no value, trace or statistic, and its
    per-state sums add up to the global ones."""
    init = _initial(data)
    plain = _learner(init, **mode, **rate)
    calls: list[int] = []

    def state_of_key(k: int) -> int:
        calls.append(k)
        return k % n_states

    rec = _learner(init, **mode, **rate, record_by_state=True, state_of_key=state_of_key)
    plain.start_trial()
    rec.start_trial()
    for t in seq:
        a, b = plain.update(*t), rec.update(*t)
        assert a.by_state is None and b.by_state is not None
        assert a._replace(by_state=None) == b._replace(by_state=None)  # floats bit for bit
        assert _values(plain).tobytes() == _values(rec).tobytes()
        assert _trace_view(plain) == _trace_view(rec)
        assert sum(n for _, n in b.by_state.values()) == b.n_changed
        assert all(n > 0 for _, n in b.by_state.values())
        assert math.isclose(
            sum(d for d, _ in b.by_state.values()), b.abs_change, rel_tol=1e-12, abs_tol=0.0
        )
        assert set(b.by_state) <= {k % n_states for k in range(N_KEYS)}
        if t.terminal:
            plain.start_trial()
            rec.start_trial()
    # a trace's state is looked up once, when its first change is recorded
    assert len(calls) <= len(seq)


def test_update_stats_without_by_state() -> None:
    q = QLambda(4, 2, alpha=0.5, gamma=0.9, lam=0.0)
    stats = q.update(0, 1, 1.0, 1, 0, True, False)
    assert stats == (0.5, 1, None, 1.0, 0, 1, 1.0, 1)
    assert q.update(2, 0, -1.0, 3, 0, True, False).step == 2
    q.start_trial()
    assert q.update(2, 0, -1.0, 3, 0, True, False).step == 1
    assert stats.delta_q == 0.5
    # a zero TD error changes nothing
    q2 = QLambda(4, 2, lam=0.5)
    stats = q2.update(0, 0, 0.0, 1, 0, True, False)
    assert (stats.abs_change, stats.n_changed, stats.delta_q) == (0.0, 0, None)


# -- traces stay bounded ------------------------------------------------------------------------


def trace_bound(gamma: float, lam: float, cutoff: float, trace: str) -> int:
    """Largest number of traces that can survive an update.

    Each update visits one trace entry (a key for replacing traces, a key-action pair for
    accumulating ones), so the surviving entries were last visited ``i = 1, 2, ...`` updates ago
    (one decay per update), all different. A replacing trace is then ``(γλ)^i``; an accumulating
    one at most ``(γλ)^i (1 + γλ + (γλ)^2 + ...) = (γλ)^i / (1 - γλ)``. It survives while above
    the cut-off ``c``: ``i < L`` with ``L = log(c) / log(γλ)`` (replacing) or
    ``L = log(c (1 - γλ)) / log(γλ)`` (accumulating). At most ``ceil(L) - 1`` ages qualify; we
    allow ``ceil(L)`` for rounding in the repeated products.
    """
    g = gamma * lam
    scale = 1.0 if trace == "replacing" else 1.0 - g
    return max(0, math.ceil(hyp.log_ratio(cutoff * scale, g)))


@settings(max_examples=80)
@given(
    trace=st.sampled_from(["replacing", "accumulating"]),
    gamma=st.sampled_from([0.5, 0.9, 0.95, 1.0]),
    lam=st.sampled_from([0.3, 0.5, 0.9]),
    cutoff=st.sampled_from([0.2, 0.05, 1e-2, 1e-4]),
    watkins=st.booleans(),
    seq=st.lists(
        st.tuples(st.integers(0, 199), st.integers(0, 1), st.sampled_from([-1.0, 0.5, 10.0])),
        min_size=1,
        max_size=150,
    ),
)
def test_traces_stay_bounded(
    trace: str,
    gamma: float,
    lam: float,
    cutoff: float,
    watkins: bool,
    seq: list[tuple[int, int, float]],
) -> None:
    bound = trace_bound(gamma, lam, cutoff, trace)
    q = QLambda(200, 2, gamma=gamma, lam=lam, trace=trace, watkins=watkins, trace_cutoff=cutoff)  # type: ignore[arg-type]
    q.start_trial()
    longest = 0
    for i, (k, a, r) in enumerate(seq):
        nk = seq[i + 1][0] if i + 1 < len(seq) else k
        q.update(k, a, r, nk, 0, True, False)  # greedy: Watkins's cut never applies
        longest = max(longest, len(q._traces))
        assert len(q._traces) <= bound
    event(f"longest trace list reached the bound - 1: {longest >= bound - 1}")


def test_trace_bound_is_reached_and_exact() -> None:
    """With distinct keys visited in a row the bound of the docstring is attained (not loose)."""
    for trace, gamma, lam, cutoff in [
        ("replacing", 0.9, 0.5, 0.01),
        ("accumulating", 0.95, 0.5, 1e-4),
    ]:
        q = QLambda(100, 2, gamma=gamma, lam=lam, trace=trace, trace_cutoff=cutoff)  # type: ignore[arg-type]
        lengths = []
        for k in range(60):
            q.update(k, 0, 1.0, k + 1, 0, True, False)
            lengths.append(len(q._traces))
        g = gamma * lam
        # a single visit decays as (γλ)^i: it survives while (γλ)^i > c
        assert max(lengths) == math.ceil(hyp.log_ratio(cutoff, g)) - 1
        assert max(lengths) <= trace_bound(gamma, lam, cutoff, trace)


def test_two_traces_that_fall_below_the_cutoff_in_one_step_both_go() -> None:
    """Worked by hand: accumulating traces, γλ = 0.5, cut-off 0.3.

    Pair X = (0, 0) is visited at steps 1 and 2, Y = (1, 0) at step 3, Z = (2, 0) at step 4.
    After each step's decay: X 0.5, 0.75, 0.375, 0.1875; Y 0.5, 0.25; Z 0.5. At step 4 both X
    (0.1875) and Y (0.25) reach the cut-off: only Z is left, and step 5 no longer moves X or Y.
    """
    q = QLambda(6, 2, alpha=0.5, gamma=1.0, lam=0.5, trace="accumulating", trace_cutoff=0.3)
    for key, nxt in [(0, 0), (0, 1), (1, 2), (2, 3)]:
        q.update(key, 0, 0.0, nxt, 0, True, False)  # zero TD errors: the values stay 0
    assert _trace_view(q) == [(2 * 2 + 0, 2, 0, 0.5)]
    q.update(3, 1, 1.0, 4, 0, True, False)
    assert [row[0] for row in q.table.rows[:3]] == [0.0, 0.0, 0.5 * 1.0 * 0.5]
    assert q.values(3) == [0.0, 0.5]


def test_watkins_cut_and_naive_traces() -> None:
    cut = QLambda(10, 2, watkins=True)
    naive = QLambda(10, 2, watkins=False)
    for q in (cut, naive):
        q.update(0, 0, 1.0, 1, 1, True, False)
        q.update(1, 1, 1.0, 2, 1, False, False)  # the next action is exploratory
    assert cut._traces == {}
    assert len(naive._traces) == 2
    naive.update(2, 0, 1.0, 3, 0, True, True)  # terminal: every trace ends
    assert naive._traces == {}
    naive.update(3, 0, 1.0, 4, 0, True, False)
    naive.start_trial()
    assert naive._traces == {}


# -- refinement ---------------------------------------------------------------------------------


@given(
    problem=hyp.focus_problems(max_joint=2000),
    mode=modes,
    data=st.data(),
)
def test_refine_preserves_values_and_clears_traces(
    problem: tuple[int, tuple[int, ...]], mode: dict[str, object], data: st.DataObject
) -> None:
    agent, sizes = problem
    focus = OneLeapFocus(agent, sizes)
    q = QLambda(focus.n_keys, N_ACTIONS, **mode)  # type: ignore[arg-type]
    seq = data.draw(
        hyp.transition_sequences(
            focus.n_keys, N_ACTIONS, min_size=1, max_size=30, terminal_weight=0
        )
    )
    for t in seq:
        q.update(*t._replace(next_greedy=True))
    assert q._traces  # the last update left a trace
    joints = hyp.all_joint_states(sizes)
    before = [hyp.bits(q.values(focus.key(s))) for s in joints]
    refinement = focus.expand(Verdict())
    assert refinement is not None
    q.refine(refinement)
    assert q._traces == {}
    assert q.n_keys == q.table.n_keys == focus.n_keys
    assert isinstance(q.table, DenseTable if mode["storage"] == "dense" else LazyTable)
    assert [hyp.bits(q.values(focus.key(s))) for s in joints] == before
    # learning goes on over the new keys
    s = joints[-1]
    stats = q.update(focus.key(s), 0, 5.0, focus.key(joints[0]), 0, True, False)
    assert stats.n_changed == 1


def test_refine_with_a_partial_map_refinement() -> None:
    old = FocusMap(0, (3, 2))
    new = old.with_seen([1], [1])
    q = QLambda(old.n_keys, 2, lam=0.0)
    q.update(1, 0, 4.0, 0, 0, True, True)
    q.refine(MapRefinement(old, new))
    assert q.table.n_keys == 4
    v = 0.3 * 4.0
    assert [q.values(k) for k in range(4)] == [[0.0, 0.0], [v, 0.0], [v, 0.0], [0.0, 0.0]]


# -- parameter validation -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "value", "allowed"),
    [
        ("alpha", 0.0, "(0, 1]"),
        ("alpha", -0.3, "(0, 1]"),
        ("alpha", 1.5, "(0, 1]"),
        ("gamma", -0.01, "[0, 1]"),
        ("gamma", 1.01, "[0, 1]"),
        ("lam", -1.0, "[0, 1]"),
        ("lam", 2.0, "[0, 1]"),
        ("trace_cutoff", 1.0, "[0, 1)"),
        ("trace_cutoff", -1e-3, "[0, 1)"),
    ],
)
def test_rates_are_validated(name: str, value: float, allowed: str) -> None:
    with pytest.raises(ValueError) as info:
        QLambda(4, 2, **{name: value})  # type: ignore[arg-type]
    assert str(info.value) == f"{name} must be in {allowed}, got {value!r}"


@pytest.mark.parametrize("name", ["alpha", "gamma", "lam", "trace_cutoff"])
def test_rates_reject_nan_and_non_numbers(name: str) -> None:
    with pytest.raises(ValueError, match=f"{name} must be a number, got nan"):
        QLambda(4, 2, **{name: float("nan")})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=f"{name} must be a real number"):
        QLambda(4, 2, **{name: "0.5"})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=f"{name} must be a real number"):
        QLambda(4, 2, **{name: True})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("trace", "dutch", ["trace", "replacing", "accumulating", "dutch"]),
        ("storage", "sparse", ["storage", "dense", "lazy", "sparse"]),
    ],
)
def test_choices_are_validated(name: str, value: str, words: list[str]) -> None:
    with pytest.raises(ValueError) as info:
        QLambda(4, 2, **{name: value})  # type: ignore[arg-type]
    for w in words:
        assert w in str(info.value)


def test_other_arguments_are_validated() -> None:
    with pytest.raises(TypeError, match="watkins"):
        QLambda(4, 2, watkins="yes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_keys must be a positive integer, got 0"):
        QLambda(0, 2)
    with pytest.raises(ValueError, match="n_actions must be a positive integer, got 0"):
        QLambda(3, 0)
    with pytest.raises(ValueError, match="record_by_state=True needs state_of_key"):
        QLambda(3, 2, record_by_state=True)


def test_paper_defaults() -> None:
    q = QLambda(4, 5)
    assert (q.alpha, q.gamma, q.lam) == (0.3, 0.95, 0.5)
    assert (q.trace, q.watkins, q.storage) == ("replacing", True, "dense")
    assert q.n_actions == 5 and q.table.n_entries == 20


def test_initial_value_is_validated() -> None:
    assert QLambda(3, 2, initial=-1).values(2) == [-1.0, -1.0]
    assert type(QLambda(3, 2, initial=np.int64(2)).initial) is float
    for bad in ("1.5", None, True):
        with pytest.raises(TypeError, match="initial must be a real number"):
            QLambda(3, 2, initial=bad)  # type: ignore[arg-type]
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="initial must be a finite number"):
            QLambda(3, 2, initial=bad)


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_refine_keeps_the_counts_of_renumbered_keys_only(data: st.DataObject) -> None:
    """After a refinement, a key that only renumbers an old key keeps its visit counts, in the
    order of the new keys; the children of a split key start unvisited."""
    agent, sizes = data.draw(hyp.focus_problems())
    old_map = data.draw(hyp.focus_maps(agent, sizes))
    others = [j for j in range(len(sizes)) if j != agent]
    states = data.draw(st.sets(st.integers(0, sizes[agent] - 1)))
    new_map = old_map.with_seen(states, data.draw(st.sets(st.sampled_from(others), min_size=1)))
    r = MapRefinement(old_map, new_map)
    learner = QLambda(old_map.n_keys, 2, count_visits=True)
    visited = data.draw(st.sets(st.integers(0, old_map.n_keys - 1)))
    learner.visits = {k: [k + 1, 2 * k] for k in sorted(visited, reverse=True)}
    old = dict(learner.visits)
    learner.refine(r)
    parents = r.parents().tolist()
    children = [parents.count(p) for p in range(old_map.n_keys)]
    expected = {k: old[p] for k, p in enumerate(parents) if children[p] == 1 and p in old}
    assert learner.visits == expected
    assert list(learner.visits) == sorted(expected)
