"""Environments and a method defined outside asf, for the command-line tests (tests/test_cli.py).

``asf run --env tests.cli_envs:corridor`` and ``--env tests.cli_envs:fixed_length`` name these
factories the way a user names their own: a module on the path and a callable in it. Both return
PettingZoo ``ParallelEnv`` objects, which asf wraps in its adapter.
"""

from __future__ import annotations

from typing import Any

from gymnasium.spaces import Discrete, Space
from pettingzoo import ParallelEnv  # type: ignore[import-untyped]

from asf import NeverDetector, SingleAgentFocus
from asf.envs.pettingzoo import GridWorldParallelEnv
from asf.experiments import Component, Method
from asf.learners.qlambda import QLambda

__all__ = ["FixedLengthEnv", "corridor", "fixed_length", "user_method"]


def corridor(size: int = 4, max_cycles: int | None = None) -> GridWorldParallelEnv:
    """Two agents in parallel corridors of ``size`` cells, each walking to the far end."""
    if size < 2:
        raise ValueError(f"size must be >= 2, got {size}")
    inner = "." * (size - 2)
    return GridWorldParallelEnv(f"0{inner}a\n1{inner}b", max_cycles=max_cycles)


class FixedLengthEnv(ParallelEnv):  # type: ignore[misc]
    """Every episode lasts ``length`` steps; an agent earns 1 per step spent at the right end.

    Two agents, each on its own line of ``size`` cells, start at the left end and move left (0) or
    right (1). Nobody is ever terminated, everybody is truncated after ``length`` steps: the steps
    of a trial say nothing about learning, the returns do, and no episode is a success.
    """

    metadata = {"name": "fixed_length_v0"}  # noqa: RUF012 - PettingZoo's class attribute

    def __init__(self, length: int = 15, size: int = 3) -> None:
        self.length = length
        self.size = size
        self.possible_agents = ["left", "right"]
        self.agents: list[str] = []
        self._obs = {a: Discrete(size) for a in self.possible_agents}
        self._act = {a: Discrete(2) for a in self.possible_agents}
        self._pos = dict.fromkeys(self.possible_agents, 0)
        self._t = 0

    def observation_space(self, agent: str) -> Space[Any]:
        return self._obs[agent]

    def action_space(self, agent: str) -> Space[Any]:
        return self._act[agent]

    def reset(self, seed: int | None = None, options: Any = None) -> Any:
        self.agents = list(self.possible_agents)
        self._pos = dict.fromkeys(self.possible_agents, 0)
        self._t = 0
        return dict(self._pos), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> Any:
        self._t += 1
        last = self._t >= self.length
        obs: dict[str, int] = {}
        rew: dict[str, float] = {}
        term: dict[str, bool] = {}
        trunc: dict[str, bool] = {}
        info: dict[str, dict[str, Any]] = {}
        for a in self.agents:
            move = 1 if int(actions[a]) == 1 else -1
            self._pos[a] = min(self.size - 1, max(0, self._pos[a] + move))
            obs[a] = self._pos[a]
            rew[a] = 1.0 if self._pos[a] == self.size - 1 else 0.0
            term[a] = False
            trunc[a] = last
            info[a] = {}
        if last:
            self.agents = []
        return obs, rew, term, trunc, info


def fixed_length(length: int = 15, size: int = 3) -> FixedLengthEnv:
    """The factory ``asf run --env tests.cli_envs:fixed_length`` calls."""
    return FixedLengthEnv(length=length, size=size)


#: A method a user might define: single-agent learning with its own learning-rate default.
user_method = Method(
    "user-single",
    focus=SingleAgentFocus,
    detector=NeverDetector,
    learner=Component(QLambda, defaults={"alpha": 0.2}),
    description="a test module's method: single-agent Q(λ) with α = 0.2",
)
