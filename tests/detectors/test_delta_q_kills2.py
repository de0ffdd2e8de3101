"""Mutation-testing kills: ``trend_windows`` validation, the initial state of the ΔQ detector and
the per-state detector's refusals of a malformed saved state, each worked by hand.

Pinned here:

* :class:`DeltaQDetector` refuses a ``trend_windows`` that is not a positive finite number with
  *its own* message (``trend_windows must be a positive number of windows``), not by the later
  sample-count checks that a zero, negative or infinite value would also fail;
* a new (or reset) :class:`DeltaQDetector` saves ``held = 0``: no sample has been above the band;
* :meth:`PerStateDeltaQDetector.load_state_dict` names its class in a missing-entry error, refuses
  a track row that is not a ``[state, record]`` pair by its index, and refuses a window longer
  than ``w`` and more than ``sigma + 1`` window means instead of cutting them silently.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from asf.detectors import DeltaQDetector
from asf.detectors.per_state import PerStateDeltaQDetector
from asf.stats import UpdateStats

# -- DeltaQDetector: trend_windows -----------------------------------------------------------------


@pytest.mark.parametrize("value", [0, 0.0, -1, -0.5, math.inf, -math.inf, math.nan, "2"])
def test_trend_windows_not_a_positive_finite_number_is_refused_by_its_own_message(
    value: object,
) -> None:
    """0 and negatives would otherwise fall to the "at least one sample" check, inf and nan to the
    "at most 2**63 - 1" one, and a string to a TypeError of math.isfinite: each must be refused
    first, as not a positive number of windows."""
    with pytest.raises(ValueError, match="trend_windows must be a positive number of windows"):
        DeltaQDetector(w=4, sigma=2, trend_windows=value)  # type: ignore[arg-type]


# -- DeltaQDetector: the initial state -------------------------------------------------------------


def fresh_state(**extra: Any) -> dict[str, Any]:
    """The saved state of a detector with w = 4, sigma = 2 that has seen nothing: the first
    sample is due at value w + w / sigma = 6, the running maximum starts at 0, the floor at
    +inf, and no sample has been held above the band (held 0)."""
    return {
        "window": [],
        "means": [],
        "count": 0,
        "next_sample": 6,
        "max_mean": 0.0,
        "max_diff": 0.0,
        "min_mean": math.inf,
        "armed": False,
        "held": 0,
        "samples": [],
    } | extra


@pytest.mark.parametrize(
    ("variant", "extra"), [("robust", {}), ("paper", {}), ("plateau", {"trend": []})]
)
def test_a_new_and_a_reset_detector_save_held_zero(variant: str, extra: dict[str, Any]) -> None:
    """A new detector saves the state above; after seven values (one sample, taken at value 6)
    and a reset it saves the same state again."""
    det = DeltaQDetector(w=4, sigma=2, variant=variant, trend_windows=1)
    assert det.state_dict() == fresh_state(**extra)
    for _ in range(7):
        det.observe(UpdateStats(1.0, 1))
    assert det.count == 7
    det.reset()
    assert det.state_dict() == fresh_state(**extra)


# -- PerStateDeltaQDetector.load_state_dict --------------------------------------------------------


def track(window: list[float] | None = None, means: list[float] | None = None) -> list[Any]:
    """An unlocalised track of a detector with w = 4, sigma = 2 (6 values seen: one mean)."""
    rec = {
        "window": [0.25] * 4 if window is None else window,
        "signed": [0.25] * 4,
        "means": [0.25] if means is None else means,
        "count": 6,
        "next_sample": 8,
        "max_mean": 0.25,
        "max_diff": 0.0,
    }
    return [None, rec]


def test_per_state_missing_entry_names_the_class() -> None:
    """A state without "samples" (or not a mapping at all) is refused naming the detector."""
    det = PerStateDeltaQDetector(w=4, sigma=2)
    with pytest.raises(ValueError, match="the state of PerStateDeltaQDetector lacks samples"):
        det.load_state_dict({"count": 0, "tracks": []})
    with pytest.raises(TypeError, match="the state of PerStateDeltaQDetector must be an object"):
        det.load_state_dict([])  # type: ignore[arg-type]


@pytest.mark.parametrize("extra", [[], [7]])
def test_per_state_track_row_must_be_a_pair(extra: list[Any]) -> None:
    """A track row is [state, record]: a row of one or three items is refused by its index (not
    by a bare tuple-unpacking error)."""
    det = PerStateDeltaQDetector(w=4, sigma=2)
    row = track() + extra if extra else track()[:1]
    n = len(row)
    state = {"count": 6, "tracks": [track(), row], "samples": []}
    with pytest.raises(ValueError, match=rf"tracks\[1\] must have 2 items, got {n}"):
        det.load_state_dict(state)


def test_per_state_window_longer_than_w_is_refused() -> None:
    """w = 4: a window of four loads and saves back unchanged; one of five is refused (the deque
    of maxlen w would keep its last four silently)."""
    det = PerStateDeltaQDetector(w=4, sigma=2)
    ok = {"count": 6, "tracks": [track(window=[0.5, 0.25, 0.25, 0.25])], "samples": []}
    det.load_state_dict(ok)
    assert det.state_dict() == ok
    bad = {"count": 6, "tracks": [track(window=[0.25] * 5)], "samples": []}
    with pytest.raises(ValueError, match="window may have at most 4 items, got 5"):
        det.load_state_dict(bad)


@pytest.mark.parametrize("n", [4, 5])
def test_per_state_more_than_sigma_plus_one_means_are_refused(n: int) -> None:
    """sigma = 2: the difference spans sigma + 1 = 3 means; three load and save back unchanged,
    four (sigma + 2) or five are refused."""
    det = PerStateDeltaQDetector(w=4, sigma=2)
    ok = {"count": 6, "tracks": [track(means=[0.5, 0.25, 0.125])], "samples": []}
    det.load_state_dict(ok)
    assert det.state_dict() == ok
    bad = {"count": 6, "tracks": [track(means=[0.25] * n)], "samples": []}
    with pytest.raises(ValueError, match=f"means may have at most 3 items, got {n}"):
        det.load_state_dict(bad)
