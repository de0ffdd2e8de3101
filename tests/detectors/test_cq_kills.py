"""The CQ detector pinned where mutation testing found it loosely tested, worked by hand.

Each test names the behaviour it pins; the numbers are chosen so that every sum, mean and sample
variance below is exact in binary floating point. ``obs`` feeds one update of ``(key, action,
reward)``; with the default ``state_of_key`` the key is the local state.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from asf.detectors import CQDetector
from asf.detectors.cq import RewardReference, _t_two_sided, welch_test
from asf.stats import UpdateStats, Verdict


def obs(det: Any, key: int, action: int, reward: float) -> Verdict | None:
    out: Verdict | None = det.observe(UpdateStats(0.1, 1, key=key, action=action, reward=reward))
    return out


def saved(**changes: Any) -> dict[str, Any]:
    """A valid saved state of a detector with a reference, with ``changes`` applied."""
    det = CQDetector(reference=RewardReference.from_samples([(0, 0, 1.0)] * 2), window=2)
    st = det.state_dict()
    st.update(changes)
    return st


# -- the first-phase reference (no ``reference``) ------------------------------------------------


def test_first_phase_sums_exactly_reference_samples_rewards() -> None:
    det = CQDetector(window=2, reference_samples=2)
    assert obs(det, 0, 0, 3.0) is None
    assert det.state_dict()["phase"] == [[0, 0, 1.0, 3.0, 9.0]]
    assert obs(det, 0, 0, 2.0) is None
    # n = 2, sum = 5, sum of squares = 9 + 4 = 13; the phase is full now
    assert det.state_dict()["phase"] == [[0, 0, 2.0, 5.0, 13.0]]
    assert obs(det, 0, 0, 5.0) is None  # the third reward opens the window, not the phase
    st = det.state_dict()
    assert st["phase"] == [[0, 0, 2.0, 5.0, 13.0]]
    assert st["windows"] == [[0, 0, [5.0], 5.0, 25.0]]


def test_first_phase_reference_is_used_with_its_count() -> None:
    # phase rewards 0, 0 (mean 0, variance 0); window of two -1: an exact rejection (p = 0)
    det = CQDetector(window=2, reference_samples=2)
    for r in (0.0, 0.0, -1.0):
        assert obs(det, 0, 0, r) is None
    v = obs(det, 0, 0, -1.0)
    assert v is not None and v.states == frozenset({0})
    assert "reference 0 (n=2)" in v.reason
    assert det.flagged == {(0, 0): (-math.inf, 0.0)}


# -- the counters ---------------------------------------------------------------------------------


def test_counts_updates_with_and_without_a_transition() -> None:
    det = CQDetector(window=2, reference_samples=2)
    det.observe(UpdateStats(0.1, 1))  # key -1: no transition
    for r in (0.0, 0.0, -1.0):
        obs(det, 0, 0, r)
    assert det.state_dict()["counts"] == [3, 1]
    assert det.n_ignored == 1
    v = obs(det, 0, 0, -1.0)
    assert v is not None and v.step == 4  # the updates with a transition, this one included
    assert det.state_dict()["counts"] == [4, 1]


# -- the cached reference -------------------------------------------------------------------------


def test_reference_is_read_once_per_pair() -> None:
    ref = RewardReference.from_samples([(0, 0, 0.0)])  # one sample < min_reference = 2
    det = CQDetector(reference=ref, window=2)
    assert obs(det, 0, 0, -1.0) is None
    assert det.state_dict()["ref"] == [[0, 0, 0, 0.0, 0.0]]  # cached as "not tested"
    for _ in range(5):
        ref.add(0, 0, 0.0)  # recorded too late: the cache decides
    assert [obs(det, 0, 0, -1.0) for _ in range(4)] == [None] * 4
    assert det.state_dict()["windows"] == []
    det.reset()  # a reset reads the reference again
    assert obs(det, 0, 0, -1.0) is None
    assert obs(det, 0, 0, -1.0) is not None


def test_unrecorded_pair_is_cached_as_zeros() -> None:
    det = CQDetector(reference=RewardReference(), window=2)
    assert obs(det, 3, 1, 5.0) is None
    assert det.state_dict()["ref"] == [[3, 1, 0, 0.0, 0.0]]


def test_reference_with_mean_zero_is_tested() -> None:
    det = CQDetector(reference=RewardReference.from_samples([(0, 0, 0.0)] * 2), window=2)
    assert obs(det, 0, 0, -1.0) is None
    v = obs(det, 0, 0, -1.0)
    assert v is not None and det.flagged[(0, 0)] == (-math.inf, 0.0)


# -- the t statistic in observe -------------------------------------------------------------------


def test_rejects_exactly_at_the_significance_level() -> None:
    # window (0, 1): mean 1/2, variance 1/2; reference (0, 2): mean 1, variance 2
    t, _df, p = welch_test(2, 0.5, 0.5, 2, 1.0, 2.0)
    det = CQDetector(
        reference=RewardReference.from_samples([(0, 0, 0.0), (0, 0, 2.0)]),
        window=2,
        significance=p,
    )
    assert obs(det, 0, 0, 0.0) is None
    v = obs(det, 0, 0, 1.0)
    assert v is not None  # p <= significance rejects
    assert det.flagged[(0, 0)] == (t, p)
    # the window's mean is 1/2 and the reference's 1: diff = -1/2, t < 0
    assert t == -0.5 / math.sqrt(0.5 / 2 + 2.0 / 2)


def test_not_significant_when_the_difference_is_within_the_spread() -> None:
    # window (0, 1) against reference (0, 2) at the default significance: t = -0.447, no rejection
    det = CQDetector(reference=RewardReference.from_samples([(0, 0, 0.0), (0, 0, 2.0)]), window=2)
    assert [obs(det, 0, 0, r) for r in (0.0, 1.0, 0.0, 1.0)] == [None] * 4
    assert det.flagged == {}


def test_window_variance_and_reference_variance_add_up() -> None:
    # window (0, 4): mean 2, variance 8; reference (0, 2): mean 1, variance 2;
    # se2 = 8/2 + 2/2 = 5, diff = 1: t = 1/sqrt(5). With var1/n1 - var2/n2 (3) or with the means
    # added (diff 3) the statistic would differ.
    t, _df, p = welch_test(2, 2.0, 8.0, 2, 1.0, 2.0)
    assert t == 1.0 / math.sqrt(5.0)
    det = CQDetector(
        reference=RewardReference.from_samples([(0, 0, 0.0), (0, 0, 2.0)]),
        window=2,
        significance=p,
    )
    obs(det, 0, 0, 0.0)
    assert obs(det, 0, 0, 4.0) is not None
    assert det.flagged[(0, 0)] == (t, p)


def test_opposite_means_differ() -> None:
    # reference -1, -1 and window 1, 1 (both constant): the means differ by 2 though they sum to 0
    det = CQDetector(reference=RewardReference.from_samples([(0, 0, -1.0)] * 2), window=2)
    assert obs(det, 0, 0, 1.0) is None
    assert obs(det, 0, 0, 1.0) is not None
    assert det.flagged[(0, 0)] == (math.inf, 0.0)
    # and with spread: window (0, 2) against reference (-2, 0); t = 2 / sqrt(2/2 + 2/2) = sqrt(2)
    t, _df, p = welch_test(2, 1.0, 2.0, 2, -1.0, 2.0)
    det = CQDetector(
        reference=RewardReference.from_samples([(0, 0, -2.0), (0, 0, 0.0)]),
        window=2,
        significance=p,
    )
    obs(det, 0, 0, 0.0)
    assert obs(det, 0, 0, 2.0) is not None
    assert det.flagged[(0, 0)] == (t, p) and t == 2.0 / math.sqrt(2.0)


def test_window_equal_to_the_reference_with_both_constant_is_silent() -> None:
    det = CQDetector(reference=RewardReference.from_samples([(0, 0, 0.1)] * 3), window=2)
    assert [obs(det, 0, 0, 0.1) for _ in range(4)] == [None] * 4


def test_tiny_reference_variance_makes_a_tiny_difference_significant() -> None:
    # a reference of variance 1e-30 (from a saved cache): window 1, 1 against reference mean
    # 1 + 2**-40; se2 = 1e-30 / 2 > 0, |diff| = 2**-40 ~ 9.1e-13 lies below 1e-12 (1 + 2), the
    # tolerance for *constant* rewards, but t ~ -1.3e3: rejected
    det = CQDetector(reference=RewardReference(), window=2)
    det.load_state_dict(saved(ref=[[0, 0, 2, 1.0 + 2.0**-40, 1e-30]]))
    assert obs(det, 0, 0, 1.0) is None
    assert obs(det, 0, 0, 1.0) is not None
    t, p = det.flagged[(0, 0)]
    assert t < -1e3 and p < 1e-3


# -- RewardReference ------------------------------------------------------------------------------


def test_reward_reference_records_key_zero_with_the_key_as_state() -> None:
    ref = RewardReference()
    assert obs(ref, 0, 1, -1.0) is None
    assert obs(ref, 3, 0, 2.0) is None
    assert obs(ref, -1, 0, 5.0) is None  # no transition: ignored
    assert ref.get(0, 1) == (1, -1.0, 0.0)
    assert ref.get(3, 0) == (1, 2.0, 0.0)
    assert ref.pairs() == [(0, 1), (3, 0)]


def test_reward_reference_reset_forgets_and_records_again() -> None:
    ref = RewardReference.from_samples([(0, 0, 1.0)])
    ref.reset()
    assert ref.pairs() == [] and ref.get(0, 0) is None
    ref.add(1, 1, 2.0)
    assert ref.to_dict() == {"pairs": [[1, 1, 1.0, 2.0, 4.0]]}


def test_variance_threshold_is_relative_to_the_squared_mean() -> None:
    # 1000 and 1000 + 2**-11: exact sums, sample variance 2**-23 ~ 1.2e-7, below the rounding
    # threshold 1e-12 (1 + 1000**2) ~ 1e-6: zero
    ref = RewardReference.from_samples([(0, 0, 1000.0), (0, 0, 1000.0 + 2.0**-11)])
    assert ref.get(0, 0) == (2, 1000.0 + 2.0**-12, 0.0)
    # 1000 and 1000 + 2**-8: variance 2**-17 ~ 7.6e-6, above it: kept
    ref = RewardReference.from_samples([(0, 0, 1000.0), (0, 0, 1000.0 + 2.0**-8)])
    assert ref.get(0, 0) == (2, 1000.0 + 2.0**-9, 2.0**-17)
    # a mean below 1 in magnitude: 0.5 and 0.5 + 2**-19, variance 2**-39 ~ 1.8e-12 > 1.25e-12
    ref = RewardReference.from_samples([(0, 0, -0.5), (0, 0, -0.5 - 2.0**-19)])
    assert ref.get(0, 0) == (2, -0.5 - 2.0**-20, 2.0**-39)


def test_t_tail_of_an_infinite_statistic_is_zero() -> None:
    assert _t_two_sided(math.inf, 3.0) == 0.0
    assert _t_two_sided(-math.inf, math.inf) == 0.0
    # an overflowing t from finite inputs: se2 = 1e-300, diff = 1e200
    t, _df, p = welch_test(2, 1e200, 1e-300, 2, 0.0, 1e-300)
    assert t == math.inf and p == 0.0


# -- the saved state ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"ref": [[0, 0, 2, 1.0]]}, r"ref\[0\] must have 5 items"),
        ({"ref": [[0, 0, 2, 1.0, 0.0, 0.0]]}, r"ref\[0\] must have 5 items"),
        ({"windows": [[0, 0, [1.0], 1.0]]}, r"windows\[0\] must have 5 items"),
        ({"windows": [[0, 0, [1.0], 1.0, 1.0, 0.0]]}, r"windows\[0\] must have 5 items"),
        ({"windows": [[0, 0, [1.0, 1.0, 1.0], 3.0, 3.0]]}, r"window may have at most 2 items"),
        ({"phase": [[0, 0, 2.0, 2.0]]}, r"phase\[0\] must have 5 items"),
        ({"phase": [[0, 0, 2.0, 2.0, 2.0, 2.0]]}, r"phase\[0\] must have 5 items"),
        ({"flagged": [[0, 0, 1.0]]}, r"flagged\[0\] must have 4 items"),
        ({"flagged": [[0, 0, 1.0, 0.0, 0.0]]}, r"flagged\[0\] must have 4 items"),
        (
            {"flagged": [[0, 0, 1.0, 0.0], [0, 0, 2.0, 0.0]]},
            r"flagged: pair \(0, 0\) appears twice",
        ),
        ({"ref": [[1, 2, 2, 1.0, 0.0], [1, 2, 2, 1.0, 0.0]]}, r"ref: pair \(1, 2\) appears twice"),
        ({"counts": [1]}, r"counts must have 2 items"),
        ({"counts": [1, 2, 3]}, r"counts must have 2 items"),
        ({"reference": {"pairs": [[0, 0, 2.0, 1.0]]}}, r"pairs\[0\] must have 5 items"),
        ({"reference": {"pairs": [[0, 0, 2.0, 1.0, 1.0, 1.0]]}}, r"pairs\[0\] must have 5 items"),
        ({"reference": {"pairs": [[0, 0, math.inf, 1.0, 1.0]]}}, r"count must be finite"),
        ({"reference": {"pairs": [[0, 0, math.nan, 1.0, 1.0]]}}, r"count must be finite"),
        ({"reference": {"pairs": [[0, 0, 0.5, 1.0, 1.0]]}}, r"has count 0.5"),
        (
            {"reference": {"pairs": [[0, 0, 1.0, 1.0, 1.0], [0, 0, 2.0, 1.0, 1.0]]}},
            r"appears twice",
        ),
    ],
)
def test_saved_state_rows_are_checked(changes: dict[str, Any], match: str) -> None:
    det = CQDetector(reference=RewardReference(), window=2)
    with pytest.raises(ValueError, match=match):
        det.load_state_dict(saved(**changes))


def test_saved_state_round_trips() -> None:
    det = CQDetector(window=2, reference_samples=2)
    for r in (0.0, 0.0, -1.0, -1.0):
        obs(det, 0, 0, r)
    det.observe(UpdateStats(0.1, 1))
    other = CQDetector(window=2, reference_samples=2)
    other.load_state_dict(det.state_dict())
    assert other.state_dict() == det.state_dict()
    assert other.n_ignored == 1 and other.flagged == det.flagged


def test_reference_state_round_trips_into_a_fresh_reference() -> None:
    # (0, 1): rewards 1 and 3 (n 2, sum 4, squares 10); (2, 0): reward -1
    ref = RewardReference.from_samples([(0, 1, 1.0), (0, 1, 3.0), (2, 0, -1.0)])
    back = RewardReference()
    back.load_state_dict(ref.state_dict())
    assert back.get(0, 1) == ref.get(0, 1) and back.get(2, 0) == ref.get(2, 0)
    assert back.state_dict() == {"pairs": [[0, 1, 2.0, 4.0, 10.0], [2, 0, 1.0, -1.0, 1.0]]}
