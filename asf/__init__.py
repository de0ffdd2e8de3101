"""asf: multi-agent reinforcement learning with adaptive state focus.

Tabular Q(λ) agents start with their own state only; a convergence detector watches how the
Q-values change; when learning does not settle, the agent's focus expands to other agents' state
while keeping every learned value (Buşoniu, De Schutter & Babuška, BNAIC 2005).

The three interfaces a researcher subclasses are :class:`StateFocus` (which part of the joint state
an agent looks at and how that grows), :class:`ConvergenceDetector` (does learning settle?) and
:class:`TabularLearner` (how values are learned).
"""

import logging as _logging

from asf._version import __version__
from asf.agent import Agent, ExpansionEvent
from asf.detectors import ConvergenceDetector, DeltaQDetector, NeverDetector
from asf.exploration import EpsilonGreedy
from asf.learners import QLambda, TabularLearner
from asf.qtable import DenseTable, LazyTable, QTable, Refinement
from asf.rng import UniformStream
from asf.saving import AgentFileError, load_agent, load_agents, save_agents
from asf.stats import UpdateStats, Verdict
from asf.strategies import (
    ComponentFocus,
    FocusMap,
    FullStateFocus,
    OneLeapFocus,
    SingleAgentFocus,
    StateFocus,
)

__all__ = [
    "Agent",
    "AgentFileError",
    "ComponentFocus",
    "ConvergenceDetector",
    "DeltaQDetector",
    "DenseTable",
    "EpsilonGreedy",
    "ExpansionEvent",
    "FocusMap",
    "FullStateFocus",
    "LazyTable",
    "NeverDetector",
    "OneLeapFocus",
    "QLambda",
    "QTable",
    "Refinement",
    "SingleAgentFocus",
    "StateFocus",
    "TabularLearner",
    "UniformStream",
    "UpdateStats",
    "Verdict",
    "__version__",
    "load_agent",
    "load_agents",
    "save_agents",
]

# The library logs through the "asf" logger and prints nothing itself; applications configure it.
_logging.getLogger("asf").addHandler(_logging.NullHandler())
