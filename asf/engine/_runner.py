"""Between the Python objects and the kernels of :mod:`asf.engine.compiled`.

:func:`run_compiled` turns the environment and the agents into numpy arrays, runs the kernel,
and writes everything back: the run's :class:`~asf.experiments.RunResult`, and each agent's
table, traces, focus, detector, exploration and counters as the Python path leaves them.

Array layouts (``N`` agents, ``A`` actions, ``i`` an agent):

* ``q[i, :n_keys * A]``: agent ``i``'s dense table, row-major; capacity for the table after its
  expansion. For lazy storage, ``q[i, r * A:(r + 1) * A]`` is row ``r`` of a pool that holds the
  rows of every table of the chain (one per expansion: ``LazyTable.refine``) in the order they
  were created; ``rowkey[i, :, r]`` is its key, its table's place in the chain and its canonical
  key (the same Q-value in every table); two open-addressing hashes ``hkey``/``hrow[i, which]``
  (``-1``: empty) map the current table's keys and the canonical keys (to their latest rows) to
  rows. The pool grows between kernel calls (status 2).
* ``off[i, stage, s]``, ``strides[i, stage, s, j]``: the focus map in use (stage 0) and the one
  the one-leap expansion switches to (stage 1): key = ``off + sum_j joint[j] * strides[j]``.
* ``parents[i, k]``: the stage-0 key that stage-1 key ``k`` refines.
* traces in insertion order: ``tr_eid``, ``tr_key``, ``tr_act``, ``tr_e``; ``tr_pos[i, eid]`` is
  the position + 1 of entry id ``eid`` (0: no trace). Keys and entry ids here are rows (the key
  itself for dense storage).
* detector rings ``win``, ``means``, ``lows``, ``logs`` with starts and lengths in ``dint``.
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from asf.agent import Agent, ExpansionEvent
from asf.detectors.delta_q import DeltaQDetector
from asf.detectors.per_state import PerStateDeltaQDetector
from asf.engine._world import rule_arrays
from asf.engine.compiled import (
    AG_CAN_EXPAND,
    AG_COLS,
    AG_FOCUS,
    AG_LSTAGE,
    AG_ROW0,
    AG_ROWS,
    FOCUS_FIXED,
    FOCUS_LEAP,
    FOCUS_REGION,
    KIND_PER_STATE,
)
from asf.envs.gridworld import GridWorld
from asf.experiments.runner import RunResult, TrialRecord
from asf.learners.qlambda import QLambda
from asf.qtable import DenseTable, LazyTable
from asf.stats import Verdict
from asf.strategies.component import FocusMap, MapRefinement
from asf.strategies.paper import OneLeapFocus
from asf.strategies.region import RegionFocus

#: Internal: :func:`asf.engine.run_trials_compiled` is the entry point.
__all__: list[str] = []

#: Floats per block, as :class:`asf.rng.UniformStream` draws them.
BLOCK = 4096
#: Decision rules of :class:`DeltaQDetector` with a compiled counterpart, and their kernel codes.
KINDS = {"robust": 1, "paper": 2, "plateau": 3, "gated": 4}


def _span(det: DeltaQDetector) -> int:
    """Length of the plateau rules' trend deques (the detector's own, as it sizes them)."""
    return int(det._lows.maxlen or 1)


class _Uniforms:
    """The run's uniforms, drawn from ``rng`` in whole blocks of :data:`BLOCK` as needed.

    A refill may draw more blocks than the Python path would have by the end of the run;
    :meth:`finish` puts the generator where the Python path leaves it: after exactly the blocks
    that hold the numbers used.
    """

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.buf: npt.NDArray[np.float64] = np.empty(0)
        self.base = 0  # index in the whole stream of buf[0]
        self.blocks = 0  # blocks drawn so far
        self.grow = 2  # blocks of the first refill, doubling up to 64 (a short run needs 1-2)
        self.marks: list[tuple[int, Any]] = []  # (blocks drawn before, generator state then)

    def refill(self, pos: int, need: int) -> None:
        rest = self.buf[pos:]
        self.base += pos
        k = max(-(-(need - len(rest)) // BLOCK), self.grow)
        self.grow = min(2 * self.grow, 64)
        self.marks.append((self.blocks, self.rng.bit_generator.state))
        fresh = self.rng.random(k * BLOCK)
        self.blocks += k
        self.buf = np.concatenate((rest, fresh))

    def finish(self, pos: int) -> None:
        used = self.base + pos
        needed = -(-used // BLOCK)
        if needed == self.blocks:
            return
        start, state = max((m for m in self.marks if m[0] <= needed), key=lambda m: m[0])
        self.rng.bit_generator.state = state
        if needed > start:
            self.rng.random((needed - start) * BLOCK)


def _trace_capacity(learner: QLambda, entries: int, steps: int) -> int:
    """Most live traces there can be: one per update of a trial at most (they are dropped at
    the start of every trial), and a bound from the decay and the cutoff."""
    entries = min(entries, steps + 2)
    decay = learner.gamma * learner.lam
    accumulating = learner.trace == "accumulating"
    if decay >= 1.0:
        return entries
    if decay <= 0.0:
        return min(entries, 8)
    emax = 1.0 / (1.0 - decay) if accumulating else 1.0
    if learner.trace_cutoff > 0.0:
        k = math.log(learner.trace_cutoff / emax) / math.log(decay)
    else:  # until the trace underflows to zero
        k = (1075.0 + math.log2(emax)) / -math.log2(decay)
    return min(entries, max(math.ceil(k), 1) + 8)


def _fill_map(off: npt.NDArray[np.int64], strides: npt.NDArray[np.int64], m: FocusMap) -> None:
    for s, (offset, terms) in enumerate(m.plans):
        off[s] = offset
        for j, stride in terms:
            strides[s, j] = stride


def _reason(det: DeltaQDetector, held: int, n_trend: int, bad: int, f: Sequence[float]) -> str:
    """:meth:`DeltaQDetector._sample`'s account of a verdict, from the values it quotes."""
    mean, floor, max_mean, diff, max_diff, slope = f
    if det.variant == "paper":
        return (
            f"mean ΔQ {mean:.4g} above τ·max {det.tau * max_mean:.4g}, "
            f"mean difference {diff:.3g} within ±τ·max {det.tau * max_diff:.3g}"
        )
    if det.variant in ("plateau", "gated"):
        reason = (
            f"mean ΔQ {mean:.4g} on a plateau: the last {n_trend} means all above "
            f"{det.plateau_level:g}·max {det.plateau_level * max_mean:.4g}, no downward "
            f"trend of log mean (slope {slope:.3g} per sample >= 0)"
        )
        if det.variant == "gated":
            reason += f"; {bad} update(s) paid differently for the same state-action"
        return reason
    return (
        f"mean ΔQ {mean:.4g} held above floor {floor:.4g} + τ·max "
        f"{det.tau * max_mean:.4g} for {held} samples, "
        f"mean difference {diff:.3g} within ±τ·max {det.tau * max_diff:.3g}"
    )


def run_compiled(
    env: GridWorld,
    agents: Sequence[Agent],
    n_trials: int,
    rng: np.random.Generator,
    max_steps: int,
    greedy_cap: int | None,
) -> RunResult:
    """The compiled run (the caller has checked that every part has a compiled counterpart)."""
    from asf.engine.compiled import run_kernel

    n = env.n_agents
    na = int(agents[0].learner.n_actions)
    sizes = env.state_sizes
    s_max = max(sizes)
    starts = np.array(env._starts, dtype=np.int64)
    rew = np.array([env.step_reward, env.collision_reward, env.goal_reward], dtype=np.float64)
    # rules other than the default ones take the general step (as the grid world does)
    rules = "step" in vars(env)
    moves, goals, shared_cells, rule_rew, rule_flags = rule_arrays(env)

    # foci: the map in use and, for a one-leap focus not yet expanded, the full map
    maps: list[tuple[FocusMap, FocusMap | None]] = []
    leaps: list[npt.NDArray[np.int64] | None] = []
    for ag in agents:
        focus: Any = ag.focus
        nxt = par = None
        if type(focus) is OneLeapFocus and not focus.exhausted:
            dense = type(ag.learner.table) is not LazyTable
            nxt, par = _leap(focus.map, focus.others(), dense)
        maps.append((focus.map, nxt))
        leaps.append(par)
    lazy = [type(ag.learner.table) is LazyTable for ag in agents]
    region = [type(ag.focus) is RegionFocus for ag in agents]
    # a region focus grows up to the full joint state
    full_keys = math.prod(sizes)
    cap_keys = [
        full_keys if z else (m1.n_keys if m1 is not None else m0.n_keys)
        for (m0, m1), z in zip(maps, region, strict=True)
    ]
    # dense tables: room for the table after its expansion; lazy ones: a pool of rows
    cap_dense = max([k for k, z in zip(cap_keys, lazy, strict=True) if not z] or [0])
    chains = [_lazy_chain(ag) if z else [] for ag, z in zip(agents, lazy, strict=True)]
    stored = [sum(len(rows) for _, rows in c) for c in chains]
    cap = max(max_steps, greedy_cap or 0)
    pool = _pool_size(max(stored) + cap + 3) if any(lazy) else 0
    cap_entries = max(cap_dense, pool) * na
    off = np.zeros((n, 2, s_max), dtype=np.int64)
    strides = np.zeros((n, 2, s_max, n), dtype=np.int64)
    n_parents = max(
        [m1.n_keys for (_, m1), z in zip(maps, lazy, strict=True) if m1 is not None and not z]
        or [1]
    )
    parents = np.zeros((n, n_parents), np.int64)
    nkeys_next = np.zeros(n, dtype=np.int64)
    q = np.zeros((n, cap_entries), dtype=np.float64)
    lp = np.zeros((n, 5), dtype=np.float64)
    lflags = np.zeros((n, 4), dtype=np.int64)
    ag_state = np.zeros((n, AG_COLS), dtype=np.int64)
    rowkey = np.zeros((n, 3, pool), dtype=np.int64)
    ckp = np.zeros((n, n + 1), dtype=np.int64)
    row_of: list[dict[int, int] | None] = []
    for i, (ag, (m0, m1)) in enumerate(zip(agents, maps, strict=True)):
        _fill_map(off[i, 0], strides[i, 0], m0)
        if m1 is not None:
            _fill_map(off[i, 1], strides[i, 1], m1)
            par = leaps[i]
            if not lazy[i] and par is not None:
                parents[i, : len(par)] = par
            nkeys_next[i] = m1.n_keys
        learner: Any = ag.learner
        table = learner.table
        if lazy[i]:
            comps = _added_components(ag.focus)
            stride = 1
            for j in reversed(comps):
                ckp[i, j] = stride
                stride *= sizes[j]
            ckp[i, n] = stride
            # every table of the chain, oldest first, rows in the order they were created; the
            # canonical key of a row (asf.engine.compiled._row) from its table's map
            r = 0
            for t, (fmap, rows) in enumerate(chains[i]):
                if t == len(chains[i]) - 1:
                    ag_state[i, AG_ROW0] = r
                keys = list(rows)
                if not keys:
                    continue
                rowkey[i, 0, r : r + len(keys)] = keys
                rowkey[i, 1, r : r + len(keys)] = t
                rowkey[i, 2, r : r + len(keys)] = [
                    _canonical(fmap, k, ckp[i], sizes[i]) if comps else k for k in keys
                ]
                q[i, r * na : (r + len(keys)) * na] = np.array(list(rows.values())).ravel()
                r += len(keys)
            ag_state[i, AG_ROWS] = r
            ag_state[i, AG_LSTAGE] = len(chains[i]) - 1
            row_of.append({k: int(x) for x, k in enumerate(rowkey[i, 0, :r].tolist())})
        else:
            q[i, : table.n_keys * na] = table.to_numpy().ravel()
            row_of.append(None)
        initial = table.initial if lazy[i] else 0.0
        lp[i] = (learner.alpha, learner.gamma, learner.lam, learner.trace_cutoff, initial)
        det: Any = ag.detector
        by_state = learner.record_by_state and type(det) is PerStateDeltaQDetector
        by_state = by_state and det.localise
        lflags[i] = (learner.trace == "accumulating", learner.watkins, lazy[i], by_state)
        ag_state[i, 0] = ag.agent_steps
        ag_state[i, AG_CAN_EXPAND] = m1 is not None or (region[i] and not ag.focus.exhausted)
        ag_state[i, 7] = m0.n_keys
        ag_state[i, AG_FOCUS] = (
            FOCUS_REGION
            if region[i]
            else FOCUS_LEAP
            if type(ag.focus) is OneLeapFocus
            else FOCUS_FIXED
        )
    hkey, hrow = _hash(rowkey, ag_state, lflags)
    t_cap = max(
        _trace_capacity(ag.learner, k * na, cap)  # type: ignore[arg-type]
        for ag, k in zip(agents, cap_keys, strict=True)
    )
    tr_eid = np.zeros((n, t_cap), dtype=np.int64)
    tr_key = np.zeros((n, t_cap), dtype=np.int64)
    tr_act = np.zeros((n, t_cap), dtype=np.int64)
    tr_e = np.zeros((n, t_cap), dtype=np.float64)
    tr_pos = np.zeros((n, cap_entries), dtype=np.int64)
    tr_st = np.zeros((n, t_cap), dtype=np.int64)
    n_tracks = s_max + 1  # a per-state detector's tracks: one per own state, one unlocalised
    bs_state = np.zeros((n, n_tracks), dtype=np.int64)
    bs_cnt = np.zeros((n, n_tracks), dtype=np.int64)
    bs_sum = np.zeros((n, n_tracks), dtype=np.float64)
    rg = _region_arrays(agents, region, sizes)

    # detectors
    dets: list[DeltaQDetector | None] = [
        ag.detector if type(ag.detector) is DeltaQDetector else None for ag in agents
    ]
    w_max = max([d.w for d in dets if d is not None] or [1])
    m_max = max([d.sigma + 1 for d in dets if d is not None] or [1])
    span_max = max([_span(d) for d in dets if d is not None] or [1])
    gated = any(d is not None and d.variant == "gated" for d in dets)
    g_size = cap_entries if gated else 1
    g_last = np.zeros((n, g_size), dtype=np.float64)
    g_pos = np.zeros((n, g_size), dtype=np.int64)
    g_order = np.zeros((n, g_size), dtype=np.int64)
    dprm = np.zeros((n, 3), dtype=np.float64)
    dipr = np.zeros((n, 4), dtype=np.int64)
    ps_dets: list[Any] = [
        ag.detector if type(ag.detector) is PerStateDeltaQDetector else None for ag in agents
    ]
    for i, d in enumerate(ps_dets):
        if d is not None:
            dipr[i, 0] = KIND_PER_STATE
    ps = _per_state_arrays(ps_dets, s_max, region, t_cap, sizes)
    dint = np.zeros((n, 12), dtype=np.int64)
    dflt = np.zeros((n, 3), dtype=np.float64)
    win = np.zeros((n, w_max), dtype=np.float64)
    means = np.zeros((n, m_max), dtype=np.float64)
    lows = np.zeros((n, span_max), dtype=np.float64)
    logs = np.zeros((n, span_max), dtype=np.float64)
    for i, d in enumerate(dets):
        if d is None:
            continue
        st = d.state_dict()
        dprm[i] = (d.tau, d.plateau_drop, d.plateau_level)
        dipr[i] = (KINDS[d.variant], d.w, d.sigma, _span(d))
        window, mlist, trend = st["window"], st["means"], st.get("trend", [])
        win[i, : len(window)] = window
        means[i, : len(mlist)] = mlist
        lows[i, : len(trend)] = trend
        logs[i, : len(trend)] = [math.log(x) if x > 0.0 else -math.inf for x in trend]
        pairs = st.get("rewards", [])
        rows_of = row_of[i]
        for k, (key, action, reward) in enumerate(pairs):
            eid = (key if rows_of is None else rows_of[key]) * na + action
            g_last[i, eid] = reward
            g_pos[i, eid] = k + 1
            g_order[i, k] = eid
        counters = (st["count"], st["next_sample"], int(st["armed"]), st["held"])
        gate = (len(pairs), st.get("inconsistent", 0))
        dint[i] = (0, len(window), 0, len(mlist), 0, len(trend), *counters, *gate)
        dflt[i] = (st["max_mean"], st["max_diff"], st["min_mean"])

    eps = np.zeros((n, n_trials + 2), dtype=np.float64)
    # one division per trial, in numpy: an IEEE division like Python's, the same doubles (a
    # Python loop over 100 trials and 2 agents took 25 us of a 2 ms run of world b)
    trials = np.arange(1, n_trials + 1, dtype=np.float64)
    for i, ag in enumerate(agents):
        ex = ag.exploration
        e0 = float(ex.epsilon0)
        eps[i, 1 : n_trials + 1] = e0 / trials if ex.schedule == "paper" else e0

    n_total = n_trials + (1 if greedy_cap is not None else 0)
    out_steps = np.zeros(n_total, dtype=np.int64)
    out_ret = np.zeros((n_total, n), dtype=np.float64)
    out_reached = np.zeros((n_total, n), dtype=np.bool_)
    out_coll = np.zeros(n_total, dtype=np.int64)
    out_qent = np.zeros((n_total, n), dtype=np.int64)
    # expansions: one per agent, or one per own state (and one more) for a region focus
    n_events = sum(sizes[i] + 1 if z else 1 for i, z in enumerate(region))
    ev_int = np.zeros((n_events, 10), dtype=np.int64)
    ev_flt = np.zeros((n_events, 6), dtype=np.float64)
    env_pos = np.array(env._starts, dtype=np.int64)
    env_fin = np.zeros(n, dtype=np.bool_)
    env_coll = np.zeros(1, dtype=np.int64)
    last_joint = np.zeros((n, n), dtype=np.int64)
    ctl = np.array([1, 0, 0, 0], dtype=np.int64)
    work_i = np.zeros((4, n), dtype=np.int64)
    work_f = np.zeros((2, n), dtype=np.float64)
    work_b = np.zeros((6, n), dtype=np.bool_)
    fire_i = np.zeros(4, dtype=np.int64)
    fire_f = np.zeros(6, dtype=np.float64)
    qtmp = np.zeros(cap_entries, dtype=np.float64)

    uniforms = _Uniforms(rng)
    neumaier = sys.version_info >= (3, 12)
    while True:
        status = run_kernel(
            ctl, n_trials, max_steps, 0 if greedy_cap is None else greedy_cap, uniforms.buf,
            moves, starts, goals, rew, env_pos, env_fin, env_coll,
            q, na, off, strides, parents, nkeys_next, lp, lflags, ag_state, last_joint,
            tr_eid, tr_key, tr_act, tr_e, tr_pos,
            dprm, dipr, dint, dflt, win, means, lows, logs, neumaier, eps,
            out_steps, out_ret, out_reached, out_coll, out_qent, ev_int, ev_flt,
            work_i, work_f, work_b, fire_i, fire_f, qtmp, g_last, g_pos, g_order,
            hkey, hrow, rowkey, tr_st, bs_state, bs_cnt, bs_sum, rg, ps,
            rules, shared_cells, rule_rew, rule_flags, ckp,
        )  # fmt: skip
        if status == 0:
            break
        if status == 2:  # a lazy table's pool is nearly full: twice the rows
            pool = _pool_size(2 * pool)
            width = max(cap_dense, pool) * na
            q, tr_pos = _wider(q, width), _wider(tr_pos, width)
            if gated:
                g_last, g_pos, g_order = (_wider(x, width) for x in (g_last, g_pos, g_order))
            rowkey = _wider(rowkey, pool)
            hkey, hrow = _hash(rowkey, ag_state, lflags)
            continue
        trial = int(ctl[0])
        cap_t = max_steps if trial <= n_trials else int(greedy_cap or 0)
        uniforms.refill(int(ctl[1]), 2 * n * (cap_t + 1))
        ctl[1] = 0
    uniforms.finish(int(ctl[1]))
    return _write_back(
        env, agents, n_trials, greedy_cap, maps, dets, q, na, ag_state, last_joint,
        tr_eid, tr_key, tr_act, tr_e, dint, dflt, win, means, lows,
        out_steps, out_ret, out_reached, out_coll, out_qent, ev_int[: ctl[2]], ev_flt,
        env_pos, env_fin, env_coll, g_last, g_order, lazy, rowkey, ps_dets, ps,
    )  # fmt: skip


def _region_arrays(agents: Sequence[Agent], region: list[bool], sizes: Sequence[int]) -> Any:
    """The region foci's arrays (``compiled``'s ``rg``): sizes, components added, the states
    that see them, the neighbour table, a scratch mark, and what a verdict without states does."""
    n, s_max = len(sizes), max(sizes)
    nb_rows: list[list[list[int]]] = []
    for ag, z in zip(agents, region, strict=True):
        focus: Any = ag.focus
        nb = focus.neighbours if z else None
        own = range(sizes[len(nb_rows)])
        nb_rows.append([] if nb is None else [sorted(int(t) for t in nb(s)) for s in own])
    k_max = max([len(r) for rows in nb_rows for r in rows] or [1])
    comp = np.zeros((n, n), dtype=np.int64)
    seen = np.zeros((n, s_max), dtype=np.int64)
    nb_arr = np.zeros((n, s_max, k_max), dtype=np.int64)
    nbn = np.zeros((n, s_max), dtype=np.int64)
    unloc = np.zeros(n, dtype=np.int64)
    for i, (ag, z) in enumerate(zip(agents, region, strict=True)):
        focus = ag.focus
        if type(focus) is OneLeapFocus:  # which states see the others (lazy rows' canonical keys)
            seen[i, : sizes[i]] = [bool(c) for c in focus.map.seen]
        if not z:
            continue
        comp[i, list(focus.components)] = 1
        seen[i, : sizes[i]] = [bool(c) for c in focus.map.seen]
        for s, row in enumerate(nb_rows[i]):
            nbn[i, s] = len(row)
            nb_arr[i, s, : len(row)] = row
        unloc[i] = focus.unlocalised == "all"
    mark = np.zeros((n, s_max), dtype=np.int64)
    return (np.array(sizes, dtype=np.int64), comp, seen, nb_arr, nbn, mark, unloc)


#: Names of the per-state arrays in ``ps`` (as :func:`asf.engine._perstate.ps_alloc` has them).
PS_NAMES = ("prm", "ipr", "win", "sgn", "means", "tint", "tflt", "order", "meta")


def _per_state_arrays(
    dets: list[Any], s_max: int, region: list[bool], t_cap: int, sizes: Sequence[int]
) -> Any:
    """The per-state detectors' arrays (``compiled``'s ``ps``), their state loaded, and the
    log of the states named by verdicts that expanded (at most one verdict per expansion, each
    naming at most the states its update changed: no more than the live traces)."""
    from asf.engine._perstate import ps_alloc

    a = ps_alloc(dets, s_max)
    assert set(PS_NAMES) <= set(a)
    n_tracks = s_max + 1
    per_event = min(n_tracks, t_cap)
    cap = sum((sizes[i] + 1 if z else 1) * per_event for i, z in enumerate(region))
    return (
        *(a[k] for k in PS_NAMES), np.zeros(n_tracks, dtype=np.int64), np.zeros((n_tracks, 5)),
        np.zeros(cap, dtype=np.int64), np.zeros((cap, 5)),
    )  # fmt: skip


def _lazy_chain(ag: Agent) -> list[tuple[FocusMap, Any]]:
    """A lazy table and the tables it reads untouched rows from, oldest first, each with the
    focus map of its keys (the caller has checked that every refinement is a
    :class:`MapRefinement`: ``asf.engine.compiled_reason``)."""
    focus: Any = ag.focus
    rows: Any = ag.learner.table.rows
    out = [(focus.map, rows)]
    while rows._parent_rows is not None:
        refinement = rows._parent.__self__
        rows = rows._parent_rows
        out.append((refinement.old, rows))
    out.reverse()
    return out


def _canonical(fmap: FocusMap, key: int, ckp: npt.NDArray[np.int64], n_own: int) -> int:
    """The canonical key of ``key`` of ``fmap`` (as ``asf.engine.compiled._row`` forms it)."""
    own, values = fmap.decode(key)
    if not fmap.seen[own]:
        return int(own)
    return int(n_own + own * ckp[-1] + sum(v * int(ckp[j]) for j, v in values.items()))


def _added_components(focus: Any) -> tuple[int, ...]:
    """The components an expanding focus adds: a region focus's, every other one for a one-leap
    focus, none for a focus that never expands."""
    if type(focus) is RegionFocus:
        return tuple(focus.components)
    if type(focus) is OneLeapFocus:
        return tuple(focus.others())
    return ()


def _fill_rows(rows: Any, keys: list[int], values: list[list[float]]) -> None:
    """Put a lazy table's rows back, in the order they were created (a dict keeps it)."""
    rows.clear()
    rows.update(zip(keys, values, strict=True))


#: One-leap expansions planned before (the full map and its parents, by the map expanded): a
#: sweep builds the same maps run after run, and planning one costs about 0.3 ms per agent.
_LEAPS: dict[tuple[FocusMap, tuple[int, ...]], tuple[FocusMap, npt.NDArray[np.int64] | None]] = {}
#: Largest parents array :data:`_LEAPS` keeps (keys of the full map).
_LEAP_KEEP = 1_000_000


def _leap(
    m0: FocusMap, others: tuple[int, ...], dense: bool
) -> tuple[FocusMap, npt.NDArray[np.int64] | None]:
    """The full map a one-leap focus on ``m0`` expands to and, for a dense table, each of its
    keys' parent in ``m0`` (a lazy table needs none)."""
    m1, par = _LEAPS.get((m0, others), (None, None))
    if m1 is None:
        m1 = m0.with_seen(None, others)
    if dense and par is None:
        par = MapRefinement(m0, m1).parents()
        par.flags.writeable = False
    if len(_LEAPS) >= 64:
        _LEAPS.clear()
    # parents of large maps are not kept (at most 64 x 8 MB): planning them is small beside the
    # run of a table that size
    _LEAPS[m0, others] = (m1, par if par is not None and len(par) <= _LEAP_KEEP else None)
    return m1, par if dense else None


def _pool_size(rows: int) -> int:
    """Rows of a lazy table's pool: a power of two, at least 1024."""
    return 1 << max(10, (rows - 1).bit_length())


def _wider(a: npt.NDArray[Any], width: int) -> npt.NDArray[Any]:
    """``a`` with its last axis widened to ``width`` (zeros appended)."""
    out = np.zeros((*a.shape[:-1], width), dtype=a.dtype)
    out[..., : a.shape[-1]] = a
    return out


def _hash(
    rowkey: npt.NDArray[np.int64], ag_state: npt.NDArray[np.int64], lflags: npt.NDArray[np.int64]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """The lazy tables' two hashes (two slots per pool row each), filled from the rows."""
    from asf.engine.compiled import rehash

    n, _, pool = rowkey.shape
    size = 2 * pool if pool else 1
    hkey = np.full((n, 2, size), -1, dtype=np.int64)
    hrow = np.zeros((n, 2, size), dtype=np.int64)
    rehash(hkey, hrow, rowkey, ag_state, lflags)
    return hkey, hrow


def _ring(buf: npt.NDArray[np.float64], start: int, length: int, cap: int) -> list[float]:
    """A ring's floats, oldest first."""
    out: list[float] = buf[(start + np.arange(length)) % cap].tolist()
    return out


def _write_back(
    env: GridWorld,
    agents: Sequence[Agent],
    n_trials: int,
    greedy_cap: int | None,
    maps: list[tuple[FocusMap, FocusMap | None]],
    dets: list[DeltaQDetector | None],
    q: npt.NDArray[np.float64],
    na: int,
    ag_state: npt.NDArray[np.int64],
    last_joint: npt.NDArray[np.int64],
    tr_eid: npt.NDArray[np.int64],
    tr_key: npt.NDArray[np.int64],
    tr_act: npt.NDArray[np.int64],
    tr_e: npt.NDArray[np.float64],
    dint: npt.NDArray[np.int64],
    dflt: npt.NDArray[np.float64],
    win: npt.NDArray[np.float64],
    means: npt.NDArray[np.float64],
    lows: npt.NDArray[np.float64],
    out_steps: npt.NDArray[np.int64],
    out_ret: npt.NDArray[np.float64],
    out_reached: npt.NDArray[np.bool_],
    out_coll: npt.NDArray[np.int64],
    out_qent: npt.NDArray[np.int64],
    ev_int: npt.NDArray[np.int64],
    ev_flt: npt.NDArray[np.float64],
    env_pos: npt.NDArray[np.int64],
    env_fin: npt.NDArray[np.bool_],
    env_coll: npt.NDArray[np.int64],
    g_last: npt.NDArray[np.float64],
    g_order: npt.NDArray[np.int64],
    lazy: list[bool],
    rowkey: npt.NDArray[np.int64],
    ps_dets: list[Any],
    ps: Any,
) -> RunResult:
    from asf.engine._perstate import ps_reason, ps_state

    # each lazy table's rows and its chain's, oldest first (the chain loaded into the pool)
    chains: list[list[Any]] = [
        [rows for _, rows in _lazy_chain(ag)] if z else []
        for ag, z in zip(agents, lazy, strict=True)
    ]
    n_tracks = ps[9].shape[0]
    ps_named = dict(zip(PS_NAMES, ps, strict=False))
    # expansions: the Python foci expand as they did in the kernel, and give their accounts
    for e, row in enumerate(ev_int.tolist()):
        i, trial, step, agent_step, before, after, held, n_trend, count, bad = row
        ag = agents[i]
        det = dets[i]
        states: frozenset[int] | None = None
        if det is not None:
            reason = _reason(det, held, n_trend, bad, ev_flt[e].tolist())
        else:  # a per-state detector: held, n_trend = the verdict's entries in the log
            fired = [
                (None if s == n_tracks - 1 else s, *f)
                for s, f in zip(
                    ps[11][held : held + n_trend].tolist(),
                    ps[12][held : held + n_trend].tolist(),
                    strict=True,
                )
            ]
            reason = ps_reason(ps_dets[i], fired)
            states = frozenset(f[0] for f in fired) if bad else None
        refinement = ag.focus.expand(Verdict(states, count, reason))
        assert refinement is not None and refinement.n_keys_after == after
        if lazy[i]:  # a new lazy table over the old one (filled below); a dense one is rebuilt
            ag.learner.refine(refinement)
            chains[i].append(ag.learner.table.rows)
        ag.expansions.append(
            ExpansionEvent(i, trial, step, agent_step, before, after, refinement.describe(), reason)
        )
    ran_greedy = greedy_cap is not None
    for i, ag in enumerate(agents):
        learner: Any = ag.learner
        keys: list[int] | None = None
        if lazy[i]:
            n_rows = int(ag_state[i, AG_ROWS])
            values = q[i, : n_rows * na].reshape(n_rows, na).tolist()
            keys = rowkey[i, 0, :n_rows].tolist()
            stages = rowkey[i, 1, :n_rows]
            starts = np.searchsorted(stages, np.arange(len(chains[i]) + 1)).tolist()
            for t, (a, b) in enumerate(itertools.pairwise(starts)):
                _fill_rows(chains[i][t], keys[a:b], values[a:b])
            table = learner.table
        else:
            nk = int(ag_state[i, 7])
            table = DenseTable.from_array(q[i, : nk * na].reshape(nk, na))
        learner.load_state_dict({"visits": []}, table)
        rows = table.rows
        traces = learner._traces
        accumulating = learner.trace == "accumulating"
        for t in range(int(ag_state[i, 8])):
            r = int(tr_key[i, t])
            key = r if keys is None else keys[r]
            action = int(tr_act[i, t])
            eid = key * na + action if accumulating else key
            traces[eid] = [rows[key], action, float(tr_e[i, t]), key, None]
        learner._trial_step[0] = int(ag_state[i, 4])
        if ps_dets[i] is not None:  # the kernel's own values: no checks (as for DeltaQDetector)
            st = ps_state(ps_dets[i], i, n_tracks, ps_named)
            ps_dets[i]._restore(st["tracks"], st["count"], [])
        det = dets[i]
        if det is not None:
            d = dint[i].tolist()
            plateau = det.variant in ("plateau", "gated")
            rewards = {}
            if det.variant == "gated":
                for eid in g_order[i, : d[10]].tolist():
                    key = eid // na if keys is None else keys[eid // na]
                    rewards[key, eid % na] = float(g_last[i, eid])
            det._restore(
                _ring(win[i], d[0], d[1], det.w),
                _ring(means[i], d[2], d[3], det.sigma + 1),
                d[6],
                d[7],
                float(dflt[i, 0]),
                float(dflt[i, 1]),
                float(dflt[i, 2]),
                bool(d[8]),
                d[9],
                _ring(lows[i], d[4], d[5], _span(det)) if plateau else [],
                rewards,
                d[11] if det.variant == "gated" else 0,
                [],
            )
        ag.exploration.start_trial(n_trials)
        ag.agent_steps = int(ag_state[i, 0])
        ag.trial = n_trials + 1 if ran_greedy else n_trials
        ag.step = int(ag_state[i, 1])
        ag._key = int(ag_state[i, 2])
        ag._action = int(ag_state[i, 3])
        ag._joint = tuple(last_joint[i].tolist())
        ag._learn = not ran_greedy
    env._pos = env_pos.tolist()
    env._finished = env_fin.tolist()
    env._collisions = int(env_coll[0])

    greedy = None
    if ran_greedy:
        g = n_trials
        greedy = TrialRecord(
            n_trials + 1,
            int(out_steps[g]),
            out_ret[g].tolist(),
            out_reached[g].tolist(),
            int(out_coll[g]),
            False,
            out_qent[g].tolist(),
        )
    expansions = sorted(
        (e for ag in agents for e in ag.expansions), key=lambda e: (e.trial, e.step, e.agent)
    )
    return RunResult(
        steps_per_trial=out_steps[:n_trials].tolist(),
        expansions=expansions,
        q_entries=[ag.learner.table.n_entries for ag in agents],
        greedy_steps=greedy.steps if greedy is not None and greedy.success else None,
        returns_per_trial=out_ret[:n_trials].tolist(),
        reached_per_trial=out_reached[:n_trials].tolist(),
        collisions_per_trial=out_coll[:n_trials].tolist(),
        greedy=greedy,
    )
