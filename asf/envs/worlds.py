"""Named worlds: the paper's three grid worlds, as reconstructed here, and further test worlds."""

from __future__ import annotations

from typing import Any

from asf.envs.gridworld import GridWorld
from asf.envs.worldfile import parse_world_file

__all__ = [
    "LARGE_WORLDS",
    "MANY_AGENT_WORLDS",
    "NO_CONFLICT_WORLDS",
    "PAPER_WORLDS",
    "PASSAGE_WORLDS",
    "PEER_WORLDS",
    "WORLDS",
    "WORLD_NAMES",
    "one_passage",
    "paper_world",
    "world",
]

#: The paper's Figure 2 worlds. **Reconstructions**: the figure itself is not available, so these
#: layouts were rebuilt from the text (sizes 5x5, 5x5 and 6x6; two agents; (b) and (c) with a
#: single-cell passage in a row of obstacles, (b) symmetric, (c) larger and asymmetric). Keep them
#: exactly as they are: results and tests refer to them.
PAPER_WORLDS: dict[str, str] = {
    "a": """
0...a
.....
.....
.....
1...b
""",
    "b": """
0...b
.....
##.##
.....
1...a
""",
    "c": """
0....b
......
##.###
......
......
1....a
""",
}

#: Test worlds where the agents can never meet: walls or separate corridors keep them apart, so
#: single-agent learning is exact and any expansion is a false alarm (docs/detector.md).
NO_CONFLICT_WORLDS: dict[str, str] = {
    "wall-5x5": """
0...a
.....
#####
.....
1...b
""",
    "corridors-3x10": """
0........a
##########
1........b
""",
    "corridors-5x12": """
0..........a
############
1..........b
############
2..........c
""",
    "rooms-7x7": """
0..#..1
...#...
...#...
...#...
...#...
...#...
a..#..b
""",
    "wall-6x8": """
0......a
########
1.......
........
........
.......b
""",
}

#: Test worlds where two agents cross a single-cell passage in opposite directions (a critical
#: shared resource, as in the paper's (b) and (c)): different sizes, passage positions, symmetric
#: and asymmetric starts. In ``passage-3agents-7x5`` a third agent, walled off below, never meets
#: the other two. In ``passage-4x6-near`` agent 0 starts next to the passage, so single-agent
#: learning mostly copes (a weak conflict).
PASSAGE_WORLDS: dict[str, str] = {
    "passage-7x7": """
0.....b
.......
.......
###.###
.......
.......
1.....a
""",
    "passage-5x7-edge": """
0.....b
.......
#.#####
.......
1.....a
""",
    "passage-6x5-low": """
0...b
.....
.....
###.#
.....
1...a
""",
    "passage-5x9": """
0.......b
.........
####.####
.........
1.......a
""",
    "passage-4x6-near": """
.0...b
##.###
......
1....a
""",
    "passage-3agents-7x5": """
0...b
.....
##.##
.....
1...a
#####
2...c
""",
}

#: Every named world (see :func:`world`): the paper's, then the test worlds above.


def one_passage(n: int) -> str:
    """An ``n`` x ``n`` layout with one passage in a wall across the middle row.

    Agent 0 starts top left for the bottom right, agent 1 bottom left for the top right, so they
    cross the passage in opposite directions; ``one_passage(5)`` is paper world (b) up to the
    goals' corners, ``one_passage(9)`` the 9x9 world of the region-limited study.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 5 or n % 2 == 0:
        raise ValueError(f"n must be an odd integer >= 5, got {n!r}")
    rows = [["."] * n for _ in range(n)]
    rows[n // 2] = ["#"] * n
    rows[n // 2][n // 2] = "."
    rows[0][0], rows[0][-1] = "0", "b"
    rows[-1][0], rows[-1][-1] = "1", "a"
    return "\n" + "\n".join("".join(r) for r in rows) + "\n"


#: Larger one-passage worlds (the window-scaling study, docs/strategies.md).
LARGE_WORLDS: dict[str, str] = {f"passage-{n}x{n}": one_passage(n) for n in (9, 11, 13)}

#: Worlds with 3 and 4 agents: ``distant-3`` is world (b) with a walled-off room for a third
#: agent that never meets the other two; ``passages-4`` two copies of (b) side by side, two
#: independent passages; ``crossing-4-10x10`` four agents crossing on a 10x10 grid.
MANY_AGENT_WORLDS: dict[str, str] = {
    "distant-3": """
0...b#2..
.....#...
##.###...
.....#...
1...a#..c
""",
    "passages-4": """
0...b#2...d
.....#.....
##.#####.##
.....#.....
1...a#3...c
""",
    "crossing-4-10x10": """
0........a
..........
..........
..........
1...##...b
c...##...2
..........
..........
..........
d........3
""",
}

#: Every named world: the paper's, the test worlds, the larger and the many-agent ones.
WORLDS: dict[str, str] = {
    **PAPER_WORLDS,
    **NO_CONFLICT_WORLDS,
    **PASSAGE_WORLDS,
    **LARGE_WORLDS,
    **MANY_AGENT_WORLDS,
}


#: The benchmark mazes of CQ-learning (De Hauwere, Vrancx & Nowé 2010-2011), as world files
#: (:mod:`asf.envs.worldfile`) with the peer's rules (preset ``cq``). ``isr`` and
#: ``tunnel2goal`` are those of ``../shared/peers/cq-learning.md``; all four were transcribed
#: from the public re-implementation GitHub ``tkujiraski/MARL``: ``ISR.py`` and
#: ``Tunnel2Goal.py`` at commit 5357992cd58da4df6715d5bd24d0323368d28608, ``CMU.py`` and
#: ``TunnelToGoal3.py`` at commit 883fa7a507e76477f3d081cf05e04f81e393a997 (their ``map``
#: arrays: obstacle cells and the blocked moves, which are thin walls where both cells are free;
#: every blocked move was checked to be blocked from both sides). Free cells: ISR 43,
#: Tunnel2Goal 25, CMU 133, Tunnel2Goal-3 55, as the modules' ``state`` counts say. Shortest
#: joint episodes (breadth-first search over joint positions from the starts, every step moving
#: all agents at once, until the step at which all are on their goals;
#: ``tests/envs/test_peer_worlds.py``): under the ``cq`` rules ISR 5, Tunnel2Goal 11, CMU 31,
#: Tunnel2Goal-3 12; with swaps forbidden ISR 6 (the figure the peer's notes give), Tunnel2Goal
#: 11, CMU 33. Under the ``cq`` rules ISR's 5 needs a swap: one agent bumps once, then they
#: swap cells in the bottom corridor.
PEER_WORLDS: dict[str, str] = {
    "isr": """\
name = "isr"
description = "ISR (CQ-learning, 10 x 9): each agent starts on the other's goal"
preset = "cq"
grid = [
    "#.#.#.#.#",
    ".........",
    "#.#####.#",
    "..#####..",
    "#.#####.#",
    "..#####..",
    "#.#.###.#",
    ".........",
    "##..#.#.#",
    "##..#####",
]

[[agents]]
start = [6, 3]
goal = [7, 0]

[[agents]]
start = [7, 0]
goal = [6, 3]
""",
    "tunnel2goal": """\
name = "tunnel2goal"
description = "Tunnel2Goal (CQ-learning, 5 x 5): one goal for both, in a tunnel open at column 4"
preset = "cq"
grid = [
    ".....",
    ".....",
    ".....",
    ".....",
    ".....",
]
walls = [
    [[1, 0], [2, 0]],
    [[1, 1], [2, 1]],
    [[1, 2], [2, 2]],
    [[1, 3], [2, 3]],
    [[2, 0], [3, 0]],
    [[2, 1], [3, 1]],
    [[2, 2], [3, 2]],
    [[2, 3], [3, 3]],
]

[[agents]]
start = [0, 0]
goal = [2, 0]

[[agents]]
start = [4, 0]
goal = [2, 0]
""",
    "cmu": """\
name = "cmu"
description = "CMU (CQ-learning, 7 x 34): each agent starts on the other's goal"
preset = "cq"
grid = [
    "###.#.#.#.#.#.######.#.#.#.#.#.#.#",
    "#.................................",
    "#####.#.#.#.#.#.##.#.#.#.#.#.#.#.#",
    "####..#########.##.#########.#####",
    "#.#.#.#.#.#.#.#....#.#.#.#.#.#.#.#",
    "..................................",
    "#.#.#.#.#.#.#.#.##.#.#.#.#.#.#.#.#",
]

[[agents]]
start = [6, 32]
goal = [6, 3]

[[agents]]
start = [6, 3]
goal = [6, 32]
""",
    "tunnel2goal-3": """\
name = "tunnel2goal-3"
description = "Tunnel2Goal-3 (CQ-learning, 5 x 11): one goal for three agents"
preset = "cq"
grid = [
    "...........",
    "...........",
    "...........",
    "...........",
    "...........",
]
walls = [
    [[1, 0], [2, 0]],
    [[1, 1], [2, 1]],
    [[1, 2], [2, 2]],
    [[1, 3], [2, 3]],
    [[2, 0], [3, 0]],
    [[2, 1], [3, 1]],
    [[2, 2], [3, 2]],
    [[2, 3], [3, 3]],
]

[[agents]]
start = [0, 0]
goal = [2, 0]

[[agents]]
start = [4, 0]
goal = [2, 0]

[[agents]]
start = [2, 10]
goal = [2, 0]
""",
}

#: Every world name :func:`world` knows: :data:`WORLDS` and :data:`PEER_WORLDS`.
WORLD_NAMES: tuple[str, ...] = (*WORLDS, *PEER_WORLDS)


def paper_world(name: str, **kwargs: float | bool) -> GridWorld:
    """One of the paper's three worlds, ``"a"``, ``"b"`` or ``"c"`` (reconstructions, see below).

    ======  ===========================  ======================
    name    world                        Q-table own -> full
    ======  ===========================  ======================
    ``a``   5x5, no conflict             125 -> 3125
    ``b``   5x5, symmetric passage       125 -> 3125
    ``c``   6x6, asymmetric passage      180 -> 6480
    ======  ===========================  ======================

    The layouts are reconstructions from the paper's text; its Figure 2 is not available.
    Keyword arguments go to :class:`~asf.envs.GridWorld`.

    Examples
    --------
    >>> env = paper_world("b")
    >>> print(env.layout.render())
    0...b
    .....
    ##.##
    .....
    1...a
    """
    if name not in PAPER_WORLDS:
        raise ValueError(
            f"unknown paper world {name!r}; allowed: {', '.join(sorted(PAPER_WORLDS))}"
        )
    return GridWorld(PAPER_WORLDS[name], **kwargs)  # type: ignore[arg-type]


def world(name: str, **kwargs: Any) -> GridWorld:
    """A named world from :data:`WORLDS`: the paper's ``a``, ``b``, ``c`` and the test worlds,
    or from :data:`PEER_WORLDS` (with the ``cq`` rules).

    The test worlds are those of ``NO_CONFLICT_WORLDS`` (agents can never meet: ``wall-5x5``,
    ``corridors-3x10``, ``corridors-5x12`` with three agents, ``rooms-7x7``, ``wall-6x8``) and of
    ``PASSAGE_WORLDS`` (a single-cell passage crossed in opposite directions: ``passage-7x7``,
    ``passage-5x7-edge``, ``passage-6x5-low``, ``passage-5x9``, ``passage-4x6-near``,
    ``passage-3agents-7x5``); docs/detector.md measures the detector on them. Keyword arguments
    go to :class:`~asf.envs.GridWorld`.

    Examples
    --------
    >>> env = world("corridors-3x10")
    >>> env.n_agents, env.state_sizes
    (2, (30, 30))
    """
    if name in PEER_WORLDS:
        return parse_world_file(PEER_WORLDS[name]).make_env(**kwargs)
    kwargs = {k: v for k, v in kwargs.items() if not (k == "rules" and v is None)}
    if name not in WORLDS:
        raise ValueError(f"unknown world {name!r}; allowed: {', '.join(sorted(WORLD_NAMES))}")
    return GridWorld(WORLDS[name], **kwargs)
