"""The per-state ΔQ analysis as a numba kernel.

:func:`ps_observe` mirrors :meth:`asf.detectors.PerStateDeltaQDetector.observe` (with
``record=False``) operation by operation: the same observations give the same verdicts, the same
fired states in the same order, bit-identical floats (window sums as CPython's ``sum()`` forms
them, :func:`asf.engine.compiled._ring_sum`), and the same track dictionary -- contents and
insertion order (a track is deleted when its state fires and comes back at the end of the
dictionary with the state's next value).

Layouts (``n`` agents, ``n_own`` own local states, ``T = n_own + 1`` tracks per agent: track
``s < n_own`` is local state ``s``, track ``n_own`` the unlocalised one, the dictionary key
``None``; agent ``i``'s track ``s`` is row ``i * T + s`` of the per-track arrays):

``bs_state``, int64 ``[n, T]``; ``bs_sum``, float64 ``[n, T]``; ``bs_cnt``, int64 ``[n, T]``
    One update's ``UpdateStats.by_state``: its states in the dictionary's order in
    ``bs_state[i, :bs_n]``, state ``s``'s ``(change, n)`` in ``bs_sum[i, s]``, ``bs_cnt[i, s]``
    (:func:`ps_by_state` fills them from a dictionary).
``prm``, float64 ``[n, 2]``; ``ipr``, int64 ``[n, 2]``
    ``(tau, drift)`` (``drift < 0``: ``None``, no oscillation condition) and ``(w, sigma)``.
``win``, ``sgn``, float64 ``[n * T, w_max]``; ``means``, float64 ``[n * T, sigma_max + 1]``
    The deques ``window``, ``signed`` and ``means`` of each track, as rings of capacity ``w``,
    ``w`` and ``sigma + 1``.
``tint``, int64 ``[n * T, 9]``; ``tflt``, float64 ``[n * T, 2]``
    Per track: ring starts and lengths, ``count``, ``next_sample``, whether the track exists
    (columns ``TR_*``); ``max_mean``, ``max_diff`` (columns ``TF_*``).
``order``, int64 ``[n, T]``; ``meta``, int64 ``[n, 2]``
    The tracks in the dictionary's insertion order (``order[i, :meta[i, 0]]``) and the
    observation count ``meta[i, 1]`` (``_count``).
``fire_s``, int64 ``[T]``; ``fire_f``, float64 ``[T, 5]``
    Outputs: the fired states in order (``n_own`` for ``None``) and what each reason quotes,
    ``(mean, max_mean, diff, max_diff, drift)``.

Every array is allocated by the caller (:func:`ps_alloc`): nothing is allocated in the kernels,
which run without numba's runtime.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from asf.detectors.per_state import PerStateDeltaQDetector
from asf.engine.compiled import F64, I64, _jit, _mean_difference, _ring_push, _ring_sum

#: Nothing here is public API.
__all__: list[str] = []

#: Columns of ``tint``.
TR_WIN_START = 0
TR_WIN_LEN = 1
TR_SGN_START = 2
TR_SGN_LEN = 3
TR_MEANS_START = 4
TR_MEANS_LEN = 5
TR_COUNT = 6
TR_NEXT = 7
TR_EXISTS = 8
TR_COLS = 9
#: Columns of ``tflt``.
TF_MAX_MEAN = 0
TF_MAX_DIFF = 1
#: Columns of ``meta``.
META_N = 0
META_COUNT = 1
#: Columns of ``fire_f``.
FIRE_COLS = 5

#: What :func:`ps_reason` reads of one fired state: ``(state, mean, max_mean, diff, max_diff,
#: drift)``, ``state`` ``None`` for the unlocalised track.
Fired = tuple[int | None, float, float, float, float, float]


@_jit
def _ps_delete(i: int, T: int, s: int, order: I64, meta: I64, tint: I64) -> None:
    """``del tracks[s]``: the track goes, the later ones move up in the insertion order."""
    tint[i * T + s, TR_EXISTS] = 0
    n = meta[i, META_N]
    k = 0
    while order[i, k] != s:
        k += 1
    for j in range(k + 1, n):
        order[i, j - 1] = order[i, j]
    meta[i, META_N] = n - 1


@_jit
def _ps_push(
    i: int,
    T: int,
    s: int,
    dq: float,
    sign: float,
    prm: F64,
    ipr: I64,
    win: F64,
    sgn: F64,
    means: F64,
    tint: I64,
    tflt: F64,
    order: I64,
    meta: I64,
    neumaier: bool,
    fire_f: F64,
    k: int,
) -> bool:
    """One value into track ``s`` (``_push`` and the inlined loop body of ``observe``), and
    ``_sample`` when it is due; ``True`` if the state fired (its quotes then in ``fire_f[k]``,
    its track deleted)."""
    w = ipr[i, 0]
    sigma = ipr[i, 1]
    r = i * T + s
    if tint[r, TR_EXISTS] == 0:
        # tracks[s] = _Track(w, sigma): at the end of the insertion order
        for c in range(TR_COLS):
            tint[r, c] = 0
        tint[r, TR_NEXT] = w + w // sigma
        tint[r, TR_EXISTS] = 1
        tflt[r, TF_MAX_MEAN] = 0.0
        tflt[r, TF_MAX_DIFF] = 0.0
        n = meta[i, META_N]
        order[i, n] = s
        meta[i, META_N] = n + 1
    _ring_push(win, r, tint, TR_WIN_START, w, dq)
    _ring_push(sgn, r, tint, TR_SGN_START, w, sign * dq)
    tint[r, TR_COUNT] += 1
    if tint[r, TR_COUNT] != tint[r, TR_NEXT]:
        return False
    tint[r, TR_NEXT] += w // sigma
    # _sample
    tau = prm[i, 0]
    limit = prm[i, 1]
    n_win = tint[r, TR_WIN_LEN]
    total = _ring_sum(win, r, tint[r, TR_WIN_START], n_win, w, neumaier) if n_win > 0 else 0.0
    mean = total / w
    drift = 1.0
    if total > 0.0:
        n_sgn = tint[r, TR_SGN_LEN]
        signed = _ring_sum(sgn, r, tint[r, TR_SGN_START], n_sgn, w, neumaier) if n_sgn > 0 else 0.0
        drift = abs(signed) / total
    _ring_push(means, r, tint, TR_MEANS_START, sigma + 1, mean)
    if mean > tflt[r, TF_MAX_MEAN]:
        tflt[r, TF_MAX_MEAN] = mean
    m_len = tint[r, TR_MEANS_LEN]
    if m_len != sigma + 1:
        return False
    diff = _mean_difference(means, r, tint[r, TR_MEANS_START], m_len, sigma + 1, sigma)
    if abs(diff) > tflt[r, TF_MAX_DIFF]:
        tflt[r, TF_MAX_DIFF] = abs(diff)
    fired = (
        abs(diff) <= tau * tflt[r, TF_MAX_DIFF]
        and mean > tau * tflt[r, TF_MAX_MEAN]
        and (limit < 0.0 or drift <= limit)
    )
    if not fired:
        return False
    fire_f[k, 0] = mean
    fire_f[k, 1] = tflt[r, TF_MAX_MEAN]
    fire_f[k, 2] = diff
    fire_f[k, 3] = tflt[r, TF_MAX_DIFF]
    fire_f[k, 4] = drift
    _ps_delete(i, T, s, order, meta, tint)
    return True


@_jit
def ps_observe(
    i: int,
    T: int,
    localised: bool,
    delta: float,
    total: float,
    changed: int,
    bs_state: I64,
    bs_n: int,
    bs_sum: F64,
    bs_cnt: I64,
    prm: F64,
    ipr: I64,
    win: F64,
    sgn: F64,
    means: F64,
    tint: I64,
    tflt: F64,
    order: I64,
    meta: I64,
    neumaier: bool,
    fire_s: I64,
    fire_f: F64,
) -> int:
    """``PerStateDeltaQDetector.observe`` of agent ``i``'s detector; the number of fired states
    (0: no verdict), their ids in ``fire_s`` (``T - 1`` for ``None``) and what their reasons
    quote in ``fire_f`` (layouts: module docstring).

    ``localised``: ``by_state is not None and det.localise``; ``delta`` the update's
    ``td_error``; ``total``, ``changed`` its ``abs_change``, ``n_changed`` (the unlocalised
    path); ``neumaier``: ``sum()`` is Neumaier-compensated (Python 3.12 on).
    """
    meta[i, META_COUNT] += 1
    sign = 1.0 if delta > 0.0 else (-1.0 if delta < 0.0 else 0.0)
    if not localised:
        if changed == 0:
            return 0
        if _ps_push(
            i, T, T - 1, total / changed, sign, prm, ipr, win, sgn, means, tint, tflt, order,
            meta, neumaier, fire_f, 0,
        ):  # fmt: skip
            fire_s[0] = T - 1
            return 1
        return 0
    nf = 0
    for k in range(bs_n):
        s = bs_state[i, k]
        n = bs_cnt[i, s]
        if n == 0:
            continue
        if _ps_push(
            i, T, s, bs_sum[i, s] / n, sign, prm, ipr, win, sgn, means, tint, tflt, order,
            meta, neumaier, fire_f, nf,
        ):  # fmt: skip
            fire_s[nf] = s
            nf += 1
    return nf


@_jit
def ps_reset(i: int, T: int, order: I64, meta: I64, tint: I64) -> None:
    """``PerStateDeltaQDetector.reset`` of agent ``i``'s detector: no tracks, count 0."""
    for s in range(T):
        tint[i * T + s, TR_EXISTS] = 0
    meta[i, META_N] = 0
    meta[i, META_COUNT] = 0


# -- the Python side ----------------------------------------------------------------------------


def ps_alloc(
    dets: Sequence[PerStateDeltaQDetector | None], n_own: int
) -> dict[str, npt.NDArray[Any]]:
    """Every array of :func:`ps_observe` for ``len(dets)`` agents with ``n_own`` local states
    each, holding each detector's current state (``None``: an agent without this detector,
    whose rows stay empty). Keys: the argument names of :func:`ps_observe`."""
    n = len(dets)
    T = n_own + 1
    present = [d for d in dets if d is not None]
    w_max = max((d.w for d in present), default=1)
    sigma_max = max((d.sigma for d in present), default=1)
    a: dict[str, npt.NDArray[Any]] = {
        "bs_state": np.zeros((n, T), dtype=np.int64),
        "bs_sum": np.zeros((n, T), dtype=np.float64),
        "bs_cnt": np.zeros((n, T), dtype=np.int64),
        "prm": np.zeros((n, 2), dtype=np.float64),
        "ipr": np.zeros((n, 2), dtype=np.int64),
        "win": np.zeros((n * T, w_max), dtype=np.float64),
        "sgn": np.zeros((n * T, w_max), dtype=np.float64),
        "means": np.zeros((n * T, sigma_max + 1), dtype=np.float64),
        "tint": np.zeros((n * T, TR_COLS), dtype=np.int64),
        "tflt": np.zeros((n * T, 2), dtype=np.float64),
        "order": np.zeros((n, T), dtype=np.int64),
        "meta": np.zeros((n, 2), dtype=np.int64),
        "fire_s": np.zeros(T, dtype=np.int64),
        "fire_f": np.zeros((T, FIRE_COLS), dtype=np.float64),
    }
    for i, det in enumerate(dets):
        if det is not None:
            ps_load(det, i, T, a)
    return a


def ps_load(
    det: PerStateDeltaQDetector, i: int, T: int, arrays: Mapping[str, npt.NDArray[Any]]
) -> None:
    """Write ``det``'s parameters and state (``det.state_dict()``) into agent ``i``'s rows
    (rings from position 0)."""
    if det.record:
        raise ValueError("the compiled per-state analysis does not record samples")
    win, sgn, means = arrays["win"], arrays["sgn"], arrays["means"]
    tint, tflt, order, meta = arrays["tint"], arrays["tflt"], arrays["order"], arrays["meta"]
    if det.w > win.shape[1] or det.sigma + 1 > means.shape[1]:
        raise ValueError("ps_load: the ring arrays are too narrow for this detector")
    arrays["prm"][i] = (det.tau, -1.0 if det.drift is None else det.drift)
    arrays["ipr"][i] = (det.w, det.sigma)
    state = det.state_dict()
    for s in range(T):
        tint[i * T + s] = 0
        tflt[i * T + s] = 0.0
    tracks = state["tracks"]
    for k, (s, rec) in enumerate(tracks):
        if s is not None and not 0 <= s < T - 1:
            raise ValueError(f"ps_load: state {s} outside 0 .. {T - 2}")
        idx = T - 1 if s is None else int(s)
        r = i * T + idx
        for buf, name, col in ((win, "window", TR_WIN_START), (sgn, "signed", TR_SGN_START)):
            vals = rec[name]
            buf[r, : len(vals)] = vals
            tint[r, col + 1] = len(vals)
        means[r, : len(rec["means"])] = rec["means"]
        tint[r, TR_MEANS_LEN] = len(rec["means"])
        tint[r, TR_COUNT] = rec["count"]
        tint[r, TR_NEXT] = rec["next_sample"]
        tint[r, TR_EXISTS] = 1
        tflt[r, TF_MAX_MEAN] = rec["max_mean"]
        tflt[r, TF_MAX_DIFF] = rec["max_diff"]
        order[i, k] = idx
    meta[i, META_N] = len(tracks)
    meta[i, META_COUNT] = state["count"]


def _ring(buf: F64, r: int, start: int, length: int, cap: int) -> list[float]:
    return [float(buf[r, (start + k) % cap]) for k in range(length)]


def ps_state(
    det: PerStateDeltaQDetector, i: int, T: int, arrays: Mapping[str, npt.NDArray[Any]]
) -> dict[str, Any]:
    """Agent ``i``'s state from the arrays, as ``det.state_dict()`` gives it (for
    ``det.load_state_dict``): tracks in insertion order, the count, no samples."""
    win, sgn, means = arrays["win"], arrays["sgn"], arrays["means"]
    tint, tflt, order, meta = arrays["tint"], arrays["tflt"], arrays["order"], arrays["meta"]
    w, cap_m = det.w, det.sigma + 1
    tracks = []
    for k in range(int(meta[i, META_N])):
        idx = int(order[i, k])
        r = i * T + idx
        t = tint[r]
        tracks.append(
            [
                None if idx == T - 1 else idx,
                {
                    "window": _ring(win, r, int(t[TR_WIN_START]), int(t[TR_WIN_LEN]), w),
                    "signed": _ring(sgn, r, int(t[TR_SGN_START]), int(t[TR_SGN_LEN]), w),
                    "means": _ring(means, r, int(t[TR_MEANS_START]), int(t[TR_MEANS_LEN]), cap_m),
                    "count": int(t[TR_COUNT]),
                    "next_sample": int(t[TR_NEXT]),
                    "max_mean": float(tflt[r, TF_MAX_MEAN]),
                    "max_diff": float(tflt[r, TF_MAX_DIFF]),
                },
            ]
        )
    return {"count": int(meta[i, META_COUNT]), "tracks": tracks, "samples": []}


def ps_by_state(
    i: int, by_state: Mapping[int, tuple[float, int]], arrays: Mapping[str, npt.NDArray[Any]]
) -> int:
    """Write one ``UpdateStats.by_state`` into agent ``i``'s ``bs_*`` rows; returns ``bs_n``."""
    bs_state, bs_sum, bs_cnt = arrays["bs_state"], arrays["bs_sum"], arrays["bs_cnt"]
    n_own = bs_state.shape[1] - 1
    for k, (s, (change, n)) in enumerate(by_state.items()):
        if not 0 <= s < n_own:
            raise ValueError(f"ps_by_state: state {s} outside 0 .. {n_own - 1}")
        bs_state[i, k] = s
        bs_sum[i, s] = change
        bs_cnt[i, s] = n
    return len(by_state)


def ps_fired(nf: int, T: int, fire_s: I64, fire_f: F64) -> list[Fired]:
    """The ``nf`` fired states of a :func:`ps_observe` call, as :func:`ps_reason` reads them."""
    out: list[Fired] = []
    for k in range(nf):
        s = int(fire_s[k])
        f = [float(x) for x in fire_f[k]]
        out.append((None if s == T - 1 else s, f[0], f[1], f[2], f[3], f[4]))
    return out


def ps_reason(det: PerStateDeltaQDetector, fired: Sequence[Fired]) -> str:
    """The verdict's reason, as ``observe`` joins ``_sample``'s reasons."""
    tau = det.tau
    reasons = []
    for state, mean, max_mean, diff, max_diff, drift in fired:
        where = "all states" if state is None else f"state {state}"
        reasons.append(
            f"{where}: mean ΔQ {float(mean):.4g} above τ·max {tau * float(max_mean):.4g}, "
            f"mean difference {float(diff):.3g} within ±τ·max {tau * float(max_diff):.3g}, "
            f"drift {float(drift):.2f}"
        )
    return "; ".join(reasons)
