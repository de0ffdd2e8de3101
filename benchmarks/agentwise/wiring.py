"""Agents for the agentwise research scripts.

:class:`~asf.strategies.agentwise.AgentwiseFocus` (reward signal) and
:class:`~asf.detectors.cq.CQDetector` read ``key``, ``action``, ``reward`` and ``step`` of each
update from its :class:`asf.stats.UpdateStats`, which :class:`asf.learners.QLambda` fills
(``TransitionQLambda`` is kept as its alias for these scripts; it was a stand-in before).

Methods (:data:`METHODS`) build one agent per agent of a world, paper parameters throughout
(the defaults of the method ``asf``'s learner, ΔQ detector and exploration; a dict of its
parameters overrides them, e.g. ``{"detector": "paper"}``), epsilon-greedy 0.3/N.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from asf.agent import Agent
from asf.detectors import DeltaQDetector
from asf.detectors.base import ConvergenceDetector
from asf.detectors.cq import CQDetector, RewardReference
from asf.envs import GridWorld
from asf.envs.gridworld import Layout
from asf.experiments import get_method, make_agents, run_trials
from asf.exploration import EpsilonGreedy
from asf.learners import QLambda
from asf.qtable import Storage
from asf.strategies import SingleAgentFocus
from asf.strategies.agentwise import AgentwiseFocus
from asf.strategies.base import StateFocus

__all__ = [
    "METHODS",
    "TransitionQLambda",
    "build_agents",
    "resolve_params",
    "solo_layout",
    "solo_reference",
]


def resolve_params(params: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Every parameter of method ``asf`` (learner, ΔQ detector, exploration), ``params`` over its
    defaults (which are the paper's). Unknown names raise ``ValueError`` naming the allowed ones."""
    return get_method("asf").resolve(params)


def _method_params(method: str, params: Mapping[str, Any] | None) -> dict[str, Any]:
    """The entries of ``params`` that the registered ``method`` has (single/full: no detector)."""
    names = {mp.name for mp in get_method(method).parameters()}
    return {k: v for k, v in (params or {}).items() if k in names}


#: QLambda reports key, action, reward and step in its UpdateStats now; the name is kept for the
#: scripts of this folder.
TransitionQLambda = QLambda


def solo_layout(layout: str, agent: int) -> str:
    """The layout with only ``agent`` (renumbered 0): others' starts free, others' goals walls.

    Other agents' goal cells stay closed to the agent, as in the multi-agent world
    (``block_other_goals``), so its solo transitions and rewards are those it has when the others
    never come near.
    """
    lay = Layout.parse(layout)
    rows = [["."] * lay.width for _ in range(lay.height)]
    for cell in lay.obstacles:
        r, c = lay.coords(cell)
        rows[r][c] = "#"
    for j, cell in enumerate(lay.goals):
        r, c = lay.coords(cell)
        rows[r][c] = "a" if j == agent else "#"
    r, c = lay.coords(lay.starts[agent])
    rows[r][c] = "0"
    return "\n".join("".join(row) for row in rows)


def solo_reference(
    layout: str, agent: int, n_trials: int, seed: int, params: Mapping[str, Any] | None = None
) -> RewardReference:
    """Rewards per (cell, action) of ``agent`` learning alone for ``n_trials`` trials.

    The solo run uses ``numpy.random.default_rng([seed, 7919, agent])``: the multi-agent run's
    generator is left untouched.
    """
    p = resolve_params(params)
    env = GridWorld(solo_layout(layout, agent))
    ref = RewardReference()
    focus = SingleAgentFocus(0, env.state_sizes)
    learner = _learner(focus, p, "dense")
    ag = Agent(0, learner, focus, ref, EpsilonGreedy(p["epsilon0"]))
    run_trials(env, [ag], n_trials, np.random.default_rng([seed, 7919, agent]))
    return ref


def _learner(focus: StateFocus, p: Mapping[str, Any], storage: Storage) -> QLambda:
    return TransitionQLambda(
        focus.n_keys,
        5,
        alpha=p["alpha"],
        gamma=p["gamma"],
        lam=p["lam"],
        watkins=p["watkins"],
        trace_cutoff=p["trace_cutoff"],
        storage=storage,
    )


def _delta_q(p: Mapping[str, Any]) -> DeltaQDetector:
    """The ΔQ detector exactly as the method ``asf`` builds it (``p`` from resolve_params)."""
    return DeltaQDetector(
        w=p["w"],
        sigma=p["sigma"],
        tau=p["tau"],
        variant=p["detector"],
        plateau_drop=p["plateau_drop"],
    )


#: Method name -> what it is.
METHODS: dict[str, str] = {
    "single": "single-agent Q(λ) (make_agents 'single')",
    "full": "full-state Q(λ) (make_agents 'full')",
    "asf": "one-leap ASF-Q with the ΔQ detector (make_agents 'asf')",
    "agentwise": "AgentwiseFocus (reward signal, time control) + ΔQ detector",
    "agentwise-nt": "AgentwiseFocus without time control + ΔQ detector (ablation)",
    "agentwise-td": "AgentwiseFocus on the TD error, time control + ΔQ detector (ablation)",
    "agentwise-cq": "AgentwiseFocus + CQDetector against a solo reference (localised verdicts)",
    "asf-cq": "one-leap focus + CQDetector against a solo reference",
}

_FOCUS_OPTIONS: dict[str, dict[str, Any]] = {
    "agentwise": {},
    "agentwise-nt": {"control_time": False},
    "agentwise-td": {"signal": "td"},
    "agentwise-cq": {},
}


def build_agents(
    layout: str,
    method: str,
    seed: int,
    *,
    params: Mapping[str, Any] | None = None,
    storage: Storage = "dense",
    solo_trials: int = 20,
    focus_options: Mapping[str, Any] | None = None,
    cq_options: Mapping[str, Any] | None = None,
) -> tuple[GridWorld, list[Agent]]:
    """The world of ``layout`` and one agent per agent for ``method`` (:data:`METHODS`).

    ``params``: values of the method ``asf``'s parameters (:func:`resolve_params`); ``single`` and
    ``full`` take those of them they have.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; allowed: {', '.join(METHODS)}")
    p = resolve_params(params)
    env = GridWorld(layout)
    if method in ("single", "full", "asf"):
        return env, make_agents(env, method, _method_params(method, params), storage=storage)
    from asf.strategies import OneLeapFocus

    agents = []
    for i in range(env.n_agents):
        focus: StateFocus
        if method == "asf-cq":
            focus = OneLeapFocus(i, env.state_sizes)
        else:
            opts = dict(_FOCUS_OPTIONS[method])
            opts.update(focus_options or {})
            focus = AgentwiseFocus(i, env.state_sizes, **opts)
        detector: ConvergenceDetector
        if method.endswith("-cq"):
            ref = solo_reference(layout, i, solo_trials, seed, p)
            detector = CQDetector(focus.local_state, reference=ref, **dict(cq_options or {}))
        else:
            detector = _delta_q(p)
        agents.append(
            Agent(i, _learner(focus, p, storage), focus, detector, EpsilonGreedy(p["epsilon0"]))
        )
    return env, agents
