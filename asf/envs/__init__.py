"""Multi-agent environments. They know nothing of learning."""

from asf.envs.base import MultiAgentEnv, StepResult
from asf.envs.gridworld import (
    ACTIONS,
    COLLISION_RULES,
    MAX_CELLS,
    MAX_SIDE,
    RULE_PRESETS,
    GridWorld,
    Layout,
    parse_rules,
)
from asf.envs.worldfile import (
    MAX_WORLD_FILE_BYTES,
    WorldFile,
    WorldFileError,
    parse_world_file,
    read_world_file,
    to_world_file,
)
from asf.envs.worlds import (
    LARGE_WORLDS,
    MANY_AGENT_WORLDS,
    NO_CONFLICT_WORLDS,
    PAPER_WORLDS,
    PASSAGE_WORLDS,
    PEER_WORLDS,
    WORLD_NAMES,
    WORLDS,
    one_passage,
    paper_world,
    world,
)

__all__ = [
    "ACTIONS",
    "COLLISION_RULES",
    "LARGE_WORLDS",
    "MANY_AGENT_WORLDS",
    "MAX_CELLS",
    "MAX_SIDE",
    "MAX_WORLD_FILE_BYTES",
    "NO_CONFLICT_WORLDS",
    "PAPER_WORLDS",
    "PASSAGE_WORLDS",
    "PEER_WORLDS",
    "RULE_PRESETS",
    "WORLDS",
    "WORLD_NAMES",
    "GridWorld",
    "Layout",
    "MultiAgentEnv",
    "StepResult",
    "WorldFile",
    "WorldFileError",
    "one_passage",
    "paper_world",
    "parse_rules",
    "parse_world_file",
    "read_world_file",
    "to_world_file",
    "world",
]
