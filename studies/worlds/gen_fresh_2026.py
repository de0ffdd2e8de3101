# ruff: noqa  (kept as it ran: it drew fresh-tuning/ and fresh-heldout/; see make_never_meet.py)
"""Fresh never-meet worlds 5x5..13x13: a full wall splits the grid; each agent has start and goal
on its own side; random obstacles keep start->goal connected. Split decided here, before any
result: world i goes to tuning if i % 2 == 0 else held-out."""

import random
from collections import deque
from asf.envs import GridWorld


def connected(g, s, t):
    H, W = len(g), len(g[0])
    q = deque([s])
    seen = {s}
    while q:
        r, c = q.popleft()
        if (r, c) == t:
            return True
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            rr, cc = r + dr, c + dc
            if 0 <= rr < H and 0 <= cc < W and g[rr][cc] != "#" and (rr, cc) not in seen:
                seen.add((rr, cc))
                q.append((rr, cc))
    return False


def make(rng):
    while True:
        H = rng.randint(5, 13)
        W = rng.randint(5, 13)
        vertical = rng.random() < 0.5
        n = W if vertical else H
        k = rng.randint(2, n - 3)  # wall index; both sides >= 2 lines
        g = [["."] * W for _ in range(H)]
        for i in range(H if vertical else W):
            if vertical:
                g[i][k] = "#"
            else:
                g[k][i] = "#"
        side = lambda r, c: (c < k) if vertical else (r < k)
        cells = [
            [(r, c) for r in range(H) for c in range(W) if g[r][c] == "." and side(r, c) == s]
            for s in (True, False)
        ]
        dens = rng.uniform(0.0, 0.15)
        for r in range(H):
            for c in range(W):
                if g[r][c] == "." and rng.random() < dens:
                    g[r][c] = "#"
        ok = True
        marks = []
        for s, (st, gl) in zip((True, False), (("0", "a"), ("1", "b"))):
            free = [x for x in cells[not s and 1 or 0] if g[x[0]][x[1]] == "."]
            if len(free) < 2:
                ok = False
                break
            a, b = rng.sample(free, 2)
            if not connected(g, a, b):
                ok = False
                break
            marks.append((a, st))
            marks.append((b, gl))
        if not ok:
            continue
        for (r, c), ch in marks:
            g[r][c] = ch
        text = "\n".join("".join(row) for row in g) + "\n"
        GridWorld(text)  # parses
        return text, H, W


if __name__ == "__main__":
    rng = random.Random(20260516)
    for i in range(40):
        text, H, W = make(rng)
        d = "fresh-tuning" if i % 2 == 0 else "fresh-heldout"
        open(f"/tmp/moon/{d}/f{i:02d}-{H}x{W}.txt", "w").write(text)
