"""The ΔQ detector's rules pinned at their exact boundaries, worked by hand.

Every example runs with ``w=2, sigma=1`` and feeds each window mean as a *pair* of equal ΔQ
values, so that (with ``m = w / sigma = 2``) sample ``k = 1, 2, ...`` is taken at value
``2 + 2k`` and its window mean is exactly the ``k``-th value of the list given (the first pair
fills the window before the first sample and is never judged). With ``sigma = 1`` the mean
difference of sample ``k >= 2`` is ``mean_k - mean_{k-1}``. The numbers are chosen so that every
product below is exact in binary floating point (halves and quarters).

``tau = 0.5`` and ``plateau_drop = 0.5`` (``plateau_level = 0.5``) throughout, so

* warm-up over (armed) once ``mean_k <= 0.5 max mean``;
* ``robust``: sample ``k`` is *held* when ``mean_k - min mean > 0.5 max mean``, flat when
  ``|d_k| <= 0.5 max |d|``, and fires when flat, armed and held for more than ``sigma = 1``
  samples in a row;
* ``paper``: fires when flat and ``mean_k > 0.5 max mean``;
* ``plateau``: with ``trend_windows = 1`` the level and trend tests span the last two means; it
  fires once armed when both are ``>= 0.5 max mean`` and ``log mean_k - log mean_{k-1} >= 0``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pytest
from hypothesis import given
from hypothesis import strategies as st

from asf.detectors import DeltaQDetector
from asf.stats import UpdateStats


def detector(variant: str = "robust", **kw: object) -> DeltaQDetector:
    params: dict[str, object] = dict(
        w=2, sigma=1, tau=0.5, variant=variant, plateau_drop=0.5, record=True
    )
    params.update(kw)
    return DeltaQDetector(**params)  # type: ignore[arg-type]


def firing_counts(det: DeltaQDetector, means: Sequence[float]) -> list[int]:
    """Feed ``[means[0]] * 2 + [means[1]] * 2 + ...``; return the value counts of the verdicts."""
    out = []
    for x in means:
        for _ in range(2):
            v = det.observe(UpdateStats(x, 1))
            if v is not None:
                out.append(v.step)
    return out


def sample_at(k: int) -> int:
    """Value count of sample ``k`` (``means[k]`` of :func:`firing_counts`)."""
    return 2 + 2 * k


def test_the_feeding_scheme_samples_each_mean_exactly() -> None:
    det = detector()
    firing_counts(det, [8.0, 8.0, 4.0, 9.0])
    assert [(s.index, s.mean) for s in det.samples] == [(4, 8.0), (6, 4.0), (8, 9.0)]
    assert math.isnan(det.samples[0].diff)
    assert [s.diff for s in det.samples[1:]] == [-4.0, 5.0]


# -- robust -----------------------------------------------------------------------------------


def test_robust_arms_when_the_mean_falls_exactly_to_the_drop() -> None:
    # means 8, 4, 9, 9: sample 2 is 4 = 0.5 * 8, which arms (<=). Sample 3: 9 - 4 = 5 > 4.5,
    # held 1, d = 5 = max|d|, not flat. Sample 4: held 2 > 1, d = 0, flat: fires.
    det = detector()
    assert firing_counts(det, [8.0, 8.0, 4.0, 9.0, 9.0]) == [sample_at(4)]
    # just above the drop, it never arms: the same signal is silent
    assert firing_counts(detector(), [8.0, 8.0, 4.25, 9.0, 9.0]) == []


def test_robust_band_is_strict_and_must_hold_longer_than_sigma() -> None:
    # means 8, 4, 8, 8.5, 8.5 (floor 4 from sample 2, which also arms):
    # sample 3: 8 - 4 = 4 is exactly 0.5 * 8, *on* the band: not held (held 0);
    # sample 4: max 8.5, 8.5 - 4 = 4.5 > 4.25: held 1; d = 0.5 <= 0.5 * 4: flat, armed, but
    #           held 1 is not more than sigma = 1: silent;
    # sample 5: held 2, d = 0: fires.
    det = detector()
    assert firing_counts(det, [8.0, 8.0, 4.0, 8.0, 8.5, 8.5]) == [sample_at(5)]
    assert [s.fired for s in det.samples] == [False, False, False, False, True]


def test_robust_difference_band_includes_its_edge() -> None:
    # means 8, 4, 9, 11.5: sample 3 sets max|d| = 5; sample 4: d = 2.5 = 0.5 * 5 exactly (flat,
    # <=), 11.5 - 4 = 7.5 > 0.5 * 11.5 = 5.75: held 2, armed: fires.
    det = detector()
    assert firing_counts(det, [8.0, 8.0, 4.0, 9.0, 11.5]) == [sample_at(4)]
    # a quarter more and the difference leaves the band
    assert firing_counts(detector(), [8.0, 8.0, 4.0, 9.0, 11.75]) == []


def test_robust_reason_names_the_numbers_of_the_rule() -> None:
    det = detector()
    for x in (8.0, 8.0, 8.0, 8.0, 4.0, 4.0, 9.0, 9.0, 9.0):
        assert det.observe(UpdateStats(x, 1)) is None
    v = det.observe(UpdateStats(9.0, 1))
    assert v is not None
    assert v.reason == (
        "mean ΔQ 9 held above floor 4 + τ·max 4.5 for 2 samples, "
        "mean difference 0 within ±τ·max 2.5"
    )


# -- paper ------------------------------------------------------------------------------------


def test_paper_upper_band_is_strict() -> None:
    # means 8, 4, 4: sample 3 has d = 0 (flat) but 4 is not above 0.5 * 8 = 4: silent
    assert firing_counts(detector("paper"), [8.0, 8.0, 4.0, 4.0]) == []
    # 4.5 > 4 and d = 0.5 <= 0.5 * 4: fires at sample 3
    det = detector("paper")
    assert firing_counts(det, [8.0, 8.0, 4.0, 4.5]) == [sample_at(3)]
    v_reason = "mean ΔQ 4.5 above τ·max 4, mean difference 0.5 within ±τ·max 2"
    det2 = detector("paper")
    reasons = []
    for x in (8.0, 8.0, 8.0, 8.0, 4.0, 4.0, 4.5, 4.5):
        v = det2.observe(UpdateStats(x, 1))
        if v is not None:
            reasons.append(v.reason)
    assert reasons == [v_reason]


def test_paper_difference_band_includes_its_edge() -> None:
    # means 8, 8, 10, 11: sample 3 sets max|d| = 2; sample 4: d = 1 = 0.5 * 2, 11 > 5.5: fires
    assert firing_counts(detector("paper"), [8.0, 8.0, 8.0, 10.0, 11.0]) == [
        sample_at(2),
        sample_at(4),
    ]


# -- plateau ----------------------------------------------------------------------------------


def test_plateau_level_and_trend_tests_include_their_edges() -> None:
    # means 8, 4, 4: sample 2 arms (4 = 0.5 * 8); its two means 8, 4 are >= 4 but log falls;
    # sample 3: means 4, 4, both exactly at the level 0.5 * 8 (>=), slope log 4 - log 4 = 0
    # (>= 0): fires.
    det = detector("plateau", trend_windows=1)
    assert firing_counts(det, [8.0, 8.0, 4.0, 4.0]) == [sample_at(3)]
    v_reason = (
        "mean ΔQ 4 on a plateau: the last 2 means all above 0.5·max 4, no downward trend of "
        "log mean (slope 0 per sample >= 0)"
    )
    det2 = detector("plateau", trend_windows=1)
    got = [det2.observe(UpdateStats(x, 1)) for x in (8.0,) * 4 + (4.0,) * 4]
    assert [v.reason for v in got if v is not None] == [v_reason]


def test_plateau_below_the_level_or_falling_is_silent() -> None:
    # 3.75 < 4 = 0.5 * 8: not on the plateau (sample 2 arms, sample 3 fails the level test)
    assert firing_counts(detector("plateau", trend_windows=1), [8.0, 8.0, 4.0, 3.75]) == []
    # means 8, 4, 6, 5: sample 3 rises (fires), sample 4 falls (slope log 5 - log 6 < 0): silent
    det = detector("plateau", trend_windows=1)
    assert firing_counts(det, [8.0, 8.0, 4.0, 6.0, 5.0]) == [sample_at(3)]


def test_plateau_trend_spans_trend_windows_and_needs_the_fall() -> None:
    # trend_windows = 2: the span is 3 means. Means 8, 4, 4 arm at sample 2; at sample 3 the
    # span 8, 4, 4 is on the level but its slope (log 4 - log 8) / 2 < 0: silent. One more 4 and
    # the span is 4, 4, 4: slope 0, fires.
    det = detector("plateau", trend_windows=2)
    assert firing_counts(det, [8.0, 8.0, 4.0, 4.0]) == []
    det = detector("plateau", trend_windows=2)
    assert firing_counts(det, [8.0, 8.0, 4.0, 4.0, 4.0]) == [sample_at(4)]
    # never fallen to the drop: the initial plateau is silent
    assert firing_counts(detector("plateau", trend_windows=1), [8.0, 8.0, 8.0, 8.0]) == []


def test_gated_opens_on_one_differing_payment_of_the_same_pair() -> None:
    def feed(det: DeltaQDetector, rewards: Sequence[float]) -> list[int]:
        out = []
        for i, x in enumerate((8.0,) * 4 + (4.0,) * 4):
            v = det.observe(UpdateStats(x, 1, None, 0.0, 3, 1, rewards[i]))
            if v is not None:
                out.append(v.step)
        return out

    same = [1.0] * 8
    assert feed(detector("gated", trend_windows=1), same) == []
    differ = [1.0] * 7 + [2.0]
    det = detector("gated", trend_windows=1)
    assert feed(det, differ) == [sample_at(3)]
    assert det.state_dict()["inconsistent"] == 1


# -- reset ------------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", ["robust", "paper", "plateau", "gated"])
@given(
    values=st.lists(st.sampled_from([0.0, 0.25, 1.0, 2.0, 8.0]), max_size=40),
    rewards=st.lists(st.sampled_from([0.0, 1.0]), min_size=40, max_size=40),
)
def test_reset_returns_to_the_state_of_a_new_detector(
    variant: str, values: list[float], rewards: list[float]
) -> None:
    det = detector(variant, trend_windows=1)
    for x, r in zip(values, rewards, strict=False):
        det.observe(UpdateStats(x, 1, None, 0.0, 0, 0, r))
    det.reset()
    assert det.state_dict() == detector(variant, trend_windows=1).state_dict()
    assert det.count == 0 and not det.armed and det.samples == []


def test_plateau_reason_reports_the_least_squares_slope() -> None:
    # means 8, 4, 6 (span 2): at sample 3 the two means are 4, 6 >= 4 and the slope of log mean
    # per sample, sum((i - 1/2) y_i) / (n (n^2 - 1) / 12) with n = 2, is log 6 - log 4 = 0.405
    det = detector("plateau", trend_windows=1)
    reasons = []
    for x in (8.0,) * 4 + (4.0,) * 2 + (6.0,) * 2:
        v = det.observe(UpdateStats(x, 1))
        if v is not None:
            reasons.append((v.step, v.states, v.reason))
    assert reasons == [
        (
            8,
            None,
            "mean ΔQ 6 on a plateau: the last 2 means all above 0.5·max 4, no downward trend of "
            "log mean (slope 0.405 per sample >= 0)",
        )
    ]


def test_plateau_slope_over_three_means() -> None:
    # trend_windows = 2 (n = 3): means 8, 4, 4, 6, 8: at sample 5 the span is 4, 6, 8, all >= 4;
    # slope = (-1 log 4 + 0 log 6 + 1 log 8) / (3 * 8 / 12) = log 2 / 2 = 0.347
    det = detector("plateau", trend_windows=2)
    reasons = []
    for x in (8.0,) * 4 + (4.0,) * 4 + (6.0,) * 2 + (8.0,) * 2:
        v = det.observe(UpdateStats(x, 1))
        if v is not None:
            reasons.append((v.step, v.reason.rsplit("(", 1)[1]))
    # sample 4 (means 4, 4, 6: slope log 1.5 / 2 >= 0) fires first, then sample 5
    assert reasons == [(10, "slope 0.203 per sample >= 0)"), (12, "slope 0.347 per sample >= 0)")]


def test_gated_reason_adds_the_inconsistent_payments() -> None:
    det = detector("gated", trend_windows=1)
    rewards = [1.0] * 7 + [2.0]
    got = []
    for i, x in enumerate((8.0,) * 4 + (4.0,) * 4):
        v = det.observe(UpdateStats(x, 1, None, 0.0, 3, 1, rewards[i]))
        if v is not None:
            got.append(v.reason)
    assert len(got) == 1
    assert got[0].startswith("mean ΔQ 4 on a plateau: the last 2 means")
    assert got[0].endswith(
        "(slope 0 per sample >= 0); 1 update(s) paid differently for the same state-action"
    )


def test_plateau_records_its_samples() -> None:
    det = detector("plateau", trend_windows=1)
    firing_counts(det, [8.0, 8.0, 4.0, 4.0])
    assert [(s.index, s.mean, s.fired) for s in det.samples] == [
        (4, 8.0, False),
        (6, 4.0, False),
        (8, 4.0, True),
    ]
    assert math.isnan(det.samples[0].diff)
    assert [s.diff for s in det.samples[1:]] == [-4.0, 0.0]


@pytest.mark.parametrize("variant", ["robust", "paper", "plateau", "gated"])
def test_a_zero_window_mean_is_judged_not_refused(variant: str) -> None:
    # ΔQ values of 0 (a learner that reports changed entries that did not move) give window
    # means of 0: log 0 is never taken, and a mean of 0 is below every plateau level
    det = detector(variant, trend_windows=1)
    assert firing_counts(det, [8.0, 8.0, 0.0, 0.0, 0.0]) == []
    assert [s.mean for s in det.samples] == [8.0, 0.0, 0.0, 0.0]


# -- per-state detector, solo CQ ----------------------------------------------------------------


def test_forgetting_a_state_without_a_track_is_a_no_op() -> None:
    from asf.detectors.per_state import PerStateDeltaQDetector

    det = PerStateDeltaQDetector(w=2, sigma=1)
    det.observe(UpdateStats(1.0, 2, by_state={4: (0.5, 1), 7: (0.5, 1)}))
    assert det.tracked_states() == frozenset({4, 7})
    det.forget([5, 4])  # 5 never seen (or already named by a verdict, whose track is dropped)
    assert det.tracked_states() == frozenset({7})
    det.forget([4])
    assert det.tracked_states() == frozenset({7})


def test_solo_cq_without_a_reference_rebuilds_without_one() -> None:
    from asf.detectors import SoloCQDetector

    det = SoloCQDetector(state_of_key=lambda k: k, window=8)
    params = det.build_params()
    assert params["reference"] is None and params["window"] == 8


# -- the CQ detector's statistics ---------------------------------------------------------------


def test_welch_test_with_one_sample_and_exact_zero_variances() -> None:
    from asf.detectors.cq import welch_test

    # both variances zero: exact, p = 0 when the means differ, 1 when they agree; n = 1 allowed
    assert welch_test(1, 2.0, 0.0, 1, 1.0, 0.0) == (math.inf, math.inf, 0.0)
    assert welch_test(3, 0.0, 0.0, 3, 1.0, 0.0) == (-math.inf, math.inf, 0.0)
    assert welch_test(1, 1.0, 0.0, 1, 1.0, 0.0) == (0.0, math.inf, 1.0)
    # means that differ by rounding noise only (1.16e-10 at 1e6, within 1e-12 of the scale) agree
    assert welch_test(2, 1000000.0000000001, 0.0, 2, 1e6, 0.0) == (0.0, math.inf, 1.0)
    with pytest.raises(ValueError, match="sample sizes must be >= 1, got 0 and 2"):
        welch_test(0, 1.0, 0.0, 2, 1.0, 0.0)


def test_welch_test_with_one_degree_of_freedom_is_a_cauchy_tail() -> None:
    from asf.detectors.cq import welch_test

    # n1 = 2, var1 = 2 -> a = 1; n2 = 1 (no variance) -> b = 0: t = 2 / sqrt(1) = 2, and
    # df = (a + b)^2 / (a^2 / (n1 - 1)) = 1; with one degree of freedom the two-sided tail is
    # 1 - (2 / pi) atan(|t|)
    t, df, p = welch_test(2, 3.0, 2.0, 1, 1.0, 0.0)
    assert (t, df) == (2.0, 1.0)
    assert p == pytest.approx(1.0 - 2.0 / math.pi * math.atan(2.0), rel=1e-12)
    # the same with the sides swapped, and a one-sample side with a variance of 0 on the left
    t, df, p = welch_test(1, 2.0, 0.0, 2, 1.0, 2.0)
    assert (t, df) == (1.0, 1.0)
    assert p == pytest.approx(0.5, rel=1e-12)


def test_welch_test_ignores_the_variance_given_for_a_single_sample() -> None:
    from asf.detectors.cq import welch_test

    # a side of one sample has no degrees of freedom: its variance enters the standard error
    # but not the Welch-Satterthwaite denominator, which is then 0 -> df = inf, the normal tail
    # erfc(|t| / sqrt 2); t = (2 - 1) / sqrt(1 / 1 + 0) = 1
    for args, t_expected in [((1, 2.0, 1.0, 2, 1.0, 0.0), 1.0), ((2, 1.0, 0.0, 1, 2.0, 1.0), -1.0)]:
        t, df, p = welch_test(*args)
        assert (t, df) == (t_expected, math.inf)
        assert p == pytest.approx(math.erfc(1.0 / math.sqrt(2.0)), rel=1e-12)


def test_sample_variance_from_running_sums() -> None:
    from asf.detectors.cq import _variance

    assert _variance(1, 3.0, 9.0) == 0.0  # one value: no spread
    assert _variance(2, 3.0, 5.0) == 0.5  # values 1 and 2: ((1 + 4) - 9 / 2) / 1
    # three equal values 0.1 summed with rounding (0.30000000000000004, 0.030000000000000006):
    # the noise is below 1e-12 of the scale and is no variance
    assert _variance(3, 0.1 + 0.1 + 0.1, 0.01 + 0.01 + 0.01) == 0.0
    assert _variance(3, 6.0, 14.0) == 1.0  # values 1, 2, 3


def test_trend_windows_too_large_for_a_sample_count_is_refused_by_name() -> None:
    # 1e308 windows x sigma 16 overflows to infinity: refused as a ValueError that says so, not
    # an OverflowError from round() (found by tests/fuzz/test_constructors.py)
    for tw in (1e308, 2.0**60):
        with pytest.raises(ValueError, match=r"trend_windows x sigma must be at most 2\*\*63 - 1"):
            DeltaQDetector(trend_windows=tw, sigma=16, w=256)
    assert DeltaQDetector(trend_windows=2.0**58, sigma=16, w=256).trend_windows == 2.0**58
