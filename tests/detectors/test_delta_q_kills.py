"""DeltaQDetector.load_state_dict pinned where mutation testing found it loosely tested.

Each test loads a saved state with one entry changed and checks what the detector holds (through
``state_dict`` and ``samples``) or which error names the bad entry. The detector is small:
``w = 4``, ``sigma = 2``, ``trend_windows = 1``, so a saved state may hold at most
``sigma + 1 = 3`` window means and ``round(trend_windows * sigma) + 1 = 3`` trend values.
"""

from __future__ import annotations

from typing import Any

import pytest

from asf.detectors import DeltaQDetector
from asf.detectors.delta_q import DeltaQSample
from asf.stats import UpdateStats


def detector(variant: str = "gated") -> DeltaQDetector:
    return DeltaQDetector(w=4, sigma=2, variant=variant, trend_windows=1)


def saved(variant: str = "gated", **changes: Any) -> dict[str, Any]:
    """The saved state of a fresh detector, with ``changes`` applied."""
    st = detector(variant).state_dict()
    st.update(changes)
    return st


def loaded(variant: str = "gated", **changes: Any) -> DeltaQDetector:
    det = detector(variant)
    det.load_state_dict(saved(variant, **changes))
    return det


def test_means_are_limited_to_sigma_plus_one() -> None:
    """sigma + 1 = 3 means load as they are; a fourth is refused, naming the entry."""
    assert loaded(means=[1.0, 2.0, 3.0]).state_dict()["means"] == [1.0, 2.0, 3.0]
    with pytest.raises(ValueError, match="means may have at most 3 items, got 4"):
        loaded(means=[1.0, 2.0, 3.0, 4.0])


def test_trend_is_limited_to_its_span() -> None:
    """round(1 * 2) + 1 = 3 trend values load as they are; a fourth is refused."""
    assert loaded(trend=[0.5, 0.25, 0.125]).state_dict()["trend"] == [0.5, 0.25, 0.125]
    with pytest.raises(ValueError, match="trend may have at most 3 items, got 4"):
        loaded(trend=[0.5, 0.25, 0.125, 1.0])
    with pytest.raises(ValueError, match="trend may have at most 3 items, got 4"):
        loaded("plateau", trend=[0.5, 0.25, 0.125, 1.0])


def test_sample_rows_are_restored_field_by_field() -> None:
    """A saved sample row [index, mean, diff, fired] comes back as that DeltaQSample."""
    det = loaded(samples=[[7, 0.5, -0.25, True], [9, 2, 0.0, False]])
    assert det.samples == [DeltaQSample(7, 0.5, -0.25, True), DeltaQSample(9, 2.0, 0.0, False)]
    assert [type(x.mean) for x in det.samples] == [float, float]  # the int 2 read as a float
    assert det.state_dict()["samples"] == [[7, 0.5, -0.25, True], [9, 2.0, 0.0, False]]


def test_sample_rows_must_have_four_items() -> None:
    """The row is refused by its own check, which names it (not by the unpacking after it)."""
    with pytest.raises(ValueError, match=r"samples\[0\] must have 4 items, got 3"):
        loaded(samples=[[7, 0.5, -0.25]])
    with pytest.raises(ValueError, match=r"samples\[1\] must have 4 items, got 5"):
        loaded(samples=[[7, 0.5, -0.25, True], [8, 0.5, -0.25, True, 1]])


def test_reward_rows_must_have_three_items() -> None:
    """A rewards row is [key, action, reward]; another length is refused by name."""
    with pytest.raises(ValueError, match=r"rewards\[0\] must have 3 items, got 2"):
        loaded(rewards=[[0, 1]])
    with pytest.raises(ValueError, match=r"rewards\[0\] must have 3 items, got 4"):
        loaded(rewards=[[0, 1, 2.0, 3.0]])


def test_reward_rows_are_restored_and_used_by_the_gate() -> None:
    """A restored reward of (2, 1) is the one a later update of (2, 1) is compared with."""
    det = loaded(rewards=[[2, 1, -1]])
    assert det.state_dict()["rewards"] == [[2, 1, -1.0]]
    det.observe(UpdateStats(0.5, 1, key=2, action=1, reward=-1.0))  # the same reward
    assert det.state_dict()["inconsistent"] == 0
    det.observe(UpdateStats(0.5, 1, key=2, action=1, reward=-2.0))  # a different one
    assert det.state_dict()["inconsistent"] == 1


def test_reward_row_fields_are_named_in_errors() -> None:
    with pytest.raises(ValueError, match=r"action must be in \[0, "):
        loaded(rewards=[[0, -1, 1.0]])
    with pytest.raises(ValueError, match=r"key must be in \[0, "):
        loaded(rewards=[[-1, 0, 1.0]])


def test_missing_entries_name_the_detector() -> None:
    st = saved()
    del st["held"]
    with pytest.raises(ValueError, match="the state of DeltaQDetector lacks held"):
        detector().load_state_dict(st)


def test_missing_inconsistent_count_is_zero() -> None:
    """A state without "inconsistent" (optional) starts the gate's count at 0: one different
    reward then makes it 1."""
    st = saved(rewards=[[0, 0, 1.0]])
    del st["inconsistent"]
    det = detector()
    det.load_state_dict(st)
    assert det.state_dict()["inconsistent"] == 0
    det.observe(UpdateStats(0.5, 1, key=0, action=0, reward=3.0))
    assert det.state_dict()["inconsistent"] == 1
