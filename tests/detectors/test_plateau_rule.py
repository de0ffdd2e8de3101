"""DeltaQDetector's experimental ``plateau`` rule: a positive plateau after the mean's first fall.

The rule (docstring of :class:`~asf.detectors.DeltaQDetector`): once the window mean has fallen
``plateau_drop`` below its running maximum, it fires at a sample where each of the last
``trend_windows * sigma + 1`` window means is at least ``plateau_level`` times the running maximum
and the least-squares slope of their logarithms is not negative. Checked against a direct
evaluation of that definition, by behaviour on hand-built signals, for invariance to the scale of
ΔQ, and for a state_dict round trip mid-stream.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asf.detectors import DeltaQDetector, DeltaQSample
from asf.detectors.delta_q import VARIANTS
from asf.stats import UpdateStats
from tests import hyp


def feed(det: DeltaQDetector, values: Sequence[float]) -> list[int]:
    """Feed ΔQ values (one changed entry each); return the value counts at which it fired."""
    return [t for t, x in enumerate(values, 1) if det.observe(UpdateStats(x, 1)) is not None]


def small(**kw: object) -> DeltaQDetector:
    """The plateau rule on a small window, over two windows unless ``kw`` says otherwise."""
    kw = {"variant": "plateau", "trend_windows": 2.0, **kw}
    return DeltaQDetector(w=32, sigma=4, **kw)  # type: ignore[arg-type]


def plateau_reference(
    samples: Sequence[DeltaQSample], span: int, level: float, drop: float
) -> list[bool]:
    """The plateau rule from its definition, sample by sample, from the whole history."""
    means = [s.mean for s in samples]
    out = []
    for k in range(len(means)):
        hi = max(means[: k + 1])
        armed = any(means[j] <= (1.0 - drop) * max(means[: j + 1]) for j in range(k + 1))
        if not armed or k + 1 < span or hi <= 0.0:
            out.append(False)
            continue
        last = means[k + 1 - span : k + 1]
        if min(last) < level * hi:
            out.append(False)
            continue
        logs = np.log(np.array(last))
        x = np.arange(span) - (span - 1) / 2.0
        out.append(float(x @ logs) >= 0.0)
    return out


def fall_then_plateau(level: float = 0.6, n_high: int = 200, n_low: int = 800) -> list[float]:
    rng = np.random.default_rng(1)
    high = 1.0 + 0.05 * rng.standard_normal(n_high)
    low = level * (1.0 + 0.1 * rng.standard_normal(n_low))
    return [abs(x) for x in np.concatenate([high, low])]


def test_listed_and_not_the_class_default() -> None:
    assert "plateau" in VARIANTS and "gated" in VARIANTS
    assert DeltaQDetector().variant == "robust"


def test_fires_on_a_positive_plateau_after_a_fall() -> None:
    fired = feed(small(), fall_then_plateau())
    assert fired
    # not before the fall, and not before the level and trend span (2 windows) is on the plateau
    assert fired[0] > 200 + 2 * 32


def test_silent_on_the_initial_plateau() -> None:
    # a flat, high ΔQ that never fell: the warm-up never ends (the literal rule fires here)
    assert feed(small(), [2.0] * 3000) == []
    assert feed(DeltaQDetector(w=32, sigma=4, variant="paper"), [2.0] * 3000)


def test_silent_on_geometric_decay_to_zero() -> None:
    for rate in (0.999, 0.99, 0.95):
        assert feed(small(), [rate**t for t in range(5000)]) == []
    rng = np.random.default_rng(3)
    noisy = [0.998**t * (1.0 + 0.3 * abs(rng.standard_normal())) for t in range(5000)]
    assert feed(small(), noisy) == []


def test_silent_on_a_burst_in_the_converged_tail() -> None:
    values = [1.0] * 100 + [0.5**t for t in range(1, 300)]
    values[250:255] = [2.0] * 5
    assert feed(small(), values + [1e-6] * 1000) == []


def test_level_test_matters() -> None:
    # the same fall, to 0.3 of the max: below plateau_level 0.5, silent; with 0.2, it fires
    values = fall_then_plateau(level=0.3)
    assert feed(small(), values) == []
    assert feed(small(plateau_level=0.2), values)


def test_trend_test_matters() -> None:
    # after the fall, a slow decay that stays above the level: a downward trend, no verdict
    values = [1.0] * 200 + [0.7 * 0.9995**t for t in range(800)]
    assert feed(small(), values) == []
    # the same signal rising slowly instead: no downward trend
    assert feed(small(), [1.0] * 200 + [0.6 * 1.0002**t for t in range(800)])


@settings(max_examples=40, deadline=None)
@given(
    params=hyp.detector_params(max_w=48),
    drop=st.sampled_from([0.1, 0.25, 0.5]),
    level=st.sampled_from([0.2, 0.5, 0.8]),
    windows=st.integers(1, 3),
    values=hyp.delta_q_values(max_segments=8, max_len=1200),
)
def test_matches_its_definition(
    params: tuple[int, int, float],
    drop: float,
    level: float,
    windows: int,
    values: list[float],
) -> None:
    w, sigma, tau = params
    det = DeltaQDetector(
        w=w,
        sigma=sigma,
        tau=tau,
        variant="plateau",
        plateau_drop=drop,
        plateau_level=level,
        trend_windows=windows,
        record=True,
    )
    feed(det, values)
    want = plateau_reference(det.samples, windows * sigma + 1, level, drop)
    got = [s.fired for s in det.samples]
    # the slope is summed in a different order: only a sample at the boundary could differ
    for g, r, k in zip(got, want, range(len(got)), strict=True):
        if g != r:
            span = windows * sigma + 1
            last = np.log([s.mean for s in det.samples[k + 1 - span : k + 1]])
            x = np.arange(span) - (span - 1) / 2.0
            assert abs(float(x @ last)) < 1e-9 * max(1.0, float(np.abs(x) @ np.abs(last)))


@settings(max_examples=40, deadline=None)
@given(
    scale=st.sampled_from([10.0, 100.0]),
    values=hyp.delta_q_values(max_segments=8, max_len=1500),
)
def test_invariant_to_the_scale_of_delta_q(scale: float, values: list[float]) -> None:
    a = small(record=True)
    b = small(record=True)
    fa = feed(a, values)
    fb = feed(b, [scale * x for x in values])
    if fa != fb:
        # only rounding at the boundary of a test may differ: the slope or the level ratio
        for sa, sb in zip(a.samples, b.samples, strict=True):
            if sa.fired != sb.fired:
                assert math.isclose(sb.mean, scale * sa.mean, rel_tol=1e-9)
    else:
        assert fa == fb


def test_scale_invariance_on_a_realistic_plateau() -> None:
    values = fall_then_plateau()
    base = feed(small(), values)
    assert base
    for scale in (10.0, 100.0, 1e-3):
        assert feed(small(), [scale * x for x in values]) == base


@pytest.mark.parametrize("cut", [150, 333, 600, 900])
def test_state_dict_round_trip_mid_stream(cut: int) -> None:
    values = fall_then_plateau(n_low=1200)
    whole = small()
    want = [t for t in feed(whole, values) if t > cut]
    first = small()
    feed(first, values[:cut])
    state = first.state_dict()
    assert "trend" in state
    second = small()
    second.load_state_dict(state)
    got = [t + cut for t in feed(second, values[cut:])]
    assert got == want
    assert want  # the round trip is checked across verdicts


def test_state_of_other_variants_unchanged() -> None:
    for variant in ("robust", "paper"):
        det = DeltaQDetector(w=32, sigma=4, variant=variant)
        feed(det, fall_then_plateau())
        assert "trend" not in det.state_dict()


def test_memory_is_bounded() -> None:
    det = small()
    feed(det, fall_then_plateau(n_low=5000))
    assert det._lows.maxlen == 2 * 4 + 1
    assert len(det._lows) == len(det._logs) == 2 * 4 + 1


def test_reset_forgets() -> None:
    det = small()
    values = fall_then_plateau()
    first = feed(det, values)
    det.reset()
    assert feed(det, values) == first


@pytest.mark.parametrize(
    "bad",
    [
        {"plateau_level": 0.0},
        {"plateau_level": 1.0},
        {"trend_windows": 0},
        {"trend_windows": -1.0},
        {"trend_windows": float("nan")},
        {"trend_windows": True},
        {"trend_windows": 0.01},  # less than one sample of 16
    ],
)
def test_parameters_validated(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        DeltaQDetector(variant="plateau", **bad)  # type: ignore[arg-type]


# -- the gated rule: the plateau test, once a state-action was paid two different rewards ------


def gated(**kw: object) -> DeltaQDetector:
    return small(variant="gated", **kw)


def feed_paid(
    det: DeltaQDetector, values: Sequence[float], pay: Callable[[int], tuple[int, int, float]]
) -> list[int]:
    """Feed ΔQ values with ``(key, action, reward) = pay(t)``; the value counts that fired."""
    fired = []
    for t, x in enumerate(values, 1):
        key, action, reward = pay(t)
        stats = UpdateStats(x, 1, key=key, action=action, reward=reward)
        if det.observe(stats) is not None:
            fired.append(t)
    return fired


def consistent(t: int) -> tuple[int, int, float]:
    """Every (key, action) always paid the same: -1 per step, +10 at key 0."""
    key, action = t % 7, t % 3
    return key, action, 10.0 if key == 0 else -1.0


def test_gated_is_silent_while_every_state_action_is_paid_the_same() -> None:
    values = fall_then_plateau()
    assert feed_paid(small(), values, consistent)  # the plateau test alone fires
    assert feed_paid(gated(), values, consistent) == []


def test_gated_fires_on_the_plateau_once_one_payment_differed() -> None:
    values = fall_then_plateau()
    plain = feed_paid(small(), values, consistent)

    def once(t: int) -> tuple[int, int, float]:  # one collision, early
        key, action, reward = consistent(t)
        return (key, action, -2.0) if t == 50 and (key, action) != (0, 0) else (key, action, reward)

    assert 50 % 7 != 0  # the collision's state-action was paid -1 before
    assert feed_paid(gated(), values, once) == plain
    det = gated()
    feed_paid(det, values, once)
    assert det.state_dict()["inconsistent"] == 2  # paid -2 once, then -1 again


def test_gated_counts_a_difference_only_for_the_same_state_and_action() -> None:
    def distinct(t: int) -> tuple[int, int, float]:  # each state-action paid once: no repeat
        return t, 0, float(t % 5)

    assert feed_paid(gated(), fall_then_plateau(), distinct) == []

    def by_action(t: int) -> tuple[int, int, float]:  # same key, rewards differ by action only
        return 3, t % 2, -1.0 if t % 2 else -2.0

    assert feed_paid(gated(), fall_then_plateau(), by_action) == []


def test_gated_skips_updates_that_changed_nothing() -> None:
    det = gated()
    det.observe(UpdateStats(0.5, 1, key=1, action=0, reward=-1.0))
    det.observe(UpdateStats(0.0, 0, key=1, action=0, reward=-2.0))  # no ΔQ value: not seen
    det.observe(UpdateStats(0.5, 1, key=1, action=0, reward=-1.0))
    assert det.state_dict()["inconsistent"] == 0 and det.count == 2


@pytest.mark.parametrize("cut", [150, 333, 600])
def test_gated_state_dict_round_trip_mid_stream(cut: int) -> None:
    values = fall_then_plateau(n_low=1200)

    def pay(t: int) -> tuple[int, int, float]:
        key, action, reward = consistent(t)
        return (key, action, -2.0) if t in (400, 401) and key else (key, action, reward)

    whole = gated()
    want = [t for t in feed_paid(whole, values, pay) if t > cut]
    first = gated()
    feed_paid(first, values[:cut], pay)
    state = first.state_dict()
    assert {"trend", "rewards", "inconsistent"} <= set(state)
    second = gated()
    second.load_state_dict(state)
    got = [t + cut for t in feed_paid(second, values[cut:], lambda t: pay(t + cut))]
    assert got == want and want


@settings(max_examples=40, deadline=None)
@given(
    values=hyp.delta_q_values(max_segments=6, max_len=900),
    collide=st.integers(1, 900),
    scale=st.sampled_from([0.1, 1.0, 100.0]),
)
def test_gated_is_the_plateau_test_from_the_first_differing_payment_on(
    values: list[float], collide: int, scale: float
) -> None:
    """Exactly the plateau rule's verdicts at or after the first differing payment, none
    before: the gate compares rewards for equality only, so their scale cannot matter."""

    def pay(t: int) -> tuple[int, int, float]:
        key, action, reward = consistent(t)
        return key, action, scale * (-2.0 if t == collide else reward)

    plain = feed_paid(small(), values, pay)  # the same span as gated()
    opened = next((t for t in range(2, len(values) + 1) if t >= collide and _differs(t, pay)), None)
    want = [] if opened is None else [t for t in plain if t >= opened]
    assert feed_paid(gated(), values, pay) == want


def _differs(t: int, pay: Callable[[int], tuple[int, int, float]]) -> bool:
    """Whether update ``t`` pays its (key, action) differently from that pair's last update."""
    key, action, reward = pay(t)
    for u in range(t - 1, 0, -1):
        k, a, r = pay(u)
        if (k, a) == (key, action):
            return r != reward
    return False


def test_gated_reset_forgets_the_payments() -> None:
    det = gated()
    det.observe(UpdateStats(0.5, 1, key=1, action=0, reward=-1.0))
    det.observe(UpdateStats(0.5, 1, key=1, action=0, reward=-2.0))
    assert det.state_dict()["inconsistent"] == 1
    det.reset()
    assert det.state_dict()["inconsistent"] == 0 and det.state_dict()["rewards"] == []
