"""A compiled engine for whole runs of the built-in parts (optional extra ``fast``: numba).

When every part of a run is a built-in with a compiled counterpart, :func:`run_trials_compiled`
runs it in numba-compiled code over numpy arrays and returns exactly what
:func:`asf.experiments.run_trials` returns for the same inputs -- the same uniforms from the same
generator in the same order, the same tie-breaking, the same expansion step, float for float --
and leaves the agents, the environment and the generator in the same state.

Compiled counterparts exist for:

* the environment: :class:`~asf.envs.GridWorld` under any rules (every option of
  :func:`~asf.envs.parse_rules`: ``stay``, ``swaps``, ``collision``, the five rewards,
  ``shared_goal``, ``block_other_goals``, ``free_states``; goal cells shared in the layout, thin
  walls);
* the learner: :class:`~asf.learners.QLambda` with dense or lazy storage (a lazy table's rows
  held in a growing pool of array rows with a hash from key to row, so memory follows the keys
  touched, as on the Python path, and a table over the older ones at every expansion, a chain
  made before the run included), any of
  ``alpha``, ``gamma``, ``lam``,
  ``trace``, ``watkins``, ``trace_cutoff``, ``initial``, ``record_by_state`` (not
  ``count_visits``);
* the foci: :class:`~asf.strategies.SingleAgentFocus`, :class:`~asf.strategies.FullStateFocus`,
  :class:`~asf.strategies.OneLeapFocus`, and :class:`~asf.strategies.RegionFocus`
  (``grow=True``, any neighbourhood, ``unlocalised`` either way);
* the detectors: :class:`~asf.detectors.NeverDetector`,
  :class:`~asf.detectors.DeltaQDetector` (variants ``robust``, ``paper``, ``plateau`` and
  ``gated``, ``record=False``) and :class:`~asf.detectors.PerStateDeltaQDetector` (localised or
  not, with or without the drift condition, ``record=False``);
* the exploration: :class:`~asf.exploration.EpsilonGreedy` (both schedules);
* the agent itself: :class:`~asf.agent.Agent`.

Types are compared exactly: a subclass of any of these, anywhere, has no compiled counterpart
(its overrides would be ignored), and :func:`compiled_reason` names it.

Examples
--------
>>> import numpy as np
>>> from asf.envs import paper_world
>>> from asf.experiments import make_agents
>>> env = paper_world("b")
>>> reason = compiled_reason(env, make_agents(env, "asf"))
>>> reason is None or reason.startswith("numba is not installed")
True
"""

from __future__ import annotations

import importlib.util
import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from asf import qtable
from asf._validate import positive_int
from asf.agent import Agent
from asf.detectors.delta_q import DeltaQDetector
from asf.detectors.never import NeverDetector
from asf.detectors.per_state import PerStateDeltaQDetector
from asf.envs.base import MultiAgentEnv
from asf.envs.gridworld import GridWorld
from asf.experiments.runner import RunResult
from asf.exploration import EpsilonGreedy
from asf.learners.qlambda import QLambda
from asf.qtable import DenseTable, LazyTable
from asf.strategies.component import MapRefinement
from asf.strategies.paper import FullStateFocus, OneLeapFocus, SingleAgentFocus
from asf.strategies.region import RegionFocus

__all__ = ["NUMBA_MISSING", "NotCompilable", "compiled_reason", "run_trials_compiled"]

log = logging.getLogger("asf.engine")

#: What :func:`compiled_reason` says when numba cannot be imported.
NUMBA_MISSING = "numba is not installed (pip install 'asf-marl[fast]')"

_FOCI = (SingleAgentFocus, FullStateFocus, OneLeapFocus, RegionFocus)
#: Decision rules of DeltaQDetector with a compiled counterpart (``asf.engine._runner.KINDS``).
_VARIANTS = ("robust", "paper", "plateau", "gated")
_DETECTORS = (NeverDetector, DeltaQDetector, PerStateDeltaQDetector)


class NotCompilable(ValueError):
    """A run asked of the compiled engine has a part without a compiled counterpart."""


def _numba_available() -> bool:
    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):
        return False


def _reason(env: MultiAgentEnv, agents: Sequence[Agent]) -> str | None:
    if not _numba_available():
        return NUMBA_MISSING
    if type(env) is not GridWorld:
        return f"the environment {type(env).__name__} has no compiled counterpart"
    sizes = tuple(env.state_sizes)
    for i, ag in enumerate(agents):
        who = f"agent {i}"
        if type(ag) is not Agent:
            return f"{who} is a {type(ag).__name__}, which has no compiled counterpart"
        if ag.listeners:
            return f"{who} has expansion listeners, which the compiled engine does not call"
        focus, det, learner, ex = ag.focus, ag.detector, ag.learner, ag.exploration
        if type(focus) not in _FOCI:
            return f"{who}'s focus {type(focus).__name__} has no compiled counterpart"
        if focus.agent != i or tuple(focus.sizes) != sizes:
            return f"{who}'s focus is not over its own component of this world's joint state"
        if type(focus) is RegionFocus:
            comps = set(focus.components)
            if not focus.grow:
                return f"{who}'s focus RegionFocus(grow=False) has no compiled counterpart"
            if any(c and set(c) != comps for c in focus.map.seen):
                return (
                    f"{who}'s RegionFocus map sees other components than its own, which has no "
                    "compiled counterpart"
                )
        if type(det) not in _DETECTORS:
            return f"{who}'s detector {type(det).__name__} has no compiled counterpart"
        if type(det) is PerStateDeltaQDetector and det.record:
            return (
                f"{who}'s detector PerStateDeltaQDetector(record=True) has no compiled counterpart"
            )
        if type(det) is DeltaQDetector and det.record:
            return f"{who}'s detector DeltaQDetector(record=True) has no compiled counterpart"
        if type(det) is DeltaQDetector and det.variant not in _VARIANTS:
            return (
                f"{who}'s detector DeltaQDetector(variant={det.variant!r}) has no compiled "
                "counterpart"
            )
        if type(learner) is not QLambda:
            return f"{who}'s learner {type(learner).__name__} has no compiled counterpart"
        table = learner.table
        if (learner.storage, type(table)) not in (("dense", DenseTable), ("lazy", LazyTable)):
            return f"{who}'s learner storage {learner.storage!r} has no compiled counterpart"
        if type(table) is LazyTable and not _chain_of_maps(table, focus):
            return (
                f"{who}'s lazy table reads untouched rows from older tables by a refinement "
                "other than a focus map's, which has no compiled counterpart"
            )
        if learner.count_visits:
            return f"{who}'s learner QLambda(count_visits=True) has no compiled counterpart"
        if learner.record_by_state and learner.state_of_key != focus.local_state:
            return (
                f"{who}'s learner records by state with a state_of_key other than its focus's "
                "local_state, which has no compiled counterpart"
            )
        if learner.n_actions != env.n_actions[i] or learner.table.n_keys != focus.n_keys:
            return f"{who}'s learner does not fit its focus and the world's actions"
        growing = type(focus) in (OneLeapFocus, RegionFocus) and not focus.exhausted
        if growing and type(table) is DenseTable:
            after = math.prod(sizes) * learner.n_actions
            if after > qtable.DENSE_LIMIT:
                kind = "one-leap" if type(focus) is OneLeapFocus else "region"
                return (
                    f"{who}'s {kind} expansion could need a dense table of {after:,} entries, "
                    f"more than dense storage allows (asf.qtable.DENSE_LIMIT)"
                )
        if type(ex) is not EpsilonGreedy:
            return f"{who}'s exploration {type(ex).__name__} has no compiled counterpart"
    return None


def _chain_of_maps(table: LazyTable, focus: object) -> bool:
    """Whether a lazy table's chain of older tables (if any) comes from map refinements of a
    one-leap or region focus, which the compiled engine loads."""
    rows: Any = table.rows
    if rows._parent is not None and type(focus) not in (OneLeapFocus, RegionFocus):
        return False
    while rows._parent is not None:
        if type(getattr(rows._parent, "__self__", None)) is not MapRefinement:
            return False
        rows = rows._parent_rows
    return True


def compiled_reason(env: MultiAgentEnv, agents: Sequence[Agent]) -> str | None:
    """Why this run cannot take the compiled engine, or ``None`` if it can.

    Parameters
    ----------
    env : MultiAgentEnv
        The environment of the run.
    agents : sequence of Agent
        Its agents.

    Returns
    -------
    str or None
        ``None`` if every part has a compiled counterpart (see the module docstring); otherwise
        one line naming the first part that has none, e.g. ``"agent 0's focus RegionFocus has
        no compiled counterpart"``, or :data:`NUMBA_MISSING`. The reason is also logged at
        DEBUG level on the ``asf.engine`` logger.
    """
    reason = _reason(env, agents)
    if reason is not None:
        log.debug("the compiled engine cannot run this: %s; the Python path runs it", reason)
    return reason


def run_trials_compiled(
    env: MultiAgentEnv,
    agents: Sequence[Agent],
    n_trials: int,
    rng: np.random.Generator,
    *,
    max_steps: int = 1000,
    greedy_cap: int | None = None,
) -> RunResult:
    """:func:`asf.experiments.run_trials` in compiled code, with the same result.

    Same parameters and the same result as :func:`~asf.experiments.run_trials` (without
    callbacks); the agents, the environment and ``rng`` are left as the Python path leaves them.
    The first call in a fresh environment compiles the kernels, or loads them from numba's
    on-disk cache.

    Raises
    ------
    NotCompilable
        If a part has no compiled counterpart (:func:`compiled_reason` says which).
    ValueError, TypeError
        For the arguments :func:`~asf.experiments.run_trials` refuses, with its messages.

    Examples
    --------
    >>> import numpy as np
    >>> from asf.envs import paper_world
    >>> from asf.experiments import make_agents, run_trials
    >>> env = paper_world("b")
    >>> if compiled_reason(env, make_agents(env, "asf")) is None:
    ...     a = run_trials_compiled(env, make_agents(env, "asf"), 20, np.random.default_rng(1))
    ...     b = run_trials(env, make_agents(env, "asf"), 20, np.random.default_rng(1))
    ...     assert a == b
    """
    positive_int("n_trials")(None, None, n_trials)
    positive_int("max_steps")(None, None, max_steps)
    if greedy_cap is not None:
        positive_int("greedy_cap")(None, None, greedy_cap)
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if len(agents) != env.n_agents:
        raise ValueError(f"the environment has {env.n_agents} agents, got {len(agents)} agents")
    for i, ag in enumerate(agents):
        if ag.index != i:
            raise ValueError(f"agents[{i}] has index {ag.index}; agents must be in index order")
    reason = compiled_reason(env, agents)
    if reason is not None:
        raise NotCompilable(reason)
    from asf.engine._runner import run_compiled

    assert isinstance(env, GridWorld)
    return run_compiled(env, agents, n_trials, rng, max_steps, greedy_cap)
