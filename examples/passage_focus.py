"""A new focus strategy, from the class to a method on the command line (docs/extending.md).

``PassageFocus`` starts, like the paper's agents, with the agent's own cell; on the first
verdict of its detector it starts to look at the other agents, but only while its own agent is
near a narrow passage of the grid — where agents actually get in each other's way. Elsewhere it
keeps its own cell, so its Q-table stays small.

The method ``passage`` composes it with the paper's ΔQ detector, Q(λ) and ε-greedy exploration.
From the repository root, without installing anything::

    asf run --method examples.passage_focus:passage --world b
    asf compare --world b --methods asf region examples.passage_focus:passage

A package makes its methods appear in ``asf methods`` by itself with an entry point::

    [project.entry-points."asf.methods"]
    passage = "examples.passage_focus:passage"
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import attrs

from asf import ComponentFocus, DeltaQDetector, Verdict
from asf._validate import positive_int
from asf.components import BuildContext, param
from asf.envs import GridWorld, Layout
from asf.experiments import Component, Method
from asf.strategies import FocusMap

__all__ = ["PassageFocus", "passage", "passage_cells"]


def passage_cells(layout: Layout, radius: int = 1) -> list[int]:
    """Free cells within ``radius`` moves (Manhattan) of a *passage* cell.

    A passage cell is a free cell with obstacles (or the edge) on both sides along one axis:
    left and right, or above and below.
    """

    def blocked(r: int, c: int) -> bool:
        inside = 0 <= r < layout.height and 0 <= c < layout.width
        return not inside or r * layout.width + c in layout.obstacles

    free = [c for c in range(layout.n_cells) if c not in layout.obstacles]
    gaps = []
    for cell in free:
        r, c = layout.coords(cell)
        if (blocked(r, c - 1) and blocked(r, c + 1)) or (blocked(r - 1, c) and blocked(r + 1, c)):
            gaps.append((r, c))
    near = []
    for cell in free:
        r, c = layout.coords(cell)
        if any(abs(r - r0) + abs(c - c0) <= radius for r0, c0 in gaps):
            near.append(cell)
    return near


class PassageFocus(ComponentFocus):
    """Own cell only; on the first verdict, also the other agents' cells near a passage.

    Parameters
    ----------
    agent : int
        Own component.
    sizes : sequence of int
        Local-state counts of every component.
    cells : sequence of int
        The own local states in which the other agents are seen after the expansion.
    """

    @attrs.frozen
    class Params:
        """What the method exposes: ``asf run --method ... --radius 2``."""

        radius: int = param(
            1,
            validator=positive_int("radius", 0),
            help="cells within this many moves of a passage see the other agents",
        )

    @classmethod
    def from_context(cls, ctx: BuildContext, *, radius: int = 1, **params: Any) -> PassageFocus:
        """On a grid world, the cells near its passages; elsewhere every local state."""
        env = ctx.env
        if isinstance(env, GridWorld):
            cells = passage_cells(env.layout, radius)
        else:
            cells = list(range(ctx.sizes[ctx.agent]))
        return cls(ctx.agent, ctx.sizes, cells, **params)

    def __init__(self, agent: int, sizes: Sequence[int], cells: Sequence[int]) -> None:
        super().__init__(agent, sizes)  # the initial map: own state only
        self.cells = sorted(int(c) for c in cells)

    def propose(self, verdict: Verdict) -> FocusMap | None:
        # A map that also sees every other component in self.cells. Returning the current map
        # (or None) declines; ComponentFocus.expand then returns None.
        return self.map.with_seen(self.cells, self.others())

    @property
    def exhausted(self) -> bool:  # lets the agent skip expand() once nothing can grow
        return all(self.map.sees(cell) for cell in self.cells)


#: The method: PassageFocus with the paper's ΔQ detector (its decision rule exposed as
#: ``detector``, as the built-in ``asf`` does), Q(λ) and ε-greedy exploration.
passage = Method(
    "passage",
    focus=PassageFocus,
    detector=Component(DeltaQDetector, rename={"variant": "detector"}),
    description="ASF with the other agents seen only near the grid's passages "
    "(examples/passage_focus.py)",
)
