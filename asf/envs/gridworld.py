"""Multi-agent grid worlds built from ASCII layouts."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Iterable, Sequence
from typing import Any

import attrs
import numpy as np

from asf.envs.base import MultiAgentEnv, StepResult

__all__ = [
    "ACTIONS",
    "COLLISION_RULES",
    "MAX_CELLS",
    "MAX_SIDE",
    "RULE_PRESETS",
    "GridWorld",
    "Layout",
    "parse_rules",
]

#: Most cells (rows x columns, obstacles included) of a layout: 1,000,000, a 1000 x 1000 grid.
#: Checked before any move table is built (a 1000 x 1000 world of two agents takes about 0.5 GB
#: and 2 s to build). Assign a larger value to ``asf.envs.gridworld.MAX_CELLS`` to lift it.
MAX_CELLS = 1_000_000
#: Most rows, and most columns, of a layout: 10,000 (``asf.envs.gridworld.MAX_SIDE``).
MAX_SIDE = 10_000

#: Action names, in index order: the paper's "move east, south, west, north, and stand still".
ACTIONS = ("east", "south", "west", "north", "stay")
_DELTAS = ((0, 1), (1, 0), (0, -1), (-1, 0), (0, 0))
_GOALS = "abcdefghij"
_ALLOWED = "'.' free, '#' obstacle, digits 0-9 (agent starts), letters a-j (their goals)"


#: What a collision does (:class:`GridWorld`'s ``collision``): ``"revert"`` puts every agent
#: involved back, repeatedly, and all of them receive ``collision_reward``; ``"stay"`` (the
#: CQ-learning peer's rule) puts back the agents that would share a cell (or swap, if swaps are
#: not allowed) and only they receive it; agents then blocked by them stay too, as a bump.
COLLISION_RULES = ("revert", "stay")

#: Rule presets: keyword arguments of :class:`GridWorld`. ``"default"`` is the default rules
#: (none changed: on a named world with its own rules, asf's defaults instead). ``"cq"`` is the
#: rules of the CQ-learning peer (De Hauwere, Vrancx & Nowé; the re-implementation
#: ``tkujiraski/MARL``): four moves and no stay, swaps allowed, a collision puts both back with
#: −10 each, every step and every bump −1, the goal reward 0 paid only when all agents are on
#: their goals (an agent on its goal waits there with reward 0), other agents' goals open, local
#: states numbered over the free cells only.
RULE_PRESETS: dict[str, dict[str, object]] = {
    "default": {},
    "cq": {
        "stay": False,
        "swaps": True,
        "collision": "stay",
        "step_reward": -1.0,
        "bump_reward": -1.0,
        "collision_reward": -10.0,
        "goal_reward": 0.0,
        "wait_reward": 0.0,
        "shared_goal": True,
        "block_other_goals": False,
        "free_states": True,
    },
}


class _Unset:
    """An option not given (the preset's or the default value applies)."""

    def __repr__(self) -> str:
        return "<default>"


_UNSET: Any = _Unset()

#: Default rules of :class:`GridWorld` (``bump_reward`` None: the step reward).
_DEFAULT_RULES: dict[str, object] = {
    "stay": True,
    "swaps": False,
    "collision": "revert",
    "step_reward": -1.0,
    "bump_reward": None,
    "collision_reward": -2.0,
    "goal_reward": 10.0,
    "wait_reward": 0.0,
    "shared_goal": False,
    "block_other_goals": True,
    "free_states": False,
}


#: Options of :class:`GridWorld` that are true or false, and those that are rewards.
_BOOL_OPTIONS = ("stay", "swaps", "shared_goal", "block_other_goals", "free_states")
_REWARD_OPTIONS = ("step_reward", "bump_reward", "collision_reward", "goal_reward", "wait_reward")


def parse_rules(text: str) -> dict[str, object]:
    """The :class:`GridWorld` options that a rules string stands for.

    A rules string is a preset of :data:`RULE_PRESETS`, ``KEY=VALUE`` overrides, or a preset
    followed by overrides, separated by commas: ``"cq"``, ``"goal_reward=100"``,
    ``"cq,collision_reward=-5"``. Keys are :class:`GridWorld`'s rule options; values are numbers
    for the rewards (``bump_reward=none``: the step reward), ``true`` or ``false`` for the
    switches, ``revert`` or ``stay`` for ``collision``. This is what ``--rules`` and an
    experiment or sweep file's ``rules`` take, so a rule can be a sweep axis.

    Raises
    ------
    ValueError
        Naming the item that is wrong and what is allowed.

    Examples
    --------
    >>> parse_rules("goal_reward=100")
    {'goal_reward': 100.0}
    >>> parse_rules("cq,collision_reward=-5")["collision_reward"]
    -5.0
    """
    if not isinstance(text, str):
        raise ValueError(f"rules must be a string, got {type(text).__name__}")
    items = [item.strip() for item in text.split(",")]
    out: dict[str, object] = {}
    seen: set[str] = set()
    for i, item in enumerate(items):
        key, eq, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not eq:
            if i == 0 and item in RULE_PRESETS:
                out.update(RULE_PRESETS[item])
                continue
            where = "first item" if i == 0 else f"item {item!r}"
            raise ValueError(
                f"unknown rules {item!r} ({where} of {text!r}); allowed: a preset "
                f"({', '.join(sorted(RULE_PRESETS))}) first, then KEY=VALUE with KEY among "
                f"{', '.join(sorted(_DEFAULT_RULES))}"
            )
        if key not in _DEFAULT_RULES:
            raise ValueError(
                f"unknown rule {key!r} in rules {text!r}; allowed: "
                f"{', '.join(sorted(_DEFAULT_RULES))}"
            )
        if key in seen:
            raise ValueError(f"rule {key!r} given twice in rules {text!r}")
        seen.add(key)
        out[key] = _rule_value(key, value, text)
    return out


def _rule_value(key: str, value: str, text: str) -> object:
    if key in _BOOL_OPTIONS:
        if value.lower() not in ("true", "false"):
            raise ValueError(f"rule {key} must be true or false, got {value!r} in rules {text!r}")
        return value.lower() == "true"
    if key in _REWARD_OPTIONS:
        if key == "bump_reward" and value.lower() == "none":
            return None
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not math.isfinite(number):
            raise ValueError(f"rule {key} must be a finite number, got {value!r} in rules {text!r}")
        return number
    if value not in COLLISION_RULES:
        raise ValueError(
            f"rule {key} must be one of {', '.join(COLLISION_RULES)}, got {value!r} in rules "
            f"{text!r}"
        )
    return value


def _at(row: int, col: int) -> str:
    return f"row {row + 1}, column {col + 1}"


def _check_extent(height: int, width: int) -> None:
    """Refuse grids beyond :data:`MAX_SIDE` or :data:`MAX_CELLS` (before anything is built)."""
    for name, value in (("height", height), ("width", width)):
        if value > MAX_SIDE:
            raise ValueError(
                f"layout {name} is {value:,} cells, more than allowed ({MAX_SIDE:,}, "
                f"asf.envs.gridworld.MAX_SIDE)"
            )
    if height * width > MAX_CELLS:
        raise ValueError(
            f"layout is {height:,} x {width:,} = {height * width:,} cells, more than allowed "
            f"({MAX_CELLS:,}, asf.envs.gridworld.MAX_CELLS; raise it to lift the limit if the "
            f"memory is there)"
        )


def _labels(
    height: int,
    width: int,
    closed: frozenset[int] | set[int],
    walls: frozenset[tuple[int, int]] = frozenset(),
) -> list[int]:
    """Connected components of the open cells (4-neighbourhood, no crossing of ``walls``);
    -1 for closed cells."""
    n = height * width
    label = [-1] * n
    current = 0
    for seed in range(n):
        if label[seed] != -1 or seed in closed:
            continue
        label[seed] = current
        stack = [seed]
        while stack:
            cell = stack.pop()
            r, c = divmod(cell, width)
            for nb, ok in (
                (cell + 1, c + 1 < width),
                (cell - 1, c > 0),
                (cell + width, r + 1 < height),
                (cell - width, r > 0),
            ):
                if (
                    ok
                    and label[nb] == -1
                    and nb not in closed
                    and not (walls and (min(cell, nb), max(cell, nb)) in walls)
                ):
                    label[nb] = current
                    stack.append(nb)
        current += 1
    return label


def _neighbours(
    cell: int, height: int, width: int, walls: frozenset[tuple[int, int]] = frozenset()
) -> list[int]:
    r, c = divmod(cell, width)
    out = []
    for dr, dc in _DELTAS[:4]:
        rr, cc = r + dr, c + dc
        nb = rr * width + cc
        if (
            0 <= rr < height
            and 0 <= cc < width
            and not (walls and (min(cell, nb), max(cell, nb)) in walls)
        ):
            out.append(nb)
    return out


def _walls(value: Iterable[Sequence[int]]) -> frozenset[tuple[int, int]]:
    return frozenset(tuple(w) if isinstance(w, list) else w for w in value)  # type: ignore[misc]


@attrs.frozen
class Layout:
    """A parsed grid-world layout.

    Cells are numbered row-major, ``cell = row * width + col``, counting obstacles too, so an
    agent's local state space has ``width * height`` states (as in the paper's table sizes).

    Attributes
    ----------
    height : int
        Number of rows.
    width : int
        Number of columns.
    obstacles : frozenset[int]
        Obstacle cells.
    starts : tuple[int, ...]
        Start cell of agent ``i``.
    goals : tuple[int, ...]
        Goal cell of agent ``i``. Several agents may share a goal, and a start may be another
        agent's goal (only a :class:`Layout` built in Python or read from a world file,
        :mod:`asf.envs.worldfile`, can say so; ASCII layouts have one character per cell).
    walls : frozenset[tuple[int, int]]
        Thin walls, each between two adjacent cells ``(a, b)`` with ``a < b``: no move crosses
        one. Default none.
    """

    height: int
    width: int
    obstacles: frozenset[int]
    starts: tuple[int, ...]
    goals: tuple[int, ...]
    walls: frozenset[tuple[int, int]] = attrs.field(default=frozenset(), converter=_walls)

    @classmethod
    def parse(cls, text: str) -> Layout:
        """Parse an ASCII layout.

        ``.`` is a free cell, ``#`` an obstacle, a digit ``0``-``9`` the start of agent 0-9 and a
        letter ``a``-``j`` the goal of agent 0-9. Surrounding blank lines and the indentation
        common to all lines are ignored, as are a leading UTF-8 byte-order mark and the ``\\r`` of
        CRLF (or CR) line ends, so a file reads the same whatever editor wrote it. Agents must be
        numbered ``0 .. n-1``, and every agent's goal must be reachable from its start around the
        obstacles (:meth:`unreachable`; :class:`GridWorld` also checks its own rules). At most
        :data:`MAX_CELLS` cells and :data:`MAX_SIDE` rows or columns.

        Raises
        ------
        ValueError
            Saying what is wrong and where (rows and columns counted from 1).

        Examples
        --------
        >>> lay = Layout.parse('''
        ...     0.a
        ...     1#b
        ... ''')
        >>> lay.width, lay.height, lay.starts, lay.goals, sorted(lay.obstacles)
        (3, 2, (0, 3), (2, 5), [4])
        """
        layout = cls._parse(text)
        layout._check_reachable(block_other_goals=False)
        return layout

    @classmethod
    def _parse(cls, text: str) -> Layout:
        """:meth:`parse` without the reachability check."""
        if not isinstance(text, str):
            raise TypeError(f"a layout must be a string, got {type(text).__name__}")
        text = text.removeprefix("\ufeff").replace("\r\n", "\n").replace("\r", "\n")
        lines = textwrap.dedent(text).strip("\n").split("\n")
        lines = [ln.rstrip() for ln in lines]
        if not any(lines):
            raise ValueError("layout is empty: give at least one row of cells")
        width = len(lines[0])
        _check_extent(len(lines), max(len(ln) for ln in lines))
        starts: dict[int, tuple[int, int]] = {}
        goals: dict[int, tuple[int, int]] = {}
        obstacles = set()
        for r, line in enumerate(lines):
            if len(line) != width:
                raise ValueError(
                    f"layout rows differ in length: row {r + 1} has {len(line)} cells, "
                    f"row 1 has {width}"
                )
            for c, ch in enumerate(line):
                if ch == ".":
                    continue
                if ch == "#":
                    obstacles.add(r * width + c)
                elif ch.isdigit() and ch.isascii():
                    i = int(ch)
                    if i in starts:
                        raise ValueError(
                            f"agent {i} starts twice: at {_at(*starts[i])} and at {_at(r, c)}"
                        )
                    starts[i] = (r, c)
                elif ch in _GOALS:
                    i = _GOALS.index(ch)
                    if i in goals:
                        raise ValueError(
                            f"goal '{ch}' appears twice: at {_at(*goals[i])} and at {_at(r, c)}"
                        )
                    goals[i] = (r, c)
                else:
                    raise ValueError(
                        f"unknown character {ch!r} at {_at(r, c)}; allowed: {_ALLOWED}"
                    )
        if not starts:
            raise ValueError("layout has no agent: place agents with the digits 0-9")
        for i, (r, c) in sorted(starts.items()):
            if i not in goals:
                raise ValueError(f"agent {i} at {_at(r, c)} has no goal: add '{_GOALS[i]}'")
        for i, (r, c) in sorted(goals.items()):
            if i not in starts:
                raise ValueError(f"goal '{_GOALS[i]}' at {_at(r, c)} has no agent: add '{i}'")
        n = len(starts)
        missing = [i for i in range(n) if i not in starts]
        if missing:
            extra = min(i for i in starts if i >= n)
            raise ValueError(
                f"agents must be numbered 0..{n - 1}; agent {missing[0]} is missing "
                f"(found {sorted(starts)}), and agent {extra} is at {_at(*starts[extra])}"
            )
        return cls(
            height=len(lines),
            width=width,
            obstacles=frozenset(obstacles),
            starts=tuple(starts[i][0] * width + starts[i][1] for i in range(n)),
            goals=tuple(goals[i][0] * width + goals[i][1] for i in range(n)),
        )

    def __attrs_post_init__(self) -> None:
        for name in ("height", "width"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"layout {name} must be a positive integer, got {value!r}")
        _check_extent(self.height, self.width)
        if not self.starts or len(self.starts) != len(self.goals):
            raise ValueError(
                f"a layout needs one goal per agent and at least one agent, got "
                f"{len(self.starts)} starts and {len(self.goals)} goals"
            )
        n = self.height * self.width
        for name, cells in (
            ("starts", self.starts),
            ("goals", self.goals),
            ("obstacles", self.obstacles),
        ):
            bad = [
                c
                for c in cells
                if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or not 0 <= c < n
            ]
            if bad:
                raise ValueError(f"layout {name} must be cells in range({n}), got {bad[0]!r}")
        for wall in self.walls:
            ok = (
                isinstance(wall, tuple)
                and len(wall) == 2
                and all(
                    not isinstance(c, bool) and isinstance(c, (int, np.integer)) and 0 <= c < n
                    for c in wall
                )
            )
            if not ok:
                raise ValueError(f"layout walls must be pairs of cells in range({n}), got {wall!r}")
            a, b = wall
            if a >= b or b not in _neighbours(a, self.height, self.width):
                raise ValueError(
                    f"layout wall {wall!r} must join two adjacent cells (a, b) with a < b"
                )

    def unreachable(self, block_other_goals: bool = False) -> list[int]:
        """Agents whose goal cannot be reached from their start, in index order.

        Moves go to the four neighbouring cells inside the grid, never onto an obstacle and,
        with ``block_other_goals``, never onto another agent's goal (the :class:`GridWorld`
        rule of that name). Other agents are not in the way: they move.
        """
        h, w = self.height, self.width
        walls = self.walls
        base = set(self.obstacles)
        if block_other_goals:
            base |= set(self.goals)
        label = _labels(h, w, base, walls)
        out = []
        for i, (start, goal) in enumerate(zip(self.starts, self.goals, strict=True)):
            start_nbs = _neighbours(start, h, w, walls)
            if start == goal or (goal in start_nbs and goal not in self.obstacles):
                continue
            if label[start] != -1:
                from_start = {label[start]}
            else:  # a start on a closed cell (only in a Layout built by hand) can step off it
                from_start = {label[c] for c in start_nbs} - {-1}
            if not block_other_goals:
                if label[goal] in from_start:
                    continue
            elif goal not in self.obstacles:
                # In agent i's grid its own goal is open: the start reaches it if it shares an
                # area with a cell next to it.
                if from_start & {label[c] for c in _neighbours(goal, h, w, walls)}:
                    continue
            out.append(i)
        return out

    def _check_reachable(self, block_other_goals: bool) -> None:
        bad = self.unreachable(block_other_goals)
        if not bad:
            return
        i = bad[0]
        walls = "obstacles and the grid's edges"
        if self.walls:
            walls = "obstacles, thin walls and the grid's edges"
        if block_other_goals:
            walls = (
                f"{walls.replace(' and the grid', ', the grid')} and the other agents' goals "
                "(closed to it with block_other_goals=True)"
            )
        raise ValueError(
            f"agent {i} cannot reach its goal '{_GOALS[i] if i < len(_GOALS) else i}' at "
            f"{_at(*self.coords(self.goals[i]))} from its start at "
            f"{_at(*self.coords(self.starts[i]))}: {walls} are in the way"
        )

    @property
    def is_ascii(self) -> bool:
        """Whether an ASCII layout can say this layout (:meth:`render` then parses back to
        it): at most ten agents, no thin walls, starts and goals all on different cells."""
        cells = (*self.starts, *self.goals)
        return (
            self.n_agents <= len(_GOALS)
            and not self.walls
            and len(set(cells)) == len(cells)
            and not set(cells) & self.obstacles
        )

    @property
    def n_agents(self) -> int:
        return len(self.starts)

    @property
    def n_cells(self) -> int:
        return self.width * self.height

    def coords(self, cell: int) -> tuple[int, int]:
        """``(row, col)`` of a cell, counted from 0."""
        return divmod(cell, self.width)

    def render(self, positions: Sequence[int] | None = None) -> str:
        """ASCII picture; agents drawn at ``positions`` (default: their starts)."""
        pos = self.starts if positions is None else tuple(positions)
        grid = [["."] * self.width for _ in range(self.height)]
        for cell in self.obstacles:
            r, c = self.coords(cell)
            grid[r][c] = "#"
        for i, cell in enumerate(self.goals):
            r, c = self.coords(cell)
            grid[r][c] = _GOALS[i]
        for i, cell in enumerate(pos):
            r, c = self.coords(cell)
            grid[r][c] = str(i)
        return "\n".join("".join(row) for row in grid)


class GridWorld(MultiAgentEnv):
    """Agents moving simultaneously on a grid towards their own goals.

    Defaults follow the grid world of Buşoniu's MARL Toolbox (the paper gives no rewards or
    collision rules):

    * actions east, south, west, north, stay (:data:`ACTIONS`); all agents move at once;
    * a move off the grid, onto an obstacle, across a thin wall, or onto another agent's goal
      leaves the agent where it is (an ordinary step);
    * agents that would end in one cell, or would swap cells, *collide*: all of them are put back
      where they were. This is repeated until no collision is left, so chains (``0`` moves into
      ``1``'s cell while ``1`` is put back) resolve too. Every agent involved in a collision, a
      standing one included, receives ``collision_reward``. Agents whose common goal a cell is
      may all stand on it;
    * rewards: ``step_reward`` (−1) for an ordinary step, staying included, ``collision_reward``
      (−2) for a collision, ``goal_reward`` (+10) for the step that reaches the agent's own goal;
    * an agent on its goal is finished: its actions are ignored, it receives nothing more, and it
      still occupies its cell (which others cannot enter anyway, as it is its goal).

    A trial ends when every agent has finished; the runner truncates it at a step cap.
    The local state of agent ``i`` is its cell; the joint state is the tuple of all agents' cells.

    The keyword options below change these rules; :data:`RULE_PRESETS` names sets of them
    (``rules="cq"``; options given as well override the preset's).

    Parameters
    ----------
    layout : str or Layout
        ASCII layout (see :meth:`Layout.parse`) or a :class:`Layout` (thin walls, shared goals
        and starts on goals need one: see :mod:`asf.envs.worldfile`).
    rules : str, optional
        A preset of :data:`RULE_PRESETS`, ``KEY=VALUE`` overrides of the rule options, or both
        (:func:`parse_rules`); the keyword options below override it.
    step_reward, collision_reward, goal_reward : float
        Rewards, defaults −1, −2, +10.
    bump_reward : float, optional
        Reward of a move that leaves the agent where it is (an edge, an obstacle, a thin wall,
        a closed goal, or blocked by an agent put back under ``collision="stay"``); default
        None, the step reward.
    wait_reward : float, default 0
        With ``shared_goal``, the reward of an agent waiting on its goal.
    block_other_goals : bool, default True
        Whether another agent's goal cell is closed to an agent.
    stay : bool, default True
        Whether the action set includes stay (five actions) or only the four moves.
    swaps : bool, default False
        Whether two agents may swap cells (otherwise a swap is a collision).
    collision : {"revert", "stay"}, default "revert"
        What a collision does (:data:`COLLISION_RULES`).
    shared_goal : bool, default False
        Whether success is shared: an agent reaching its goal waits there (its actions ignored,
        ``wait_reward`` per step, the step that reaches it an ordinary step), and the step at
        which every agent is on its goal pays ``goal_reward`` to every agent and ends the
        trial. Otherwise each agent receives ``goal_reward`` and finishes when it arrives.
    free_states : bool, default False
        Number local states over the free (non-obstacle) cells only, row-major, instead of over
        all cells; :attr:`positions` still gives cells (:meth:`cell_of`).

    Raises
    ------
    ValueError
        For a bad layout (:meth:`Layout.parse`), a grid beyond :data:`MAX_CELLS` or
        :data:`MAX_SIDE`, a bad option, or an agent that cannot reach its goal under these rules
        (:meth:`Layout.unreachable`), naming the agent and its start and goal cells.

    Examples
    --------
    >>> env = GridWorld('''
    ...     0.a
    ...     1.b
    ... ''')
    >>> env.reset()
    (0, 3)
    >>> env.step([0, 0])  # both move east
    ((1, 4), [-1.0, -1.0], [False, False])
    >>> env.step([0, 0])
    ((2, 5), [10.0, 10.0], [True, True])
    """

    def __init__(
        self,
        layout: str | Layout,
        *,
        rules: str | None = None,
        step_reward: float = _UNSET,
        collision_reward: float = _UNSET,
        goal_reward: float = _UNSET,
        block_other_goals: bool = _UNSET,
        bump_reward: float | None = _UNSET,
        wait_reward: float = _UNSET,
        stay: bool = _UNSET,
        swaps: bool = _UNSET,
        collision: str = _UNSET,
        shared_goal: bool = _UNSET,
        free_states: bool = _UNSET,
    ) -> None:
        given = {
            "step_reward": step_reward,
            "collision_reward": collision_reward,
            "goal_reward": goal_reward,
            "block_other_goals": block_other_goals,
            "bump_reward": bump_reward,
            "wait_reward": wait_reward,
            "stay": stay,
            "swaps": swaps,
            "collision": collision,
            "shared_goal": shared_goal,
            "free_states": free_states,
        }
        opts = dict(_DEFAULT_RULES)
        if rules is not None:
            opts.update(parse_rules(rules))
        opts.update({k: v for k, v in given.items() if v is not _UNSET})
        self.layout = layout if isinstance(layout, Layout) else Layout._parse(layout)
        for name in (
            "step_reward",
            "collision_reward",
            "goal_reward",
            "bump_reward",
            "wait_reward",
        ):
            value = opts[name]
            if value is None and name == "bump_reward":
                continue
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float, np.integer, np.floating))
                or not np.isfinite(value)
            ):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        for name in ("block_other_goals", "stay", "swaps", "shared_goal", "free_states"):
            if not isinstance(opts[name], (bool, np.bool_)):
                raise ValueError(f"{name} must be true or false, got {opts[name]!r}")
        if opts["collision"] not in COLLISION_RULES:
            raise ValueError(
                f"collision must be one of {', '.join(COLLISION_RULES)}, got {opts['collision']!r}"
            )
        self.step_reward = float(opts["step_reward"])  # type: ignore[arg-type]
        self.collision_reward = float(opts["collision_reward"])  # type: ignore[arg-type]
        self.goal_reward = float(opts["goal_reward"])  # type: ignore[arg-type]
        self.block_other_goals = bool(opts["block_other_goals"])
        bump = opts["bump_reward"]
        self.bump_reward = self.step_reward if bump is None else float(bump)  # type: ignore[arg-type]
        self.wait_reward = float(opts["wait_reward"])  # type: ignore[arg-type]
        self.stay = bool(opts["stay"])
        self.swaps = bool(opts["swaps"])
        self.collision = str(opts["collision"])
        self.shared_goal = bool(opts["shared_goal"])
        self.free_states = bool(opts["free_states"])
        # The goals must be reachable under this world's rules (other goals closed or not).
        self.layout._check_reachable(self.block_other_goals)
        lay = self.layout
        self.n_agents = lay.n_agents
        self._n_act = len(ACTIONS) if self.stay else 4
        self.n_actions = (self._n_act,) * self.n_agents
        self._base_moves = self._rows(set(lay.obstacles), range(lay.n_cells))
        moves = tuple(self._move_table(i) for i in range(self.n_agents))
        del self._base_moves
        # Local state numbers: the cells, or the free cells only (row-major).
        self._cells: tuple[int, ...] | None = None
        goals, starts = lay.goals, lay.starts
        if self.free_states:
            cells = tuple(c for c in range(lay.n_cells) if c not in lay.obstacles)
            index = {c: k for k, c in enumerate(cells)}
            for what, group in (("start", starts), ("goal", goals)):
                for i, c in enumerate(group):
                    if c not in index:
                        raise ValueError(
                            f"agent {i}'s {what} at {_at(*lay.coords(c))} is an obstacle: "
                            "free_states numbers free cells only"
                        )
            self._cells = cells
            moves = tuple(
                tuple(tuple(index.get(t, k) for t in table[c]) for k, c in enumerate(cells))
                for table in moves
            )
            starts = tuple(index[c] for c in starts)
            goals = tuple(index[c] for c in goals)
            self.state_sizes = (len(cells),) * self.n_agents
        else:
            self.state_sizes = (lay.n_cells,) * self.n_agents
        self._moves = moves
        self._starts = starts
        self._goals = goals
        counts: dict[int, int] = {}
        for g in goals:
            counts[g] = counts.get(g, 0) + 1
        # goal states shared by several agents: they may all stand on them
        self._shared_cells = frozenset(g for g, k in counts.items() if k > 1)
        self._pos: list[int] = list(starts)
        self._finished: list[bool] = [False] * self.n_agents
        self._collisions = 0
        fast = (
            self.stay
            and not self.swaps
            and self.collision == "revert"
            and not self.shared_goal
            and self.bump_reward == self.step_reward
            and not self._shared_cells
        )
        if not fast:
            # Anything beyond the default rules takes the general step; the default rules keep
            # the fast one (the per-step path is hot).
            self.step = self._step_rules  # type: ignore[method-assign]

    def rules(self) -> dict[str, object]:
        """The rule options of this world, as keyword arguments of :class:`GridWorld`.

        Examples
        --------
        >>> GridWorld("0.a", rules="cq").rules()["stay"]
        False
        """
        return {
            "stay": self.stay,
            "swaps": self.swaps,
            "collision": self.collision,
            "step_reward": self.step_reward,
            "bump_reward": self.bump_reward,
            "collision_reward": self.collision_reward,
            "goal_reward": self.goal_reward,
            "wait_reward": self.wait_reward,
            "shared_goal": self.shared_goal,
            "block_other_goals": self.block_other_goals,
            "free_states": self.free_states,
        }

    @property
    def default_rules(self) -> bool:
        """Whether every rule option is the default (rewards aside, which are recorded anyway)."""
        rules = self.rules()
        return all(
            rules[k] == v
            for k, v in _DEFAULT_RULES.items()
            if not k.endswith("_reward") and k != "block_other_goals"
        ) and (self.bump_reward == self.step_reward)

    def _rows(self, closed: set[int], cells: Iterable[int]) -> list[tuple[int, ...]]:
        """Move rows of ``cells``: the cell each action leads to, ``closed`` cells refused."""
        lay = self.layout
        walls = lay.walls
        out = []
        for cell in cells:
            r, c = lay.coords(cell)
            row = []
            for dr, dc in _DELTAS:
                rr, cc = r + dr, c + dc
                target = rr * lay.width + cc
                inside = 0 <= rr < lay.height and 0 <= cc < lay.width
                if walls and (min(cell, target), max(cell, target)) in walls:
                    inside = False
                row.append(target if inside and target not in closed else cell)
            out.append(tuple(row))
        return out

    def _move_table(self, agent: int) -> tuple[tuple[int, ...], ...]:
        lay = self.layout
        base = getattr(self, "_base_moves", None)
        if base is None:
            base = self._rows(set(lay.obstacles), range(lay.n_cells))
        if not self.block_other_goals:
            return tuple(base)
        own = lay.goals[agent]
        extra = {g for j, g in enumerate(lay.goals) if j != agent and g != own} - lay.obstacles
        # Only the rows of cells next to a closed goal differ from the obstacle-only table; the
        # others are shared between agents (same values, a fraction of the memory).
        touched = sorted({n for g in extra for n in _neighbours(g, lay.height, lay.width)})
        table = list(base)
        closed = set(lay.obstacles) | extra
        for cell, row in zip(touched, self._rows(closed, touched), strict=True):
            table[cell] = row
        return tuple(table)

    @property
    def positions(self) -> tuple[int, ...]:
        """Current cell of every agent."""
        if self._cells is not None:
            return tuple(self._cells[s] for s in self._pos)
        return tuple(self._pos)

    def cell_of(self, state: int) -> int:
        """The cell of local state ``state`` (the same number unless ``free_states``)."""
        return state if self._cells is None else self._cells[state]

    @property
    def finished(self) -> list[bool]:
        return list(self._finished)

    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        self._pos = list(self._starts)
        self._finished = [False] * self.n_agents
        self._collisions = 0
        return tuple(self._pos)

    def trial_info(self) -> dict[str, float]:
        """``{"collisions": steps of this trial at which agents collided}``."""
        return {"collisions": self._collisions}

    def step(self, actions: Sequence[int]) -> StepResult:
        n = self.n_agents
        if len(actions) != n:
            raise ValueError(f"expected {n} actions, got {len(actions)}")
        pos = self._pos
        fin = self._finished
        moves = self._moves
        prop = pos[:]
        for i in range(n):
            if not fin[i]:
                a = actions[i]
                if not 0 <= a < 5:
                    raise ValueError(f"action of agent {i} must be in range(5), got {a}")
                prop[i] = moves[i][pos[i]][a]
        hit = self._resolve(pos, prop) if n > 1 else None
        if hit is not None:
            self._collisions += 1
        rewards = [0.0] * n
        arrived = [False] * n
        goals = self._goals
        for i in range(n):
            if fin[i]:
                continue
            if prop[i] == goals[i]:
                rewards[i] = self.goal_reward
                arrived[i] = fin[i] = True
            elif hit is not None and hit[i]:
                rewards[i] = self.collision_reward
            else:
                rewards[i] = self.step_reward
        self._pos = prop
        return tuple(prop), rewards, arrived

    def _step_rules(self, actions: Sequence[int]) -> StepResult:
        """:meth:`step` under any rules (the default rules take the faster :meth:`step`)."""
        n = self.n_agents
        if len(actions) != n:
            raise ValueError(f"expected {n} actions, got {len(actions)}")
        pos = self._pos
        fin = self._finished
        moves = self._moves
        goals = self._goals
        shared = self.shared_goal
        n_act = self._n_act
        prop = pos[:]
        bumped = [False] * n
        waiting = [shared and not fin[i] and pos[i] == goals[i] for i in range(n)]
        for i in range(n):
            if not fin[i]:
                a = actions[i]
                if not 0 <= a < n_act:
                    raise ValueError(f"action of agent {i} must be in range({n_act}), got {a}")
                if waiting[i]:
                    continue
                prop[i] = moves[i][pos[i]][a]
                bumped[i] = prop[i] == pos[i] and a != 4
        hit = self._resolve_rules(pos, prop, bumped) if n > 1 else None
        if hit is not None:
            self._collisions += 1
        rewards = [0.0] * n
        arrived = [False] * n
        home = shared and all(prop[i] == goals[i] for i in range(n))
        for i in range(n):
            if fin[i]:
                continue
            if home or (not shared and prop[i] == goals[i]):
                rewards[i] = self.goal_reward
                arrived[i] = fin[i] = True
            elif hit is not None and hit[i]:
                rewards[i] = self.collision_reward
            elif waiting[i]:
                rewards[i] = self.wait_reward
            elif bumped[i]:
                rewards[i] = self.bump_reward
            else:
                rewards[i] = self.step_reward
        self._pos = prop
        return tuple(prop), rewards, arrived

    def _resolve_rules(
        self, pos: list[int], prop: list[int], bumped: list[bool]
    ) -> list[bool] | None:
        """Put colliding agents back under this world's rules; return who collided.

        Several agents may stand on a goal they share. With ``collision="revert"`` every agent
        involved in any round is hit; with ``"stay"`` only those of the first round are, and
        agents blocked by them afterwards count as bumped.
        """
        n = len(pos)
        goals = self._goals
        shared_cells = self._shared_cells
        swaps = self.swaps
        where: dict[int, list[int]] = {}
        for i, c in enumerate(pos):
            where.setdefault(c, []).append(i)
        hit = [False] * n
        first = True
        any_hit = False
        while True:
            bad: set[int] = set()
            groups: dict[int, list[int]] = {}
            for i, c in enumerate(prop):
                groups.setdefault(c, []).append(i)
            for c, members in groups.items():
                if len(members) > 1 and not (
                    c in shared_cells and all(goals[i] == c for i in members)
                ):
                    bad.update(members)
            if not swaps:
                for i in range(n):
                    if prop[i] != pos[i]:
                        for k in where.get(prop[i], ()):
                            if k != i and prop[k] == pos[i]:
                                bad.add(i)
                                bad.add(k)
            if not bad:
                return hit if any_hit else None
            for i in bad:
                if first or self.collision == "revert":
                    hit[i] = True
                    any_hit = True
                elif prop[i] != pos[i]:
                    bumped[i] = True
                prop[i] = pos[i]
            first = False

    @staticmethod
    def _resolve(pos: list[int], prop: list[int]) -> list[bool] | None:
        """Put colliding agents back until no collision is left; return who collided."""
        n = len(pos)
        if n == 2:  # the common case, without building dictionaries
            if prop[0] != prop[1] and not (prop[0] == pos[1] and prop[1] == pos[0]):
                return None
        elif len(set(prop)) == n and not any(
            prop[i] != pos[i] and prop[i] in pos and prop[pos.index(prop[i])] == pos[i]
            for i in range(n)
        ):
            return None
        where = {c: i for i, c in enumerate(pos)}
        hit = [False] * n
        while True:
            bad: set[int] = set()
            first: dict[int, int] = {}
            for i, c in enumerate(prop):
                j = first.setdefault(c, i)
                if j != i:
                    bad.add(i)
                    bad.add(j)
            for i in range(n):
                if prop[i] != pos[i]:
                    k = where.get(prop[i])
                    if k is not None and k != i and prop[k] == pos[i]:
                        bad.add(i)
                        bad.add(k)
            if not bad:
                return hit
            for i in bad:
                hit[i] = True
                prop[i] = pos[i]

    def render(self) -> str:
        """ASCII picture of the current positions."""
        return self.layout.render(self.positions)
