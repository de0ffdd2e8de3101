"""PerStateDeltaQDetector pinned where mutation testing found it loosely tested, worked by hand.

Pinned here: the recorded samples' exact values (step, mean, diff, drift, fired), the drift of an
empty (all-zero) window, the test's boundaries (``mean > τ·max mean`` strictly, ``drift <=
drift`` inclusively), the verdicts of the unlocalised path, updates that touch a state without
changing it, and the reason texts (their numbers, and several states' reasons joined by "; ").

Every example uses ``w = 4, sigma = 2``: a state's sample is taken at its values 6, 8, 10, ...
(``w + m`` with ``m = 2``), and the first test with a difference -- the first possible verdict --
is at its value 10 (``2w + m``). ΔQ values are 0.25 or 0.5, so all sums are exact.
"""

from __future__ import annotations

import math

from asf.detectors.per_state import PerStateDeltaQDetector, PerStateSample
from asf.stats import UpdateStats, Verdict


def sign(t: int) -> float:
    """TD error of update ``t``: + - + - ..., so a window of four changes sums to 0 (drift 0)."""
    return 1.0 if t % 2 else -1.0


def plateau(level: str, band: str) -> str:
    """The reason of a state whose window means are all ``level`` with signs + - + -: mean
    difference 0 (max 0), ``band`` = τ·max mean = 0.1 · level, drift 0."""
    return f"mean ΔQ {level} above τ·max {band}, mean difference 0 within ±τ·max 0, drift 0.00"


def test_samples_record_the_exact_signals() -> None:
    """State 3, each update changing two of its entries by 0.5 in all: ΔQ = 0.5 / 2 = 0.25.
    Window of four 0.25: mean 0.25, signed sum 0, so drift 0 / 1 = 0."""
    det = PerStateDeltaQDetector(w=4, sigma=2, record=True)
    out = [
        det.observe(UpdateStats(0.5, 2, by_state={3: (0.5, 2)}, td_error=sign(t)))
        for t in range(1, 11)
    ]
    assert out[:9] == [None] * 9
    first = det.samples[0]
    assert (first.step, first.state, first.index, first.mean, first.drift) == (6, 3, 6, 0.25, 0.0)
    assert first.fired is False and math.isnan(first.diff)
    assert [(s.step, s.index, s.mean) for s in det.samples] == [
        (6, 6, 0.25),
        (8, 8, 0.25),
        (10, 10, 0.25),
    ]
    # the third sample has sigma + 1 = 3 means: difference 0, and the plateau fails the test
    assert det.samples[2] == PerStateSample(10, 3, 10, 0.25, 0.0, 0.0, True)
    assert out[9] == Verdict(frozenset({3}), 10, "state 3: " + plateau("0.25", "0.025"))


def test_an_unchanging_state_is_settled() -> None:
    """ΔQ 0 everywhere: the window sums to 0, its drift is 1 by definition (no change goes
    either way), and a mean of 0 is not above τ·max mean = 0, even with the literal test."""
    det = PerStateDeltaQDetector(w=4, sigma=2, drift=None, record=True)
    out = [
        det.observe(UpdateStats(0.0, 1, by_state={0: (0.0, 1)}, td_error=0.0)) for _ in range(30)
    ]
    assert out == [None] * 30
    assert [s.index for s in det.samples] == list(range(6, 31, 2))
    assert all(s.mean == 0.0 and s.drift == 1.0 and s.fired is False for s in det.samples)


def test_drift_condition_includes_its_bound() -> None:
    """Changes all going down (TD error -1): |Σ signed| / Σ = 1 exactly; drift=1.0 accepts
    it (<=), so the plateau fires at its value 10."""
    det = PerStateDeltaQDetector(w=4, sigma=2, drift=1.0)
    out = [
        det.observe(UpdateStats(0.5, 1, by_state={2: (0.5, 1)}, td_error=-1.0)) for _ in range(10)
    ]
    assert out[:9] == [None] * 9
    assert out[9] == Verdict(
        frozenset({2}),
        10,
        "state 2: mean ΔQ 0.5 above τ·max 0.05, mean difference 0 within ±τ·max 0, drift 1.00",
    )


def test_small_windows_have_a_drift_too() -> None:
    """A window summing to 1 or less still has its drift computed (0 here, the signs
    alternating), not the 1 of an all-zero window."""
    det = PerStateDeltaQDetector(w=4, sigma=2, record=True)
    for t in range(1, 7):
        det.observe(UpdateStats(0.125, 1, by_state={1: (0.125, 1)}, td_error=sign(t)))
    assert [(s.mean, s.drift) for s in det.samples] == [(0.125, 0.0)]


def test_unlocalised_verdict() -> None:
    """No per-state statistics: one signal ΔQ = 0.5 / 2 = 0.25 per update, and verdicts that
    name no state but carry the observation count and the reason for "all states"."""
    det = PerStateDeltaQDetector(w=4, sigma=2)
    out = [det.observe(UpdateStats(0.5, 2, td_error=sign(t))) for t in range(1, 11)]
    assert out[:9] == [None] * 9
    assert out[9] == Verdict(None, 10, "all states: " + plateau("0.25", "0.025"))


def test_a_state_touched_without_changes_does_not_stop_the_others() -> None:
    """State 1 is listed with no changed entry (n = 0) before state 2: state 2 is still
    analysed, and fires at its value 10."""
    det = PerStateDeltaQDetector(w=4, sigma=2)
    out = [
        det.observe(UpdateStats(0.5, 1, by_state={1: (0.0, 0), 2: (0.5, 1)}, td_error=sign(t)))
        for t in range(1, 11)
    ]
    assert det.tracked_states() == frozenset()  # state 2 fired and was consumed; 1 never tracked
    assert out[:9] == [None] * 9
    assert out[9] == Verdict(frozenset({2}), 10, "state 2: " + plateau("0.5", "0.05"))
    det.observe(UpdateStats(0.5, 1, by_state={1: (0.0, 0), 2: (0.5, 1)}, td_error=1.0))
    assert det.tracked_states() == frozenset({2})


def test_reasons_of_several_states_are_joined() -> None:
    """States 3 (ΔQ 0.25) and 5 (ΔQ 0.5) fail together at the same update: one verdict naming
    both, their reasons in the order of the update's states, joined by "; "."""
    det = PerStateDeltaQDetector(w=4, sigma=2)
    by_state = {3: (0.25, 1), 5: (0.5, 1)}
    out = [
        det.observe(UpdateStats(0.75, 2, by_state=by_state, td_error=sign(t))) for t in range(1, 11)
    ]
    assert out[:9] == [None] * 9
    assert out[9] == Verdict(
        frozenset({3, 5}),
        10,
        "state 3: " + plateau("0.25", "0.025") + "; state 5: " + plateau("0.5", "0.05"),
    )
