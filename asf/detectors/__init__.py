"""Convergence detectors: does learning settle?"""

from asf.detectors.base import ConvergenceDetector
from asf.detectors.cq import CQDetector, RewardReference
from asf.detectors.cq_solo import (
    SOLO_LEARNING,
    SoloCQDetector,
    record_solo_reference,
    solo_world,
)
from asf.detectors.delta_q import VARIANTS, DeltaQDetector, DeltaQSample
from asf.detectors.never import NeverDetector
from asf.detectors.per_state import PerStateDeltaQDetector, PerStateSample

__all__ = [
    "SOLO_LEARNING",
    "VARIANTS",
    "CQDetector",
    "ConvergenceDetector",
    "DeltaQDetector",
    "DeltaQSample",
    "NeverDetector",
    "PerStateDeltaQDetector",
    "PerStateSample",
    "RewardReference",
    "SoloCQDetector",
    "record_solo_reference",
    "solo_world",
]
