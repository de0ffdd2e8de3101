"""Hypothesis strategies shared by every property test of asf.

One module, imported by every property test (``from tests import hyp``), so that "a random
layout", "a random Q-table" or "a random expansion sequence" means the same thing everywhere.
Sizes are kept small on purpose: every strategy here is cheap enough for a test to enumerate the
whole joint space of what it draws.

Joint spaces and foci
---------------------
:func:`component_sizes`
    Local-state counts of 2-4 components, with a bound on the size of the joint space.
:func:`grid_sizes`
    The same, as a grid world gives them: ``(height * width,) * n_agents``.
:func:`focus_problems`
    ``(agent, sizes)``: an own component and the sizes (either of the two above).
:func:`joint_states`, :func:`all_joint_states`
    One random joint state; every joint state (a plain function).
:func:`focus_maps`
    A random :class:`~asf.strategies.FocusMap` (random components seen in random local states).
:func:`expansion_steps`, :func:`expansion_sequences`
    Arguments of :meth:`FocusMap.with_seen <asf.strategies.FocusMap.with_seen>`, one or a list;
    :class:`ScriptedFocus` is a :class:`~asf.strategies.ComponentFocus` that expands by them.

Q-tables
--------
:func:`q_arrays`
    A random ``(n_keys, n_actions)`` float array (normal values, many ties, or special floats).
:func:`table_pairs`
    A :class:`~asf.qtable.DenseTable` and a :class:`~asf.qtable.LazyTable` holding the same values
    (the lazy one with only some rows materialised); :func:`tables` gives one of the two.
:func:`bits`
    Bit patterns of float values, for "identical, not merely equal" comparisons.
:class:`ArrayRefinement`, :func:`refinement_chains`
    Arbitrary refinements given by parent lists, to test tables without any focus.

Grid worlds
-----------
:class:`LayoutSpec`, :func:`layout_specs`, :func:`layout_texts`, :func:`layouts`
    Random valid layouts with 2-4 agents (as a cell grid that tests can corrupt, as ASCII text,
    or parsed); :func:`action_sequences` gives joint actions to play in them; :func:`at` spells
    a cell the way layout errors do.

Learners and detectors
----------------------
:class:`Transition`, :func:`transitions`, :func:`transition_sequences`
    Arguments of :meth:`TabularLearner.update <asf.learners.TabularLearner.update>`.
:func:`qlambda_modes`, :func:`qlambda_rates`
    Keyword arguments of :class:`~asf.learners.QLambda`: its variant, and its rates.
:func:`log_ratio`
    ``log(x) / log(base)``, for trace-length bounds.
:func:`detector_params`
    ``(w, sigma, tau)`` accepted by :class:`~asf.detectors.DeltaQDetector`, small windows.
:func:`delta_q_values`, :func:`update_stats_sequences`
    ΔQ signals built from plateaus, rises, decays and noise, and the
    :class:`~asf.stats.UpdateStats` streams that carry them (with ``n_changed == 0`` steps mixed
    in, which detectors must skip).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from typing import NamedTuple

import attrs
import numpy as np
import numpy.typing as npt
from hypothesis import assume
from hypothesis import strategies as st

from asf.envs.gridworld import Layout
from asf.qtable import DenseTable, LazyTable, QTable, Refinement
from asf.stats import UpdateStats, Verdict
from asf.strategies.component import ComponentFocus, FocusMap

__all__ = [
    "MAX_JOINT",
    "REWARDS",
    "SPECIAL_FLOATS",
    "ArrayRefinement",
    "ExpansionStep",
    "LayoutSpec",
    "ScriptedFocus",
    "Transition",
    "action_sequences",
    "all_joint_states",
    "at",
    "bits",
    "cell_layout",
    "component_sizes",
    "delta_q_values",
    "detector_params",
    "expansion_sequences",
    "expansion_steps",
    "focus_maps",
    "focus_problems",
    "grid_sizes",
    "joint_states",
    "layout_specs",
    "layout_texts",
    "layouts",
    "log_ratio",
    "q_arrays",
    "qlambda_modes",
    "qlambda_rates",
    "refinement_chains",
    "table_pairs",
    "tables",
    "transition_sequences",
    "transitions",
    "update_stats_sequences",
]

#: Default bound on the number of joint states of the spaces drawn here.
MAX_JOINT = 4096

# -- joint spaces -------------------------------------------------------------------------------


@st.composite
def component_sizes(
    draw: st.DrawFn,
    min_components: int = 2,
    max_components: int = 4,
    min_size: int = 1,
    max_size: int = 6,
    max_joint: int = MAX_JOINT,
) -> tuple[int, ...]:
    """Local-state counts of ``min_components..max_components`` components.

    Each count is in ``min_size..max_size`` and their product (the joint space) is at most
    ``max_joint``.
    """
    n = draw(st.integers(min_components, max_components))
    out: list[int] = []
    budget = max_joint
    for i in range(n):
        rest = n - i - 1
        hi = min(max_size, budget // (min_size**rest))
        size = draw(st.integers(min_size, max(min_size, hi)))
        out.append(size)
        budget //= size
    return tuple(out)


@st.composite
def grid_sizes(
    draw: st.DrawFn,
    min_agents: int = 2,
    max_agents: int = 4,
    max_joint: int = MAX_JOINT,
) -> tuple[int, ...]:
    """State sizes of a random grid world: ``(height * width,) * n_agents``.

    The grid has at least ``2 * n_agents`` cells (a start and a goal per agent) and at most
    ``max_joint ** (1 / n_agents)`` cells.
    """
    n = draw(st.integers(min_agents, max_agents))
    max_cells = round(max_joint ** (1.0 / n))
    while max_cells**n > max_joint:
        max_cells -= 1
    max_cells = max(max_cells, 2 * n)
    heights = [h for h in range(1, max_cells + 1) if -(-2 * n // h) * h <= max_cells]
    height = draw(st.sampled_from(heights))
    width = draw(st.integers(-(-2 * n // height), max_cells // height))
    return (height * width,) * n


def focus_problems(
    min_components: int = 2, max_components: int = 4, max_joint: int = MAX_JOINT
) -> st.SearchStrategy[tuple[int, tuple[int, ...]]]:
    """``(agent, sizes)``: sizes from :func:`component_sizes` or :func:`grid_sizes`, any agent."""
    sizes = st.one_of(
        component_sizes(min_components, max_components, max_joint=max_joint),
        grid_sizes(min_components, max_components, max_joint=max_joint),
    )
    return sizes.flatmap(lambda s: st.tuples(st.integers(0, len(s) - 1), st.just(s)))


def joint_states(sizes: Sequence[int]) -> st.SearchStrategy[tuple[int, ...]]:
    """A joint state: component ``j`` in ``range(sizes[j])``."""
    return st.tuples(*(st.integers(0, n - 1) for n in sizes))


def all_joint_states(sizes: Sequence[int]) -> list[tuple[int, ...]]:
    """Every joint state of ``sizes``, in lexicographic order."""
    return list(itertools.product(*(range(n) for n in sizes)))


# -- foci and expansions ------------------------------------------------------------------------


class ExpansionStep(NamedTuple):
    """Arguments of :meth:`FocusMap.with_seen`: local states (``None``: all) and components."""

    states: frozenset[int] | None
    components: tuple[int, ...]


def _others(agent: int, sizes: Sequence[int]) -> list[int]:
    return [j for j in range(len(sizes)) if j != agent]


@st.composite
def expansion_steps(draw: st.DrawFn, agent: int, sizes: Sequence[int]) -> ExpansionStep:
    """One expansion: a set of own local states (or ``None``) and a set of other components.

    About one step in six has an empty set of states or of components: such an expansion adds
    nothing, and a focus must decline it.
    """
    n_own = sizes[agent]
    others = _others(agent, sizes)
    empty = draw(st.sampled_from([False] * 5 + [True]))
    states: frozenset[int] | None
    if draw(st.sampled_from([True, False, False, False])):
        states = None
    else:
        states = draw(st.frozensets(st.integers(0, n_own - 1), min_size=1, max_size=n_own))
    comps = tuple(sorted(draw(st.lists(st.sampled_from(others), min_size=1, unique=True))))
    if empty:
        if draw(st.booleans()):
            comps = ()
        else:
            states = frozenset()
    return ExpansionStep(states, comps)


def expansion_sequences(
    agent: int, sizes: Sequence[int], min_size: int = 1, max_size: int = 4
) -> st.SearchStrategy[list[ExpansionStep]]:
    """A list of :func:`expansion_steps`."""
    return st.lists(expansion_steps(agent, sizes), min_size=min_size, max_size=max_size)


@st.composite
def focus_maps(draw: st.DrawFn, agent: int, sizes: Sequence[int]) -> FocusMap:
    """A random :class:`FocusMap` of ``agent``: any subset of the others seen in each own state."""
    others = _others(agent, sizes)
    kind = draw(st.sampled_from(["single", "single", "random", "random", "full"]))
    if kind == "single":
        return FocusMap(agent, sizes)
    if kind == "full":
        return FocusMap(agent, sizes, [others] * sizes[agent])
    seen = draw(
        st.lists(
            st.lists(st.sampled_from(others), unique=True),
            min_size=sizes[agent],
            max_size=sizes[agent],
        )
    )
    return FocusMap(agent, sizes, seen)


class ScriptedFocus(ComponentFocus):
    """A :class:`ComponentFocus` that answers every verdict with the next scripted step.

    Each expansion applies ``FocusMap.with_seen(*step)`` to the current map; once the script is
    used up it declines.

    Parameters
    ----------
    agent, sizes, seen
        As for :class:`ComponentFocus`.
    script : iterable of ExpansionStep
        The expansions to perform, in order.
    """

    def __init__(
        self,
        agent: int,
        sizes: Sequence[int],
        seen: Sequence[Iterable[int]] | None = None,
        script: Iterable[ExpansionStep] = (),
    ) -> None:
        super().__init__(agent, sizes, seen)
        self.script = list(script)

    def propose(self, verdict: Verdict) -> FocusMap | None:
        if not self.script:
            return None
        states, comps = self.script.pop(0)
        return self.map.with_seen(states, comps)


# -- Q-tables -----------------------------------------------------------------------------------

#: Floats that break careless copying: signed zeros, the smallest subnormal, huge magnitudes.
SPECIAL_FLOATS = (0.0, -0.0, 5e-324, -5e-324, 1e300, -1e300, 1.0 / 3.0, -2.5)


@st.composite
def q_arrays(draw: st.DrawFn, n_keys: int, n_actions: int) -> npt.NDArray[np.float64]:
    """A ``(n_keys, n_actions)`` float64 array of Q-values.

    Kinds: ``normal`` (continuous values), ``ties`` (few distinct values, so greedy ties and
    zero TD errors are common) and ``special`` (continuous values with :data:`SPECIAL_FLOATS`
    sprinkled in). Values come from a numpy generator seeded by hypothesis, so large tables are
    cheap to draw and still shrink to a reproducible seed.
    """
    seed = draw(st.integers(0, 2**32 - 1))
    kind = draw(st.sampled_from(["normal", "ties", "special"]))
    rng = np.random.default_rng(seed)
    shape = (n_keys, n_actions)
    if kind == "ties":
        return rng.integers(-2, 3, size=shape).astype(np.float64) / 2.0
    arr = rng.normal(scale=10.0, size=shape)
    if kind == "special":
        mask = rng.random(shape) < 0.3
        arr[mask] = rng.choice(np.array(SPECIAL_FLOATS), size=int(mask.sum()))
    return arr


@st.composite
def table_pairs(draw: st.DrawFn, n_keys: int, n_actions: int) -> tuple[DenseTable, LazyTable]:
    """A dense and a lazy table with the same value for every key and action.

    The lazy table has a random ``initial`` value and only a random subset of its rows
    materialised (written through ``rows[key][:] = ...``); the dense twin holds ``initial`` in
    the rows the lazy table never touched.
    """
    arr = draw(q_arrays(n_keys, n_actions))
    initial = draw(st.sampled_from([0.0, -1.0, 2.5]))
    seed = draw(st.integers(0, 2**32 - 1))
    frac = draw(st.sampled_from([0.0, 0.2, 0.7, 1.0]))
    touched = np.random.default_rng(seed).random(n_keys) < frac
    arr = arr.copy()
    arr[~touched] = initial
    lazy = LazyTable(n_keys, n_actions, initial)
    for k in np.flatnonzero(touched).tolist():
        lazy.rows[k][:] = arr[k].tolist()
    return DenseTable.from_array(arr), lazy


def tables(
    n_keys: int, n_actions: int, storage: Sequence[str] = ("dense", "lazy")
) -> st.SearchStrategy[QTable]:
    """One table of :func:`table_pairs`, of a backend in ``storage``."""
    idx = [{"dense": 0, "lazy": 1}[s] for s in storage]
    return st.tuples(table_pairs(n_keys, n_actions), st.sampled_from(idx)).map(lambda p: p[0][p[1]])


class ArrayRefinement(Refinement):
    """A :class:`~asf.qtable.Refinement` given by an explicit parent list (no focus behind it).

    Parameters
    ----------
    parents : sequence of int
        ``parents[k]`` is the old key that new key ``k`` refines.
    n_before : int
        Number of old keys.
    """

    def __init__(self, parents: Sequence[int], n_before: int) -> None:
        self._parents = [int(p) for p in parents]
        self.n_keys_before = n_before
        self.n_keys_after = len(self._parents)

    def parent(self, key: int) -> int:
        return self._parents[key]


@st.composite
def refinement_chains(
    draw: st.DrawFn, n_keys: int, max_len: int = 3, max_keys: int = 60
) -> list[ArrayRefinement]:
    """1 to ``max_len`` arbitrary refinements in a row, starting from ``n_keys`` keys.

    Each maps ``1..max_keys`` new keys to any old keys (several new keys may share a parent,
    an old key may have none): what a table must handle, whatever a focus does.
    """
    chain = []
    n = n_keys
    for _ in range(draw(st.integers(1, max_len))):
        m = draw(st.integers(1, max_keys))
        parents = draw(st.lists(st.integers(0, n - 1), min_size=m, max_size=m))
        chain.append(ArrayRefinement(parents, n))
        n = m
    return chain


def bits(values: Iterable[float]) -> list[int]:
    """The IEEE-754 bit patterns of ``values`` (``-0.0`` and ``0.0`` differ here)."""
    return np.asarray(list(values), dtype=np.float64).view(np.int64).tolist()


# -- grid worlds --------------------------------------------------------------------------------

_GOALS = "abcdefghij"


@attrs.frozen
class LayoutSpec:
    """A valid grid layout as a cell grid, with the positions of starts and goals.

    Attributes
    ----------
    grid : tuple[str, ...]
        One string per row, every row ``width`` long, characters ``. # 0-9 a-j``.
    starts, goals : tuple[tuple[int, int], ...]
        ``(row, col)`` (from 0) of agent ``i``'s start and goal.
    """

    grid: tuple[str, ...]
    starts: tuple[tuple[int, int], ...]
    goals: tuple[tuple[int, int], ...]

    @property
    def height(self) -> int:
        return len(self.grid)

    @property
    def width(self) -> int:
        return len(self.grid[0])

    @property
    def n_agents(self) -> int:
        return len(self.starts)

    @property
    def text(self) -> str:
        """The layout as ASCII text, one row per line."""
        return "\n".join(self.grid)

    def cells(self, chars: str) -> list[tuple[int, int]]:
        """``(row, col)`` of every cell holding one of ``chars``, in reading order."""
        return [
            (r, c) for r, row in enumerate(self.grid) for c, ch in enumerate(row) if ch in chars
        ]

    def with_cell(self, row: int, col: int, ch: str) -> tuple[str, ...]:
        """The grid with cell ``(row, col)`` replaced by ``ch`` (a new grid; not validated)."""
        rows = list(self.grid)
        rows[row] = rows[row][:col] + ch + rows[row][col + 1 :]
        return tuple(rows)


def cell_layout(
    rows: Sequence[str],
    starts: Sequence[tuple[int, int]],
    goals: Sequence[tuple[int, int]],
    walls: Sequence[tuple[tuple[int, int], tuple[int, int]]] = (),
) -> Layout:
    """A :class:`~asf.envs.Layout` from a grid of ``.``/``#`` rows and ``(row, col)`` cells:
    what the ASCII form cannot say (shared goals, starts on goals, thin walls between cells)."""
    w = len(rows[0])

    def cell(rc: tuple[int, int]) -> int:
        return rc[0] * w + rc[1]

    return Layout(
        height=len(rows),
        width=w,
        obstacles=frozenset(
            r * w + c for r, row in enumerate(rows) for c, ch in enumerate(row) if ch == "#"
        ),
        starts=tuple(cell(s) for s in starts),
        goals=tuple(cell(g) for g in goals),
        walls=frozenset(tuple(sorted((cell(a), cell(b)))) for a, b in walls),
    )


def at(row: int, col: int) -> str:
    """How layout errors name a cell given from 0: ``"row R, column C"`` counted from 1."""
    return f"row {row + 1}, column {col + 1}"


@st.composite
def layout_specs(
    draw: st.DrawFn,
    min_agents: int = 2,
    max_agents: int = 4,
    max_height: int = 5,
    max_width: int = 6,
    obstacles: bool = True,
) -> LayoutSpec:
    """A random valid layout: 2-4 agents, distinct start and goal cells, random obstacles.

    Valid includes reachable: every agent can reach its goal around the obstacles and the other
    agents' goals (the grid world's default rules); placements that cannot are redrawn.
    """
    n = draw(st.integers(min_agents, max_agents))
    height = draw(st.integers(1, max_height))
    width = draw(st.integers(max(1, -(-2 * n // height)), max(max_width, -(-2 * n // height))))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    density = draw(st.sampled_from([0.0, 0.15, 0.3, 0.6])) if obstacles else 0.0
    for _attempt in range(50):
        cells = rng.permutation(height * width).tolist()
        starts = cells[:n]
        goals = cells[n : 2 * n]
        rest = cells[2 * n :]
        walls: set[int] = {c for c in rest if rng.random() < density} if density else set()
        lay = Layout(height, width, frozenset(walls), tuple(starts), tuple(goals))
        if not lay.unreachable(block_other_goals=True):
            break
    else:
        assume(False)
    grid = [["."] * width for _ in range(height)]
    for c in walls:
        grid[c // width][c % width] = "#"
    for i, (s, g) in enumerate(zip(starts, goals, strict=True)):
        grid[s // width][s % width] = str(i)
        grid[g // width][g % width] = _GOALS[i]
    return LayoutSpec(
        tuple("".join(r) for r in grid),
        tuple(divmod(s, width) for s in starts),
        tuple(divmod(g, width) for g in goals),
    )


def layout_texts(**kwargs: int | bool) -> st.SearchStrategy[str]:
    """ASCII text of :func:`layout_specs` (same keyword arguments)."""
    return layout_specs(**kwargs).map(lambda spec: spec.text)  # type: ignore[arg-type]


def layouts(**kwargs: int | bool) -> st.SearchStrategy[Layout]:
    """Parsed :class:`~asf.envs.Layout` of :func:`layout_specs` (same keyword arguments)."""
    return layout_texts(**kwargs).map(Layout.parse)


def action_sequences(
    n_agents: int, n_actions: int = 5, min_size: int = 1, max_size: int = 60
) -> st.SearchStrategy[list[tuple[int, ...]]]:
    """A list of joint actions (one action per agent, each in ``range(n_actions)``)."""
    joint = st.tuples(*(st.integers(0, n_actions - 1) for _ in range(n_agents)))
    return st.lists(joint, min_size=min_size, max_size=max_size)


# -- learners -----------------------------------------------------------------------------------


class Transition(NamedTuple):
    """Positional arguments of :meth:`TabularLearner.update`."""

    key: int
    action: int
    reward: float
    next_key: int
    next_action: int
    next_greedy: bool
    terminal: bool


#: Rewards of the grid world plus values that make TD errors of every sign and size.
REWARDS = (-1.0, -2.0, 10.0, 0.0, 0.5, -0.1)


def _weighted(weight: int) -> st.SearchStrategy[bool]:
    return st.sampled_from([True] * weight + [False] * (10 - weight))


def transitions(
    n_keys: int, n_actions: int, terminal_weight: int = 1, greedy_weight: int = 8
) -> st.SearchStrategy[Transition]:
    """A random transition.

    Terminal with probability ``terminal_weight / 10``; the next action is flagged greedy with
    probability ``greedy_weight / 10`` (Watkins's Q(λ) cuts its traces on the others).
    """
    return st.builds(
        Transition,
        st.integers(0, n_keys - 1),
        st.integers(0, n_actions - 1),
        st.sampled_from(REWARDS),
        st.integers(0, n_keys - 1),
        st.integers(0, n_actions - 1),
        _weighted(greedy_weight),
        _weighted(terminal_weight),
    )


def transition_sequences(
    n_keys: int,
    n_actions: int,
    min_size: int = 1,
    max_size: int = 80,
    terminal_weight: int = 1,
    greedy_weight: int = 8,
) -> st.SearchStrategy[list[Transition]]:
    """A list of :func:`transitions` (same weights)."""
    return st.lists(
        transitions(n_keys, n_actions, terminal_weight, greedy_weight),
        min_size=min_size,
        max_size=max_size,
    )


def qlambda_modes() -> st.SearchStrategy[dict[str, object]]:
    """Keyword arguments of :class:`~asf.learners.QLambda` that choose its variant.

    ``trace`` (replacing or accumulating), ``watkins`` (on or off) and ``storage`` (dense or
    lazy).
    """
    return st.fixed_dictionaries(
        {
            "trace": st.sampled_from(["replacing", "accumulating"]),
            "watkins": st.booleans(),
            "storage": st.sampled_from(["dense", "lazy"]),
        }
    )


def qlambda_rates() -> st.SearchStrategy[dict[str, float]]:
    """Keyword arguments ``alpha``, ``gamma``, ``lam``, ``trace_cutoff`` of a QLambda.

    The paper's values, the edges of the allowed ranges (γ = 0 or 1, λ = 1, α = 1, cut-off 0)
    and arbitrary learning rates.
    """
    return st.fixed_dictionaries(
        {
            "alpha": st.sampled_from([0.3, 1.0, 0.05]) | st.floats(0.01, 1.0),
            "gamma": st.sampled_from([0.95, 1.0, 0.0, 0.5]),
            "lam": st.sampled_from([0.5, 0.9, 1.0, 0.2]),
            "trace_cutoff": st.sampled_from([1e-4, 0.0, 0.05]),
        }
    )


# -- detectors ----------------------------------------------------------------------------------


@st.composite
def detector_params(draw: st.DrawFn, max_w: int = 64) -> tuple[int, int, float]:
    """``(w, sigma, tau)`` with ``sigma`` dividing ``w``, ``2 <= w <= max_w``, ``0 < tau < 1``."""
    w = draw(st.integers(2, max_w))
    sigma = draw(st.sampled_from([d for d in range(1, w + 1) if w % d == 0]))
    tau = draw(st.sampled_from([0.05, 0.1, 0.2, 0.5]) | st.floats(0.01, 0.99))
    return w, sigma, tau


@st.composite
def delta_q_values(draw: st.DrawFn, max_segments: int = 6, max_len: int = 400) -> list[float]:
    """A positive ΔQ signal: a concatenation of plateaus, linear ramps, geometric decays and noise.

    Such signals make the paper's detector fire often enough for comparisons against a reference
    to be meaningful; values are non-negative floats.
    """
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    out: list[float] = []
    level = draw(st.sampled_from([1.0, 0.01, 100.0]))
    for _ in range(draw(st.integers(1, max_segments))):
        if len(out) >= max_len:
            break
        kind = draw(st.sampled_from(["plateau", "ramp", "decay", "noise"]))
        n = draw(st.integers(1, max_len))
        t = np.arange(n, dtype=np.float64)
        if kind == "plateau":
            seg = np.full(n, level)
        elif kind == "ramp":
            target = level * draw(st.sampled_from([0.0, 0.5, 2.0, 5.0]))
            seg = level + (target - level) * (t + 1) / n
        elif kind == "decay":
            seg = level * draw(st.sampled_from([0.9, 0.99, 0.999])) ** (t + 1)
        else:
            seg = np.abs(level + rng.normal(scale=level * 0.5, size=n))
        out.extend(seg.tolist())
        level = out[-1] if out[-1] > 0 else 1.0
    return out[:max_len]


@st.composite
def update_stats_sequences(
    draw: st.DrawFn, max_segments: int = 6, max_len: int = 400, zero_weight: int = 1
) -> list[UpdateStats]:
    """:class:`UpdateStats` carrying a :func:`delta_q_values` signal, with idle steps mixed in.

    Each value ``q`` becomes ``UpdateStats(q * c, c)`` for a random ``c`` in ``1..4`` (so
    ``ΔQ = q`` up to rounding); about ``zero_weight / 10`` of the steps are
    ``UpdateStats(0.0, 0)``, updates that changed nothing.
    """
    values = draw(delta_q_values(max_segments, max_len))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    out: list[UpdateStats] = []
    for q in values:
        while rng.random() < zero_weight / 10:
            out.append(UpdateStats(0.0, 0))
        c = int(rng.integers(1, 5))
        out.append(UpdateStats(q * c, c))
    return out


def log_ratio(x: float, base: float) -> float:
    """``log(x) / log(base)`` (for trace-length bounds)."""
    return math.log(x) / math.log(base)
