"""A minimal numba multi-agent Q(λ) on a grid world: the speed baseline of asf's compiled engine.

This is :mod:`minimal_qlambda` (the hand-written pure-Python baseline) written as a plain numba
loop: the same algorithm, the same parameters and, for the same seed, *exactly* the same
trajectories (``python benchmarks/minimal_numba.py --check`` asserts that the results equal
``run_minimal``'s). The whole-trial loop -- environment step, collisions, ε-greedy selection with
random tie-breaking, Watkins's Q(λ) with replacing traces, the paper's literal ΔQ detector
(eqs. 3.4-3.6) and the one-leap expansion (rows copied from their parent, eq. 3.3) -- runs in one
``@numba.njit(cache=True)`` kernel on numpy arrays:

* Q-tables are dense ``float64`` arrays of shape ``(keys, 5)``, the agents' tables stacked in
  one array (agent i's rows from ``offset[i]`` on); an expansion allocates the new, larger array
  inside the kernel, fills agent i's new rows from their parents and copies the other agents' rows
  along (a few hundred rows: the only work the Python loop does not do; a ``numba.typed.List`` of
  per-agent arrays avoids that copy but made every step about 30 % slower);
* an agent's traces are three arrays (key, action, e) in insertion order, which reproduces the
  Python dict's order semantics: a visited key already traced keeps its position (its action and
  e are replaced), a new key goes to the end, and dropped entries are compacted out keeping the
  others' order. The visited key is looked up by a linear scan fused into the update pass (which
  visits every entry anyway), not by hashing; the float sum of |ΔQ| is taken in the same order;
* the detector's window and mean queues are ring buffers; ``sum(window)`` is summed as CPython's
  ``sum`` does (plain left-to-right before Python 3.12, Neumaier-compensated from 3.12 on);
* the uniforms come from ``numpy.random.default_rng(seed)`` in blocks of 4096, as in
  ``run_minimal``: the kernel consumes a buffer and, when fewer than ``2 * n_agents`` uniforms
  (the most one environment step can use) are left at a step boundary, returns to Python, which
  appends the next block to the unused tail and calls the kernel again; all state (position,
  traces, detector, tables) lives in arrays, so the run resumes exactly where it stopped. The
  stream is the same because consecutive ``Generator.random(k)`` calls give the same numbers as
  one larger call.

What it does (the same work as ``run_minimal``, all inside the timed call): parsing the layout
(with ``minimal_qlambda.parse_layout``), building the move tables and the key strides, allocating
the tables, the learning loop, the result lists. What it does not do: no validation beyond the
method name, no classes, no statistics objects, no detector for ``single`` and ``full`` and none
after the expansion (as in ``run_minimal``), no precomputed random numbers beyond the current
block. Compilation is not part of a run: call :func:`warm_up` (or any run) first; with
``cache=True`` numba stores the machine code in ``__pycache__`` (or ``NUMBA_CACHE_DIR``).

Run::

    python benchmarks/minimal_numba.py --check     # identity with run_minimal, then speeds
    python benchmarks/minimal_numba.py --check --worlds b --seeds 3 --repeats 7
"""

from __future__ import annotations

import argparse
import sys
import time

import numba
import numpy as np
from _common import load_note, machine
from minimal_qlambda import parse_layout, run_minimal

__all__ = ["run_minimal_numba", "warm_up"]

_N_ACT = 5
_BLOCK = 4096
#: CPython's ``sum`` of floats is compensated (Neumaier) from 3.12 on.
_NEUMAIER = sys.version_info >= (3, 12)

# state vector of a run (int64), kept between kernel calls
_TRIAL, _STEPS, _NFIN, _STARTED, _AGENT_STEPS, _NEXP = range(6)
# per-agent detector integers
_WLEN, _WHEAD, _MLEN, _MHEAD, _COUNT, _NEXT = range(6)


@numba.njit(cache=True)
def _setup(height, width, obstacle, goals, full, n_act):  # pragma: no cover - compiled
    """Move tables, key strides and the zeroed Q-tables (the construction part of a run)."""
    n = goals.size
    ncell = height * width
    moves = np.empty((n, ncell, n_act), np.int64)
    dr = (0, 1, 0, -1, 0)
    dc = (1, 0, -1, 0, 0)
    for i in range(n):
        closed = obstacle.copy()
        for j in range(n):
            if j != i:
                closed[goals[j]] = True
        for cell in range(ncell):
            r = cell // width
            c = cell % width
            for a in range(n_act):
                rr = r + dr[a]
                cc = c + dc[a]
                t = rr * width + cc
                ok = 0 <= rr < height and 0 <= cc < width and not closed[t]
                moves[i, cell, a] = t if ok else cell
    # full-state key of agent i: sum_j joint[j] * strides[i, j] (own cell has stride ncell**(n-1))
    strides = np.zeros((n, n), np.int64)
    size = 1
    for i in range(n):
        s = 1
        for j in range(n - 1, -1, -1):
            if j != i:
                strides[i, j] = s
                s *= ncell
        strides[i, i] = s
        size = s
    # all agents' Q-tables in one array, agent i's rows from offset[i] on
    offset = np.zeros(n + 1, np.int64)
    for i in range(n):
        offset[i + 1] = offset[i] + (ncell * size if full[i] else ncell)
    q = np.zeros((offset[n], n_act))
    return moves, strides, size, q, offset


@numba.njit(cache=True, inline="always")
def _key(i, joint, full, strides):  # pragma: no cover - compiled
    if not full[i]:
        return joint[i]
    k = 0
    for j in range(joint.size):
        k += joint[j] * strides[i, j]
    return k


@numba.njit(cache=True, inline="always")
def _select(q, k, eps, u, p):  # pragma: no cover - compiled
    """ε-greedy with random tie-breaking, drawing as ``run_minimal``'s ``select``."""
    n_act = q.shape[1]
    best = q[k, 0]
    for j in range(1, n_act):
        if q[k, j] > best:
            best = q[k, j]
    if eps != 0.0:
        r = u[p]
        p += 1
        if r < eps:
            a = int(u[p] * n_act)
            p += 1
            if a >= n_act:
                a = n_act - 1
            return a, q[k, a] == best, p
    ties = 0
    first = -1
    for j in range(n_act):
        if q[k, j] == best:
            if ties == 0:
                first = j
            ties += 1
    a = first
    if ties > 1:
        pick = int(u[p] * ties)
        p += 1
        if pick >= ties:
            pick = ties - 1
        seen = -1
        for j in range(n_act):
            if q[k, j] == best:
                seen += 1
                if seen == pick:
                    a = j
                    break
    return a, True, p


@numba.njit(cache=True, inline="always")
def _collide(pos, prop, hit, bad):  # pragma: no cover - compiled
    """Put colliding agents back until none is left (in place); return whether any collided."""
    n = pos.size
    hit[:] = False
    any_hit = False
    while True:
        bad[:] = False
        found = False
        for i in range(n):
            for j in range(i + 1, n):
                if prop[i] == prop[j] or (prop[i] == pos[j] and prop[j] == pos[i]):
                    bad[i] = True
                    bad[j] = True
                    found = True
        if not found:
            return any_hit
        any_hit = True
        for i in range(n):
            if bad[i]:
                hit[i] = True
                prop[i] = pos[i]


@numba.njit(cache=True)
def _observe(i, total, changed, win, means, di, df, sigma, tau, neumaier):  # pragma: no cover
    """The paper's ΔQ detector (``minimal_qlambda._Detector.observe``) on ring buffers."""
    if changed == 0:
        return False
    w = win.shape[1]
    x = total / changed
    if di[i, _WLEN] < w:
        win[i, (di[i, _WHEAD] + di[i, _WLEN]) % w] = x
        di[i, _WLEN] += 1
    else:
        win[i, di[i, _WHEAD]] = x
        di[i, _WHEAD] = (di[i, _WHEAD] + 1) % w
    di[i, _COUNT] += 1
    if di[i, _COUNT] != di[i, _NEXT]:
        return False
    di[i, _NEXT] += w // sigma
    # sum(self.window), oldest first, as CPython sums floats
    head = di[i, _WHEAD]
    s = 0.0
    if neumaier:
        c = 0.0
        for j in range(di[i, _WLEN]):
            v = win[i, (head + j) % w]
            if j == 0:
                s = 0.0 + v
                continue
            t = s + v
            if abs(s) >= abs(v):
                c += (s - t) + v
            else:
                c += (v - t) + s
            s = t
        if c != 0.0 and c - c == 0.0:
            s += c
    else:
        for j in range(di[i, _WLEN]):
            s += win[i, (head + j) % w]
    mean = s / w
    nm = means.shape[1]  # sigma + 1
    if di[i, _MLEN] < nm:
        means[i, (di[i, _MHEAD] + di[i, _MLEN]) % nm] = mean
        di[i, _MLEN] += 1
    else:
        means[i, di[i, _MHEAD]] = mean
        di[i, _MHEAD] = (di[i, _MHEAD] + 1) % nm
    if mean > df[i, 0]:
        df[i, 0] = mean
    if di[i, _MLEN] != nm:
        return False
    head = di[i, _MHEAD]
    prev = means[i, head]
    acc = 0.0
    for j in range(1, nm):
        v = means[i, (head + j) % nm]
        acc += v - prev
        prev = v
    diff = acc / sigma
    if abs(diff) > df[i, 1]:
        df[i, 1] = abs(diff)
    return abs(diff) <= tau * df[i, 1] and mean > tau * df[i, 0]


@numba.njit(cache=True)
def _run(
    q,
    offset,
    full,
    moves,
    goals,
    starts,
    strides,
    size,
    n_trials,
    max_steps,
    alpha,
    gamma,
    lam,
    eps0,
    cutoff,
    u,
    p,
    st,
    pos,
    fin,
    keys,
    acts,
    tkey,
    tact,
    te,
    tlen,
    det_on,
    win,
    means,
    di,
    df,
    sigma,
    tau,
    neumaier,
    steps_out,
    exp_out,
):  # pragma: no cover - compiled
    """Run trials from the state in ``st`` until done or the uniforms may run short.

    Return ``(p, q)``: the position in ``u`` and the Q-tables (a new array after an expansion).
    """
    n = pos.size
    ncell = moves.shape[1]
    nu = u.size
    gl = gamma * lam
    need = 2 * n  # the most uniforms one step (or one trial start) can draw
    prop = np.empty(n, np.int64)
    hit = np.zeros(n, np.bool_)
    bad = np.zeros(n, np.bool_)
    trial = st[_TRIAL]
    steps = st[_STEPS]
    n_fin = st[_NFIN]
    started = st[_STARTED]
    agent_steps = st[_AGENT_STEPS]
    n_exp = st[_NEXP]
    short = False
    while trial <= n_trials:
        eps = eps0 / trial
        if not started:
            if nu - p < need:
                break
            for i in range(n):
                pos[i] = starts[i]
                fin[i] = False
                tlen[i] = 0
            n_fin = 0
            for i in range(n):
                keys[i] = _key(i, pos, full, strides)
                a0, _, p = _select(q, offset[i] + keys[i], eps, u, p)
                acts[i] = a0
            steps = 0
            started = 1
        while steps < max_steps and n_fin < n:
            if nu - p < need:
                short = True
                break
            # -- environment step
            for i in range(n):
                prop[i] = pos[i] if fin[i] else moves[i, pos[i], acts[i]]
            if n == 2 and prop[0] != prop[1] and not (prop[0] == pos[1] and prop[1] == pos[0]):
                any_hit = False
            else:
                any_hit = _collide(pos, prop, hit, bad)
            steps += 1
            # -- agents learn, in index order
            for i in range(n):
                if fin[i]:
                    continue
                done = prop[i] == goals[i]
                if done:
                    reward = 10.0
                else:
                    reward = -2.0 if any_hit and hit[i] else -1.0
                agent_steps += 1
                base = offset[i]
                k = keys[i]
                a = acts[i]
                if done:
                    fin[i] = True
                    n_fin += 1
                    delta = reward - q[base + k, a]
                    nk = k
                    na = 0
                    greedy = False
                else:
                    nk = _key(i, prop, full, strides) if full[i] else prop[i]
                    na, greedy, p = _select(q, base + nk, eps, u, p)
                    best = q[base + nk, 0]
                    for j in range(1, _N_ACT):
                        if q[base + nk, j] > best:
                            best = q[base + nk, j]
                    delta = reward + gamma * best - q[base + k, a]
                # traces: tr[k] = (a, 1.0) keeps k's position if present, else appends; then one
                # pass updates every entry in order, sums |ΔQ| and compacts out the dead ones
                ad = alpha * delta
                cut = done or not greedy
                decay = 0.0 if cut else gl
                total = 0.0
                changed = 0
                length = tlen[i]
                kept = 0
                found = False
                for j in range(length + 1):
                    if j < length:
                        kk = tkey[i, j]
                        if kk == k:
                            found = True
                            aa = a
                            e = 1.0
                        else:
                            aa = tact[i, j]
                            e = te[i, j]
                    elif not found:
                        kk = k
                        aa = a
                        e = 1.0
                    else:
                        break
                    old = q[base + kk, aa]
                    new = old + ad * e
                    q[base + kk, aa] = new
                    if new != old:
                        total += new - old if new > old else old - new
                        changed += 1
                    e *= decay
                    if not e <= cutoff:
                        tkey[i, kept] = kk
                        tact[i, kept] = aa
                        te[i, kept] = e
                        kept += 1
                tlen[i] = 0 if cut else kept
                if det_on[i] and _observe(
                    i, total, changed, win, means, di, df, sigma, tau, neumaier
                ):
                    # one leap to the full state, every row copied from its parent (eq. 3.3);
                    # the other agents' rows are copied along into the new array
                    grow = ncell * size - (offset[i + 1] - base)
                    big = np.empty((q.shape[0] + grow, _N_ACT))
                    for kk in range(base):
                        for j in range(_N_ACT):
                            big[kk, j] = q[kk, j]
                    for kk in range(ncell * size):
                        for j in range(_N_ACT):
                            big[base + kk, j] = q[base + kk // size, j]
                    for kk in range(offset[i + 1], q.shape[0]):
                        for j in range(_N_ACT):
                            big[kk + grow, j] = q[kk, j]
                    for j in range(i + 1, n + 1):
                        offset[j] += grow
                    q = big
                    full[i] = True
                    tlen[i] = 0
                    det_on[i] = False
                    exp_out[n_exp, 0] = i
                    exp_out[n_exp, 1] = trial
                    exp_out[n_exp, 2] = steps
                    n_exp += 1
                    if not done:
                        nk = _key(i, prop, full, strides)
                keys[i] = nk
                acts[i] = na
            for i in range(n):
                pos[i] = prop[i]
        if short:
            break
        steps_out[trial - 1] = steps
        trial += 1
        started = 0
    st[_TRIAL] = trial
    st[_STEPS] = steps
    st[_NFIN] = n_fin
    st[_STARTED] = started
    st[_AGENT_STEPS] = agent_steps
    st[_NEXP] = n_exp
    return p, q


def run_minimal_numba(
    layout: str,
    method: str,
    n_trials: int,
    seed: int,
    *,
    max_steps: int = 1000,
    alpha: float = 0.3,
    gamma: float = 0.95,
    lam: float = 0.5,
    eps0: float = 0.3,
    w: int = 256,
    sigma: int = 16,
    tau: float = 0.1,
    cutoff: float = 1e-4,
) -> tuple[list[int], int, list[tuple[int, int, int]]]:
    """Run ``n_trials`` learning trials; return (steps per trial, agent-steps, expansions).

    Same signature, result and trajectories as ``minimal_qlambda.run_minimal``.
    """
    if method not in ("single", "full", "asf"):
        raise ValueError(f"method must be 'single', 'full' or 'asf', got {method!r}")
    height, width, obstacles, start_list, goal_list = parse_layout(layout)
    n = len(start_list)
    obstacle = np.zeros(height * width, np.bool_)
    obstacle[list(obstacles)] = True
    goals = np.array(goal_list, np.int64)
    starts = np.array(start_list, np.int64)
    full = np.full(n, method == "full")
    moves, strides, size, q, offset = _setup(height, width, obstacle, goals, full, _N_ACT)
    cap = max_steps + 1  # at most one new trace entry per step, traces cleared at trial start
    tkey = np.empty((n, cap), np.int64)
    tact = np.empty((n, cap), np.int64)
    te = np.empty((n, cap))
    tlen = np.zeros(n, np.int64)
    asf = method == "asf"
    det_on = np.full(n, asf)
    win = np.empty((n, w if asf else 1))
    means = np.empty((n, sigma + 1 if asf else 1))
    di = np.zeros((n, 6), np.int64)
    di[:, _NEXT] = w + w // sigma
    df = np.zeros((n, 2))
    st = np.zeros(6, np.int64)
    st[_TRIAL] = 1
    pos = np.empty(n, np.int64)
    fin = np.zeros(n, np.bool_)
    keys = np.zeros(n, np.int64)
    acts = np.zeros(n, np.int64)
    steps_out = np.zeros(n_trials, np.int64)
    exp_out = np.zeros((n, 3), np.int64)
    rng = np.random.default_rng(seed)
    u = rng.random(_BLOCK)
    p = 0
    while True:
        p, q = _run(
            q, offset, full, moves, goals, starts, strides, size, n_trials, max_steps,
            alpha, gamma, lam, eps0, cutoff, u, p, st, pos, fin, keys, acts, tkey, tact, te, tlen,
            det_on, win, means, di, df, sigma, tau, _NEUMAIER, steps_out, exp_out,
        )  # fmt: skip
        if st[_TRIAL] > n_trials:
            break
        u = np.concatenate((u[p:], rng.random(_BLOCK)))  # the next block after the unused tail
        p = 0
    expansions = [(int(i), int(t), int(s)) for i, t, s in exp_out[: st[_NEXP]].tolist()]
    return steps_out.tolist(), int(st[_AGENT_STEPS]), expansions


def warm_up() -> float:
    """Compile (or load from the cache) every kernel; return the seconds it took."""
    t0 = time.perf_counter()
    layout = "0.a\n...\n1.b\n"
    for method in ("single", "full", "asf"):
        run_minimal_numba(layout, method, 2, 0, max_steps=20, w=4, sigma=2)
    return time.perf_counter() - t0


def _check(worlds: list[str], seeds: list[int], trials: int, repeats: int) -> None:
    from asf.envs import PAPER_WORLDS

    first = warm_up()
    print(f"first call (compilation or cache load): {first:.3f} s", flush=True)
    methods = ("single", "full", "asf")
    for world in worlds:
        layout = PAPER_WORLDS[world]
        for method in methods:
            for seed in seeds:
                want = run_minimal(layout, method, trials, seed)
                got = run_minimal_numba(layout, method, trials, seed)
                assert got == want, (world, method, seed)
            print(f"world {world} {method:6}: identical for seeds {seeds[0]}..{seeds[-1]}")
    print(f"identical: {len(worlds)} worlds x {len(methods)} methods x {len(seeds)} seeds")
    layout = PAPER_WORLDS["b"]
    runners = {"python": run_minimal, "numba": run_minimal_numba}
    print(f"\nagent-steps per second, world b, {trials} trials, seeds {seeds[0]}..{seeds[-1]}")
    print(f"(medians of {repeats} repeats, process time, after warm-up)")
    print(f"{machine()}; numba {numba.__version__}; {load_note()}")
    print(f"{'method':8} {'agent-steps':>11} {'python /s':>12} {'numba /s':>14} {'speed-up':>9}")
    for method in methods:
        for run in runners.values():
            run(layout, method, trials, seeds[0])  # warm-up
        rates: dict[str, list[float]] = {name: [] for name in runners}
        work = 0
        for rep in range(repeats):
            order = list(runners) if rep % 2 == 0 else list(reversed(runners))
            for name in order:
                t0 = time.process_time()
                work = sum(runners[name](layout, method, trials, s)[1] for s in seeds)
                rates[name].append(work / (time.process_time() - t0))
        py = float(np.median(rates["python"]))
        nb = float(np.median(rates["numba"]))
        print(f"{method:8} {work:>11,} {py:>12,.0f} {nb:>14,.0f} {nb / py:>8.1f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--check", action="store_true", help="identity with run_minimal, speeds")
    parser.add_argument("--worlds", nargs="+", default=["a", "b", "c"])
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1")
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if not args.check:
        parser.print_help()
        return
    _check(args.worlds, list(range(args.seeds)), args.trials, args.repeats)


if __name__ == "__main__":
    main()
