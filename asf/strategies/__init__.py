"""Focus strategies: which part of the joint state each agent looks at, and how that grows."""

from asf.strategies.agentwise import AgentwiseFocus, AgentwiseRefinement
from asf.strategies.base import JointState, StateFocus
from asf.strategies.component import (
    MAX_JOINT_STATES,
    MAX_LOCAL_STATES,
    ComponentFocus,
    FocusMap,
    MapRefinement,
)
from asf.strategies.contraction import ContractingFocus
from asf.strategies.paper import FullStateFocus, OneLeapFocus, SingleAgentFocus
from asf.strategies.region import Neighbours, RegionFocus, grid_neighbours
from asf.strategies.relevance import Anova, GroupedStats, Relevance, RelevanceMeasure

__all__ = [
    "MAX_JOINT_STATES",
    "MAX_LOCAL_STATES",
    "AgentwiseFocus",
    "AgentwiseRefinement",
    "Anova",
    "ComponentFocus",
    "ContractingFocus",
    "FocusMap",
    "FullStateFocus",
    "GroupedStats",
    "JointState",
    "MapRefinement",
    "Neighbours",
    "OneLeapFocus",
    "RegionFocus",
    "Relevance",
    "RelevanceMeasure",
    "SingleAgentFocus",
    "StateFocus",
    "grid_neighbours",
]
