"""Replays: a greedy trial of trained agents, drawn as an animated GIF (or MP4) and a still strip.

:func:`greedy_trajectory` plays one greedy trial (ε = 0, learning off) the way the runner plays
its final greedy trial (:func:`~asf.experiments.run_trials`), and keeps what the runner only
counts: every agent's cell at every step, the rewards, and which agents collided at which step.
:func:`draw_replay` animates it on the grid — obstacles, thin walls, each agent's goal in its
colour, each agent's trail so far, a red ring on the cells of agents that collided at that step —
and :func:`draw_strip` draws a few of its frames side by side, for a paper.

:func:`replay_source` finds the agents of run ``r`` of a results folder: the agents ``asf run
--save-agents`` saved, or, without them, the agents the results file's configuration trains when
run ``r`` is run again with its seed. ``asf replay`` (``docs/replay.md``) is these functions.

matplotlib (the ``plot`` extra) is imported only by the drawing functions.
"""

from __future__ import annotations

import logging
import os
import secrets
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import attrs
import numpy as np

from asf.agent import Agent
from asf.envs.base import MultiAgentEnv
from asf.envs.gridworld import GridWorld
from asf.experiments.parallel import RunSpec, prepare
from asf.experiments.plots import FORMATS, _write, require_matplotlib
from asf.experiments.results import Results, RunRecord, read_results
from asf.experiments.runner import RunResult, _trial, run_trials
from asf.experiments.saved_agents import agents_file_name
from asf.rng import UniformStream

log = logging.getLogger("asf")

#: File suffixes :func:`draw_replay` writes, and the matplotlib writer of each.
ANIMATION_SUFFIXES = {".gif": "pillow", ".mp4": "ffmpeg"}
#: Default number of frames of a strip (:func:`draw_strip`).
STRIP_FRAMES = 5
#: Most frames a replay draws (a greedy cap of a million steps would not fit in memory anyway).
MAX_FRAMES = 10_000


class ReplayError(ValueError):
    """A replay cannot be made: the message names what is wrong and what is allowed."""


@attrs.frozen
class Trajectory:
    """One greedy trial, step by step.

    Attributes
    ----------
    positions : list[tuple[int, ...]]
        ``positions[k]``: every agent's cell after step ``k`` (``positions[0]``: the start), so
        ``steps + 1`` entries. For an environment that is not a grid world, the joint state.
    rewards : list[list[float]]
        ``rewards[k - 1][i]``: agent ``i``'s reward at step ``k`` (0 once it finished).
    collisions : list[tuple[int, ...]]
        ``collisions[k - 1]``: the agents that collided at step ``k`` (empty: none). In a grid
        world, an agent collided at a step at which the world counted a collision and the
        agent received the collision reward.
    reached : list[bool]
        Per agent, whether it reached its goal.
    returns : list[float]
        Per agent, the sum of its rewards.
    n_collisions : int or None
        Steps at which agents collided, as the environment counts them
        (``trial_info()["collisions"]``), ``None`` if it does not.
    """

    positions: list[tuple[int, ...]]
    rewards: list[list[float]]
    collisions: list[tuple[int, ...]]
    reached: list[bool]
    returns: list[float]
    n_collisions: int | None

    @property
    def steps(self) -> int:
        """Steps of the trial (its replay has ``steps + 1`` frames)."""
        return len(self.rewards)

    @property
    def success(self) -> bool:
        """Every agent reached its goal."""
        return all(self.reached)


def _where(env: MultiAgentEnv, joint: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(env.positions) if isinstance(env, GridWorld) else tuple(joint)


def greedy_trajectory(
    env: MultiAgentEnv,
    agents: Sequence[Agent],
    rng: np.random.Generator,
    max_steps: int = 100,
    *,
    trial: int | None = None,
) -> Trajectory:
    """Play one greedy trial (ε = 0, learning off) of ``agents`` in ``env`` and record it.

    The trial is the runner's greedy trial (:func:`~asf.experiments.run_trials` with
    ``greedy_cap``): the same calls in the same order, ``rng`` giving the environment's reset
    and the ties between greedy actions. Given the generator the runner's greedy trial starts
    from, it is that trial. The agents' Q-tables are not changed; their trial and step counters
    are, as by the runner's greedy trial.

    Parameters
    ----------
    env : MultiAgentEnv
        The environment; ``agents[i]`` acts for its agent ``i``.
    agents : sequence of Agent
        One per agent of ``env``, in index order.
    rng : numpy.random.Generator
        The trial's only source of randomness.
    max_steps : int, default 100
        Step cap (the greedy cap); at most :data:`MAX_FRAMES` − 1.
    trial : int, optional
        The trial number the agents are told (default: one after the last trial they learned
        in, as in the runner).

    Raises
    ------
    ValueError
        For agents that do not fit ``env``, or a bad ``max_steps``.
    """
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    if max_steps >= MAX_FRAMES:
        raise ValueError(
            f"max_steps must be below {MAX_FRAMES:,} (one frame a step), got {max_steps:,}"
        )
    if len(agents) != env.n_agents:
        raise ValueError(f"the environment has {env.n_agents} agents, got {len(agents)} agents")
    for i, ag in enumerate(agents):
        if ag.index != i:
            raise ValueError(f"agents[{i}] has index {ag.index}; agents must be in index order")
    if trial is None:
        trial = max(ag.trial for ag in agents) + 1
    positions: list[tuple[int, ...]] = []
    rewards_per_step: list[list[float]] = []
    collisions: list[tuple[int, ...]] = []
    grid = env if isinstance(env, GridWorld) else None
    counted: list[Any] = [None]

    def record(joint: Sequence[int], rewards: Sequence[float], active: Sequence[int]) -> None:
        positions.append(_where(env, tuple(joint)))
        now = env.trial_info().get("collisions")
        if not positions[1:]:  # the reset
            counted[0] = now
            return
        rewards_per_step.append([float(r) for r in rewards])
        hit: tuple[int, ...] = ()
        if grid is not None and now is not None and counted[0] is not None and now > counted[0]:
            hit = tuple(i for i in sorted(active) if rewards[i] == grid.collision_reward)
        counted[0] = now
        collisions.append(hit)

    # the runner's own trial, learning off: the same calls in the same order
    rec = _trial(env, agents, trial, rng, UniformStream(rng), max_steps, False, record)
    return Trajectory(
        positions=positions,
        rewards=rewards_per_step,
        collisions=collisions,
        reached=list(rec.reached),
        returns=list(rec.returns),
        n_collisions=rec.collisions,
    )


# --- where the agents come from ------------------------------------------------------------------


@attrs.frozen
class ReplaySource:
    """The environment and agents of one run of a results file, ready for a greedy trial.

    Attributes
    ----------
    env : GridWorld
        The run's environment.
    agents : list[Agent]
        Its agents at the end of the run.
    spec : RunSpec
        The results file's configuration.
    record : RunRecord
        The run's record in the results file.
    results_file : Path
        The results file.
    agents_file : Path or None
        The saved agents read, ``None`` if the run was run again.
    rerun : RunResult or None
        The run run again (``None`` for saved agents); its records equal the file's when
        this asf reproduces the file (:attr:`reproduced`).
    """

    env: GridWorld
    agents: list[Agent]
    spec: RunSpec
    record: RunRecord
    results_file: Path
    agents_file: Path | None
    rerun: RunResult | None = None

    @property
    def reproduced(self) -> bool:
        """Whether the run run again gave the file's steps per trial (always, for saved agents)."""
        if self.rerun is None:
            return True
        return list(self.rerun.steps_per_trial) == list(self.record.steps_per_trial)


def results_file(path: str | os.PathLike[str], method: str | None = None) -> Path:
    """The results file of ``path``: the file itself, or a folder's ``results.json`` or its one
    ``results-<method>.json`` (``method`` picks one of several).

    Raises
    ------
    ReplayError
        If there is no such file or folder, no results file in the folder, or several and no
        ``method`` (naming them).
    """
    p = Path(path)
    if not p.exists():
        raise ReplayError(f"{str(p)!r} does not exist; give a results folder or a results file")
    if p.is_file():
        return p
    if not p.is_dir():
        raise ReplayError(f"{str(p)!r} is neither a folder nor a file")
    files = sorted(p.glob("results*.json"))
    if not files:
        raise ReplayError(
            f"{str(p)!r} holds no results file (results.json or results-<method>.json)"
        )
    if len(files) == 1 and method is None:
        return files[0]
    if method is None:
        names = ", ".join(f.name for f in files)
        raise ReplayError(
            f"{str(p)!r} holds several results files ({names}); pick one with a method"
        )
    for f in files:
        try:
            if read_results(f).method == method:
                return f
        except (ValueError, OSError):
            continue
    names = ", ".join(f.name for f in files)
    raise ReplayError(f"no results file of method {method!r} in {str(p)!r}; it holds {names}")


def spec_of(results: Results) -> RunSpec:
    """The :class:`RunSpec` a results file records (its ``config``).

    Raises
    ------
    ReplayError
        For a file without a configuration (format version 1) or one this asf cannot build.
    """
    from asf.experiments.experiment import Experiment

    config = results.config
    if not config:
        raise ReplayError(
            "the results file records no configuration (format version 1); run it again with "
            "this asf to replay it"
        )
    try:
        run = dict(config["run"])
        method = config["method"]["name"]
        exp = Experiment(
            env=dict(config["env"]), methods=[(method, dict(config["params"]))], run=run
        )
        return exp.specs()[0]
    except (KeyError, TypeError, ValueError) as exc:
        raise ReplayError(f"the results file's configuration cannot be built: {exc}") from None


def _record(results: Results, run: int) -> RunRecord:
    if isinstance(run, bool) or not isinstance(run, int):
        raise ReplayError(f"run must be an integer, got {run!r}")
    for r in results.runs:
        if r.run == run:
            return r
    held = [r.run for r in results.runs]
    if not held:
        raise ReplayError("the results file holds no runs")
    listed = (
        f"runs 0 to {held[-1]}"
        if held == list(range(len(held)))
        else "runs " + ", ".join(map(str, held))
    )
    raise ReplayError(f"no run {run} in the results file; it holds {listed}")


def replay_source(
    path: str | os.PathLike[str], run: int = 0, *, method: str | None = None, rerun: bool = False
) -> ReplaySource:
    """The environment and agents of run ``run`` of the results at ``path``.

    The agents ``asf run --save-agents`` saved beside the results file
    (``agents/<method>-run<r>.npz``) if they are there (and ``rerun`` is false); otherwise run
    ``run`` is run again from the file's configuration and the run's seed, on the Python path
    (the records are the same as the compiled engine's), and its agents are taken at its end.

    Raises
    ------
    ReplayError
        No such file or folder, no such run, a configuration that is not a grid world.
    asf.saving.AgentFileError
        A saved-agents file that cannot be read.
    asf.experiments.ResultsFormatError
        A results file that does not follow the format.
    """
    from asf.saving import load_agents

    file = results_file(path, method)
    results = read_results(file)
    record = _record(results, run)
    spec = spec_of(results)
    env = spec.make_env()
    if not isinstance(env, GridWorld):
        raise ReplayError(
            f"a replay draws grid worlds (asf.envs.GridWorld); this results file's environment is "
            f"a {type(env).__name__}"
        )
    saved = file.parent / "agents" / agents_file_name(results.method, run)
    if saved.is_file() and not rerun:
        return ReplaySource(env, load_agents(saved, env), spec, record, file, saved)
    env, agents = prepare(spec)
    assert isinstance(env, GridWorld)
    log.info("replay: running run %d of %s again (seed %d)", run, file, record.seed)
    res = run_trials(
        env, agents, spec.n_trials, np.random.default_rng(record.seed), max_steps=spec.max_steps
    )
    return ReplaySource(env, agents, spec, record, file, None, res)


# --- drawing ---------------------------------------------------------------------------------


def _colours(n: int) -> list[Any]:
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(i % cmap.N) for i in range(n)]


def _draw_world(ax: Any, env: GridWorld, colours: Sequence[Any]) -> None:
    """Draw ``env``'s grid on ``ax``: cell lines, obstacles, thin walls, each agent's goal in its
    colour (``colours[i]``) and letter; the y axis runs down, one unit per cell."""
    from matplotlib.patches import Rectangle

    lay = env.layout
    h, w = lay.height, lay.width
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for x in range(w + 1):
        ax.plot([x, x], [0, h], color="0.85", lw=0.6, zorder=1)
    for y in range(h + 1):
        ax.plot([0, w], [y, y], color="0.85", lw=0.6, zorder=1)
    for cell in lay.obstacles:
        r, c = lay.coords(cell)
        ax.add_patch(Rectangle((c, r), 1, 1, color="0.3", zorder=2))
    for a, b in lay.walls:  # thin walls: the side two cells share
        (ra, ca), (rb, cb) = lay.coords(a), lay.coords(b)
        if ra == rb:
            x = max(ca, cb)
            ax.plot([x, x], [ra, ra + 1], color="0.1", lw=3, zorder=5)
        else:
            y = max(ra, rb)
            ax.plot([ca, ca + 1], [y, y], color="0.1", lw=3, zorder=5)
    for i, cell in enumerate(lay.goals):
        r, c = lay.coords(cell)
        ax.add_patch(
            Rectangle(
                (c + 0.08, r + 0.08),
                0.84,
                0.84,
                fill=True,
                alpha=0.25,
                color=colours[i],
                zorder=2,
            )
        )
        ax.add_patch(
            Rectangle(
                (c + 0.08, r + 0.08),
                0.84,
                0.84,
                fill=False,
                lw=2,
                edgecolor=colours[i],
                zorder=3,
            )
        )
        ax.text(
            c + 0.82,
            r + 0.24,
            "abcdefghij"[i] if i < 10 else str(i),
            ha="right",
            va="center",
            fontsize=7,
            color=colours[i],
            zorder=3,
        )


class _Board:
    """A grid world drawn on one matplotlib Axes, with the artists one frame changes."""

    def __init__(self, ax: Any, env: GridWorld, traj: Trajectory) -> None:
        from matplotlib.patches import Circle

        self.ax, self.env, self.traj = ax, env, traj
        n = env.n_agents
        self.colours = _colours(n)
        _draw_world(ax, env, self.colours)
        self.trails = [
            ax.plot(
                [], [], color=self.colours[i], lw=2.5, alpha=0.55, zorder=6, solid_capstyle="round"
            )[0]
            for i in range(n)
        ]
        self.dots = [
            Circle((0.5, 0.5), 0.32, color=self.colours[i], ec="black", lw=1, zorder=8)
            for i in range(n)
        ]
        self.labels = [
            ax.text(
                0.5,
                0.5,
                str(i),
                ha="center",
                va="center",
                fontsize=8,
                color="white",
                fontweight="bold",
                zorder=9,
            )
            for i in range(n)
        ]
        for d in self.dots:
            ax.add_patch(d)
        self.rings = [
            Circle((0.5, 0.5), 0.45, fill=False, ec="red", lw=2.5, zorder=10, visible=False)
            for _ in range(n)
        ]
        for ring in self.rings:
            ax.add_patch(ring)
        # small offsets so that agents sharing a cell (a shared goal) stay visible
        self.offsets = [(0.0, 0.0)] * n

    def centre(self, cell: int) -> tuple[float, float]:
        r, c = self.env.layout.coords(cell)
        return c + 0.5, r + 0.5

    def show(self, k: int) -> None:
        """Draw frame ``k``: the positions after step ``k``, the trails up to it."""
        traj = self.traj
        pos = traj.positions[k]
        for i, cell in enumerate(pos):
            xs, ys = zip(*(self.centre(p[i]) for p in traj.positions[: k + 1]), strict=True)
            self.trails[i].set_data(xs, ys)
            x, y = self.centre(cell)
            self.dots[i].center = (x, y)
            self.labels[i].set_position((x, y))
            self.rings[i].center = (x, y)
            self.rings[i].set_visible(False)
        hit = traj.collisions[k - 1] if k > 0 else ()
        for i in hit:
            self.rings[i].set_visible(True)
        status = f"step {k}/{traj.steps}"
        if hit:
            status += ", collision"
        if k == traj.steps:
            done = sum(traj.reached)
            status += f" — {done}/{len(traj.reached)} at goal"
        self.ax.set_title(status, fontsize=9)


def _check_grid(env: MultiAgentEnv, traj: Trajectory) -> GridWorld:
    if not isinstance(env, GridWorld):
        raise ReplayError(
            f"a replay draws grid worlds (asf.envs.GridWorld), got a {type(env).__name__}"
        )
    if not traj.positions or any(len(p) != env.n_agents for p in traj.positions):
        raise ReplayError(f"the trajectory does not hold {env.n_agents} agents' positions")
    cells = env.layout.n_cells
    if any(not 0 <= c < cells for p in traj.positions for c in p):
        raise ReplayError(f"the trajectory has cells outside this world's {cells} cells")
    return env


def _figure(env: GridWorld, ncols: int = 1) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    lay = env.layout
    cell = min(0.5, 6.0 / max(lay.width, lay.height))
    width = max(2.5, lay.width * cell)
    height = max(2.5 * lay.height / lay.width, lay.height * cell) + 0.4
    fig = Figure(figsize=(width * ncols, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _temporary(path: Path) -> Path:
    return path.with_name(f".{path.stem}.{os.getpid()}.{secrets.token_hex(4)}.tmp{path.suffix}")


def draw_replay(
    env: MultiAgentEnv,
    trajectory: Trajectory,
    path: str | os.PathLike[str],
    fps: int = 4,
    *,
    dpi: int = 100,
) -> Path:
    """Write ``trajectory`` as an animation, one frame per step plus the start.

    The file's suffix picks the format: ``.gif`` (Pillow) or ``.mp4`` (needs ``ffmpeg`` on
    the ``PATH``). It is written through a temporary file and a rename.

    Raises
    ------
    ReplayError
        An environment that is not a grid world, a trajectory that does not fit it, another
        suffix, or MP4 without ffmpeg (naming it).
    asf.experiments.PlotDependencyError
        Without matplotlib (the ``plot`` extra).
    """
    grid = _check_grid(env, trajectory)
    path = check_output(path, "animation")
    suffix = path.suffix.lower()
    if isinstance(fps, bool) or not isinstance(fps, int) or not 1 <= fps <= 100:
        raise ReplayError(f"fps must be an integer from 1 to 100, got {fps!r}")
    require_matplotlib()
    from matplotlib import animation

    writer: Any
    if suffix == ".mp4":
        writer = animation.FFMpegWriter(fps=fps)
    else:
        writer = animation.PillowWriter(fps=fps)
    fig = _figure(grid)
    board = _Board(fig.add_subplot(), grid, trajectory)
    tmp = _temporary(path)
    try:
        with writer.saving(fig, str(tmp), dpi):
            for k in range(trajectory.steps + 1):
                board.show(k)
                writer.grab_frame()
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def strip_frames(steps: int, k: int = STRIP_FRAMES) -> list[int]:
    """``k`` frames of a trial of ``steps`` steps, evenly spread, the first and the last included.

    Examples
    --------
    >>> strip_frames(12, 5), strip_frames(2, 5)
    ([0, 3, 6, 9, 12], [0, 1, 2])
    """
    if steps + 1 <= k:
        return list(range(steps + 1))
    if k == 1:
        return [steps]
    return sorted({round(j * steps / (k - 1)) for j in range(k)})


def draw_strip(
    env: MultiAgentEnv,
    trajectory: Trajectory,
    path: str | os.PathLike[str],
    frames: int | Sequence[int] = STRIP_FRAMES,
    *,
    dpi: int = 150,
) -> Path:
    """Write a still strip of frames of ``trajectory`` side by side (PNG, SVG or PDF by suffix).

    ``frames``: how many, evenly spread (:func:`strip_frames`), or which (step numbers). Written
    through a temporary file and a rename.

    Raises
    ------
    ReplayError
        An environment that is not a grid world, a bad frame, another suffix.
    asf.experiments.PlotDependencyError
        Without matplotlib (the ``plot`` extra).
    """
    grid = _check_grid(env, trajectory)
    path = check_output(path, "strip")
    suffix = path.suffix.lower()
    if isinstance(frames, bool):
        raise ReplayError(f"frames must be a count or step numbers, got {frames!r}")
    if isinstance(frames, int):
        if not 1 <= frames <= 50:
            raise ReplayError(f"a strip has 1 to 50 frames, got {frames}")
        which = strip_frames(trajectory.steps, frames)
    else:
        which = list(frames)
        bad = [
            f
            for f in which
            if isinstance(f, bool) or not isinstance(f, int) or not 0 <= f <= trajectory.steps
        ]
        if not which or bad or len(which) > 50:
            raise ReplayError(
                f"strip frames must be 1 to 50 step numbers from 0 to {trajectory.steps}, "
                f"got {which!r}"
            )
    require_matplotlib()
    fig = _figure(grid, len(which))
    axes = fig.subplots(1, len(which), squeeze=False)[0]
    for ax, k in zip(axes, which, strict=True):
        _Board(ax, grid, trajectory).show(k)
    return _write(fig, path, suffix[1:], dpi)


#: File suffixes :func:`draw_strip` writes.
STRIP_SUFFIXES = tuple(f".{f}" for f in FORMATS)


def check_output(path: str | os.PathLike[str], kind: str = "animation", name: str = "") -> Path:
    """Refuse, before anything runs, a ``path`` that :func:`draw_replay` (``kind="animation"``)
    or :func:`draw_strip` (``kind="strip"``) could not write: another suffix, a folder, a
    missing parent folder, MP4 without ffmpeg. ``name`` prefixes the message (an option).

    Raises
    ------
    ReplayError
        Naming what is wrong and what is allowed.
    """
    p = Path(path)
    what = f"{name} {p}" if name else repr(str(p))
    allowed = tuple(ANIMATION_SUFFIXES) if kind == "animation" else STRIP_SUFFIXES
    suffix = p.suffix.lower()
    if suffix not in allowed:
        raise ReplayError(
            f"{what}: cannot write {suffix or 'a file without a suffix'} files; a {kind} is "
            + ", ".join(allowed)
        )
    if p.is_dir():
        raise ReplayError(f"{what} is a folder; give a file")
    if not p.parent.is_dir():
        raise ReplayError(f"{what}: folder {str(p.parent)!r} does not exist")
    if suffix == ".mp4":
        require_matplotlib()
        from matplotlib import animation

        if not animation.writers.is_available("ffmpeg"):
            raise ReplayError(
                f"{what}: MP4 needs ffmpeg, which is not on the PATH (matplotlib's "
                "FFMpegWriter); install ffmpeg or write a .gif"
            )
    return p
