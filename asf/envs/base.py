"""The multi-agent environment interface asf learns in.

The joint state is a tuple of integer local states, one per component; in the paper's setting (and
the grid world) one component per agent, ``S = S^1 x ... x S^n``. Subclass
:class:`MultiAgentEnv` to bring your own environment.

Override
--------
The attributes ``n_agents``, ``n_actions`` and ``state_sizes``;
:meth:`~asf.envs.MultiAgentEnv.reset`, :meth:`~asf.envs.MultiAgentEnv.step` and
:attr:`~asf.envs.MultiAgentEnv.finished`.

Invariants a subclass must keep
-------------------------------
* ``reset`` and ``step`` return joint states whose component ``j`` lies in
  ``range(state_sizes[j])``; agent ``i``'s own component is component ``i``.
* An agent that is finished stays finished until the next ``reset``; its action is ignored.
* All randomness comes from the generator passed to ``reset``.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["MultiAgentEnv", "StepResult"]

#: ``(joint_state, rewards, arrived)``: the new joint state, one reward per agent, and per agent
#: whether it finished at this step. Rewards of agents finished earlier are 0 and ignored.
StepResult = tuple[tuple[int, ...], list[float], list[bool]]


class MultiAgentEnv(abc.ABC):
    """Abstract episodic multi-agent environment with discrete states and actions.

    Attributes
    ----------
    n_agents : int
        Number of agents.
    n_actions : tuple[int, ...]
        Number of actions of every agent.
    state_sizes : tuple[int, ...]
        Number of local states of every component of the joint state.
    """

    n_agents: int
    n_actions: tuple[int, ...]
    state_sizes: tuple[int, ...]

    @abc.abstractmethod
    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        """Start a trial; return the initial joint state."""

    @abc.abstractmethod
    def step(self, actions: Sequence[int]) -> StepResult:
        """Apply one action per agent (ignored for finished agents)."""

    @property
    @abc.abstractmethod
    def finished(self) -> Sequence[bool]:
        """Per agent, whether it has finished in the current trial."""

    def trial_info(self) -> Mapping[str, float]:
        """Counters of the current trial, since the last :meth:`reset` (optional).

        The runner reads this once at the end of every trial and records the values it knows:
        ``"collisions"``, the number of steps at which agents collided. The default reports
        nothing; an environment that has such events overrides it. Keep it cheap to maintain
        (count in :meth:`step`, build the mapping here).
        """
        return {}

    @property
    def done(self) -> bool:
        """Whether every agent has finished."""
        return all(self.finished)
