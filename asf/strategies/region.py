"""Region-limited expansion: see the other agents only where learning does not settle.

The paper's section 3.2 observes that "almost certainly the coordination problem will only arise
in a small region of the state space ... So, an agent needs to expand only parts of its own state
space with external state information." :class:`RegionFocus` does that on top of
:class:`~asf.strategies.ComponentFocus`: a verdict that names local states (as
:class:`~asf.detectors.PerStateDeltaQDetector` gives) makes the agent look at the other agents in
those states -- and, optionally, in a neighbourhood around them -- and nowhere else.

:func:`grid_neighbours` builds the neighbourhood of a :class:`~asf.envs.GridWorld` cell: the
cells within a number of moves.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Literal

import attrs

from asf._plain import as_ints, as_list, fields
from asf._validate import one_of, positive_int
from asf.components import BuildContext, param
from asf.envs.gridworld import GridWorld, Layout
from asf.stats import Verdict
from asf.strategies.component import ComponentFocus, FocusMap

__all__ = ["Neighbours", "RegionFocus", "grid_neighbours"]

#: ``neighbours(state)``: the local states to expand together with ``state``.
Neighbours = Callable[[int], Iterable[int]]


class RegionFocus(ComponentFocus):
    """Expand only the local states a verdict names, plus their neighbourhood.

    The rule: on a verdict naming the local states ``V``, the agent sees ``components`` (default:
    every other agent) in every state of ``V`` and of ``neighbours(v)`` for ``v`` in ``V``; the
    focus elsewhere is unchanged. The focus only grows, so the refinement and value-preservation
    invariants hold (every new key of a state ``s`` starts from ``Q(s, ·)``, eq. 3.3).

    Parameters
    ----------
    agent : int
        Own component.
    sizes : sequence of int
        Local-state counts of every component.
    neighbours : callable, optional
        ``neighbours(state) -> iterable of states`` expanded together with a named state (for a
        grid world, :func:`grid_neighbours`). Default: none, only the named states.
    components : iterable of int, optional
        The other components to add in the region. Default: every other component.
    unlocalised : {"all", "decline"}, default "all"
        What a verdict without states (``Verdict.states is None``, e.g. from the paper's global
        detector) does: expand every local state (the one-leap expansion), or nothing.
    grow : bool, default True
        When a named state already sees ``components``, still expand its neighbourhood (the region
        grows around a state that keeps failing to settle). ``False`` ignores such states.

    Attributes
    ----------
    region : frozenset[int]
        Local states where the agent sees ``components``.

    Examples
    --------
    >>> from asf.stats import Verdict
    >>> f = RegionFocus(0, (9, 9), neighbours=lambda s: (s - 1, s + 1) if 0 < s < 8 else ())
    >>> f.n_keys
    9
    >>> r = f.expand(Verdict(frozenset({4})))
    >>> sorted(f.region), f.n_keys, r.describe()["states"]
    ([3, 4, 5], 33, [3, 4, 5])
    >>> f.key((4, 7)) == f.key((4, 2)), f.key((0, 7)) == f.key((0, 2))
    (False, True)
    """

    @attrs.frozen
    class Params:
        """The parameters a method exposes (:mod:`asf.components`)."""

        radius: int = param(
            1,
            validator=positive_int("radius", 0),
            help="on grid worlds, a failing local state also expands the cells within this "
            "many moves; 0: the failing states only",
        )
        unlocalised: str = param(
            "all",
            validator=one_of("unlocalised", ("all", "decline")),
            choices=("all", "decline"),
            help="a verdict naming no states expands every state (all) or nothing (decline)",
        )
        grow: bool = param(
            True,
            validator=attrs.validators.instance_of(bool),
            help="a named state that already sees the others still grows its neighbourhood",
        )

    @classmethod
    def from_context(cls, ctx: BuildContext, *, radius: int = 1, **params: Any) -> RegionFocus:
        """The region focus of ``ctx.agent``: on a grid world with ``radius > 0`` the
        neighbourhood of a state is :func:`grid_neighbours` within ``radius`` moves."""
        positive_int("radius", 0)(None, None, radius)
        env = ctx.env
        neighbours = (
            grid_neighbours(env, radius, agent=ctx.agent)
            if isinstance(env, GridWorld) and radius
            else None
        )
        return cls(ctx.agent, ctx.sizes, neighbours=neighbours, **params)

    def __init__(
        self,
        agent: int,
        sizes: Sequence[int],
        *,
        neighbours: Neighbours | None = None,
        components: Iterable[int] | None = None,
        unlocalised: Literal["all", "decline"] = "all",
        grow: bool = True,
    ) -> None:
        super().__init__(agent, sizes)
        if neighbours is not None and not callable(neighbours):
            raise TypeError(f"neighbours must be a callable state -> states, got {neighbours!r}")
        if unlocalised not in ("all", "decline"):
            raise ValueError(f"unlocalised must be 'all' or 'decline', got {unlocalised!r}")
        if not isinstance(grow, bool):
            raise TypeError(f"grow must be True or False, got {grow!r}")
        others = self.others()
        if components is None:
            comps = others
        else:
            try:
                comps = tuple(sorted({int(j) for j in components}))
            except (TypeError, ValueError):
                raise TypeError(
                    f"components must be an iterable of component indices, got {components!r}"
                ) from None
            bad = [j for j in comps if j not in others]
            if bad or not comps:
                raise ValueError(
                    f"components must be a non-empty set of other components {list(others)}, "
                    f"got {list(comps)}"
                )
        self.neighbours = neighbours
        self.components: tuple[int, ...] = comps
        self.unlocalised = unlocalised
        self.grow = grow
        self._comps = frozenset(comps)

    @property
    def region(self) -> frozenset[int]:
        """Local states where the agent sees every one of :attr:`components`."""
        return frozenset(s for s, c in enumerate(self.map.seen) if self._comps <= set(c))

    def _expanded(self, state: int) -> bool:
        return self._comps <= set(self.map.seen[state])

    def targets(self, verdict: Verdict) -> frozenset[int] | None:
        """The local states a verdict would expand (``None``: every state)."""
        if verdict.states is None:
            return None if self.unlocalised == "all" else frozenset()
        n_own = self.sizes[self.agent]
        named = verdict_states(verdict.states, n_own)
        out = set(named)
        if self.neighbours is not None:
            for s in named:
                if not self.grow and self._expanded(s):
                    out.discard(s)
                    continue
                for t in self.neighbours(s):
                    if not _is_index(t) or not 0 <= t < n_own:
                        raise ValueError(
                            f"neighbours({s}) must give own local states in range({n_own}), "
                            f"got {t!r}"
                        )
                    out.add(int(t))
        return frozenset(out)

    def propose(self, verdict: Verdict) -> FocusMap | None:
        states = self.targets(verdict)
        if states is not None:
            states = frozenset(s for s in states if not self._expanded(s))
            if not states:
                return None
        return self.map.with_seen(states, self.components)

    @property
    def exhausted(self) -> bool:
        return all(self._expanded(s) for s in range(len(self.map.seen)))

    def describe(self) -> dict[str, object]:
        out = super().describe()
        out["region"] = sorted(self.region)
        return out

    def state_dict(self) -> dict[str, Any]:
        """The map, the components added, and the neighbourhood as a table (``neighbours(s)``
        for every own local state ``s``, or ``None``): a saved focus needs no environment."""
        out = super().state_dict()
        n_own = self.sizes[self.agent]
        nb = self.neighbours
        out["components"] = list(self.components)
        out["neighbours"] = (
            None if nb is None else [sorted(int(t) for t in nb(s)) for s in range(n_own)]
        )
        return out

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        st = fields(state, "RegionFocus", ("seen", "components", "neighbours"))
        super().load_state_dict({"seen": st["seen"]})
        others = self.others()
        comps = tuple(as_ints(st["components"], "components", max_length=len(others)))
        if not comps or sorted(set(comps)) != list(comps) or not set(comps) <= set(others):
            raise ValueError(f"components must be sorted other components {list(others)}")
        n_own = self.sizes[self.agent]
        table = st["neighbours"]
        if table is not None:
            rows = as_list(table, "neighbours", n_own)
            self.neighbours = _NeighbourTable(
                tuple(
                    tuple(as_ints(r, f"neighbours[{s}]", None, 0, n_own - 1))
                    for s, r in enumerate(rows)
                )
            )
        else:
            self.neighbours = None
        self.components = comps
        self._comps = frozenset(comps)


class _NeighbourTable:
    """``neighbours(state)`` read from a saved table."""

    __slots__ = ("cells",)

    def __init__(self, cells: tuple[tuple[int, ...], ...]) -> None:
        self.cells = cells

    def __call__(self, state: int) -> tuple[int, ...]:
        if not 0 <= state < len(self.cells):
            raise ValueError(f"state must be in range({len(self.cells)}), got {state!r}")
        return self.cells[state]


def _is_index(x: object) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def verdict_states(states: Iterable[object], n_own: int) -> frozenset[int]:
    """The own local states a verdict names (``Verdict.states``), checked: each an integer in
    ``range(n_own)``; a bool or a float is refused, not read as a state."""
    out = set()
    for s in states:
        if not _is_index(s) or not 0 <= s < n_own:  # type: ignore[operator]
            raise ValueError(
                f"verdict states must be own local states in range({n_own}), got {s!r}"
            )
        out.add(int(s))  # type: ignore[call-overload]
    return frozenset(out)


def grid_neighbours(
    world: GridWorld | Layout, radius: int, *, agent: int | None = None
) -> Neighbours:
    """The cells within ``radius`` moves of a cell, for :class:`RegionFocus`.

    Moves are the four compass moves through cells the agent can stand on: never obstacles or
    across a thin wall, and with ``agent`` given, not the goals of other agents when the world
    blocks them (the agent cannot enter those, so their Q-values are never used). The cell itself
    is not included. On a world that numbers its free cells only (``free_states``), cells are
    those numbers: the local states.

    Parameters
    ----------
    world : GridWorld or Layout
    radius : int
        Largest number of moves, >= 0 (0: no neighbours).
    agent : int, optional
        Leave out the cells this agent can never occupy (other agents' goals).

    Returns
    -------
    callable
        ``neighbours(cell) -> tuple of cells``, sorted.

    Examples
    --------
    >>> from asf.envs import paper_world
    >>> nb = grid_neighbours(paper_world("b"), 1)
    >>> nb(12)  # the passage of world (b): the cells above and below it
    (7, 17)
    """
    if isinstance(world, GridWorld):
        layout = world.layout
        blocked = world.block_other_goals
    elif isinstance(world, Layout):
        layout, blocked = world, True
    else:
        raise TypeError(f"world must be a GridWorld or a Layout, got {type(world).__name__}")
    if isinstance(radius, bool) or not isinstance(radius, int) or radius < 0:
        raise ValueError(f"radius must be an integer >= 0, got {radius!r}")
    closed = set(layout.obstacles)
    if agent is not None:
        if isinstance(agent, bool) or not isinstance(agent, int):
            raise TypeError(f"agent must be an integer, got {agent!r}")
        if not 0 <= agent < layout.n_agents:
            raise ValueError(f"agent must be in range({layout.n_agents}), got {agent}")
        if blocked:
            closed |= {g for j, g in enumerate(layout.goals) if j != agent}
    h, w = layout.height, layout.width
    walls = layout.walls

    def adjacent(cell: int) -> Iterable[int]:
        r, c = divmod(cell, w)
        for rr, cc in ((r, c + 1), (r + 1, c), (r, c - 1), (r - 1, c)):
            t = rr * w + cc
            if 0 <= rr < h and 0 <= cc < w and t not in closed:
                if not (walls and (min(cell, t), max(cell, t)) in walls):  # a thin wall
                    yield t

    table: list[tuple[int, ...]] = []
    for start in range(h * w):
        seen = {start}
        frontier = [start]
        for _ in range(min(radius, h * w)):  # no path is longer than the grid has cells
            if not frontier:
                break
            nxt = []
            for cell in frontier:
                for t in adjacent(cell):
                    if t not in seen:
                        seen.add(t)
                        nxt.append(t)
            frontier = nxt
        seen.discard(start)
        table.append(tuple(sorted(seen)))
    cells = tuple(table)
    n = h * w
    if isinstance(world, GridWorld) and world.free_states:
        # local states number the free cells only: translate cells to states both ways
        free = [world.cell_of(k) for k in range(world.state_sizes[0])]
        index = {cell: k for k, cell in enumerate(free)}
        cells = tuple(tuple(sorted(index[t] for t in cells[cell] if t in index)) for cell in free)
        n = len(free)

    def neighbours(cell: int) -> tuple[int, ...]:
        if not 0 <= cell < n:
            raise ValueError(f"cell must be in range({n}), got {cell!r}")
        return cells[cell]

    neighbours.__doc__ = f"Cells within {radius} moves (grid {h}x{w})."
    return neighbours
