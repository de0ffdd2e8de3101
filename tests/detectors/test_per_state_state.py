"""PerStateDeltaQDetector's state as plain data: saved, loaded, and refused without a change."""

from __future__ import annotations

import json

import numpy as np
import pytest

from asf.detectors.per_state import PerStateDeltaQDetector
from asf.stats import UpdateStats


def test_state_round_trip_and_refusal() -> None:
    det = PerStateDeltaQDetector(w=4, sigma=2)
    rng = np.random.default_rng(0)
    for _ in range(40):
        s = int(rng.integers(3))
        change = float(rng.random())
        det.observe(UpdateStats(change, 1, {s: (change, 1)}, td_error=0.5))
    st = det.state_dict()
    other = PerStateDeltaQDetector(w=4, sigma=2)
    other.load_state_dict(json.loads(json.dumps(st)))
    assert other.state_dict() == st
    with pytest.raises(ValueError, match="appears twice"):
        other.load_state_dict({**st, "tracks": st["tracks"] + st["tracks"][:1]})
    assert other.state_dict() == st  # a refused state changes nothing
