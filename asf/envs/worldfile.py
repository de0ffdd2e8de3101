"""World files: grid worlds in TOML, beyond one character per cell.

A world file says what an ASCII layout cannot: starts on other agents' goals, goals shared by
several agents, thin walls between cells, and the rules of the world::

    name = "swap-corridor"                 # optional
    description = "each starts on the other's goal"   # optional
    preset = "cq"                          # optional: a rule preset (asf.envs.RULE_PRESETS)
    grid = [                               # '.' free, '#' obstacle; or one multi-line string
        "....",
        ".##.",
    ]
    walls = [[[0, 1], [0, 2]]]             # optional: thin walls, pairs of adjacent cells

    [[agents]]                             # one table per agent, in index order
    start = [0, 0]                         # [row, column], counted from 0
    goal = [0, 3]

    [[agents]]
    start = [0, 3]
    goal = [0, 0]

    [rules]                                # optional: GridWorld options (override the preset)
    collision_reward = -5.0

Every problem is a :class:`WorldFileError` (a ``ValueError``) whose one-line message names the
field (``agents[1].goal``, ``rules.stay``) or the grid's row and column.

Examples
--------
>>> wf = parse_world_file('''
... grid = ["...", "..."]
... [[agents]]
... start = [0, 0]
... goal = [0, 2]
... [[agents]]
... start = [0, 2]
... goal = [0, 0]
... ''')
>>> env = wf.make_env()
>>> env.reset(), env.layout.goals
((0, 2), (2, 0))
>>> parse_world_file(to_world_file(wf.layout)).layout == wf.layout
True
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any

import attrs

from asf._files import read_text_capped
from asf._toml import TomlError, loads
from asf.envs.gridworld import (
    _DEFAULT_RULES,
    COLLISION_RULES,
    RULE_PRESETS,
    GridWorld,
    Layout,
    _check_extent,
    parse_rules,
)

__all__ = [
    "MAX_WORLD_FILE_BYTES",
    "WorldFile",
    "WorldFileError",
    "parse_world_file",
    "read_world_file",
    "to_world_file",
]

#: Largest world file read (4 MiB).
MAX_WORLD_FILE_BYTES = 4 * 1024 * 1024

_TOP_KEYS = ("name", "description", "preset", "grid", "walls", "agents", "rules")
_AGENT_KEYS = ("start", "goal")
_BOOL_RULES = ("stay", "swaps", "shared_goal", "block_other_goals", "free_states")
_REWARD_RULES = (
    "step_reward",
    "bump_reward",
    "collision_reward",
    "goal_reward",
    "wait_reward",
)


class WorldFileError(ValueError):
    """A world file is not valid; the one-line message names the field or the grid's cell."""


def _type(value: object) -> str:
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "an array",
        dict: "a table",
    }.get(type(value), type(value).__name__)


@attrs.frozen
class WorldFile:
    """A parsed, validated world file.

    Attributes
    ----------
    layout : Layout
        The grid, starts, goals and thin walls.
    rules : dict
        Keyword arguments of :class:`~asf.envs.GridWorld` (the preset's, then the
        ``[rules]`` table's); empty for the default rules.
    name : str
        The world's name, as given (empty if not).
    description : str
        As given (empty if not).
    preset : str or None
        The rule preset named by the file.
    """

    layout: Layout
    rules: dict[str, Any] = attrs.field(factory=dict)
    name: str = ""
    description: str = ""
    preset: str | None = None

    def make_env(self, rules: str | None = None, **overrides: Any) -> GridWorld:
        """The :class:`~asf.envs.GridWorld` of this file.

        ``rules`` (:func:`~asf.envs.parse_rules`) that start with a preset of
        :data:`~asf.envs.RULE_PRESETS` replace the file's own rules (then its overrides
        apply); ``KEY=VALUE`` overrides alone change those options of the file's rules.
        ``overrides`` (keyword options of :class:`~asf.envs.GridWorld`) replace single options.
        """
        if rules is not None:
            parsed = parse_rules(rules)
            if rules.partition(",")[0].strip() in RULE_PRESETS:
                return GridWorld(self.layout, rules=rules, **overrides)
            return GridWorld(self.layout, **{**self.rules, **parsed, **overrides})
        return GridWorld(self.layout, **{**self.rules, **overrides})


def _cell(value: object, field: str, h: int, w: int) -> int:
    if (
        not isinstance(value, list)
        or len(value) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    ):
        shown = value if not isinstance(value, str) else repr(value)
        raise WorldFileError(f"{field}: expected a cell [row, column] of two integers, got {shown}")
    r, c = value
    if not (0 <= r < h and 0 <= c < w):
        raise WorldFileError(
            f"{field}: cell [{r}, {c}] is outside the {h} x {w} grid "
            f"(rows 0-{h - 1}, columns 0-{w - 1}, counted from 0)"
        )
    return int(r * w + c)


def _rows(grid: object) -> list[str]:
    if isinstance(grid, str):
        text = grid.replace("\r\n", "\n").replace("\r", "\n")
        rows = [ln.strip() for ln in text.strip("\n").split("\n")]
        if not any(rows):
            raise WorldFileError("grid: empty; give at least one row of cells")
        return rows
    if isinstance(grid, list):
        if not grid:
            raise WorldFileError("grid: empty; give at least one row of cells")
        for r, row in enumerate(grid):
            if not isinstance(row, str):
                raise WorldFileError(f"grid[{r}]: expected a string of cells, got {_type(row)}")
        if not any(grid):
            raise WorldFileError("grid: empty; give at least one row of cells")
        return list(grid)
    raise WorldFileError(
        f"grid: expected an array of strings or one multi-line string, got {_type(grid)}"
    )


def _rules(doc: Mapping[str, Any]) -> tuple[str | None, dict[str, Any]]:
    preset = doc.get("preset")
    rules: dict[str, Any] = {}
    if preset is not None:
        if not isinstance(preset, str):
            raise WorldFileError(f"preset: expected a string, got {_type(preset)}")
        if preset not in RULE_PRESETS:
            raise WorldFileError(
                f"preset: unknown rule preset {preset!r}; "
                f"allowed: {', '.join(sorted(RULE_PRESETS))}"
            )
        rules.update(RULE_PRESETS[preset])
    table = doc.get("rules", {})
    if not isinstance(table, dict):
        raise WorldFileError(f"rules: expected a table, got {_type(table)}")
    for key, value in table.items():
        field = f"rules.{key}"
        if key not in _DEFAULT_RULES:
            raise WorldFileError(
                f"{field}: unknown rule; allowed: {', '.join(sorted(_DEFAULT_RULES))}"
            )
        if key in _BOOL_RULES:
            if not isinstance(value, bool):
                raise WorldFileError(f"{field}: expected true or false, got {_type(value)}")
        elif key in _REWARD_RULES:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise WorldFileError(f"{field}: expected a number, got {_type(value)}")
            if not math.isfinite(value):
                raise WorldFileError(f"{field}: expected a finite number, got {value}")
            value = float(value)
        elif key == "collision":
            allowed = COLLISION_RULES
            if value not in allowed:
                raise WorldFileError(
                    f"{field}: expected one of {', '.join(map(repr, allowed))}, got {value!r}"
                )
        rules[key] = value
    return preset, rules


def parse_world_file(text: str, *, source: str | None = None) -> WorldFile:
    """Parse and validate the text of a world file.

    Parameters
    ----------
    text : str
        The TOML document.
    source : str, optional
        Where it came from (a path): messages start with it.

    Raises
    ------
    WorldFileError
        Naming the field, or the grid's row and column (counted from 0), that is wrong: invalid
        TOML, unknown keys, wrong types, an empty, ragged or too large grid, unknown grid
        characters, cells outside the grid, starts or goals on obstacles, two agents on one
        start, an agent starting on its own goal, thin walls between cells that are not
        adjacent, unknown rules or presets, and goals that an agent cannot reach (a
        breadth-first search around obstacles, walls and, with ``block_other_goals``, other
        agents' goals).
    """
    if source is None:
        return _parse(text)
    try:
        return _parse(text)
    except WorldFileError as exc:
        raise WorldFileError(f"{source}: {exc}") from None


def _parse(text: str) -> WorldFile:
    try:
        doc = loads(text)
    except TomlError as exc:
        raise WorldFileError(" ".join(str(exc).split())) from None
    unknown = sorted(set(doc) - set(_TOP_KEYS))
    if unknown:
        raise WorldFileError(f"{unknown[0]}: unknown field; allowed: {', '.join(_TOP_KEYS)}")
    for key in ("name", "description"):
        if key in doc and not isinstance(doc[key], str):
            raise WorldFileError(f"{key}: expected a string, got {_type(doc[key])}")
    if "grid" not in doc:
        raise WorldFileError("grid: missing; give the rows of cells ('.' free, '#' obstacle)")
    rows = _rows(doc["grid"])
    h, w = len(rows), len(rows[0])
    try:
        _check_extent(h, max(len(r) for r in rows))
    except ValueError as exc:
        raise WorldFileError(f"grid: {exc}") from None
    obstacles = set()
    for r, row in enumerate(rows):
        if len(row) != w:
            raise WorldFileError(
                f"grid row {r}: {len(row)} cells, but row 0 has {w} (rows must be equally long)"
            )
        for c, ch in enumerate(row):
            if ch == "#":
                obstacles.add(r * w + c)
            elif ch != ".":
                raise WorldFileError(
                    f"grid row {r}, column {c}: unknown character {ch!r}; allowed: '.' free, "
                    "'#' obstacle (starts and goals go in [[agents]])"
                )
    agents = doc.get("agents")
    if agents is None:
        raise WorldFileError("agents: missing; give one [[agents]] table per agent")
    if not isinstance(agents, list) or not all(isinstance(a, dict) for a in agents):
        raise WorldFileError(f"agents: expected an array of tables [[agents]], got {_type(agents)}")
    if not agents:
        raise WorldFileError("agents: empty; give at least one [[agents]] table")
    starts: list[int] = []
    goals: list[int] = []
    for i, agent in enumerate(agents):
        extra = sorted(set(agent) - set(_AGENT_KEYS))
        if extra:
            raise WorldFileError(f"agents[{i}].{extra[0]}: unknown field; allowed: start, goal")
        for key, out in (("start", starts), ("goal", goals)):
            field = f"agents[{i}].{key}"
            if key not in agent:
                raise WorldFileError(f"{field}: missing; give a cell [row, column]")
            cell = _cell(agent[key], field, h, w)
            if cell in obstacles:
                r, c = divmod(cell, w)
                raise WorldFileError(f"{field}: cell [{r}, {c}] is an obstacle ('#' in the grid)")
            out.append(cell)
        if starts[i] in starts[:i]:
            j = starts.index(starts[i])
            r, c = divmod(starts[i], w)
            raise WorldFileError(
                f"agents[{i}].start: cell [{r}, {c}] is agent {j}'s start too; starts must differ"
            )
        if starts[i] == goals[i]:
            r, c = divmod(starts[i], w)
            raise WorldFileError(
                f"agents[{i}].goal: cell [{r}, {c}] is its own start; an agent must start off "
                "its goal"
            )
    walls_doc = doc.get("walls", [])
    if not isinstance(walls_doc, list):
        raise WorldFileError(f"walls: expected an array of cell pairs, got {_type(walls_doc)}")
    walls: set[tuple[int, int]] = set()
    for k, wall in enumerate(walls_doc):
        field = f"walls[{k}]"
        if not isinstance(wall, list) or len(wall) != 2:
            raise WorldFileError(
                f"{field}: expected a pair of cells [[row, column], [row, column]], got "
                f"{_type(wall) if not isinstance(wall, list) else f'{len(wall)} items'}"
            )
        a = _cell(wall[0], f"{field}[0]", h, w)
        b = _cell(wall[1], f"{field}[1]", h, w)
        (ra, ca), (rb, cb) = divmod(a, w), divmod(b, w)
        if abs(ra - rb) + abs(ca - cb) != 1:
            raise WorldFileError(
                f"{field}: cells [{ra}, {ca}] and [{rb}, {cb}] are not adjacent; a thin wall "
                "runs between two cells that share a side"
            )
        pair = (min(a, b), max(a, b))
        if pair in walls:
            raise WorldFileError(f"{field}: the wall between [{ra}, {ca}] and [{rb}, {cb}] twice")
        walls.add(pair)
    preset, rules = _rules(doc)
    layout = Layout(
        height=h,
        width=w,
        obstacles=frozenset(obstacles),
        starts=tuple(starts),
        goals=tuple(goals),
        walls=frozenset(walls),
    )
    block = bool(rules.get("block_other_goals", _DEFAULT_RULES["block_other_goals"]))
    bad = layout.unreachable(block)
    if bad:
        i = bad[0]
        (rs, cs), (rg, cg) = layout.coords(layout.starts[i]), layout.coords(layout.goals[i])
        what = "obstacles, thin walls and the grid's edges"
        if block:
            what += " and the other agents' goals (rules.block_other_goals)"
        raise WorldFileError(
            f"agents[{i}].goal: cell [{rg}, {cg}] cannot be reached from its start "
            f"[{rs}, {cs}]; {what} are in the way"
        )
    wf = WorldFile(
        layout=layout,
        rules=rules,
        name=str(doc.get("name", "")),
        description=str(doc.get("description", "")),
        preset=preset,
    )
    try:
        wf.make_env()
    except ValueError as exc:  # anything the rules refuse that is not checked above
        raise WorldFileError(" ".join(str(exc).split())) from None
    return wf


def read_world_file(path: str | os.PathLike[str]) -> WorldFile:
    """Read and validate a world file (:func:`parse_world_file`).

    Raises
    ------
    WorldFileError
        If it cannot be read (missing, not a regular file, too large, not UTF-8) or is not
        valid; the message names the file.
    """
    try:
        text = read_text_capped(path, MAX_WORLD_FILE_BYTES, "world file")
    except FileNotFoundError:
        raise WorldFileError(f"{os.fspath(path)}: no such world file") from None
    except (OSError, ValueError) as exc:
        raise WorldFileError(f"{os.fspath(path)}: {' '.join(str(exc).split())}") from None
    return parse_world_file(text, source=os.fspath(path))


def _q(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return _q(v)
    if isinstance(v, float):
        return repr(v)
    return str(v)


def to_world_file(
    world: str | Layout | GridWorld,
    *,
    rules: Mapping[str, Any] | None = None,
    preset: str | None = None,
    name: str = "",
    description: str = "",
) -> str:
    """The world file of an ASCII layout, a :class:`Layout` or a :class:`GridWorld`.

    Parameters
    ----------
    world : str, Layout or GridWorld
        An ASCII layout (:meth:`Layout.parse`), a layout, or a world (whose rules are written
        unless ``rules`` is given).
    rules : mapping, optional
        Rule options to write in ``[rules]``; only those that differ from the defaults (or
        from ``preset``'s) are written.
    preset : str, optional
        A rule preset to name.
    name, description : str
        Written if not empty.

    Returns
    -------
    str
        A world file that :func:`parse_world_file` reads back to the same layout and rules.
    """
    if isinstance(world, GridWorld):
        layout = world.layout
        if rules is None:
            rules = world.rules()
    elif isinstance(world, Layout):
        layout = world
    else:
        layout = Layout.parse(world)
    base = dict(_DEFAULT_RULES)
    if preset is not None:
        if preset not in RULE_PRESETS:
            raise ValueError(f"unknown rule preset {preset!r}")
        base.update(RULE_PRESETS[preset])
    given = dict(rules or {})
    if given.get("bump_reward") is not None and given.get("bump_reward") == given.get(
        "step_reward", base["step_reward"]
    ):
        if base["bump_reward"] is None:
            given["bump_reward"] = None  # the default: the step reward
    lines = []
    if name:
        lines.append(f"name = {_q(name)}")
    if description:
        lines.append(f"description = {_q(description)}")
    if preset is not None:
        lines.append(f"preset = {_q(preset)}")
    w = layout.width
    grid = [
        "".join("#" if r * w + c in layout.obstacles else "." for c in range(w))
        for r in range(layout.height)
    ]
    lines.append("grid = [")
    lines.extend(f'    "{row}",' for row in grid)
    lines.append("]")
    if layout.walls:
        cells = [f"[[{a // w}, {a % w}], [{b // w}, {b % w}]]" for a, b in sorted(layout.walls)]
        lines.append("walls = [")
        lines.extend(f"    {c}," for c in cells)
        lines.append("]")
    for s, g in zip(layout.starts, layout.goals, strict=True):
        lines += ["", "[[agents]]", f"start = [{s // w}, {s % w}]", f"goal = [{g // w}, {g % w}]"]
    changed = {k: v for k, v in given.items() if k in base and v != base[k] and v is not None}
    if changed:
        lines += ["", "[rules]"]
        lines.extend(f"{k} = {_value(v)}" for k, v in changed.items())
    return "\n".join(lines) + "\n"
