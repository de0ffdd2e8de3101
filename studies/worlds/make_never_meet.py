"""Random worlds where two agents can never meet: a full wall splits the grid in two, each agent
has its start and goal on its own side, random obstacles keep start and goal connected.

::

    python studies/worlds/make_never_meet.py SEED COUNT OUT_DIR

writes ``OUT_DIR/n<seed>-<i>-<rows>x<cols>.txt`` (ASCII layouts), sides drawn from 5 to 13, all
randomness from ``numpy.random.default_rng(SEED)``. The same algorithm as
``gen_fresh_2026.py`` (which drew ``fresh-tuning/`` and ``fresh-heldout/`` with Python's own
``random.Random(20260516)``, kept as it ran); ``fresh-3/`` is ``SEED = 3, COUNT = 20``, drawn
after the ``plateau`` rule was frozen.
"""

from __future__ import annotations

import sys
from collections import deque
from pathlib import Path

import numpy as np

from asf.envs import GridWorld


def _connected(g: list[list[str]], s: tuple[int, int], t: tuple[int, int]) -> bool:
    rows, cols = len(g), len(g[0])
    todo, seen = deque([s]), {s}
    while todo:
        r, c = todo.popleft()
        if (r, c) == t:
            return True
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            rr, cc = r + dr, c + dc
            if 0 <= rr < rows and 0 <= cc < cols and g[rr][cc] != "#" and (rr, cc) not in seen:
                seen.add((rr, cc))
                todo.append((rr, cc))
    return False


def make(rng: np.random.Generator) -> tuple[str, int, int]:
    """One layout, its rows and columns."""
    while True:
        rows, cols = int(rng.integers(5, 14)), int(rng.integers(5, 14))
        vertical = bool(rng.random() < 0.5)
        n = cols if vertical else rows
        k = int(rng.integers(2, n - 2))  # the wall's line; at least two lines on each side
        g = [["."] * cols for _ in range(rows)]
        for i in range(rows if vertical else cols):
            if vertical:
                g[i][k] = "#"
            else:
                g[k][i] = "#"
        density = rng.uniform(0.0, 0.15)
        for r in range(rows):
            for c in range(cols):
                if g[r][c] == "." and rng.random() < density:
                    g[r][c] = "#"
        marks = []
        for first, (start, goal) in ((True, ("0", "a")), (False, ("1", "b"))):
            free = [
                (r, c)
                for r in range(rows)
                for c in range(cols)
                if g[r][c] == "." and ((c < k) if vertical else (r < k)) == first
            ]
            if len(free) < 2:
                break
            i, j = rng.choice(len(free), size=2, replace=False)
            a, b = free[int(i)], free[int(j)]
            if not _connected(g, a, b):
                break
            marks += [(a, start), (b, goal)]
        else:
            for (r, c), ch in marks:
                g[r][c] = ch
            text = "\n".join("".join(row) for row in g) + "\n"
            GridWorld(text)  # a valid layout
            return text, rows, cols


def main(argv: list[str]) -> None:
    seed, count, out = int(argv[0]), int(argv[1]), Path(argv[2])
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    for i in range(count):
        text, rows, cols = make(rng)
        (out / f"n{seed}-{i:02d}-{rows}x{cols}.txt").write_text(text, encoding="utf-8")


if __name__ == "__main__":
    main(sys.argv[1:])
