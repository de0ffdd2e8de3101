"""PerStateDeltaQDetector: the ΔQ analysis per local state."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asf.detectors import DeltaQDetector
from asf.detectors.per_state import PerStateDeltaQDetector
from asf.learners import QLambda
from asf.stats import UpdateStats, Verdict
from asf.strategies import FocusMap
from asf.testing import check_detector
from tests import hyp


def first_value(w: int, sigma: int) -> int:
    """The ΔQ value of a state at which its first decision is taken: ``2w + m``."""
    return 2 * w + w // sigma


def oscillating(level: float, t: int) -> tuple[float, float]:
    """(ΔQ, TD error) of an oscillating plateau: the same size, alternating sign."""
    return level, (-1.0) ** t


def feed(
    det: PerStateDeltaQDetector, steps: list[dict[int, tuple[float, float]]]
) -> list[tuple[int, Verdict]]:
    """Feed per-state (ΔQ, sign) dicts (one dict per update, states touched by it)."""
    out = []
    for t, step in enumerate(steps, 1):
        # One update has one TD error: all states it touched move in its direction.
        sign = next(iter(step.values()))[1] if step else 0.0
        by_state = {s: (dq, 1) for s, (dq, _) in step.items()}
        total = sum(dq for dq, _ in step.values())
        v = det.observe(UpdateStats(total, len(step), by_state=by_state, td_error=sign))
        if v is not None:
            out.append((t, v))
    return out


# -- fires where it should, and only there --------------------------------------------------------


@pytest.mark.parametrize(("w", "sigma"), [(16, 4), (32, 8), (64, 16)])
def test_fires_on_a_per_state_plateau_at_its_first_decision(w: int, sigma: int) -> None:
    det = PerStateDeltaQDetector(w=w, sigma=sigma)
    steps = [{7: oscillating(0.3, t)} for t in range(1, 3 * w)]
    verdicts = feed(det, steps)
    assert verdicts, "an oscillating plateau must fire"
    t, v = verdicts[0]
    assert t == first_value(w, sigma)
    assert v.states == frozenset({7})
    assert v.step == t
    assert "state 7" in v.reason


def test_names_only_the_states_that_do_not_settle_each_on_its_own_clock() -> None:
    w, sigma = 16, 4
    det = PerStateDeltaQDetector(w=w, sigma=sigma)
    steps = []
    for t in range(1, 400):
        step = {0: (0.5 * 0.97**t, 0.0), 1: (0.2 * 0.95**t, 0.0)}  # converging states
        if t % 2 == 0:
            step[4] = (0.3, 0.0)  # a plateau, visited every second update
        if t % 3 == 0:
            step[9] = (0.1, 0.0)  # a plateau, visited every third update
        steps.append(step)
    # TD errors of both signs (+ + - - ...), so that states visited every 2nd or 3rd update
    # see changes of both signs too
    steps = [
        {s: (dq, 1.0 if t % 4 < 2 else -1.0) for s, (dq, _) in step.items()}
        for t, step in enumerate(steps, 1)
    ]
    verdicts = [(t, v.states) for t, v in feed(det, steps)]
    assert all(states is not None for _, states in verdicts)
    named = set().union(*(states or () for _, states in verdicts))
    assert named == {4, 9}
    first = {s: min(t for t, states in verdicts if s in (states or ())) for s in named}
    # state 4 gets a value every 2nd update, state 9 every 3rd: each decides at its own 2w + m.
    assert first[4] == 2 * first_value(w, sigma)
    assert first[9] == 3 * first_value(w, sigma)


@settings(max_examples=60, deadline=None)
@given(
    params=hyp.detector_params(max_w=48),
    rate=st.sampled_from([0.9, 0.97, 0.995]),
    signs=st.lists(st.sampled_from([-1.0, 1.0]), min_size=1, max_size=7),
    n_states=st.integers(1, 4),
)
def test_silent_on_decay(
    params: tuple[int, int, float], rate: float, signs: list[float], n_states: int
) -> None:
    """Geometrically decaying ΔQ in every state, whatever the signs, never fires."""
    w, sigma, tau = params
    det = PerStateDeltaQDetector(w=w, sigma=sigma, tau=tau)
    for t in range(1, 6 * w + 50):
        by_state = {s: (rate**t * (s + 1), 1) for s in range(n_states)}
        v = det.observe(
            UpdateStats(1.0, n_states, by_state=by_state, td_error=signs[t % len(signs)])
        )
        assert v is None, f"fired at update {t} on a decaying signal"


def test_drift_condition_separates_a_monotone_transient_from_an_oscillation() -> None:
    w, sigma = 16, 4
    monotone = [{2: (0.3, -1.0)} for _ in range(200)]  # values falling steadily: a transient
    assert feed(PerStateDeltaQDetector(w=w, sigma=sigma), monotone) == []
    literal = feed(PerStateDeltaQDetector(w=w, sigma=sigma, drift=None), monotone)
    assert literal and literal[0][0] == first_value(w, sigma)


def test_unknown_signs_count_as_going_both_ways() -> None:
    steps = [{2: (0.3, 0.0)} for _ in range(200)]
    assert feed(PerStateDeltaQDetector(w=16, sigma=4), steps)


def test_a_verdict_consumes_the_named_states_evidence() -> None:
    w, sigma = 16, 4
    det = PerStateDeltaQDetector(w=w, sigma=sigma)
    steps = [{1: oscillating(0.3, t), 2: (0.1 * 0.9**t, 1.0)} for t in range(1, 300)]
    times = [t for t, _ in feed(det, steps)]
    fv = first_value(w, sigma)
    assert times[:3] == [fv, 2 * fv, 3 * fv]


# -- the same analysis as the paper's detector ----------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(params=hyp.detector_params(max_w=32), seq=hyp.update_stats_sequences(max_len=300))
def test_unlocalised_literal_is_the_papers_detector(
    params: tuple[int, int, float], seq: list[UpdateStats]
) -> None:
    """With drift=None and no per-state statistics, the first verdict is the paper's."""
    w, sigma, tau = params
    ours = PerStateDeltaQDetector(w=w, sigma=sigma, tau=tau, drift=None)
    paper = DeltaQDetector(w=w, sigma=sigma, tau=tau, variant="paper")
    for t, stats in enumerate(seq):
        a, b = ours.observe(stats), paper.observe(stats)
        assert (a is None) == (b is None), f"differ at update {t}"
        if a is not None:
            assert a.states is None
            break


@settings(max_examples=40, deadline=None)
@given(
    params=hyp.detector_params(max_w=24),
    signals=st.lists(hyp.delta_q_values(max_len=200), min_size=1, max_size=3),
    seed=st.integers(0, 2**16),
)
def test_each_state_is_analysed_as_the_paper_would_analyse_it_alone(
    params: tuple[int, int, float], signals: list[list[float]], seed: int
) -> None:
    """Interleave several states' signals: each state's first verdict comes when a paper
    detector fed only that state's values fires."""
    import random

    w, sigma, tau = params
    rnd = random.Random(seed)
    order = [s for s, sig in enumerate(signals) for _ in sig]
    rnd.shuffle(order)
    pos = [0] * len(signals)
    det = PerStateDeltaQDetector(w=w, sigma=sigma, tau=tau, drift=None)
    alone = [DeltaQDetector(w=w, sigma=sigma, tau=tau, variant="paper") for _ in signals]
    done: set[int] = set()
    for t, s in enumerate(order):
        dq = signals[s][pos[s]]
        pos[s] += 1
        if dq == 0.0:
            continue
        v = det.observe(UpdateStats(dq, 1, by_state={s: (dq, 1)}, td_error=1.0))
        ref = None if s in done else alone[s].observe(UpdateStats(dq, 1))
        if s in done:
            continue
        assert (v is not None) == (ref is not None), f"state {s} differs at update {t}"
        if v is not None:
            assert v.states == frozenset({s})
            done.add(s)


# -- reset, forget, bookkeeping -------------------------------------------------------------------


def test_forget_keeps_the_other_states() -> None:
    w, sigma = 16, 4
    steps = [{1: oscillating(0.3, t), 2: oscillating(0.3, t)} for t in range(1, 200)]
    det = PerStateDeltaQDetector(w=w, sigma=sigma)
    fv = first_value(w, sigma)
    feed(det, steps[: fv - 10])
    det.forget([1])
    assert det.tracked_states() == frozenset({2})
    verdicts = feed(det, steps[fv - 10 :])
    first = verdicts[0]
    assert first[1].states == frozenset({2}) and first[0] == 10  # state 2 kept its values
    det.forget(None)
    assert det.tracked_states() == frozenset()


def test_reset_forgets_everything() -> None:
    det = PerStateDeltaQDetector(w=8, sigma=2, record=True)
    feed(det, [{0: oscillating(0.3, t), 5: oscillating(0.1, t)} for t in range(1, 40)])
    assert det.samples and det.count == 39
    det.reset()
    assert det.tracked_states() == frozenset() and det.count == 0 and det.samples == []


def test_per_step_work_is_limited_to_the_states_touched() -> None:
    det = PerStateDeltaQDetector(w=8, sigma=2)
    touched: set[int] = set()
    for t in range(50):
        states = {t % 7, (3 * t) % 11}
        touched |= states
        det.observe(UpdateStats(1.0, 2, by_state={s: (0.5, 1) for s in states}, td_error=1.0))
        assert det.tracked_states() <= touched


def test_records_samples() -> None:
    det = PerStateDeltaQDetector(w=8, sigma=2, record=True)
    feed(det, [{3: oscillating(0.3, t)} for t in range(1, 60)])
    assert [s.index for s in det.samples][:3] == [12, 16, 20]
    assert {s.state for s in det.samples} == {3}
    assert any(s.fired for s in det.samples)
    assert all(0.0 <= s.drift <= 1.0 for s in det.samples)


def test_unlocalised_when_the_learner_gives_no_per_state_statistics() -> None:
    det = PerStateDeltaQDetector(w=8, sigma=2)
    verdicts = [det.observe(UpdateStats(0.5, 1, td_error=(-1.0) ** t)) for t in range(60)]
    fired = [v for v in verdicts if v is not None]
    assert fired and all(v.states is None for v in fired)
    # localise=False ignores per-state statistics
    det = PerStateDeltaQDetector(w=8, sigma=2, localise=False)
    fired = [
        v
        for t in range(60)
        if (v := det.observe(UpdateStats(0.5, 1, by_state={3: (0.5, 1)}, td_error=(-1.0) ** t)))
        is not None
    ]
    assert fired and all(v.states is None for v in fired)


def test_with_q_lambda_statistics() -> None:
    """Fed by a QLambda that records per-state changes, verdicts name states the updates touched."""
    focus = FocusMap(0, (6, 6))
    q = QLambda(focus.n_keys, 2, record_by_state=True, state_of_key=focus.local_state)
    det = PerStateDeltaQDetector(w=8, sigma=2)
    named: set[int] = set()
    touched: set[int] = set()
    # two states, rewards that keep changing (as under a conflict): learning never settles
    rng = np.random.default_rng(0)
    cycle = itertools.cycle([(0, 0), (1, 1), (0, 1), (1, 0)])
    for _ in range(400):
        k, a = next(cycle)
        stats = q.update(k, a, float(rng.choice([-3.0, 2.0])), 1 - k, 0, True, False)
        assert stats.by_state is not None
        touched |= set(stats.by_state)
        v = det.observe(stats)
        if v is not None:
            assert v.states is not None
            named |= v.states
    assert named and named <= touched <= {0, 1}


# -- conformance and validation -------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"w": 16, "sigma": 4, "drift": None}, {"localise": False}, {"w": 32, "sigma": 8}],
)
def test_conformance(kwargs: dict[str, object]) -> None:
    check_detector(lambda: PerStateDeltaQDetector(**kwargs))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"w": 1}, ValueError, "w must be an integer >= 2"),
        ({"w": 2.5}, TypeError, "w must be an integer"),
        ({"w": 32, "sigma": 5}, ValueError, "w must be divisible by sigma"),
        ({"sigma": 0}, ValueError, "sigma must be an integer >= 1"),
        ({"tau": 0.0}, ValueError, r"tau must be in \(0, 1\)"),
        ({"tau": 1.5}, ValueError, r"tau must be in \(0, 1\)"),
        ({"drift": 0.0}, ValueError, r"drift must be in \(0, 1\]"),
        ({"drift": 1.2}, ValueError, r"drift must be in \(0, 1\]"),
        ({"drift": "high"}, TypeError, "drift must be a real number"),
        ({"localise": 1}, TypeError, "localise"),
        ({"record": None}, TypeError, "record"),
    ],
)
def test_validation(kwargs: dict[str, object], error: type[Exception], match: str) -> None:
    with pytest.raises(error, match=match):
        PerStateDeltaQDetector(**kwargs)  # type: ignore[arg-type]


def test_the_per_observation_path_has_no_python_setattr_hook() -> None:
    """The counters updated on every observation are plain attribute writes (an attrs
    validating __setattr__ costs ~0.35 us each); parameters are validated at construction."""
    from asf.detectors import DeltaQDetector

    for cls in (PerStateDeltaQDetector, DeltaQDetector):
        assert cls.__setattr__ is object.__setattr__, cls
    with pytest.raises(ValueError, match="drift"):
        PerStateDeltaQDetector(drift=2.0)
