"""The four study methods that are not built into asf, for sweep files.

A sweep file names them as ``[methods."studies.methods:NAME"]`` (run ``asf sweep`` from the
repository root, so that ``studies`` is importable). Each is an :class:`asf.experiments.Method`
built from the package's components; only two small component subclasses are new here.

``leap_ps``
    One leap (:class:`~asf.strategies.OneLeapFocus`) triggered by the per-state detector
    (:class:`~asf.detectors.per_state.PerStateDeltaQDetector`): the first local state that fails
    makes the agent see everything (docs/strategies.md, the window-scaling table). Parameters as
    the method ``region``'s detector (``region_w``, ``region_sigma``, ``tau``, ``drift``).
``region_keep``
    The method ``region`` with the alternative reset of docs/strategies.md (*Reset semantics*):
    after an expansion the detector forgets only the local states that joined the region
    (:meth:`~asf.detectors.per_state.PerStateDeltaQDetector.forget`) and keeps the other states'
    windows, instead of starting afresh.
``agentwise_cq``
    :class:`~asf.strategies.AgentwiseFocus` driven by the CQ-style detector
    (:class:`~asf.detectors.CQDetector`) against a reference recorded while each agent learns
    alone (docs/agentwise.md): before the run, agent ``i`` learns alone for ``solo_trials``
    trials in the world without the others (their starts free, their goals walls), from
    ``numpy.random.default_rng([solo_seed, 7919, i])``; a
    :class:`~asf.detectors.RewardReference` records its rewards.
``observer``
    Single-agent learning with the ΔQ detector of the method ``asf`` watching (its verdicts are
    declined: the focus never expands), for ``record_signals = true``: the signals ASF-Q sees
    before any expansion, with either decision rule's tests (``detector = "paper"`` or
    ``"robust"``); docs/detector.md's figure.
"""

from __future__ import annotations

from typing import Any

import attrs
import numpy as np

from asf._validate import positive_int
from asf.components import BuildContext, param
from asf.detectors.cq import CQDetector, RewardReference
from asf.detectors.delta_q import DeltaQDetector
from asf.detectors.per_state import PerStateDeltaQDetector
from asf.envs.gridworld import GridWorld, Layout
from asf.experiments import Component, Method, make_agents, run_trials
from asf.strategies import OneLeapFocus, SingleAgentFocus
from asf.strategies.agentwise import AgentwiseFocus
from asf.strategies.region import RegionFocus

__all__ = ["agentwise_cq", "leap_ps", "observer", "region_keep"]

_PER_STATE_NAMES = {"w": "region_w", "sigma": "region_sigma"}


@attrs.define(eq=False)
class KeepWindowsDetector(PerStateDeltaQDetector):
    """A per-state detector whose reset after an expansion forgets only the states that joined
    the focus's region; the other states keep their windows."""

    focus: Any = attrs.field(default=None, repr=False)  # wiring (a RegionFocus), not a parameter
    _region: frozenset[int] = attrs.field(init=False, factory=frozenset, repr=False)
    _started: bool = attrs.field(init=False, default=False, repr=False)

    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> KeepWindowsDetector:
        focus = ctx.need_focus()
        if not isinstance(focus, RegionFocus):
            raise TypeError("KeepWindowsDetector needs a RegionFocus")
        return cls(focus=focus, **params)

    def reset(self) -> None:
        if not self._started or self.focus is None:  # construction: start empty
            super().reset()
            self._started = True
            return
        region = self.focus.region
        self.forget(region - self._region)
        self._region = region


def _solo_layout(layout: Layout, agent: int) -> str:
    """``layout`` with only ``agent`` (renumbered 0): others' starts free, others' goals walls."""
    rows = [["."] * layout.width for _ in range(layout.height)]
    for cell in layout.obstacles:
        r, c = layout.coords(cell)
        rows[r][c] = "#"
    for j, cell in enumerate(layout.goals):
        r, c = layout.coords(cell)
        rows[r][c] = "a" if j == agent else "#"
    r, c = layout.coords(layout.starts[agent])
    rows[r][c] = "0"
    return "\n".join("".join(row) for row in rows)


@attrs.define(eq=False)
class SoloCQDetector(CQDetector):
    """:class:`~asf.detectors.CQDetector` whose reference is recorded by a solo phase."""

    solo_trials: int = param(
        20, validator=positive_int("solo_trials", 1), help="trials of the solo phase"
    )
    solo_seed: int = param(
        0, validator=positive_int("solo_seed", 0), help="seed of the solo phase's generator"
    )

    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> SoloCQDetector:
        focus = ctx.need_focus()
        env = ctx.env
        if not isinstance(env, GridWorld):
            raise TypeError("the solo phase needs a grid world")
        solo = GridWorld(
            _solo_layout(env.layout, ctx.agent),
            step_reward=env.step_reward,
            collision_reward=env.collision_reward,
            goal_reward=env.goal_reward,
            block_other_goals=env.block_other_goals,
        )
        (agent,) = make_agents(solo, "single")  # the paper's learning parameters
        reference = RewardReference()
        agent.detector = reference
        seed = params.get("solo_seed", 0)
        run_trials(
            solo,
            [agent],
            params.get("solo_trials", 20),
            np.random.default_rng([seed, 7919, ctx.agent]),
        )
        return cls(state_of_key=focus.local_state, reference=reference, **params)


leap_ps = Method(
    "leap-ps",
    focus=OneLeapFocus,
    detector=Component(PerStateDeltaQDetector, fixed={"localise": True}, rename=_PER_STATE_NAMES),
    description="one leap on the first verdict of the per-state ΔQ detector",
)

region_keep = Method(
    "region-keep",
    focus=RegionFocus,
    detector=Component(KeepWindowsDetector, fixed={"localise": True}, rename=_PER_STATE_NAMES),
    description="region-limited ASF whose detector keeps the windows of the states that did "
    "not expand",
)

agentwise_cq = Method(
    "agentwise-cq",
    focus=AgentwiseFocus,
    detector=Component(
        SoloCQDetector, rename={"window": "cq_window", "significance": "cq_significance"}
    ),
    description="AgentwiseFocus with the CQ-style detector against a solo reference",
)

observer = Method(
    "observer",
    focus=SingleAgentFocus,
    detector=Component(DeltaQDetector, rename={"variant": "detector"}),
    description="single-agent learning watched by ASF-Q's ΔQ detector (verdicts declined)",
)
