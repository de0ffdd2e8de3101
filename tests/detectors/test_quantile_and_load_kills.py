"""Mutation-testing kills: the CQ normal quantile, the per-state detector's saved state and
``LazyTable.stored_keys``, each worked by hand.

Pinned here:

* the normal quantile of :class:`~asf.detectors.CQDetector` (``_normal_quantile``): its value,
  that it is the *largest* double whose two-sided normal tail exceeds the significance (the
  ``<=`` shortcut of ``observe`` relies on that), and the documented cost rule it serves -- the
  exact t tail (``welch_test``) is computed only when ``|t|`` exceeds it;
* :meth:`PerStateDeltaQDetector.load_state_dict` restores the recorded samples field by field
  (a state of ``None`` included) and refuses a signed window longer than ``w``;
* :meth:`LazyTable.stored_keys` is an int64 array even when no row is stored.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from asf.detectors import CQDetector, cq
from asf.detectors.cq import RewardReference, _normal_quantile
from asf.detectors.per_state import PerStateDeltaQDetector, PerStateSample
from asf.qtable import LazyTable
from asf.stats import UpdateStats

# -- the normal quantile of the CQ detector --------------------------------------------------------


@pytest.mark.parametrize(
    ("p", "z"),
    # the textbook two-sided quantiles: P(|Z| > 1.959964) = 0.05, 2.575829 -> 0.01, ...
    [(0.05, 1.959963984540054), (0.01, 2.5758293035489), (0.001, 3.2905267314919255)],
)
def test_normal_quantile_values(p: float, z: float) -> None:
    """The bisection converges to the quantile (to rounding)."""
    assert _normal_quantile(p) == pytest.approx(z, rel=1e-12)


@pytest.mark.parametrize("p", [0.5, 0.05, 0.01, 0.001, 1e-6])
def test_normal_quantile_is_the_largest_double_with_a_larger_tail(p: float) -> None:
    """``z`` is the lower end of the bisection: its tail erfc(z / sqrt 2) is strictly above p,
    the next double's is not. (At p = 0.05 and 0.5 the next double's tail *equals* p in floating
    point, so a bisection that keeps ``>=`` ends one double higher.)"""
    z = _normal_quantile(p)
    assert math.erfc(z / math.sqrt(2.0)) > p
    assert math.erfc(math.nextafter(z, math.inf) / math.sqrt(2.0)) <= p


def count_welch_calls(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Replace ``welch_test`` in the detector's module by a wrapper that counts its calls."""
    calls: list[int] = []
    original = cq.welch_test

    def counting(*args: Any) -> tuple[float, float, float]:
        calls.append(1)
        return original(*args)

    monkeypatch.setattr(cq, "welch_test", counting)
    return calls


@pytest.mark.parametrize(("ones", "expected_calls"), [(5, 0), (6, 1)])
def test_exact_tail_only_beyond_the_normal_quantile(
    monkeypatch: pytest.MonkeyPatch, ones: int, expected_calls: int
) -> None:
    """Reference: two rewards 0 (mean 0, variance 0); window of 10 rewards, ``ones`` of them 1.
    With k ones, t = sqrt(k (n - 1) / (n - k)) (module docs): k = 5 gives t = 3, below the
    quantile 3.29 of the default significance 0.001 -> no exact test; k = 6 gives t = 3.67 ->
    one exact test, whose p (t = 3.67 with 9 df, about 0.005) is not below 0.001: no verdict."""
    calls = count_welch_calls(monkeypatch)
    det = CQDetector(reference=RewardReference.from_samples([(0, 0, 0.0)] * 2), window=10)
    rewards = [1.0] * ones + [0.0] * (10 - ones)
    out = [det.observe(UpdateStats(0.1, 1, key=0, action=0, reward=r)) for r in rewards]
    assert out == [None] * 10
    assert len(calls) == expected_calls


# -- PerStateDeltaQDetector.load_state_dict --------------------------------------------------------


def test_load_restores_the_samples_field_by_field() -> None:
    """Two samples with all fields distinct, one of a state and one unlocalised (state None):
    loaded, they are the same PerStateSample values, and saved again, the same rows."""
    det = PerStateDeltaQDetector(w=4, sigma=2, record=True)
    rows = [[10, 3, 8, 0.25, 0.5, 0.75, True], [12, None, 9, 1.5, -0.25, 0.125, False]]
    det.load_state_dict({"count": 12, "tracks": [], "samples": rows})
    assert det.samples == [
        PerStateSample(10, 3, 8, 0.25, 0.5, 0.75, True),
        PerStateSample(12, None, 9, 1.5, -0.25, 0.125, False),
    ]
    assert det.state_dict() == {"count": 12, "tracks": [], "samples": rows}


def track(signed: list[float]) -> list[Any]:
    """An unlocalised track of a detector with w = 4, sigma = 2, with the given signed window."""
    rec = {
        "window": [0.25] * 4,
        "signed": signed,
        "means": [0.25],
        "count": 6,
        "next_sample": 8,
        "max_mean": 0.25,
        "max_diff": 0.0,
    }
    return [None, rec]


def test_load_refuses_a_signed_window_longer_than_w() -> None:
    """w = 4: a signed window of four loads (and saves back unchanged), one of five is refused
    (it would be cut to its last four silently)."""
    det = PerStateDeltaQDetector(w=4, sigma=2)
    ok = {"count": 6, "tracks": [track([0.25, -0.25, 0.25, 0.25])], "samples": []}
    det.load_state_dict(ok)
    assert det.state_dict() == ok
    bad = {"count": 6, "tracks": [track([0.25] * 5)], "samples": []}
    with pytest.raises(ValueError, match="signed may have at most 4 items, got 5"):
        det.load_state_dict(bad)


# -- LazyTable.stored_keys -------------------------------------------------------------------------


def test_lazy_table_stored_keys_are_integers_when_empty() -> None:
    """No row stored: the keys are an empty int64 array, usable as an index (an empty float
    array is not: numpy refuses non-integer indices)."""
    table = LazyTable(3, 2)
    keys = table.stored_keys()
    assert keys.dtype == np.int64 and keys.shape == (0,)
    assert table.snapshot()[keys].shape == (0, 2)
    assert table.to_numpy().shape == (0, 2)
