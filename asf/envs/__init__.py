"""Multi-agent environments. They know nothing of learning."""

from asf.envs.base import MultiAgentEnv, StepResult
from asf.envs.gridworld import ACTIONS, MAX_CELLS, MAX_SIDE, GridWorld, Layout
from asf.envs.worlds import (
    LARGE_WORLDS,
    MANY_AGENT_WORLDS,
    NO_CONFLICT_WORLDS,
    PAPER_WORLDS,
    PASSAGE_WORLDS,
    WORLDS,
    one_passage,
    paper_world,
    world,
)

__all__ = [
    "ACTIONS",
    "LARGE_WORLDS",
    "MANY_AGENT_WORLDS",
    "MAX_CELLS",
    "MAX_SIDE",
    "NO_CONFLICT_WORLDS",
    "PAPER_WORLDS",
    "PASSAGE_WORLDS",
    "WORLDS",
    "GridWorld",
    "Layout",
    "MultiAgentEnv",
    "StepResult",
    "one_passage",
    "paper_world",
    "world",
]
