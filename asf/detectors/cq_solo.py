"""CQ-learning's reward test against a reference recorded in a solo phase.

CQ-learning (De Hauwere, Vrancx & Nowé, AAMAS 2010) compares the immediate rewards an agent gets
among others with those it got while learning *alone*. :class:`SoloCQDetector` is
:class:`~asf.detectors.CQDetector` with that reference built for it: when the agents of a run are
built (:meth:`SoloCQDetector.from_context`), agent ``i`` first learns alone for ``solo_trials``
trials in :func:`solo_world` -- the run's world with the other agents removed -- while a
:class:`~asf.detectors.RewardReference` records the reward of every (local state, action) it
tries. The detector then tests each pair's window of recent rewards against that reference.

With a deterministic reference (variance 0, as every reward alone is in asf's grid worlds),
:class:`~asf.detectors.CQDetector`'s Welch test *is* CQ-learning's one-sample Student t-test of
the window against the solo mean (``df = window - 1``).

The solo phase is one-step Q-learning on the agent's own cell with constant ε-greedy exploration
(:data:`SOLO_LEARNING`; ties between greedy actions broken at random), from the generator
``numpy.random.default_rng([solo_seed, 7919, i])``: it does not draw on the run's generator, so the
run itself is unchanged by it, and the reference of a world is the same in every run. Only its
reward statistics are kept; the run's learner starts from its own initial values. Pairs the solo
learner never tried have no reference and are never tested
(:attr:`~asf.detectors.CQDetector.min_reference`).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

import attrs
import numpy as np

from asf._validate import positive_int
from asf.components import BuildContext, param, parameters
from asf.detectors.cq import CQDetector, RewardReference
from asf.envs.base import MultiAgentEnv
from asf.envs.gridworld import GridWorld

__all__ = ["SOLO_LEARNING", "SoloCQDetector", "record_solo_reference", "solo_world"]

#: Learning parameters of the solo phase: CQ-learning's (α, γ, λ, constant ε).
SOLO_LEARNING: dict[str, Any] = {"alpha": 0.1, "gamma": 1.0, "lam": 0.0, "epsilon": 0.1}


def solo_world(env: MultiAgentEnv, agent: int) -> GridWorld:
    """The grid world ``env`` with only ``agent`` in it (renumbered 0).

    The other agents' starts become free cells; their goals stay closed when ``env`` closes other
    agents' goals (``block_other_goals``; never the agent's own start or goal), so the agent meets
    the same walls as in the run. The layout keeps everything else it holds (through
    ``attrs.evolve``), and the rules are ``env``'s (``env.rules()`` where the world has it, else
    every keyword-only parameter of :class:`~asf.envs.GridWorld` that ``env`` keeps as an
    attribute of the same name: the rewards, ``block_other_goals``, ...). The solo world's local
    states are numbered as its own cells are; :func:`record_solo_reference` maps them to ``env``'s
    numbering.

    Parameters
    ----------
    env : GridWorld
    agent : int

    Returns
    -------
    GridWorld
        One agent, same grid, same rewards.

    Raises
    ------
    TypeError
        If ``env`` is not a :class:`~asf.envs.GridWorld` (other environments have no solo version
        asf knows how to build).

    Examples
    --------
    >>> from asf.envs import paper_world
    >>> solo = solo_world(paper_world("b"), 1)
    >>> solo.n_agents, solo.state_sizes, solo.layout.starts == (paper_world("b").layout.starts[1],)
    (1, (25,), True)
    """
    if not isinstance(env, GridWorld):
        raise TypeError(
            f"the solo phase needs a GridWorld (to remove the other agents), got "
            f"{type(env).__name__}"
        )
    lay = env.layout
    if not 0 <= agent < lay.n_agents:
        raise ValueError(f"agent must be in range({lay.n_agents}), got {agent!r}")
    own = {lay.starts[agent], lay.goals[agent]}
    closed = set(lay.obstacles)
    if env.block_other_goals:
        closed |= {g for j, g in enumerate(lay.goals) if j != agent and g not in own}
    # attrs.evolve keeps whatever else the layout holds (thin walls, ...)
    layout = attrs.evolve(
        lay, obstacles=frozenset(closed), starts=(lay.starts[agent],), goals=(lay.goals[agent],)
    )
    rules_of = getattr(env, "rules", None)
    if callable(rules_of):
        rules = dict(rules_of())
    else:  # every keyword of GridWorld that the world keeps under the same name
        rules = {
            name: getattr(env, name)
            for name, p in inspect.signature(GridWorld.__init__).parameters.items()
            if p.kind is inspect.Parameter.KEYWORD_ONLY and hasattr(env, name)
        }
    return GridWorld(layout, **rules)


def record_solo_reference(
    env: MultiAgentEnv, agent: int, trials: int, seed: int = 0, *, max_steps: int = 1000
) -> RewardReference:
    """The rewards ``agent`` gets learning alone in :func:`solo_world` for ``trials`` trials.

    Parameters
    ----------
    env : GridWorld
        The run's world.
    agent : int
    trials : int
        Solo trials (>= 1).
    seed : int, default 0
        Seed of the solo phase: its generator is ``default_rng([seed, 7919, agent])``.
    max_steps : int, default 1000
        Step cap of a solo trial.

    Returns
    -------
    RewardReference
        ``(own cell, action) -> (n, mean, variance)`` of the solo rewards.

    Examples
    --------
    >>> from asf.envs import paper_world
    >>> ref = record_solo_reference(paper_world("b"), 0, trials=5)
    >>> n, mean, var = ref.get(*ref.pairs()[0])
    >>> var
    0.0
    """
    # a plain loop, not asf's Agent and runner: detectors sit below them (docs/architecture.md)
    positive_int("trials", 1)(None, None, trials)
    positive_int("seed", 0)(None, None, seed)
    positive_int("max_steps", 1)(None, None, max_steps)
    solo = solo_world(env, agent)
    alpha, gamma, epsilon = (SOLO_LEARNING[k] for k in ("alpha", "gamma", "epsilon"))
    n_actions = int(solo.n_actions[0])
    q = np.zeros((int(solo.state_sizes[0]), n_actions))
    rng = np.random.default_rng([seed, 7919, agent])
    reference = RewardReference()
    for _ in range(trials):
        (state,) = solo.reset(rng)
        for _ in range(max_steps):
            if rng.random() < epsilon:
                action = int(rng.integers(n_actions))
            else:
                row = q[state]
                best = np.flatnonzero(row == row.max())
                action = int(best[0] if len(best) == 1 else best[rng.integers(len(best))])
            result = solo.step([action])
            (nxt,), (reward,), (done,) = result[0], result[1], result[2]
            reference.add(int(state), action, float(reward))
            target = reward if done else reward + gamma * q[nxt].max()
            q[state, action] += alpha * (target - q[state, action])
            state = nxt
            if done:
                break
    return _renumbered(reference, solo, env)


def _renumbered(reference: RewardReference, solo: Any, env: Any) -> RewardReference:
    """``reference`` over ``solo``'s local states, as ``env``'s local states of the same cells
    (worlds that number free cells only number the solo world's cells differently)."""
    solo_cell = getattr(solo, "cell_of", None)
    run_cell = getattr(env, "cell_of", None)
    if solo_cell is None or run_cell is None:
        return reference
    index = {run_cell(k): k for k in range(env.state_sizes[0])}
    if all(index.get(solo_cell(k)) == k for k in range(solo.state_sizes[0])):
        return reference
    out = RewardReference()
    for s, a in reference.pairs():
        rec = reference._sums[(s, a)]
        out._sums[(index[solo_cell(s)], a)] = list(rec)
    return out


@attrs.define(eq=False)
class SoloCQDetector(CQDetector):
    """:class:`~asf.detectors.CQDetector` against the rewards of a solo phase (module docs).

    Built by :meth:`from_context` (as a method builds it), it records its reference first; built
    directly, it is a :class:`~asf.detectors.CQDetector` (give ``reference``) whose
    ``solo_trials`` and ``solo_seed`` are only recorded.

    Parameters
    ----------
    solo_trials : int, default 100
        Trials of the solo phase (>= 1).
    solo_seed : int, default 0
        Seed of the solo phase (>= 0).
    **kwargs
        Those of :class:`~asf.detectors.CQDetector`.

    Examples
    --------
    >>> from asf.detectors.cq import RewardReference
    >>> det = SoloCQDetector(reference=RewardReference.from_samples([(4, 1, -1.0)] * 20),
    ...                      window=20, significance=0.01)
    >>> det.solo_trials, det.window
    (100, 20)
    """

    solo_trials: int = param(
        100,
        validator=positive_int("solo_trials", 1),
        help="trials each agent learns alone, before the run, to record the reward reference "
        "of CQ's test (one-step Q-learning, α 0.1, γ 1, constant ε 0.1)",
    )
    solo_seed: int = param(
        0,
        validator=positive_int("solo_seed", 0),
        help="seed of the solo phase (its own generator: the run's seed is not used)",
    )

    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> SoloCQDetector:
        """Record ``ctx.agent``'s solo reference in ``ctx.env``, then build the detector."""
        focus = ctx.need_focus()
        trials = params.get("solo_trials", 100)
        seed = params.get("solo_seed", 0)
        positive_int("solo_trials", 1)(None, None, trials)
        positive_int("solo_seed", 0)(None, None, seed)
        given = params.get("reference")
        if isinstance(given, Mapping):  # a saved agent's reference (build_params): no solo phase
            params["reference"] = RewardReference.from_dict(given)
        if params.get("reference") is None:  # (not setdefault: that would record it anyway)
            params["reference"] = record_solo_reference(ctx.env, ctx.agent, trials, seed)
        return cls(state_of_key=focus.local_state, **params)

    def build_params(self) -> dict[str, Any]:
        """The keywords of :meth:`from_context` that rebuild this detector (saved agents,
        :mod:`asf.saving`): its parameters and its recorded reference, so that a loaded agent
        needs no solo phase (and no grid world) to be built."""
        out = {p.name: getattr(self, p.name) for p in parameters(type(self))}
        out["reference"] = None if self.reference is None else self.reference.to_dict()
        return out
