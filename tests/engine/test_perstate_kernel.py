"""The compiled per-state analysis (:mod:`asf.engine._perstate`) equals
``PerStateDeltaQDetector.observe``.

A Python detector and the kernel are fed the same streams of :class:`~asf.stats.UpdateStats`
(states that sit on plateaus with changes of both signs, so that they fire again and again,
decays, noise, updates without per-state statistics, updates that changed nothing); after every
observation the verdicts (fired states, their order in the reason, the count) and the whole
state -- every float bit for bit, the tracks in the dictionary's insertion order -- must agree.

Without numba these tests skip, unless ``ASF_REQUIRE_EXTRAS=1`` (CI, which installs the ``fast``
extra), where a missing numba is a failure.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any
from unittest import mock

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

# compiled.py imports names from _perstate at its end, and _perstate imports compiled: import
# compiled first, as the engine does (importing _perstate first currently fails: the cycle)
import asf.engine.compiled  # noqa: F401
from asf.detectors import per_state
from asf.detectors.per_state import PerStateDeltaQDetector
from asf.engine._perstate import (
    ps_alloc,
    ps_by_state,
    ps_fired,
    ps_observe,
    ps_reason,
    ps_reset,
    ps_state,
)
from asf.stats import UpdateStats, Verdict
from tests import extras

extras.need("numba")

Arrays = dict[str, npt.NDArray[Any]]
NATIVE_NEUMAIER = sys.version_info >= (3, 12)


# -- CPython's sum() of floats, both ways (to test the flag the running Python does not use) ----


def _sum_plain(xs: Iterable[float]) -> float:
    """``sum()`` of floats before Python 3.12: left to right from the integer 0."""
    total: float = 0
    for x in xs:
        total = total + x
    return total


def _sum_neumaier(xs: Iterable[float]) -> float:
    """``sum()`` of floats from Python 3.12 on: Neumaier-compensated, the compensation added at
    the end when finite and non-zero."""
    it = iter(xs)
    try:
        f: float = 0 + next(it)
    except StopIteration:
        return 0
    c = 0.0
    for x in it:
        t = f + x
        if abs(f) >= abs(x):
            c += (f - t) + x
        else:
            c += (x - t) + f
        f = t
    if c and math.isfinite(c):
        f += c
    return f


@contextmanager
def python_sum(neumaier: bool | None) -> Iterator[bool]:
    """The detector's ``sum`` as CPython forms it with or without Neumaier's compensation
    (``None``: the running Python's own); yields the kernel's ``neumaier`` flag."""
    if neumaier is None:
        yield NATIVE_NEUMAIER
        return
    fn: Callable[[Iterable[float]], float] = _sum_neumaier if neumaier else _sum_plain
    with mock.patch.object(per_state, "sum", fn, create=True):
        yield neumaier


def test_neumaier_emulation_is_cpythons() -> None:
    """The emulation does what CPython 3.12's changelog says its ``sum()`` does (compensated:
    ``sum([0.1] * 10) == 1.0``), and on 3.12 or later it is the running Python's ``sum``."""
    assert _sum_neumaier([0.1] * 10) == 1.0 and _sum_plain([0.1] * 10) != 1.0
    assert _sum_neumaier([1e100, 1.0, -1e100]) == 1.0 and _sum_plain([1e100, 1.0, -1e100]) == 0
    assert _sum_neumaier([1.0, math.inf]) == math.inf  # an infinite compensation is not added
    rng = np.random.default_rng(0)
    for _ in range(200):
        xs = (rng.random(20) * 10.0 ** rng.integers(-8, 8, size=20)).tolist()
        native = sum(xs)
        emulated = _sum_neumaier(xs) if NATIVE_NEUMAIER else _sum_plain(xs)
        assert emulated.hex() == native.hex()


# -- driving both -------------------------------------------------------------------------------


def exact(obj: Any) -> Any:
    """``obj`` with every float replaced by its hex form (``-0.0`` differs from ``0.0``, an int
    from a float)."""
    if isinstance(obj, float):
        return ("float", obj.hex())
    if isinstance(obj, dict):
        return {k: exact(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [exact(v) for v in obj]
    return obj


def kernel_observe(
    det: PerStateDeltaQDetector, i: int, T: int, stats: UpdateStats, a: Arrays, neumaier: bool
) -> int:
    """``ps_observe`` of agent ``i`` on one update, as the integrator calls it."""
    localised = stats.by_state is not None and det.localise
    bs_n = ps_by_state(i, stats.by_state, a) if localised and stats.by_state is not None else 0
    return int(
        ps_observe(
            i, T, localised, float(stats.td_error), float(stats.abs_change),
            int(stats.n_changed), a["bs_state"], bs_n, a["bs_sum"], a["bs_cnt"], a["prm"],
            a["ipr"], a["win"], a["sgn"], a["means"], a["tint"], a["tflt"], a["order"],
            a["meta"], neumaier, a["fire_s"], a["fire_f"],
        )
    )  # fmt: skip


def check_verdict(
    det: PerStateDeltaQDetector, v: Verdict | None, nf: int, i: int, T: int, a: Arrays
) -> None:
    if v is None:
        assert nf == 0
        return
    assert nf > 0
    fired = ps_fired(nf, T, a["fire_s"], a["fire_f"])
    states = [f[0] for f in fired]
    assert len(set(states)) == nf
    if v.states is None:
        assert states == [None]
    else:
        assert None not in states
        assert frozenset(states) == v.states
    assert int(a["meta"][i, 1]) == v.step == det.count
    assert ps_reason(det, fired) == v.reason


def check_state(det: PerStateDeltaQDetector, i: int, T: int, a: Arrays) -> None:
    got = ps_state(det, i, T, a)
    want = det.state_dict()
    assert got == want
    assert exact(got) == exact(want)


def feed(
    dets: list[tuple[int, PerStateDeltaQDetector]],
    T: int,
    stream: list[UpdateStats],
    a: Arrays,
    neumaier: bool,
) -> int:
    """Every update to the Python detector of every agent ``(i, det)`` and to the kernel,
    compared after each; returns how many verdicts there were."""
    n_verdicts = 0
    for stats in stream:
        for i, det in dets:
            v = det.observe(stats)
            nf = kernel_observe(det, i, T, stats, a, neumaier)
            check_verdict(det, v, nf, i, T, a)
            check_state(det, i, T, a)
            n_verdicts += v is not None
    return n_verdicts


# -- streams ------------------------------------------------------------------------------------


@st.composite
def detectors(draw: st.DrawFn) -> PerStateDeltaQDetector:
    w = draw(st.sampled_from([4, 8, 16]))
    sigma = draw(st.sampled_from([d for d in (1, 2, 4, 8, 16) if w % d == 0]))
    tau = draw(st.sampled_from([0.1, 0.2, 0.5]) | st.floats(0.01, 0.99))
    drift = draw(st.sampled_from([None, 0.5, 1.0]))
    localise = draw(st.booleans())
    return PerStateDeltaQDetector(w=w, sigma=sigma, tau=tau, drift=drift, localise=localise)


@st.composite
def streams(draw: st.DrawFn, max_len: int = 300) -> tuple[int, list[UpdateStats]]:
    """``(n_own, updates)``: each own state on a plateau (fires repeatedly when the signs
    alternate), a decay, noise or zero changes; some updates without ``by_state``, some that
    changed nothing, TD errors of both signs and zero."""
    n_own = draw(st.integers(1, 4))
    length = draw(st.integers(1, max_len))
    modes = draw(
        st.lists(
            st.sampled_from(["plateau", "plateau", "decay", "noise", "zero"]),
            min_size=n_own,
            max_size=n_own,
        )
    )
    p_none = draw(st.sampled_from([0.0, 0.05, 0.3, 1.0]))
    p_unchanged = draw(st.sampled_from([0.0, 0.1]))
    signs = draw(st.sampled_from(["alternate", "alternate", "random", "positive", "zero"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    levels = rng.choice([1.0, 0.1, 0.01, 100.0, 3.7, 1e-5], size=n_own).tolist()
    out: list[UpdateStats] = []
    for t in range(length):
        if signs == "alternate":
            td = (1.0 if t % 2 else -1.0) * (0.0 if rng.random() < 0.05 else 0.25)
        elif signs == "random":
            td = float(rng.choice([-2.5, -1.0, 0.0, 0.5, 1.0]))
        else:
            td = 1.0 if signs == "positive" else 0.0
        if rng.random() < p_unchanged:
            out.append(
                UpdateStats(0.0, 0, by_state=None if rng.random() < 0.5 else {}, td_error=td)
            )
            continue
        by_state: dict[int, tuple[float, int]] | None = None
        total, changed = 0.0, 0
        if rng.random() >= p_none:
            by_state = {}
            k = int(rng.integers(0, n_own + 1))
            for s in rng.permutation(n_own)[:k].tolist():
                n = int(rng.choice([0, 1, 1, 1, 2, 3]))
                mode, level = modes[s], levels[s]
                if mode == "plateau":
                    dq = level
                elif mode == "decay":
                    dq = level * 0.97**t
                elif mode == "noise":
                    dq = abs(float(rng.normal(level, level)))
                else:
                    dq = 0.0
                change = dq * n
                by_state[s] = (change, n)
                total += change
                changed += n
        if by_state is None or rng.random() < 0.2:
            changed = int(rng.integers(0, 4))
            total = float(rng.choice(levels)) * changed * (1.0 + 0.1 * float(rng.random()))
        out.append(UpdateStats(total, changed, by_state=by_state, td_error=td))
    return n_own, out


# -- the property tests -------------------------------------------------------------------------


@settings(max_examples=60)
@given(
    problem=streams(),
    det0=detectors(),
    det1=detectors(),
    neumaier=st.sampled_from([None, False, True]),
)
def test_observe_bit_identical(
    problem: tuple[int, list[UpdateStats]],
    det0: PerStateDeltaQDetector,
    det1: PerStateDeltaQDetector,
    neumaier: bool | None,
) -> None:
    """Two agents with their own parameters (rings narrower than the arrays) on one stream."""
    n_own, stream = problem
    T = n_own + 1
    a = ps_alloc([det0, det1], n_own)
    with python_sum(neumaier) as flag:
        n = feed([(0, det0), (1, det1)], T, stream, a, flag)
    event("verdicts: " + ("none" if n == 0 else "1-3" if n <= 3 else "4+"))


@settings(max_examples=25)
@given(
    problem=streams(),
    det=detectors(),
    cut=st.integers(0, 300),
    neumaier=st.sampled_from([None, False, True]),
)
def test_alloc_state_round_trip(
    problem: tuple[int, list[UpdateStats]],
    det: PerStateDeltaQDetector,
    cut: int,
    neumaier: bool | None,
) -> None:
    """Arrays built from a detector mid-stream continue as it does; the state they give back
    loads into a fresh detector, and arrays built from that one (rings from position 0 again)
    continue as well."""
    n_own, stream = problem
    T = n_own + 1
    cut = min(cut, len(stream))
    half = cut + (len(stream) - cut) // 2
    with python_sum(neumaier) as flag:
        for stats in stream[:cut]:
            det.observe(stats)
        # agent 1 of 3, between an agent without the detector and one with a fresh one
        other = PerStateDeltaQDetector(w=det.w, sigma=det.sigma, tau=det.tau, drift=det.drift)
        a = ps_alloc([None, det, other], n_own)
        check_state(det, 1, T, a)
        check_state(other, 2, T, a)
        feed([(1, det)], T, stream[cut:half], a, flag)
        check_state(other, 2, T, a)
        copy = PerStateDeltaQDetector(
            w=det.w, sigma=det.sigma, tau=det.tau, drift=det.drift, localise=det.localise
        )
        copy.load_state_dict(ps_state(det, 1, T, a))
        assert exact(copy.state_dict()) == exact(det.state_dict())
        b = ps_alloc([copy], n_own)
        check_state(det, 0, T, b)
        feed([(0, copy)], T, stream[half:], b, flag)
        feed([(1, det)], T, stream[half:], a, flag)
        assert exact(copy.state_dict()) == exact(det.state_dict())


@settings(max_examples=25)
@given(problem=streams(), det=detectors(), cuts=st.lists(st.integers(0, 300), max_size=3))
def test_reset(
    problem: tuple[int, list[UpdateStats]], det: PerStateDeltaQDetector, cuts: list[int]
) -> None:
    """``ps_reset`` is ``reset``, at any point of a stream (and of the other agent's)."""
    n_own, stream = problem
    T = n_own + 1
    other = PerStateDeltaQDetector(w=8, sigma=4, drift=None)
    a = ps_alloc([other, det], n_own)
    start = 0
    for cut in [*sorted(min(c, len(stream)) for c in cuts), len(stream)]:
        feed([(0, other), (1, det)], T, stream[start:cut], a, NATIVE_NEUMAIER)
        det.reset()
        ps_reset(1, T, a["order"], a["meta"], a["tint"])
        check_state(det, 1, T, a)
        check_state(other, 0, T, a)
        start = cut


# -- examples -----------------------------------------------------------------------------------


def test_states_fire_repeatedly_and_come_back_last() -> None:
    """The docstring's example and more: a state fires, its track is deleted and re-created at
    the end of the dictionary; two states fire at one observation; the unlocalised track."""
    det = PerStateDeltaQDetector(w=16, sigma=4)
    n_own = 6
    T = n_own + 1
    a = ps_alloc([det], n_own)
    stream = []
    for t in range(1, 400):
        by_state = {3: (0.5, 1), 5: (0.5 * 0.9**t, 1)}
        if t > 100:
            by_state = {1: (0.25, 1), **by_state, 0: (0.7, 2)}
        stream.append(UpdateStats(1.0, 2, by_state=by_state, td_error=(-1.0) ** t))
    for t in range(50):
        stream.append(UpdateStats(0.5 * (t % 3 + 1), t % 3 + 1, td_error=(-1.0) ** t))
    fired: list[tuple[int, list[int | None]]] = []
    orders: set[tuple[int | None, ...]] = set()
    for t, stats in enumerate(stream, 1):
        v = det.observe(stats)
        nf = kernel_observe(det, 0, T, stats, a, NATIVE_NEUMAIER)
        check_verdict(det, v, nf, 0, T, a)
        check_state(det, 0, T, a)
        orders.add(tuple(s for s, _ in det.state_dict()["tracks"]))
        if nf:
            fired.append((t, [f[0] for f in ps_fired(nf, T, a["fire_s"], a["fire_f"])]))
    assert fired[:2] == [(36, [3]), (72, [3])]
    assert any(len(states) > 1 for _, states in fired)
    assert any(states == [None] for _, states in fired)
    assert (3, 5) in orders and (5, 3) in orders


def test_load_checks() -> None:
    with pytest.raises(ValueError, match="record"):
        ps_alloc([PerStateDeltaQDetector(record=True)], 3)
    det = PerStateDeltaQDetector(w=4, sigma=2)
    det.observe(UpdateStats(1.0, 1, by_state={5: (1.0, 1)}))
    with pytest.raises(ValueError, match="state 5"):
        ps_alloc([det], 3)
    a = ps_alloc([None], 3)
    with pytest.raises(ValueError, match="state 3"):
        ps_by_state(0, {3: (1.0, 1)}, a)
