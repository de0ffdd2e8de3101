"""Multi-agent grid worlds built from ASCII layouts."""

from __future__ import annotations

import textwrap
from collections.abc import Iterable, Sequence

import attrs
import numpy as np

from asf.envs.base import MultiAgentEnv, StepResult

__all__ = ["ACTIONS", "MAX_CELLS", "MAX_SIDE", "GridWorld", "Layout"]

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


def _labels(height: int, width: int, closed: frozenset[int] | set[int]) -> list[int]:
    """Connected components of the open cells (4-neighbourhood); -1 for closed cells."""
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
                if ok and label[nb] == -1 and nb not in closed:
                    label[nb] = current
                    stack.append(nb)
        current += 1
    return label


def _neighbours(cell: int, height: int, width: int) -> list[int]:
    r, c = divmod(cell, width)
    out = []
    for dr, dc in _DELTAS[:4]:
        rr, cc = r + dr, c + dc
        if 0 <= rr < height and 0 <= cc < width:
            out.append(rr * width + cc)
    return out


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
        Goal cell of agent ``i``.
    """

    height: int
    width: int
    obstacles: frozenset[int]
    starts: tuple[int, ...]
    goals: tuple[int, ...]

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

    def unreachable(self, block_other_goals: bool = False) -> list[int]:
        """Agents whose goal cannot be reached from their start, in index order.

        Moves go to the four neighbouring cells inside the grid, never onto an obstacle and,
        with ``block_other_goals``, never onto another agent's goal (the :class:`GridWorld`
        rule of that name). Other agents are not in the way: they move.
        """
        h, w = self.height, self.width
        base = set(self.obstacles)
        if block_other_goals:
            base |= set(self.goals)
        label = _labels(h, w, base)
        out = []
        for i, (start, goal) in enumerate(zip(self.starts, self.goals, strict=True)):
            start_nbs = _neighbours(start, h, w)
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
                if from_start & {label[c] for c in _neighbours(goal, h, w)}:
                    continue
            out.append(i)
        return out

    def _check_reachable(self, block_other_goals: bool) -> None:
        bad = self.unreachable(block_other_goals)
        if not bad:
            return
        i = bad[0]
        walls = "obstacles and the grid's edges"
        if block_other_goals:
            walls = (
                "obstacles, the grid's edges and the other agents' goals "
                "(closed to it with block_other_goals=True)"
            )
        raise ValueError(
            f"agent {i} cannot reach its goal '{_GOALS[i] if i < len(_GOALS) else i}' at "
            f"{_at(*self.coords(self.goals[i]))} from its start at "
            f"{_at(*self.coords(self.starts[i]))}: {walls} are in the way"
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
    * a move off the grid, onto an obstacle, or onto another agent's goal leaves the agent where it
      is (an ordinary step);
    * agents that would end in one cell, or would swap cells, *collide*: all of them are put back
      where they were. This is repeated until no collision is left, so chains (``0`` moves into
      ``1``'s cell while ``1`` is put back) resolve too. Every agent involved in a collision, a
      standing one included, receives ``collision_reward``;
    * rewards: ``step_reward`` (−1) for an ordinary step, staying included, ``collision_reward``
      (−2) for a collision, ``goal_reward`` (+10) for the step that reaches the agent's own goal;
    * an agent on its goal is finished: its actions are ignored, it receives nothing more, and it
      still occupies its cell (which others cannot enter anyway, as it is its goal).

    A trial ends when every agent has finished; the runner truncates it at a step cap.
    The local state of agent ``i`` is its cell; the joint state is the tuple of all agents' cells.

    Parameters
    ----------
    layout : str or Layout
        ASCII layout (see :meth:`Layout.parse`).
    step_reward, collision_reward, goal_reward : float
        Rewards, defaults −1, −2, +10.
    block_other_goals : bool, default True
        Whether another agent's goal cell is closed to an agent.

    Raises
    ------
    ValueError
        For a bad layout (:meth:`Layout.parse`), a grid beyond :data:`MAX_CELLS` or
        :data:`MAX_SIDE`, or an agent that cannot reach its goal under these rules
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
        step_reward: float = -1.0,
        collision_reward: float = -2.0,
        goal_reward: float = 10.0,
        block_other_goals: bool = True,
    ) -> None:
        self.layout = layout if isinstance(layout, Layout) else Layout._parse(layout)
        # The goals must be reachable under this world's rules (other goals closed or not).
        self.layout._check_reachable(bool(block_other_goals))
        for name, value in (
            ("step_reward", step_reward),
            ("collision_reward", collision_reward),
            ("goal_reward", goal_reward),
        ):
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float, np.integer, np.floating))
                or not np.isfinite(value)
            ):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        self.step_reward = float(step_reward)
        self.collision_reward = float(collision_reward)
        self.goal_reward = float(goal_reward)
        self.block_other_goals = bool(block_other_goals)
        lay = self.layout
        self.n_agents = lay.n_agents
        self.n_actions = (len(ACTIONS),) * self.n_agents
        self.state_sizes = (lay.n_cells,) * self.n_agents
        self._base_moves = self._rows(set(lay.obstacles), range(lay.n_cells))
        self._moves = tuple(self._move_table(i) for i in range(self.n_agents))
        del self._base_moves
        self._pos: list[int] = list(lay.starts)
        self._finished: list[bool] = [False] * self.n_agents
        self._collisions = 0

    def _rows(self, closed: set[int], cells: Iterable[int]) -> list[tuple[int, ...]]:
        """Move rows of ``cells``: the cell each action leads to, ``closed`` cells refused."""
        lay = self.layout
        out = []
        for cell in cells:
            r, c = lay.coords(cell)
            row = []
            for dr, dc in _DELTAS:
                rr, cc = r + dr, c + dc
                target = rr * lay.width + cc
                inside = 0 <= rr < lay.height and 0 <= cc < lay.width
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
        extra = {g for j, g in enumerate(lay.goals) if j != agent} - lay.obstacles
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
        return tuple(self._pos)

    @property
    def finished(self) -> list[bool]:
        return list(self._finished)

    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        self._pos = list(self.layout.starts)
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
        goals = self.layout.goals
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
        return self.layout.render(self._pos)
