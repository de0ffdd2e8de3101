"""Expansion maps and greedy policies of trained agents, drawn over the grid.

Two questions about a trained agent of a grid world have answers that fit on its grid:

* *Where does it look at the other agents?* :func:`expansion_map` gives, for every cell the agent
  can be in, which other agents its focus tells apart there -- nowhere for single-agent learning,
  everywhere after one-leap ASF-Q's expansion, the expanded region for the region-limited focus,
  one chosen agent per state for the agentwise focus -- and the trial of the expansion that made
  it look (from the agent's expansion events). :func:`draw_expansion_maps` draws it as a heatmap,
  one panel per agent.
* *What does it do there?* :func:`greedy_policy` gives, for every cell, the greedy action of the
  agent's Q-table with the other agents at chosen cells (default: their start cells), and
  :func:`draw_policy` draws it as arrows (a dot: stay; grey: a tie between several actions).

The data functions read agents only through public interfaces -- the focus's
:meth:`~asf.strategies.StateFocus.key` and the learner's
:meth:`~asf.learners.TabularLearner.values` -- so they work for every focus, a user's subclass of
:class:`~asf.strategies.StateFocus` included, with no special case for any built-in one.
:func:`components_seen` is that query: an agent sees component ``j`` in own state ``s`` when
changing ``j`` alone changes the key.

:func:`trained_agents` runs one run of a :class:`~asf.experiments.RunSpec` again from its seed
and keeps its agents (the runs of :func:`~asf.experiments.run_many` keep only their records);
:func:`write_maps` writes both pictures of a set of agents. ``asf compare`` uses them to write
``maps-<method>.png`` and ``policy-<method>.png`` beside its table (``docs/maps.md``).

matplotlib (the ``plot`` extra) is needed by the drawing functions only.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np
import numpy.typing as npt

from asf.agent import Agent
from asf.envs.base import MultiAgentEnv
from asf.envs.gridworld import ACTIONS, GridWorld
from asf.experiments import plots
from asf.experiments.parallel import RunSpec, prepare, run_seed
from asf.experiments.replay import _colours, _draw_world
from asf.experiments.runner import RunResult, run_trials
from asf.strategies.base import StateFocus

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "MAP_DPI",
    "MAX_MAP_CELLS",
    "MAX_PROBE_VALUES",
    "ExpansionMap",
    "MapError",
    "PolicyMap",
    "TrainedAgents",
    "components_seen",
    "draw_expansion_maps",
    "draw_policy",
    "expansion_map",
    "greedy_policy",
    "map_file_names",
    "trained_agents",
    "write_maps",
]

log = logging.getLogger("asf")

#: Resolution of the pictures :func:`write_maps` writes (dots per inch): small files.
MAP_DPI = 100
#: Most cells of a grid whose maps ``asf compare`` draws (a larger world's are left out, and
#: compare.md says so); the library functions take any grid.
MAX_MAP_CELLS = 4096
#: :func:`components_seen` tries every local state of a component with at most this many, and
#: this many evenly spread ones (the first and last included) of a larger one.
MAX_PROBE_VALUES = 1024
#: Grids up to this many cells a side get text in their cells (trials, agents seen).
_TEXT_SIDE = 20
_ARROW = 0.62  # length of a policy arrow, in cells


class MapError(ValueError):
    """A map cannot be made: the message names what is wrong and what is allowed."""


# --- data ------------------------------------------------------------------------------------


def _readonly(a: npt.NDArray[Any]) -> npt.NDArray[Any]:
    a.setflags(write=False)
    return a


@attrs.frozen(eq=False)
class ExpansionMap:
    """Where one agent's focus looks at the other agents, cell by cell (:func:`expansion_map`).

    Arrays are indexed ``[row, column]`` of the grid (``[j, row, column]`` for :attr:`seen`) and
    read-only.

    Attributes
    ----------
    agent : int
        The agent (its own component of the joint state).
    seen : numpy.ndarray of bool, shape (n_agents, height, width)
        ``seen[j, r, c]``: the agent, in cell ``(r, c)``, tells apart where agent ``j`` is
        (:func:`components_seen`). Never true for ``j == agent`` or off :attr:`states`.
    trial : numpy.ndarray of int, shape (height, width)
        Trial (from 1) of the expansion that made the agent first see other agents in the cell
        (since the cell last contracted, for a contracting focus); -1 where it sees none, or
        where its expansion events do not say which states they expanded (a refinement whose
        ``describe()`` has no ``"states"``).
    states : numpy.ndarray of bool, shape (height, width)
        Cells that are local states of the agent (all cells, or the free ones for a world with
        ``free_states``).
    free : numpy.ndarray of bool, shape (height, width)
        Cells the agent can stand on: not obstacles, nor other agents' goals where the world
        closes them.
    """

    agent: int
    seen: npt.NDArray[np.bool_]
    trial: npt.NDArray[np.int64]
    states: npt.NDArray[np.bool_]
    free: npt.NDArray[np.bool_]

    @property
    def count(self) -> npt.NDArray[np.int64]:
        """Number of other agents seen in each cell, ``(height, width)``."""
        return np.asarray(self.seen.sum(axis=0), dtype=np.int64)

    @property
    def expanded(self) -> npt.NDArray[np.bool_]:
        """Cells where the agent sees at least one other agent, ``(height, width)``."""
        return np.asarray(self.seen.any(axis=0))

    def to_dict(self) -> dict[str, Any]:
        """Plain data (lists of rows) for JSON: ``agent``, ``seen``, ``trial``, ``states``,
        ``free``."""
        return {
            "agent": self.agent,
            "seen": self.seen.tolist(),
            "trial": self.trial.tolist(),
            "states": self.states.tolist(),
            "free": self.free.tolist(),
        }


@attrs.frozen(eq=False)
class PolicyMap:
    """One agent's greedy action in every cell, the others at fixed cells (:func:`greedy_policy`).

    Arrays are indexed ``[row, column]`` of the grid and read-only.

    Attributes
    ----------
    agent : int
        The agent.
    positions : tuple[int, ...]
        The cell of every agent the values were read with (the agent's own entry is its start
        cell and is not used).
    values : numpy.ndarray of float, shape (height, width, n_actions)
        The agent's Q-values in each cell (``NaN`` off :attr:`states`).
    actions : numpy.ndarray of int, shape (height, width)
        The greedy action (an index of :data:`asf.envs.ACTIONS`), the first of tied ones;
        -1 off :attr:`states`.
    tied : numpy.ndarray of bool, shape (height, width)
        Cells where several actions share the greatest value (untrained cells, for one): the
        agent picks one of them at random.
    states : numpy.ndarray of bool, shape (height, width)
        Cells that are local states of the agent.
    free : numpy.ndarray of bool, shape (height, width)
        Cells the agent can stand on (see :class:`ExpansionMap`).
    """

    agent: int
    positions: tuple[int, ...]
    values: npt.NDArray[np.float64]
    actions: npt.NDArray[np.int64]
    tied: npt.NDArray[np.bool_]
    states: npt.NDArray[np.bool_]
    free: npt.NDArray[np.bool_]

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON: ``agent``, ``positions``, ``actions``, ``tied``, ``states`` and
        ``free`` (the values are left out: ``NaN`` is not JSON)."""
        return {
            "agent": self.agent,
            "positions": list(self.positions),
            "actions": self.actions.tolist(),
            "tied": self.tied.tolist(),
            "states": self.states.tolist(),
            "free": self.free.tolist(),
        }


def _grid(env: object, what: str = "maps") -> GridWorld:
    if not isinstance(env, GridWorld):
        raise MapError(
            f"{what} are drawn over grid worlds (asf.envs.GridWorld); got a {type(env).__name__}"
        )
    return env


def _is_int(x: object) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _check_agent(agent: object, env: GridWorld) -> tuple[Agent, StateFocus, int]:
    if not isinstance(agent, Agent):
        raise MapError(f"agent must be an asf.Agent, got {type(agent).__name__}")
    focus = agent.focus
    sizes = tuple(int(s) for s in focus.sizes)
    if sizes != tuple(env.state_sizes):
        raise MapError(
            f"agent {agent.index}'s focus is over local-state counts {sizes}, but this world's "
            f"joint state has {tuple(env.state_sizes)}; give the agent of this world"
        )
    i = int(focus.agent)
    if not 0 <= i < env.n_agents:
        raise MapError(f"agent {agent.index}'s focus is of agent {i}, not in range({env.n_agents})")
    return agent, focus, i


def _positions(env: GridWorld, others: Sequence[int] | Mapping[int, int] | None) -> list[int]:
    """Every agent's cell: the start cells, with ``others`` (all cells, or some by agent)."""
    lay = env.layout
    n = env.n_agents
    cells = list(lay.starts)
    if others is None:
        return cells
    if isinstance(others, Mapping):
        given = dict(others)
        bad = [j for j in given if not _is_int(j) or not 0 <= int(j) < n]
        if bad:
            raise MapError(f"others names agents in range({n}); got {bad[0]!r}")
    elif isinstance(others, (str, bytes)) or not isinstance(others, Sequence):
        raise MapError(
            f"others must be a cell per agent ({n} of them) or a mapping agent -> cell, got "
            f"{type(others).__name__}"
        )
    else:
        if len(others) != n:
            raise MapError(f"others must give one cell per agent ({n}), got {len(others)}")
        given = dict(enumerate(others))
    for j, cell in given.items():
        if not _is_int(cell) or not 0 <= int(cell) < lay.n_cells:
            raise MapError(
                f"agent {j}'s cell must be a cell number in range({lay.n_cells}) (row * "
                f"{lay.width} + column), got {cell!r}"
            )
        if int(cell) in lay.obstacles:
            r, c = lay.coords(int(cell))
            raise MapError(f"agent {j}'s cell {cell} (row {r}, column {c}) is an obstacle")
        cells[int(j)] = int(cell)
    return cells


def _local_states(env: GridWorld) -> dict[int, int]:
    """``cell -> local state`` of the cells that are local states (the same for every agent)."""
    return {env.cell_of(k): k for k in range(env.state_sizes[0])}


def _masks(env: GridWorld, agent: int) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    lay = env.layout
    states = np.zeros(lay.n_cells, dtype=bool)
    states[list(_local_states(env))] = True
    free = np.ones(lay.n_cells, dtype=bool)
    free[list(lay.obstacles)] = False
    if env.block_other_goals:
        own = lay.goals[agent]
        free[[g for j, g in enumerate(lay.goals) if j != agent and g != own]] = False
    shape = (lay.height, lay.width)
    return states.reshape(shape), free.reshape(shape)


def _probe_values(size: int) -> list[int]:
    if size <= MAX_PROBE_VALUES:
        return list(range(size))
    return sorted({int(v) for v in np.rint(np.linspace(0, size - 1, MAX_PROBE_VALUES))})


def components_seen(focus: StateFocus, state: int, reference: Sequence[int]) -> tuple[int, ...]:
    """The other components ``focus`` tells apart when its own component is in ``state``.

    Component ``j`` is seen when changing it alone, in the joint state ``reference`` with the
    own component set to ``state``, changes :meth:`~asf.strategies.StateFocus.key`. Every value
    of ``j`` is tried (:data:`MAX_PROBE_VALUES` evenly spread ones of a larger component). For a
    focus whose keys are built from per-state component sets, as every built-in one is
    (:class:`~asf.strategies.ComponentFocus`), the answer is exact and does not depend on
    ``reference``; a focus that tells values apart only near some states sees them if ``reference``
    is one of those. A component with a single local state is never seen (there is nothing to
    tell apart).

    Parameters
    ----------
    focus : StateFocus
        Any focus.
    state : int
        An own local state, in ``range(focus.sizes[focus.agent])``.
    reference : sequence of int
        A joint state (one local state per component; the own one is replaced by ``state``).

    Returns
    -------
    tuple of int
        The components seen, ascending.

    Raises
    ------
    MapError
        For a state or reference outside the focus's sizes.

    Examples
    --------
    >>> from asf.strategies import FocusMap, ComponentFocus
    >>> f = ComponentFocus(0, (4, 4, 4), seen=[(), (2,), (1, 2), ()])
    >>> [components_seen(f, s, (0, 0, 0)) for s in range(4)]
    [(), (2,), (1, 2), ()]
    """
    if not isinstance(focus, StateFocus):
        raise MapError(f"focus must be an asf.strategies.StateFocus, got {type(focus).__name__}")
    sizes = tuple(int(s) for s in focus.sizes)
    own = int(focus.agent)
    if not _is_int(state) or not 0 <= int(state) < sizes[own]:
        raise MapError(f"state must be an own local state in range({sizes[own]}), got {state!r}")
    ref = list(reference)
    if len(ref) != len(sizes) or any(
        not _is_int(v) or not 0 <= int(v) < n for v, n in zip(ref, sizes, strict=True)
    ):
        raise MapError(
            f"reference must be a joint state: {len(sizes)} local states, each in range of its "
            f"component's count {sizes}; got {reference!r}"
        )
    base = [int(v) for v in ref]
    base[own] = int(state)
    k0 = focus.key(base)
    out = []
    for j, size in enumerate(sizes):
        if j == own:
            continue
        probe = list(base)
        for v in _probe_values(size):
            if v == base[j]:
                continue
            probe[j] = v
            if focus.key(probe) != k0:
                out.append(j)
                break
    return tuple(out)


def _first_trials(agent: Agent, n_own: int) -> dict[int, int]:
    """Own local state -> trial of the expansion that first made it see others (since its last
    contraction), from the agent's expansion events' ``added["states"]``."""
    first: dict[int, int] = {}
    for event in agent.expansions:
        named = event.added.get("states") if isinstance(event.added, Mapping) else None
        if named == "all":
            states: Sequence[int] = range(n_own)
        elif isinstance(named, (list, tuple)):
            states = [int(s) for s in named if _is_int(s)]
        else:
            continue
        for s in states:
            if event.kind == "contract":
                first.pop(s, None)
            else:
                first.setdefault(s, int(event.trial))
    return first


def expansion_map(
    agent: Agent, env: MultiAgentEnv, *, others: Sequence[int] | Mapping[int, int] | None = None
) -> ExpansionMap:
    """Where ``agent``'s focus sees the other agents, per cell of ``env``'s grid.

    Parameters
    ----------
    agent : Agent
        An agent of ``env`` (trained or not).
    env : GridWorld
        Its world.
    others : sequence of int or mapping of int to int, optional
        The reference cells of the other agents for :func:`components_seen` (a cell per agent,
        or ``{agent: cell}`` for some, the rest at their start cells). Default: the start cells.
        Every built-in focus gives the same map for every reference.

    Returns
    -------
    ExpansionMap

    Raises
    ------
    MapError
        For an environment that is not a grid world, an agent that is not one of it, or bad
        reference cells.

    Examples
    --------
    >>> from asf.envs import paper_world
    >>> from asf.experiments import make_agents
    >>> env = paper_world("b")
    >>> m = expansion_map(make_agents(env, "full")[0], env)
    >>> int(m.count.sum()), m.seen[1, 0].tolist()  # sees agent 1 in each of the 25 cells
    (25, [True, True, True, True, True])
    """
    grid = _grid(env)
    agent, focus, i = _check_agent(agent, grid)
    cells = _positions(grid, others)
    index = _local_states(grid)
    reference = [index.get(c, 0) for c in cells]
    lay = grid.layout
    n = grid.n_agents
    seen = np.zeros((n, lay.n_cells), dtype=bool)
    trial = np.full(lay.n_cells, -1, dtype=np.int64)
    first = _first_trials(agent, grid.state_sizes[i])
    for cell, s in index.items():
        comps = components_seen(focus, s, reference)
        seen[list(comps), cell] = True
        if comps:
            trial[cell] = first.get(s, -1)
    states, free = _masks(grid, i)
    shape = (lay.height, lay.width)
    return ExpansionMap(
        i,
        _readonly(seen.reshape((n, *shape))),
        _readonly(trial.reshape(shape)),
        _readonly(states),
        _readonly(free),
    )


def greedy_policy(
    agent: Agent, env: MultiAgentEnv, *, others: Sequence[int] | Mapping[int, int] | None = None
) -> PolicyMap:
    """``agent``'s greedy action in every cell, the other agents at the cells ``others``.

    For each own cell ``s``, the joint state is ``others`` with the agent at ``s``; the values are
    the learner's :meth:`~asf.learners.TabularLearner.values` of the focus's key of it, and the
    greedy action is their argmax (the agent breaks ties at random; :attr:`PolicyMap.tied` marks
    them). A lazy table (``storage="lazy"``) materialises the rows read, as the agent's own
    greedy trial does.

    Parameters
    ----------
    agent : Agent
    env : GridWorld
    others : sequence of int or mapping of int to int, optional
        The cells of the other agents: a cell per agent (the agent's own entry is not used), or
        ``{agent: cell}`` for some of them, the rest at their start cells. Default: every other
        agent at its start cell.

    Returns
    -------
    PolicyMap

    Raises
    ------
    MapError
        For an environment that is not a grid world, an agent that is not one of it, or cells
        that are not free cells of the grid.

    Examples
    --------
    >>> from asf.envs import paper_world
    >>> from asf.experiments import make_agents
    >>> env = paper_world("b")
    >>> p = greedy_policy(make_agents(env, "single")[0], env)
    >>> bool(p.tied[0, 0]), int(p.actions[0, 0])  # untrained: every action ties, the first shown
    (True, 0)
    """
    grid = _grid(env, "policies")
    agent, focus, i = _check_agent(agent, grid)
    cells = _positions(grid, others)
    index = _local_states(grid)
    joint = [index.get(c, 0) for c in cells]
    lay = grid.layout
    n_actions = int(grid.n_actions[i])
    values = np.full((lay.n_cells, n_actions), np.nan)
    for cell, s in index.items():
        joint[i] = s
        row = np.asarray(agent.learner.values(focus.key(joint)), dtype=np.float64)
        if row.shape != (n_actions,):
            raise MapError(
                f"agent {i}'s learner gave {row.size} values for a state, the world has "
                f"{n_actions} actions"
            )
        values[cell] = row
    states, free = _masks(grid, i)
    flat = states.reshape(-1)
    actions = np.full(lay.n_cells, -1, dtype=np.int64)
    tied = np.zeros(lay.n_cells, dtype=bool)
    if flat.any():
        v = values[flat]
        actions[flat] = np.argmax(v, axis=1)
        tied[flat] = (v == v.max(axis=1, keepdims=True)).sum(axis=1) > 1
    shape = (lay.height, lay.width)
    positions = list(cells)
    positions[i] = lay.starts[i]
    return PolicyMap(
        i,
        tuple(positions),
        _readonly(values.reshape((*shape, n_actions))),
        _readonly(actions.reshape(shape)),
        _readonly(tied.reshape(shape)),
        _readonly(states),
        _readonly(free),
    )


# --- re-running one run ----------------------------------------------------------------------


@attrs.frozen
class TrainedAgents:
    """The agents of one run at its end (:func:`trained_agents`).

    Attributes
    ----------
    env : MultiAgentEnv
        The run's environment.
    agents : list[Agent]
        Its agents.
    result : RunResult
        What the run produced (equal to the records of the same run of :func:`run_many`).
    run : int
        The run's index.
    seed : int
        Its seed (:func:`~asf.experiments.run_seed`).
    """

    env: MultiAgentEnv
    agents: list[Agent]
    result: RunResult
    run: int
    seed: int


def trained_agents(spec: RunSpec, run: int = 0) -> TrainedAgents:
    """Run run ``run`` of ``spec`` again from its seed and keep its agents.

    The run is :func:`~asf.experiments.run_one`'s -- the same agents, generator, trials and
    greedy trial -- on the Python path, whose records equal the compiled engine's (a single run
    there is quicker than loading the compiled kernels), so its result equals that run's record.
    No other run's generator is touched.

    Parameters
    ----------
    spec : RunSpec
    run : int, default 0
        In ``range(spec.n_runs)``.

    Returns
    -------
    TrainedAgents

    Raises
    ------
    MapError
        For a run outside ``range(spec.n_runs)``.
    """
    if not isinstance(spec, RunSpec):
        raise MapError(f"spec must be an asf.experiments.RunSpec, got {type(spec).__name__}")
    if not _is_int(run) or not 0 <= int(run) < spec.n_runs:
        raise MapError(f"run must be one of the spec's runs, 0 to {spec.n_runs - 1}; got {run!r}")
    run = int(run)
    env, agents = prepare(spec)
    seed = run_seed(spec.seed, run)
    res = run_trials(
        env,
        agents,
        spec.n_trials,
        np.random.default_rng(seed),
        max_steps=spec.max_steps,
        greedy_cap=spec.greedy_cap,
    )
    return TrainedAgents(env, list(agents), res, run, seed)


# --- drawing ---------------------------------------------------------------------------------


def _panel_size(grid: GridWorld) -> tuple[float, float]:
    lay = grid.layout
    cell = min(0.45, 3.2 / max(lay.width, lay.height))
    return max(2.0, lay.width * cell), max(1.6, lay.height * cell) + 0.45


def _check_items(grid: GridWorld, items: object, cls: type, what: str) -> list[Any]:
    if isinstance(items, cls):
        items = [items]
    if isinstance(items, (str, bytes)) or not isinstance(items, Sequence) or not items:
        raise MapError(f"{what} must be a non-empty sequence of {cls.__name__}")
    lay = grid.layout
    out: list[Any] = []
    for k, raw in enumerate(items):
        if not isinstance(raw, cls):
            raise MapError(f"{what}[{k}] must be a {cls.__name__}, got {type(raw).__name__}")
        item: Any = raw
        if item.states.shape != (lay.height, lay.width):
            raise MapError(
                f"{what}[{k}] is of a {item.states.shape[0]}x{item.states.shape[1]} grid, this "
                f"world's is {lay.height}x{lay.width}"
            )
        if not 0 <= item.agent < grid.n_agents:
            raise MapError(f"{what}[{k}] is of agent {item.agent}, not in range({grid.n_agents})")
        out.append(item)
    return out


def _save(fig: Figure, path: str | os.PathLike[str] | None, dpi: int) -> Figure:
    if path is not None:
        plots._write(fig, Path(path), plots._format_of(path), dpi)
    return fig


def _cell_text(grid: GridWorld) -> bool:
    return max(grid.layout.width, grid.layout.height) <= _TEXT_SIDE


def draw_expansion_maps(
    env: MultiAgentEnv,
    maps: Sequence[ExpansionMap] | ExpansionMap,
    path: str | os.PathLike[str] | None = None,
    *,
    title: str | None = None,
    dpi: int = MAP_DPI,
) -> Figure:
    """Draw expansion maps side by side, one panel per agent.

    A cell is shaded by the share of the other agents the agent sees there (darker: more of
    them); with more than two agents it also names them. Only the cells where the agent acts are
    shaded and counted: not obstacles, the goals closed to it, or its own goal. The trial of the
    expansion is in the panel's title when every expanded cell was expanded in the same one
    (one-leap ASF-Q), and in each cell otherwise (grids up to 20 cells a side). Obstacles are
    dark, goals framed in their agent's colour, cells the agent cannot enter left blank.

    Parameters
    ----------
    env : GridWorld
    maps : ExpansionMap or sequence of ExpansionMap
        From :func:`expansion_map` on ``env``.
    path : path-like, optional
        Also save the figure there (PNG, SVG or PDF by the suffix), atomically.
    title : str, optional
        The figure's title.
    dpi : int, default MAP_DPI
        Resolution of a PNG saved to ``path``.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    MapError
        For an environment that is not a grid world or maps that are not of it.
    PlotDependencyError
        Without matplotlib.
    """
    grid = _grid(env)
    items: list[ExpansionMap] = _check_items(grid, maps, ExpansionMap, "maps")
    plots.require_matplotlib()
    from matplotlib import colormaps

    lay = grid.layout
    n = grid.n_agents
    w, h = _panel_size(grid)
    fig = plots._figure(w * len(items), h + (0.3 if title else 0.0))
    axes = fig.subplots(1, len(items), squeeze=False)[0]
    colours = _colours(n)
    cmap = colormaps["Blues"].with_extremes(bad=(1, 1, 1, 0))
    text = _cell_text(grid)
    for ax, m in zip(axes, items, strict=True):
        share = m.count / max(1, n - 1)
        acting = m.free & m.states  # the cells where the agent acts: not its goal either
        acting.reshape(-1)[lay.goals[m.agent]] = False
        shown = np.ma.masked_where(~acting, share.astype(float))
        ax.imshow(
            shown,
            cmap=cmap,
            vmin=0.0,
            vmax=1.5,  # the darkest shade a mid blue, so that text and goals stay legible
            extent=(0, lay.width, lay.height, 0),
            interpolation="nearest",
            zorder=0,
        )
        _draw_world(ax, grid, colours)
        expanded = m.expanded & acting
        trials = sorted({int(t) for t in m.trial[expanded] if t >= 0})
        one_trial = len(trials) == 1 and bool((m.trial[expanded] == trials[0]).all())
        if text:
            for r, c in zip(*np.nonzero(expanded), strict=True):
                if n > 2:
                    names = ",".join(str(j) for j in np.nonzero(m.seen[:, r, c])[0])
                    ax.text(c + 0.1, r + 0.3, names, fontsize=5.5, color="0.1", zorder=4)
                if not one_trial and m.trial[r, c] >= 0:
                    ax.text(
                        c + 0.5,
                        r + 0.62,
                        str(int(m.trial[r, c])),
                        ha="center",
                        va="center",
                        fontsize=6,
                        color="0.1",
                        zorder=4,
                    )
        k, total = int(expanded.sum()), int(acting.sum())
        head = f"agent {m.agent}: sees others in {k}/{total} cells"
        if one_trial:
            head += f"\n(expanded in trial {trials[0]})"
        elif trials:
            head += f"\n(trials {trials[0]}–{trials[-1]}, in the cells)"
        else:
            head += "\n(never expanded)" if not k else "\n"
        ax.set_title(head, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    return _save(fig, path, dpi)


#: ``(column, row)`` direction of each action of :data:`asf.envs.ACTIONS` on the drawn grid.
_DIRECTIONS = {"east": (1, 0), "south": (0, 1), "west": (-1, 0), "north": (0, -1), "stay": (0, 0)}


def draw_policy(
    env: MultiAgentEnv,
    policies: Sequence[PolicyMap] | PolicyMap,
    path: str | os.PathLike[str] | None = None,
    *,
    title: str | None = None,
    dpi: int = MAP_DPI,
) -> Figure:
    """Draw greedy policies side by side, one panel per agent, as an arrow per cell.

    An arrow points the way of the greedy action, a dot means stay; grey ones are ties (the agent
    picks among several actions at random). The other agents are drawn where the policy has them
    (numbered discs in their colours); cells the agent cannot enter, its goal and the cells of
    the other agents have no arrow.

    Parameters
    ----------
    env : GridWorld
    policies : PolicyMap or sequence of PolicyMap
        From :func:`greedy_policy` on ``env``.
    path : path-like, optional
        Also save the figure there (PNG, SVG or PDF by the suffix), atomically.
    title : str, optional
        The figure's title.
    dpi : int, default MAP_DPI
        Resolution of a PNG saved to ``path``.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    MapError
        For an environment that is not a grid world or policies that are not of it.
    PlotDependencyError
        Without matplotlib.
    """
    grid = _grid(env, "policies")
    items: list[PolicyMap] = _check_items(grid, policies, PolicyMap, "policies")
    plots.require_matplotlib()
    from matplotlib.patches import Circle

    lay = grid.layout
    n = grid.n_agents
    w, h = _panel_size(grid)
    fig = plots._figure(w * len(items), h + (0.3 if title else 0.0))
    axes = fig.subplots(1, len(items), squeeze=False)[0]
    colours = _colours(n)
    for ax, p in zip(axes, items, strict=True):
        _draw_world(ax, grid, colours)
        shown = p.states & p.free
        shown.reshape(-1)[lay.goals[p.agent]] = False
        for j, cell in enumerate(p.positions):
            if j != p.agent:
                shown.reshape(-1)[cell] = False
        groups: dict[bool, tuple[list[float], ...]] = {
            False: ([], [], [], []),
            True: ([], [], [], []),
        }
        dots: dict[bool, tuple[list[float], list[float]]] = {False: ([], []), True: ([], [])}
        for r, c in zip(*np.nonzero(shown), strict=True):
            dx, dy = _DIRECTIONS[ACTIONS[int(p.actions[r, c])]]
            tie = bool(p.tied[r, c])
            if dx == dy == 0:
                dots[tie][0].append(c + 0.5)
                dots[tie][1].append(r + 0.5)
                continue
            xs, ys, us, vs = groups[tie]
            xs.append(c + 0.5 - dx * _ARROW / 2)
            ys.append(r + 0.5 - dy * _ARROW / 2)
            us.append(dx * _ARROW)
            vs.append(dy * _ARROW)
        for tie, colour in ((False, colours[p.agent]), (True, "0.65")):
            xs, ys, us, vs = groups[tie]
            if xs:
                ax.quiver(
                    xs,
                    ys,
                    us,
                    vs,
                    angles="xy",
                    scale_units="xy",
                    scale=1,
                    color=colour,
                    width=0.012,
                    headwidth=3.5,
                    headlength=3.5,
                    headaxislength=3.2,
                    zorder=6,
                )
            if dots[tie][0]:
                ax.scatter(*dots[tie], s=9, color=colour, zorder=6)
        for j, cell in enumerate(p.positions):
            if j == p.agent:
                continue
            r, c = lay.coords(cell)
            ax.add_patch(
                Circle((c + 0.5, r + 0.5), 0.32, color=colours[j], ec="black", lw=1, zorder=8)
            )
            ax.text(
                c + 0.5,
                r + 0.5,
                str(j),
                ha="center",
                va="center",
                fontsize=7,
                color="white",
                fontweight="bold",
                zorder=9,
            )
        starts = all(cell == lay.starts[j] for j, cell in enumerate(p.positions))
        where = "at their starts" if starts else "where shown"
        ax.set_title(f"agent {p.agent}: greedy action\n(the others {where})", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    return _save(fig, path, dpi)


# --- files -----------------------------------------------------------------------------------


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


def map_file_names(name: str, formats: Sequence[str] = ("png",)) -> list[str]:
    """The files :func:`write_maps` writes for ``name``: ``maps-<name>.<fmt>`` for every format,
    then ``policy-<name>.<fmt>``; characters a file name cannot hold become ``_``.

    Examples
    --------
    >>> map_file_names("asf"), map_file_names("pkg.mod:m", ("png", "svg"))
    (['maps-asf.png', 'policy-asf.png'], ['maps-pkg.mod_m.png', 'maps-pkg.mod_m.svg', \
'policy-pkg.mod_m.png', 'policy-pkg.mod_m.svg'])
    """
    if isinstance(formats, str):
        formats = (formats,)
    fmts = list(dict.fromkeys(plots._check_format(f) for f in formats))
    if not fmts:
        raise MapError(f"no figure format given; the formats are {', '.join(plots.FORMATS)}")
    return [f"{kind}-{_safe(name)}.{f}" for kind in ("maps", "policy") for f in fmts]


def write_maps(
    env: MultiAgentEnv,
    agents: Sequence[Agent],
    folder: str | os.PathLike[str],
    name: str,
    *,
    formats: Sequence[str] = ("png",),
    others: Sequence[int] | Mapping[int, int] | None = None,
    title: str | None = None,
    dpi: int = MAP_DPI,
) -> list[Path]:
    """Write the expansion maps and the greedy policies of ``agents`` into ``folder``.

    One panel per agent in each picture: ``maps-<name>.<fmt>`` (:func:`draw_expansion_maps`)
    and ``policy-<name>.<fmt>`` (:func:`draw_policy`, the other agents at ``others``), for every
    format of ``formats`` (PNG, SVG, PDF); each file is written atomically.

    Parameters
    ----------
    env : GridWorld
    agents : sequence of Agent
        One per agent of ``env``, in index order.
    folder : path-like
        An existing folder.
    name : str
        Names the files (a method's name).
    formats : sequence of str, default ("png",)
    others : sequence of int or mapping of int to int, optional
        Where the other agents are for the policies (:func:`greedy_policy`).
    title : str, optional
        Both figures' title (default: ``name``).
    dpi : int, default MAP_DPI

    Returns
    -------
    list of Path
        The files, in the order of :func:`map_file_names`.

    Raises
    ------
    MapError
        For an environment that is not a grid world, agents that are not its own, a folder that
        does not exist, an unknown format.
    PlotDependencyError
        Without matplotlib.
    """
    grid = _grid(env)
    names = map_file_names(name, formats)
    out = Path(folder)
    if not out.is_dir():
        raise MapError(f"folder {str(out)!r} does not exist or is not a folder")
    given: object = agents  # from the outside: any type at all
    if isinstance(given, (str, bytes)) or not isinstance(given, Sequence):
        raise MapError(f"agents must be a sequence of asf.Agent, got {type(given).__name__}")
    if len(agents) != grid.n_agents:
        raise MapError(f"the world has {grid.n_agents} agents, got {len(agents)}")
    maps = [expansion_map(a, grid, others=others) for a in agents]
    if [m.agent for m in maps] != list(range(grid.n_agents)):
        raise MapError("agents must be the world's agents in index order")
    policies = [greedy_policy(a, grid, others=others) for a in agents]
    plots.require_matplotlib()
    heading = name if title is None else title
    written = []
    half = len(names) // 2
    figures = (
        draw_expansion_maps(grid, maps, title=heading),
        draw_policy(grid, policies, title=heading),
    )
    for fig, files in zip(figures, (names[:half], names[half:]), strict=True):
        for file in files:
            path = out / file
            written.append(plots._write(fig, path, path.suffix[1:], dpi))
    return written
