"""numba kernels that run whole trials of the built-in parts over numpy arrays.

Every kernel here mirrors one piece of the Python path operation by operation, so that the same
inputs give bit-identical floats:

* the grid world's default-rules step (:meth:`asf.envs.GridWorld.step` and ``_resolve``);
* :class:`asf.agent.Agent`'s ``start_trial`` and ``observe``;
* :class:`asf.exploration.EpsilonGreedy` and ``greedy_action`` (same draws, same tie-breaking);
* :class:`asf.learners.QLambda`'s update over its insertion-ordered trace dictionary (the order
  of the trace loop fixes the summation order of ``abs_change``);
* :class:`asf.detectors.DeltaQDetector` (``robust``, ``paper`` and ``plateau``), including the
  summation that CPython's ``sum()`` performs on floats (plain left to right before 3.12,
  Neumaier-compensated from 3.12 on);
* the one-leap expansion: rows copied from their parents (eq. 3.3) at the step the detector fires.

The uniforms come pre-drawn from the run's generator (:mod:`asf.engine._runner` draws them in the
same 4096-number blocks as :class:`asf.rng.UniformStream`); a kernel call stops before a trial
whose worst-case number of draws the buffer might not cover, and the caller refills it.

The arrays and their layouts are documented in :mod:`asf.engine._runner`, which builds them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np
import numpy.typing as npt

_njit: Any = None
try:
    from numba import njit  # type: ignore[import-untyped,import-not-found,unused-ignore]

    _njit = njit
except ImportError:  # importable without numba (the kernels are then plain Python, unused)
    pass

#: Nothing here is public API: :func:`asf.engine.run_trials_compiled` is the entry point.
__all__: list[str] = []

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
B1 = npt.NDArray[np.bool_]

_F = TypeVar("_F", bound=Callable[..., Any])


#: Options of every compiled function. ``cache``: the compiled code persists across processes.
#: ``_nrt`` (numba's runtime; a private option): off, as every array is allocated by the caller,
#: so nothing needs reference counting -- the counting of array arguments at every helper call
#: (two atomic operations per array) took 60 % of the run time with it on (3 instead of 8
#: million agent-steps per second). Helpers are plain compiled functions, not inlined in numba's
#: IR (``inline="always"``): as fast once LLVM has inlined them, and half the compile time.
KERNEL_OPTIONS: dict[str, Any] = {"cache": True, "_nrt": False}


def _jit(func: _F) -> _F:
    """``numba.njit(**KERNEL_OPTIONS)``, typed for mypy (without numba: ``func`` itself)."""
    if _njit is None:
        return func
    return cast(_F, _njit(**KERNEL_OPTIONS)(func))


def _jit_inline(func: _F) -> _F:
    """:func:`_jit`, and inlined in numba's IR where it is called: for a per-step function
    with many array arguments, whose call LLVM does not inline (measured: a per-step call with
    26 arrays halved the engine's speed)."""
    if _njit is None:
        return func
    return cast(_F, _njit(inline="always", **KERNEL_OPTIONS)(func))


# Control array ``ctl``: next trial to run, position in the uniforms, expansion events recorded.
CTL_TRIAL = 0
CTL_UPOS = 1
CTL_EVENTS = 2
CTL_LOG = 3  # entries of the per-state verdict log used

# Per-agent integer state ``ag`` columns.
AG_STEPS = 0  # learning steps since the start of the run (Agent.agent_steps)
AG_STEP = 1  # steps of the current trial (Agent.step)
AG_KEY = 2  # Agent._key
AG_ACTION = 3  # Agent._action
AG_TRIAL_STEP = 4  # QLambda._trial_step
AG_STAGE = 5  # which focus map is in use (0 current, 1 after the expansion)
AG_CAN_EXPAND = 6  # 1 while the focus is not exhausted
AG_NKEYS = 7  # keys of the current table
AG_TRACES = 8  # live traces
AG_ROWS = 9  # lazy storage: rows of the pool in use (every table of the chain)
AG_ROW0 = 10  # lazy storage: first row of the current stage's table
AG_FOCUS = 11  # what an expansion does: FOCUS_FIXED, FOCUS_LEAP or FOCUS_REGION
AG_BY_STATE = 12  # states listed in bs_state by the last update
AG_LSTAGE = 13  # lazy storage: tables in the chain before the current one (expansions)
AG_COLS = 14

# The lazy tables' two hashes (``hkey``/``hrow[:, which]``): the current table's keys, and the
# canonical keys' latest rows (over every table of the chain).
H_STAGE = 0
H_LATEST = 1

FOCUS_FIXED = 0  # single, full: never expands
FOCUS_LEAP = 1  # one-leap: to the precomputed map of stage 1
FOCUS_REGION = 2  # region: the named states (and their neighbours) see the components

# Learner flags ``lflags`` columns and parameters ``lp`` columns.
LF_ACCUMULATING = 0
LF_WATKINS = 1
LF_LAZY = 2
LF_BY_STATE = 3  # QLambda(record_by_state=True): changes summed per own local state
LP_INITIAL = 4  # lazy storage: the value of a row that has no parent

# Detector integer state ``dint`` columns (deques as rings: start and length).
D_WIN_START = 0
D_WIN_LEN = 1
D_MEANS_START = 2
D_MEANS_LEN = 3
D_LOWS_START = 4
D_LOWS_LEN = 5
D_COUNT = 6
D_NEXT = 7
D_ARMED = 8
D_HELD = 9
D_GATE_N = 10  # gated rule: (key, action) pairs with a last reward
D_GATE_BAD = 11  # gated rule: updates paid differently for the same (key, action)
# Detector float state ``dflt`` columns.
D_MAX_MEAN = 0
D_MAX_DIFF = 1
D_MIN_MEAN = 2
# Detector parameters: ``dprm`` (tau, plateau_drop, plateau_level), ``dipr`` (kind, w, sigma,
# span). Kinds: 0 never fires, 1 robust, 2 paper, 3 plateau.
KIND_NEVER = 0
KIND_ROBUST = 1
KIND_PAPER = 2
KIND_PLATEAU = 3
KIND_GATED = 4

# Gated rule: ``g_last[i, eid]`` the last reward of entry ``eid = key * A + action``,
# ``g_pos[i, eid]`` its position + 1 in ``g_order[i]`` (the dictionary's insertion order).

# Expansion event records: ``ev_int`` (agent, trial, step, agent_step, n_keys_before,
# n_keys_after, held, trend length, detector count, inconsistent updates) and ``ev_flt``
# (mean, min_mean, max_mean, diff, max_diff, slope).
EV_INT = 10
EV_FLT = 6


@_jit
def _draw(u: F64, ctl: I64) -> float:
    """The next uniform (``UniformStream.random``)."""
    p = ctl[CTL_UPOS]
    ctl[CTL_UPOS] = p + 1
    return float(u[p])


@_jit
def _integer(u: F64, ctl: I64, n: int) -> int:
    """``UniformStream.integer(n)``."""
    i = int(_draw(u, ctl) * n)
    return i if i < n else n - 1


@_jit
def _row_max(q: F64, i: int, base: int, na: int) -> float:
    best = q[i, base]
    for a in range(1, na):
        v = q[i, base + a]
        if v > best:
            best = v
    return float(best)


@_jit
def _greedy(q: F64, i: int, base: int, na: int, best: float, u: F64, ctl: I64) -> int:
    """``greedy_action``: the first greedy action, or a uniformly drawn one among ties."""
    ties = 0
    first = -1
    for a in range(na):
        if q[i, base + a] == best:
            ties += 1
            if first < 0:
                first = a
    if ties == 1:
        return first
    pick = _integer(u, ctl, ties)
    for a in range(na):
        if q[i, base + a] == best:
            if pick == 0:
                return a
            pick -= 1
    return first  # not reached


@_jit
def _select(q: F64, i: int, base: int, na: int, eps: float, u: F64, ctl: I64) -> tuple[int, bool]:
    """``EpsilonGreedy.select``: (action, whether it is greedy)."""
    best = _row_max(q, i, base, na)
    if eps != 0.0:
        if _draw(u, ctl) < eps:
            a = _integer(u, ctl, na)
            return a, bool(q[i, base + a] == best)
    return _greedy(q, i, base, na, best, u, ctl), True


@_jit
def _key(off: I64, strides: I64, i: int, stage: int, joint: I64, n: int) -> int:
    """``ComponentFocus.key``: offset of the own state plus the seen components' values."""
    s = joint[i]
    k = off[i, stage, s]
    for j in range(n):
        k += joint[j] * strides[i, stage, s, j]
    return int(k)


#: Multiplier of the lazy tables' hash (``key * HASH_MUL``, high bits folded in).
HASH_MUL = 6364136223846793005


@_jit
def _slot(key: int, mask: int) -> int:
    h = key * HASH_MUL
    return int((h ^ (h >> 29)) & mask)


@_jit
def _probe(hkey: I64, i: int, which: int, key: int) -> int:
    """The slot of ``key`` in agent ``i``'s hash ``which``, or the empty slot where it goes
    (linear probing)."""
    mask = hkey.shape[2] - 1
    s = _slot(key, mask)
    while hkey[i, which, s] != key and hkey[i, which, s] != -1:
        s = (s + 1) & mask
    return s


@_jit
def _find(hkey: I64, hrow: I64, i: int, which: int, key: int) -> int:
    """The row of ``key`` in agent ``i``'s hash ``which``, or -1 if it holds none."""
    s = _probe(hkey, i, which, key)
    return int(hrow[i, which, s]) if hkey[i, which, s] == key else -1


@_jit
def _put(hkey: I64, hrow: I64, i: int, which: int, key: int, row: int) -> None:
    s = _probe(hkey, i, which, key)
    hkey[i, which, s] = key
    hrow[i, which, s] = row


@_jit
def rehash(hkey: I64, hrow: I64, rowkey: I64, ag: I64, lflags: I64) -> None:
    """Fill the (empty, ``-1``) hash arrays from the rows of every lazy table: the current
    stage's keys, and every canonical key's latest row."""
    for i in range(ag.shape[0]):
        if lflags[i, LF_LAZY] == 0:
            continue
        for r in range(ag[i, AG_ROWS]):
            if rowkey[i, 1, r] == ag[i, AG_LSTAGE]:
                _put(hkey, hrow, i, H_STAGE, rowkey[i, 0, r], r)
            if ag[i, AG_FOCUS] != FOCUS_FIXED:
                _put(hkey, hrow, i, H_LATEST, rowkey[i, 2, r], r)


@_jit
def _row(
    q: F64,
    i: int,
    na: int,
    key: int,
    joint: I64,
    ag: I64,
    lp: F64,
    hkey: I64,
    hrow: I64,
    rowkey: I64,
    ckp: I64,
    rg: Any,
) -> int:
    """The row of ``key`` in agent ``i``'s lazy table (``rows[key]``), created on first touch
    as ``_LazyRows.__missing__`` creates it: a copy of what the chain of older tables holds for
    the same joint state ``joint`` -- the latest row of its canonical key (the own state, with
    the other agents' states once that state sees them), else, for a state that sees them, the
    latest row of the own state alone -- or the initial value. The caller guarantees a free row
    (the check at the start of a trial).

    The canonical key names the same Q-value in every table of the chain: ``own`` before the
    state sees the others, ``n_own + own * P + packed(others)`` after (``ckp``: the others'
    strides and ``P``, their product)."""
    s = _probe(hkey, i, H_STAGE, key)
    if hkey[i, H_STAGE, s] == key:
        return int(hrow[i, H_STAGE, s])
    r = ag[i, AG_ROWS]
    hkey[i, H_STAGE, s] = key
    hrow[i, H_STAGE, s] = r
    rowkey[i, 0, r] = key
    rowkey[i, 1, r] = ag[i, AG_LSTAGE]
    ag[i, AG_ROWS] = r + 1
    p = -1
    ck = key
    focus = ag[i, AG_FOCUS]
    if focus != FOCUS_FIXED:
        own = joint[i]
        n = joint.shape[0]
        sees = rg[2][i, own] != 0
        ck = own
        if sees:
            ck = rg[0][i] + own * ckp[i, n]
            for j in range(n):
                ck += joint[j] * ckp[i, j]
        if ag[i, AG_LSTAGE] > 0:
            p = _find(hkey, hrow, i, H_LATEST, ck)
            if p < 0 and sees:
                p = _find(hkey, hrow, i, H_LATEST, own)
        _put(hkey, hrow, i, H_LATEST, ck, r)
    rowkey[i, 2, r] = ck
    base = r * na
    if p >= 0:
        for a in range(na):
            q[i, base + a] = q[i, p * na + a]
    else:
        init = lp[i, LP_INITIAL]
        for a in range(na):
            q[i, base + a] = init
    return int(r)


@_jit
def _lazy_stage(i: int, ag: I64, hkey: I64) -> None:
    """A lazy table's expansion: a new, empty table over the old ones (``LazyTable.refine``);
    nothing is copied until a key is touched."""
    ag[i, AG_LSTAGE] += 1
    ag[i, AG_ROW0] = ag[i, AG_ROWS]
    for s in range(hkey.shape[2]):
        hkey[i, H_STAGE, s] = -1


@_jit
def _clear_traces(ag: I64, tr_eid: I64, tr_pos: I64, i: int) -> None:
    for t in range(ag[i, AG_TRACES]):
        tr_pos[i, tr_eid[i, t]] = 0
    ag[i, AG_TRACES] = 0


@_jit_inline
def _update(
    q: F64,
    i: int,
    na: int,
    row: int,
    action: int,
    reward: float,
    next_row: int,
    next_greedy: bool,
    terminal: bool,
    lp: F64,
    lflags: I64,
    ag: I64,
    tr_eid: I64,
    tr_key: I64,
    tr_act: I64,
    tr_e: F64,
    tr_pos: I64,
    own: int,
    tr_st: I64,
    bs_state: I64,
    bs_cnt: I64,
    bs_sum: F64,
) -> tuple[float, int, float, int]:
    """``QLambda.update``: returns ``(abs_change, n_changed, td_error, states)``. Inlined
    where it is called (p1c single 0.51 -> 0.61 of the plain numba loop).

    ``row`` and ``next_row`` are the rows of the two keys (:func:`_row`; the keys themselves for
    dense storage); entry ids and ``tr_key`` are in rows too. The traces are kept in insertion
    order (``tr_*`` rows, ``tr_pos`` maps an entry id to its position + 1), as the Python
    dictionary keeps them: an entry updated in place keeps its place, a dropped one that comes
    back goes to the end.

    With ``record_by_state`` (``lflags[i, LF_BY_STATE]``) the changes are also summed per own
    local state (``_apply_recording_states``): ``tr_st`` holds each trace's state (``own``, the
    updated key's, when the trace is made), and on return ``bs_state[i, :states]`` lists the
    states changed in the order the dictionary ``by_state`` has them, ``bs_cnt[i, s]`` and
    ``bs_sum[i, s]`` their counts and sums.
    """
    alpha = lp[i, 0]
    gamma = lp[i, 1]
    base = row * na
    if terminal:
        delta = reward - q[i, base + action]
    else:
        delta = reward + gamma * _row_max(q, i, next_row * na, na) - q[i, base + action]
    accumulating = lflags[i, LF_ACCUMULATING] != 0
    eid = row * na + action if accumulating else row
    p = tr_pos[i, eid]
    if p == 0:
        n = ag[i, AG_TRACES]
        if n >= tr_eid.shape[1]:
            raise RuntimeError("asf.engine: eligibility-trace capacity exceeded")
        tr_eid[i, n] = eid
        tr_key[i, n] = row
        tr_act[i, n] = action
        tr_e[i, n] = 1.0
        tr_st[i, n] = own
        tr_pos[i, eid] = n + 1
        ag[i, AG_TRACES] = n + 1
    elif accumulating:
        tr_e[i, p - 1] += 1.0
    else:
        tr_act[i, p - 1] = action
        tr_e[i, p - 1] = 1.0
    ad = alpha * delta
    cut = terminal or (lflags[i, LF_WATKINS] != 0 and not next_greedy)
    by_state = lflags[i, LF_BY_STATE] != 0
    n_states = 0
    if by_state:  # forget the last update's states
        for k in range(ag[i, AG_BY_STATE]):
            bs_cnt[i, bs_state[i, k]] = 0
            bs_sum[i, bs_state[i, k]] = 0.0
    total = 0.0
    changed = 0
    n = ag[i, AG_TRACES]
    decay = 0.0 if cut else gamma * lp[i, 2]
    cutoff = lp[i, 3]
    kept = 0
    for t in range(n):
        idx = tr_key[i, t] * na + tr_act[i, t]
        old = q[i, idx]
        e = tr_e[i, t]
        new = old + ad * e
        q[i, idx] = new
        if new != old:
            d = new - old if new > old else old - new
            total += d
            changed += 1
            if by_state:
                st = tr_st[i, t]
                if bs_cnt[i, st] == 0:
                    bs_state[i, n_states] = st
                    n_states += 1
                bs_sum[i, st] += d
                bs_cnt[i, st] += 1
        if cut:
            continue
        e *= decay
        if e <= cutoff:
            tr_pos[i, tr_eid[i, t]] = 0
        else:
            if kept != t:
                tr_eid[i, kept] = tr_eid[i, t]
                tr_key[i, kept] = tr_key[i, t]
                tr_act[i, kept] = tr_act[i, t]
                tr_st[i, kept] = tr_st[i, t]
            tr_e[i, kept] = e
            tr_pos[i, tr_eid[i, kept]] = kept + 1
            kept += 1
    if cut:
        _clear_traces(ag, tr_eid, tr_pos, i)
    else:
        ag[i, AG_TRACES] = kept
    ag[i, AG_TRIAL_STEP] += 1
    ag[i, AG_BY_STATE] = n_states
    return total, changed, float(delta), n_states


@_jit
def _sum_add(f: float, c: float, x: float, neumaier: bool) -> tuple[float, float]:
    """One addition of CPython's ``sum()`` of floats: the running sum and its compensation
    (Neumaier's, from Python 3.12 on; none before)."""
    if not neumaier:
        return f + x, c
    t = f + x
    if abs(f) >= abs(x):
        c += (f - t) + x
    else:
        c += (x - t) + f
    return t, c


@_jit
def _sum_total(f: float, c: float, neumaier: bool) -> float:
    """The end of CPython's ``sum()``: the compensation added when finite and non-zero."""
    if neumaier and c != 0.0 and math.isfinite(c):
        f += c
    return float(f)


@_jit
def _ring_sum(buf: F64, i: int, start: int, length: int, cap: int, neumaier: bool) -> float:
    """CPython's ``sum()`` of a deque of floats (``length >= 1``), oldest first.

    ``sum`` starts from the integer 0, so the first addition is ``0.0 + x0``; from Python 3.12
    on the rest is Neumaier-compensated, the compensation added at the end when finite and
    non-zero.
    """
    f = 0.0 + buf[i, start % cap]
    c = 0.0
    for k in range(1, length):
        f, c = _sum_add(f, c, buf[i, (start + k) % cap], neumaier)
    return _sum_total(f, c, neumaier)


@_jit
def _ring_push(buf: F64, i: int, dint: I64, col_start: int, cap: int, x: float) -> None:
    """``deque(maxlen=cap).append(x)`` on a ring stored in ``buf[i]``."""
    start = dint[i, col_start]
    length = dint[i, col_start + 1]
    if length < cap:
        buf[i, (start + length) % cap] = x
        dint[i, col_start + 1] = length + 1
    else:
        buf[i, start] = x
        dint[i, col_start] = (start + 1) % cap


@_jit
def _mean_difference(means: F64, i: int, start: int, length: int, cap: int, sigma: int) -> float:
    prev = means[i, start % cap]
    acc = 0.0
    for k in range(1, length):
        x = means[i, (start + k) % cap]
        acc += x - prev
        prev = x
    return float(acc / sigma)


@_jit
def _det_reset(i: int, dipr: I64, dint: I64, dflt: F64, g_pos: I64, g_order: I64) -> None:
    """``DeltaQDetector.reset``."""
    for k in range(dint[i, D_GATE_N]):
        g_pos[i, g_order[i, k]] = 0
    w = dipr[i, 1]
    sigma = dipr[i, 2]
    for c in range(dint.shape[1]):
        dint[i, c] = 0
    dint[i, D_NEXT] = w + w // sigma
    dflt[i, D_MAX_MEAN] = 0.0
    dflt[i, D_MAX_DIFF] = 0.0
    dflt[i, D_MIN_MEAN] = math.inf


@_jit
def _det_observe(
    i: int,
    abs_change: float,
    n_changed: int,
    eid: int,
    reward: float,
    dprm: F64,
    dipr: I64,
    dint: I64,
    dflt: F64,
    win: F64,
    means: F64,
    lows: F64,
    logs: F64,
    neumaier: bool,
    g_last: F64,
    g_pos: I64,
    g_order: I64,
    fire_i: I64,
    fire_f: F64,
) -> bool:
    """``DeltaQDetector.observe``; on a verdict, what its reason quotes goes to ``fire_*``.

    ``eid`` (``key * A + action``) and ``reward`` are the update's, for the gated rule.
    """
    kind = dipr[i, 0]
    if kind == KIND_NEVER or n_changed == 0:
        return False
    if kind == KIND_GATED:
        p = g_pos[i, eid]
        if p == 0:
            n_pairs = dint[i, D_GATE_N]
            g_order[i, n_pairs] = eid
            g_pos[i, eid] = n_pairs + 1
            dint[i, D_GATE_N] = n_pairs + 1
        elif g_last[i, eid] != reward:
            dint[i, D_GATE_BAD] += 1
        g_last[i, eid] = reward
    w = dipr[i, 1]
    sigma = dipr[i, 2]
    span = dipr[i, 3]
    _ring_push(win, i, dint, D_WIN_START, w, abs_change / n_changed)
    dint[i, D_COUNT] += 1
    if dint[i, D_COUNT] != dint[i, D_NEXT]:
        return False
    dint[i, D_NEXT] += w // sigma
    tau = dprm[i, 0]
    drop = dprm[i, 1]
    mean = _ring_sum(win, i, dint[i, D_WIN_START], dint[i, D_WIN_LEN], w, neumaier) / w
    _ring_push(means, i, dint, D_MEANS_START, sigma + 1, mean)
    if mean > dflt[i, D_MAX_MEAN]:
        dflt[i, D_MAX_MEAN] = mean
    m_start = dint[i, D_MEANS_START]
    m_len = dint[i, D_MEANS_LEN]
    fired = False
    diff = math.nan
    slope = math.nan
    if kind == KIND_PLATEAU or kind == KIND_GATED:
        if dint[i, D_ARMED] == 0 and mean <= (1.0 - drop) * dflt[i, D_MAX_MEAN]:
            dint[i, D_ARMED] = 1
        lg = math.log(mean) if mean > 0.0 else -math.inf
        _ring_push(logs, i, dint, D_LOWS_START, span, lg)
        if m_len == sigma + 1:
            diff = _mean_difference(means, i, m_start, m_len, sigma + 1, sigma)
            if abs(diff) > dflt[i, D_MAX_DIFF]:
                dflt[i, D_MAX_DIFF] = abs(diff)
        l_start = dint[i, D_LOWS_START]
        l_len = dint[i, D_LOWS_LEN]
        # ``_lows`` and ``_logs`` are deques of one length: one ring position for both
        last = (l_start + l_len - 1) % span
        lows[i, last] = mean
        gate_open = kind != KIND_GATED or dint[i, D_GATE_BAD] > 0
        if gate_open and dint[i, D_ARMED] != 0 and l_len == span and dflt[i, D_MAX_MEAN] > 0.0:
            level = dprm[i, 2] * dflt[i, D_MAX_MEAN]
            low = lows[i, l_start]
            for k in range(1, l_len):
                x = lows[i, (l_start + k) % span]
                if x < low:
                    low = x
            if low >= level:
                n = l_len
                half = (n - 1) / 2.0
                # sum((i - half) * y for i, y in enumerate(logs)), as CPython sums it
                f = 0.0 + (0 - half) * logs[i, l_start]
                c = 0.0
                for k in range(1, n):
                    f, c = _sum_add(f, c, (k - half) * logs[i, (l_start + k) % span], neumaier)
                slope = _sum_total(f, c, neumaier) / (n * (n * n - 1) / 12.0)
                fired = slope >= 0.0
    else:
        paper = kind == KIND_PAPER
        if not paper:
            if mean < dflt[i, D_MIN_MEAN]:
                dflt[i, D_MIN_MEAN] = mean
            if dint[i, D_ARMED] == 0 and mean <= (1.0 - drop) * dflt[i, D_MAX_MEAN]:
                dint[i, D_ARMED] = 1
            if mean - dflt[i, D_MIN_MEAN] > tau * dflt[i, D_MAX_MEAN]:
                dint[i, D_HELD] += 1
            else:
                dint[i, D_HELD] = 0
        if m_len == sigma + 1:
            diff = _mean_difference(means, i, m_start, m_len, sigma + 1, sigma)
            if abs(diff) > dflt[i, D_MAX_DIFF]:
                dflt[i, D_MAX_DIFF] = abs(diff)
            flat = abs(diff) <= tau * dflt[i, D_MAX_DIFF]
            if paper:
                fired = flat and mean > tau * dflt[i, D_MAX_MEAN]
            else:
                fired = flat and dint[i, D_ARMED] != 0 and dint[i, D_HELD] > sigma
    if fired:
        fire_i[0] = dint[i, D_HELD]
        fire_i[1] = dint[i, D_LOWS_LEN]
        fire_i[2] = dint[i, D_COUNT]
        fire_i[3] = dint[i, D_GATE_BAD]
        fire_f[0] = mean
        fire_f[1] = dflt[i, D_MIN_MEAN]
        fire_f[2] = dflt[i, D_MAX_MEAN]
        fire_f[3] = diff
        fire_f[4] = dflt[i, D_MAX_DIFF]
        fire_f[5] = slope
    return fired


@_jit
def _expand(
    q: F64,
    qtmp: F64,
    i: int,
    na: int,
    ag: I64,
    lflags: I64,
    nkeys_next: I64,
    parents: I64,
) -> None:
    """The one-leap expansion: every new key's row copied from its parent's (eq. 3.3), the
    focus exhausted. A lazy table copies nothing (:func:`_lazy_stage`)."""
    before = ag[i, AG_NKEYS]
    after = nkeys_next[i]
    if lflags[i, LF_LAZY] == 0:
        for k in range(before * na):
            qtmp[k] = q[i, k]
        for k in range(after):
            p = parents[i, k]
            for a in range(na):
                q[i, k * na + a] = qtmp[p * na + a]
    ag[i, AG_NKEYS] = after
    ag[i, AG_STAGE] = 1
    ag[i, AG_CAN_EXPAND] = 0


# Region focus arrays ``rg``: (sizes (N,), comp (N, N): 1 where a component is added, seen (N, S):
# 1 where a local state sees them (one-leap foci too), nb (N, S, K) and nbn (N, S): the
# neighbour table, mark (N, S): scratch, unloc (N,): 1 if a verdict without states expands every
# state).


@_jit
def _region_plan(
    i: int, states: I64, n_states: int, localised: bool, off: I64, strides: I64, rg: Any
) -> int:
    """``RegionFocus.propose`` (``grow=True``): mark the states a verdict expands (named ones,
    their neighbours, minus those already expanded), put the new map in stage 1 of ``off`` and
    ``strides``; return its number of keys, or -1 if the verdict expands nothing."""
    sizes, comp, seen, nb, nbn, mark, unloc = rg
    n = sizes.shape[0]
    n_own = sizes[i]
    for s in range(n_own):
        mark[i, s] = 0
    if localised:
        for k in range(n_states):
            st = states[k]
            mark[i, st] = 1
            for t in range(nbn[i, st]):
                mark[i, nb[i, st, t]] = 1
    elif unloc[i] != 0:
        for s in range(n_own):
            mark[i, s] = 1
    anything = False
    for s in range(n_own):
        if seen[i, s] != 0:
            mark[i, s] = 0
        elif mark[i, s] != 0:
            anything = True
    if not anything:
        return -1
    total = 0
    for s in range(n_own):
        off[i, 1, s] = total
        stride = 1
        sees = seen[i, s] != 0 or mark[i, s] != 0
        for j in range(n - 1, -1, -1):
            if sees and comp[i, j] != 0:
                strides[i, 1, s, j] = stride
                stride *= sizes[j]
            else:
                strides[i, 1, s, j] = 0
        total += stride
    return total


@_jit
def _region_commit(
    q: F64,
    qtmp: F64,
    i: int,
    na: int,
    ag: I64,
    nkeys_next: I64,
    off: I64,
    strides: I64,
    rg: Any,
    lazy: bool,
) -> None:
    """The region expansion planned by :func:`_region_plan`: a newly expanded state's keys all
    start from its old row (eq. 3.3), the other states' rows move to their new keys."""
    sizes, seen, mark = rg[0], rg[2], rg[5]
    n = sizes.shape[0]
    n_own = sizes[i]
    after = nkeys_next[i]
    if not lazy:  # a lazy table copies nothing (_lazy_stage)
        for k in range(ag[i, AG_NKEYS] * na):
            qtmp[k] = q[i, k]
        for s in range(n_own):
            old = off[i, 0, s]
            new = off[i, 1, s]
            end = off[i, 1, s + 1] if s + 1 < n_own else after
            for t in range(end - new):
                src = (old + t if seen[i, s] != 0 else old) * na
                for a in range(na):
                    q[i, (new + t) * na + a] = qtmp[src + a]
    left = False
    for s in range(n_own):
        off[i, 0, s] = off[i, 1, s]
        for j in range(n):
            strides[i, 0, s, j] = strides[i, 1, s, j]
        if mark[i, s] != 0:
            seen[i, s] = 1
        if seen[i, s] == 0:
            left = True
    ag[i, AG_NKEYS] = after
    if not left:
        ag[i, AG_CAN_EXPAND] = 0


@_jit
def _record_event(
    i: int,
    trial: int,
    ag: I64,
    nkeys_next: I64,
    ctl: I64,
    ev_int: I64,
    ev_flt: F64,
    fire_i: I64,
    fire_f: F64,
) -> None:
    e = ctl[CTL_EVENTS]
    if e >= ev_int.shape[0]:
        raise RuntimeError("asf.engine: expansion event capacity exceeded")
    ev_int[e, 0] = i
    ev_int[e, 1] = trial
    ev_int[e, 2] = ag[i, AG_STEP]
    ev_int[e, 3] = ag[i, AG_STEPS]
    ev_int[e, 4] = ag[i, AG_NKEYS]
    ev_int[e, 5] = nkeys_next[i]
    ev_int[e, 6] = fire_i[0]
    ev_int[e, 7] = fire_i[1]
    ev_int[e, 8] = fire_i[2]
    ev_int[e, 9] = fire_i[3]
    for c in range(EV_FLT):
        ev_flt[e, c] = fire_f[c]
    ctl[CTL_EVENTS] = e + 1


# Per-state detector arrays ``ps`` (:mod:`asf.engine._perstate`): (prm, ipr, win, sgn, means,
# tint, tflt, order, meta, fire_s, fire_f, log_s, log_f); ``log_s``/``log_f`` keep the fired
# states of every verdict that expanded, for the accounts written back (``ctl[CTL_LOG]`` used).
KIND_PER_STATE = 5


@_jit_inline
def _observe(
    i: int,
    total: float,
    changed: int,
    delta: float,
    n_states: int,
    eid: int,
    reward: float,
    lflags: I64,
    bs_state: I64,
    bs_cnt: I64,
    bs_sum: F64,
    dprm: F64,
    dipr: I64,
    dint: I64,
    dflt: F64,
    win: F64,
    means: F64,
    lows: F64,
    logs: F64,
    neumaier: bool,
    g_last: F64,
    g_pos: I64,
    g_order: I64,
    fire_i: I64,
    fire_f: F64,
    ps: Any,
) -> int:
    """The detector's look at one update: the number of states a verdict names (per-state
    detector), 1 for a verdict of the others, 0 for none. Inlined where it is called: it runs
    at every step, and a call with this many arrays costs more than its work."""
    if dipr[i, 0] == KIND_PER_STATE:
        prm, ipr, pwin, psgn, pmeans, tint, tflt, order, meta, fire_s, fire_f_ps, _ls, _lf = ps
        return int(
            _perstate.ps_observe(
                i, fire_s.shape[0], lflags[i, LF_BY_STATE] != 0, delta, total, changed,
                bs_state, n_states, bs_sum, bs_cnt, prm, ipr, pwin, psgn, pmeans, tint, tflt,
                order, meta, neumaier, fire_s, fire_f_ps,
            )
        )  # fmt: skip
    fired = _det_observe(
        i, total, changed, eid, reward, dprm, dipr, dint, dflt, win, means, lows, logs,
        neumaier, g_last, g_pos, g_order, fire_i, fire_f,
    )  # fmt: skip
    return 1 if fired else 0


@_jit
def _on_verdict(
    i: int,
    trial: int,
    n_fired: int,
    q: F64,
    qtmp: F64,
    na: int,
    ag: I64,
    lflags: I64,
    nkeys_next: I64,
    parents: I64,
    off: I64,
    strides: I64,
    tr_eid: I64,
    tr_pos: I64,
    dipr: I64,
    dint: I64,
    dflt: F64,
    g_pos: I64,
    g_order: I64,
    fire_i: I64,
    fire_f: F64,
    ctl: I64,
    ev_int: I64,
    ev_flt: F64,
    rg: Any,
    ps: Any,
    hkey: I64,
) -> bool:
    """``Agent._expand`` on a verdict (the focus not exhausted): the focus expands or
    declines; on an expansion the event is recorded, traces are dropped and the detector reset.
    Returns whether the focus expanded (the caller's key is then stale)."""
    kind = dipr[i, 0]
    localised = kind == KIND_PER_STATE and lflags[i, LF_BY_STATE] != 0
    focus = ag[i, AG_FOCUS]
    if focus == FOCUS_REGION:
        after = _region_plan(i, ps[9], n_fired, localised, off, strides, rg)
        if after < 0:
            return False  # declined: nothing changes, the detector is not reset
        nkeys_next[i] = after
    if kind == KIND_PER_STATE:
        fire_s, fire_f_ps, log_s, log_f = ps[9], ps[10], ps[11], ps[12]
        start = ctl[CTL_LOG]
        if start + n_fired > log_s.shape[0]:
            raise RuntimeError("asf.engine: verdict log capacity exceeded")
        for k in range(n_fired):
            log_s[start + k] = fire_s[k]
            for c in range(5):
                log_f[start + k, c] = fire_f_ps[k, c]
        ctl[CTL_LOG] = start + n_fired
        fire_i[0] = start
        fire_i[1] = n_fired
        fire_i[2] = ps[8][i, 1]
        fire_i[3] = localised
    _record_event(i, trial, ag, nkeys_next, ctl, ev_int, ev_flt, fire_i, fire_f)
    lazy = lflags[i, LF_LAZY] != 0
    if focus == FOCUS_REGION:
        _region_commit(q, qtmp, i, na, ag, nkeys_next, off, strides, rg, lazy)
    else:
        _expand(q, qtmp, i, na, ag, lflags, nkeys_next, parents)
        for s in range(rg[0][i]):  # every state sees the others now
            rg[2][i, s] = 1
    if lazy:
        _lazy_stage(i, ag, hkey)
    _clear_traces(ag, tr_eid, tr_pos, i)
    if kind == KIND_PER_STATE:
        _perstate.ps_reset(i, ps[9].shape[0], ps[7], ps[8], ps[5])
    elif kind != KIND_NEVER:
        _det_reset(i, dipr, dint, dflt, g_pos, g_order)
    return True


@_jit
def _resolve(pos: I64, prop: I64, hit: B1, bad: B1, n: int) -> bool:
    """``GridWorld._resolve``: put colliding agents back; ``True`` where Python returns a list
    (even an all-false one), ``False`` where it returns ``None``."""
    if n == 2:
        if prop[0] != prop[1] and not (prop[0] == pos[1] and prop[1] == pos[0]):
            return False
    else:
        distinct = True
        for a in range(n):
            for b in range(a):
                if prop[a] == prop[b]:
                    distinct = False
        if distinct:
            swap = False
            for a in range(n):
                if prop[a] != pos[a]:
                    first = -1
                    for b in range(n):
                        if pos[b] == prop[a]:
                            first = b
                            break
                    if first >= 0 and prop[first] == pos[a]:
                        swap = True
            if not swap:
                return False
    for a in range(n):
        hit[a] = False
    while True:
        anybad = False
        for a in range(n):
            bad[a] = False
        for a in range(n):
            for b in range(a):
                if prop[a] == prop[b]:
                    bad[a] = True
                    bad[b] = True
        for a in range(n):
            if prop[a] != pos[a]:
                last = -1  # {cell: agent} keeps the last agent on a cell
                for b in range(n):
                    if pos[b] == prop[a]:
                        last = b
                if last >= 0 and last != a and prop[last] == pos[a]:
                    bad[a] = True
                    bad[last] = True
        for a in range(n):
            if bad[a]:
                anybad = True
                hit[a] = True
                prop[a] = pos[a]
        if not anybad:
            return True


@_jit
def run_kernel(
    ctl: I64,
    n_trials: int,
    max_steps: int,
    greedy_cap: int,
    u: F64,
    moves: I64,
    starts: I64,
    goals: I64,
    rew: F64,
    env_pos: I64,
    env_fin: B1,
    env_coll: I64,
    q: F64,
    na: int,
    off: I64,
    strides: I64,
    parents: I64,
    nkeys_next: I64,
    lp: F64,
    lflags: I64,
    ag: I64,
    last_joint: I64,
    tr_eid: I64,
    tr_key: I64,
    tr_act: I64,
    tr_e: F64,
    tr_pos: I64,
    dprm: F64,
    dipr: I64,
    dint: I64,
    dflt: F64,
    win: F64,
    means: F64,
    lows: F64,
    logs: F64,
    neumaier: bool,
    eps: F64,
    out_steps: I64,
    out_ret: F64,
    out_reached: B1,
    out_coll: I64,
    out_qent: I64,
    ev_int: I64,
    ev_flt: F64,
    work_i: I64,
    work_f: F64,
    work_b: B1,
    fire_i: I64,
    fire_f: F64,
    qtmp: F64,
    g_last: F64,
    g_pos: I64,
    g_order: I64,
    hkey: I64,
    hrow: I64,
    rowkey: I64,
    tr_st: I64,
    bs_state: I64,
    bs_cnt: I64,
    bs_sum: F64,
    rg: Any,
    ps: Any,
    rules: bool,
    shared_cells: B1,
    rule_rew: F64,
    rule_flags: I64,
    ckp: I64,
) -> int:
    """Run trials ``ctl[0] ..`` of ``runner._run``: learning trials ``1 .. n_trials``, then the
    greedy trial ``n_trials + 1`` if ``greedy_cap > 0``.

    Returns 0 when every trial has run, 1 when the uniforms left might not cover the next trial
    (``ctl[0]`` is then that trial; refill ``u`` from ``ctl[1]`` on and call again), 2 when a
    lazy table might run out of rows in it (grow the pool and the hash arrays, call again).
    """
    n = starts.shape[0]
    last_trial = n_trials + 1 if greedy_cap > 0 else n_trials
    actions = work_i[0]
    prop = work_i[1]
    active = work_i[2]
    still = work_i[3]
    rewards = work_f[0]
    returns = work_f[1]
    arrived = work_b[0]
    hit = work_b[1]
    reached = work_b[2]
    bad = work_b[3]
    bumped = work_b[4]
    waiting = work_b[5]
    step_r = rew[0]
    coll_r = rew[1]
    goal_r = rew[2]
    while ctl[CTL_TRIAL] <= last_trial:
        trial = ctl[CTL_TRIAL]
        learn = trial <= n_trials
        cap = max_steps if learn else greedy_cap
        # at most two uniforms per decision, one decision per agent and step (and at the start)
        if u.shape[0] - ctl[CTL_UPOS] < 2 * n * (cap + 1):
            return 1
        # at most one new row per decision, and one after an expansion
        for i in range(n):
            if lflags[i, LF_LAZY] != 0 and ag[i, AG_ROWS] + cap + 3 > rowkey.shape[2]:
                return 2
        # env.reset
        for i in range(n):
            env_pos[i] = starts[i]
            env_fin[i] = False
        env_coll[0] = 0
        # Agent.start_trial, agent by agent
        for i in range(n):
            ag[i, AG_STEP] = 0
            _clear_traces(ag, tr_eid, tr_pos, i)
            ag[i, AG_TRIAL_STEP] = 0
            key = _key(off, strides, i, ag[i, AG_STAGE], env_pos, n)
            ag[i, AG_KEY] = key
            for j in range(n):
                last_joint[i, j] = env_pos[j]
            base = na * key
            if lflags[i, LF_LAZY] != 0:
                base = na * _row(q, i, na, key, env_pos, ag, lp, hkey, hrow, rowkey, ckp, rg)
            if learn:
                a, _g = _select(q, i, base, na, eps[i, trial], u, ctl)
            else:
                a = _greedy(q, i, base, na, _row_max(q, i, base, na), u, ctl)
            ag[i, AG_ACTION] = a
            actions[i] = a
        n_active = n
        for i in range(n):
            active[i] = i
            returns[i] = 0.0
            reached[i] = False
        steps = 0
        while steps < cap:
            if rules:  # GridWorld._step_rules
                if _world.step_rules(
                    env_pos, env_fin, actions, prop, rewards, arrived, hit, bumped, waiting, bad,
                    moves, goals, shared_cells, rule_rew, rule_flags,
                ):  # fmt: skip
                    env_coll[0] += 1
            else:  # GridWorld.step (default rules)
                for i in range(n):
                    prop[i] = env_pos[i] if env_fin[i] else moves[i, env_pos[i], actions[i]]
                collided = _resolve(env_pos, prop, hit, bad, n) if n > 1 else False
                if collided:
                    env_coll[0] += 1
                for i in range(n):
                    rewards[i] = 0.0
                    arrived[i] = False
                    if env_fin[i]:
                        continue
                    if prop[i] == goals[i]:
                        rewards[i] = goal_r
                        arrived[i] = True
                        env_fin[i] = True
                    elif collided and hit[i]:
                        rewards[i] = coll_r
                    else:
                        rewards[i] = step_r
                for i in range(n):
                    env_pos[i] = prop[i]
            steps += 1
            n_still = 0
            for idx in range(n_active):
                i = active[idx]
                r = rewards[i]
                returns[i] += r
                here = arrived[i]
                # Agent.observe
                ag[i, AG_STEP] += 1
                if not learn:
                    if here:
                        actions[i] = 0
                        reached[i] = True
                        continue
                    key = _key(off, strides, i, ag[i, AG_STAGE], env_pos, n)
                    base = na * key
                    if lflags[i, LF_LAZY] != 0:
                        base = na * _row(
                            q, i, na, key, env_pos, ag, lp, hkey, hrow, rowkey, ckp, rg,
                        )  # fmt: skip
                    a = _greedy(q, i, base, na, _row_max(q, i, base, na), u, ctl)
                    ag[i, AG_ACTION] = a
                    actions[i] = a
                    still[n_still] = i
                    n_still += 1
                    continue
                ag[i, AG_STEPS] += 1
                if here:
                    k0 = ag[i, AG_KEY]
                    if lflags[i, LF_LAZY] != 0:
                        k0 = _row(
                            q, i, na, k0, last_joint[i], ag, lp, hkey, hrow, rowkey, ckp, rg,
                        )  # fmt: skip
                    total, changed, delta, n_states = _update(
                        q, i, na, k0, ag[i, AG_ACTION], r, k0, False, True,
                        lp, lflags, ag, tr_eid, tr_key, tr_act, tr_e, tr_pos,
                        last_joint[i, i], tr_st, bs_state, bs_cnt, bs_sum,
                    )  # fmt: skip
                    n_fired = _observe(
                        i, total, changed, delta, n_states, k0 * na + ag[i, AG_ACTION], r, lflags,
                        bs_state, bs_cnt, bs_sum, dprm, dipr, dint, dflt, win, means, lows, logs,
                        neumaier, g_last, g_pos, g_order, fire_i, fire_f, ps,
                    )  # fmt: skip
                    if n_fired > 0 and ag[i, AG_CAN_EXPAND] != 0:
                        _on_verdict(
                            i, trial, n_fired, q, qtmp, na, ag, lflags, nkeys_next, parents, off,
                            strides, tr_eid, tr_pos, dipr, dint, dflt, g_pos, g_order, fire_i,
                            fire_f, ctl, ev_int, ev_flt, rg, ps, hkey,
                        )  # fmt: skip
                    actions[i] = 0
                    reached[i] = True
                    continue
                key = _key(off, strides, i, ag[i, AG_STAGE], env_pos, n)
                lazy = lflags[i, LF_LAZY] != 0
                rn = key
                if lazy:
                    rn = _row(q, i, na, key, env_pos, ag, lp, hkey, hrow, rowkey, ckp, rg)
                a, greedy = _select(q, i, rn * na, na, eps[i, trial], u, ctl)
                r0 = ag[i, AG_KEY]
                if lazy:
                    r0 = _row(
                        q, i, na, r0, last_joint[i], ag, lp, hkey, hrow, rowkey, ckp, rg,
                    )  # fmt: skip
                total, changed, delta, n_states = _update(
                    q, i, na, r0, ag[i, AG_ACTION], r, rn, greedy, False,
                    lp, lflags, ag, tr_eid, tr_key, tr_act, tr_e, tr_pos,
                    last_joint[i, i], tr_st, bs_state, bs_cnt, bs_sum,
                )  # fmt: skip
                n_fired = _observe(
                    i, total, changed, delta, n_states, r0 * na + ag[i, AG_ACTION], r, lflags,
                    bs_state, bs_cnt, bs_sum, dprm, dipr, dint, dflt, win, means, lows, logs,
                    neumaier, g_last, g_pos, g_order, fire_i, fire_f, ps,
                )  # fmt: skip
                if (
                    n_fired > 0
                    and ag[i, AG_CAN_EXPAND] != 0
                    and _on_verdict(
                        i, trial, n_fired, q, qtmp, na, ag, lflags, nkeys_next, parents, off,
                        strides, tr_eid, tr_pos, dipr, dint, dflt, g_pos, g_order, fire_i,
                        fire_f, ctl, ev_int, ev_flt, rg, ps, hkey,
                    )
                ):  # fmt: skip
                    key = _key(off, strides, i, ag[i, AG_STAGE], env_pos, n)
                ag[i, AG_KEY] = key
                for j in range(n):
                    last_joint[i, j] = env_pos[j]
                ag[i, AG_ACTION] = a
                actions[i] = a
                still[n_still] = i
                n_still += 1
            if n_still == 0:
                break
            n_active = n_still
            for idx in range(n_still):
                active[idx] = still[idx]
        t = trial - 1
        out_steps[t] = steps
        out_coll[t] = env_coll[0]
        for i in range(n):
            out_ret[t, i] = returns[i]
            out_reached[t, i] = reached[i]
            if lflags[i, LF_LAZY] != 0:
                out_qent[t, i] = (ag[i, AG_ROWS] - ag[i, AG_ROW0]) * na
            else:
                out_qent[t, i] = ag[i, AG_NKEYS] * na
        ctl[CTL_TRIAL] = trial + 1
    return 0


# The per-state detector's kernels use the helpers above (imported here, at the end, as they
# import this module's names); numba resolves them when run_kernel is first compiled.
from asf.engine import _perstate, _world  # noqa: E402  (not their names: either may come first)
