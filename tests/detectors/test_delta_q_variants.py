"""DeltaQDetector's decision rules: the default ``robust`` rule against the literal ``paper`` one.

The signals (eqs. 3.4-3.6) are the same for both variants; only the decision differs. The robust
rule is checked against a direct, slow evaluation of its definition (warm-up until the mean has
fallen ``plateau_drop`` below its running maximum; the upper band on the floor; the mean held
above it for more than ``sigma`` samples; the paper's difference band), and by behaviour on
hand-built signals. The test worlds the detector was measured on are checked to be what their
names say.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asf.detectors import DeltaQDetector, DeltaQSample
from asf.detectors.delta_q import VARIANTS
from asf.envs.gridworld import Layout
from asf.envs.worlds import (
    LARGE_WORLDS,
    MANY_AGENT_WORLDS,
    NO_CONFLICT_WORLDS,
    PAPER_WORLDS,
    PASSAGE_WORLDS,
    WORLDS,
    world,
)
from asf.experiments import get_method, make_agents, run_trials
from asf.stats import UpdateStats, Verdict
from asf.testing import check_detector
from tests import hyp


def feed(det: DeltaQDetector, values: Sequence[float]) -> list[int]:
    """Feed ΔQ values (one changed entry each); return the value counts at which it fired."""
    out = []
    for t, x in enumerate(values, 1):
        if det.observe(UpdateStats(x, 1)) is not None:
            out.append(t)
    return out


def robust_reference(
    samples: Sequence[DeltaQSample], sigma: int, tau: float, plateau_drop: float
) -> list[bool]:
    """The robust rule evaluated from its definition, sample by sample, from the whole history."""
    means = [s.mean for s in samples]
    lo = [min(means[: j + 1]) for j in range(len(means))]
    hi = [max(means[: j + 1]) for j in range(len(means))]
    fallen = [means[j] <= (1.0 - plateau_drop) * hi[j] for j in range(len(means))]
    high = [means[j] - lo[j] > tau * hi[j] for j in range(len(means))]
    fired = []
    for k, s in enumerate(samples):
        if math.isnan(s.diff):
            fired.append(False)
            continue
        armed = any(fallen[: k + 1])
        held = k >= sigma and all(high[k - sigma : k + 1])
        max_diff = max(abs(x.diff) for x in samples[: k + 1] if not math.isnan(x.diff))
        flat = abs(s.diff) <= tau * max_diff
        fired.append(armed and held and flat)
    return fired


# -- the rule against its definition ------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(
    params=hyp.detector_params(max_w=48),
    drop=st.sampled_from([0.1, 0.25, 0.5]) | st.floats(0.01, 0.99),
    stats=hyp.update_stats_sequences(max_segments=8, max_len=1200),
)
def test_robust_matches_its_definition(
    params: tuple[int, int, float], drop: float, stats: list[UpdateStats]
) -> None:
    w, sigma, tau = params
    det = DeltaQDetector(w=w, sigma=sigma, tau=tau, plateau_drop=drop, record=True)
    verdicts = [det.observe(s) for s in stats]
    assert [s.fired for s in det.samples] == robust_reference(det.samples, sigma, tau, drop)
    # a verdict is returned exactly at the samples that fired
    fired_at = [s.index for s in det.samples if s.fired]
    counts, n = [], 0
    for s, v in zip(stats, verdicts, strict=True):
        n += s.n_changed != 0
        if v is not None:
            counts.append(n)
            assert isinstance(v, Verdict) and v.states is None and v.step == n
    assert counts == fired_at


@settings(max_examples=60, deadline=None)
@given(params=hyp.detector_params(max_w=48), stats=hyp.update_stats_sequences(max_len=1000))
def test_variants_share_the_signals(
    params: tuple[int, int, float], stats: list[UpdateStats]
) -> None:
    """Only the decision differs: same sample times, same means and differences, bit for bit."""
    w, sigma, tau = params
    dets = [DeltaQDetector(w=w, sigma=sigma, tau=tau, variant=v, record=True) for v in VARIANTS]
    for s in stats:
        for d in dets:
            d.observe(s)
    first, *others = ([(x.index, x.mean, x.diff) for x in d.samples] for d in dets)
    assert len(others) == len(VARIANTS) - 1 >= 2
    for other in others:
        assert hyp.bits(v for row in first for v in row[1:]) == hyp.bits(
            v for row in other for v in row[1:]
        )
        assert [r[0] for r in first] == [r[0] for r in other]


@settings(max_examples=40, deadline=None)
@given(params=hyp.detector_params(max_w=32), stats=hyp.update_stats_sequences(max_len=800))
def test_robust_never_fires_before_the_mean_has_fallen(
    params: tuple[int, int, float], stats: list[UpdateStats]
) -> None:
    w, sigma, tau = params
    det = DeltaQDetector(w=w, sigma=sigma, tau=tau, plateau_drop=0.3, record=True)
    top = -math.inf
    fallen = False
    seen = 0
    for s in stats:
        det.observe(s)
        for x in det.samples[seen:]:
            top = max(top, x.mean)
            fallen = fallen or x.mean <= 0.7 * top
            assert fallen or not x.fired
        seen = len(det.samples)
        assert det.armed == fallen


# -- behaviour on hand-built signals ------------------------------------------------------------

W, SIGMA, M = 32, 4, 8


def test_plateau_from_the_start_never_fires_robust_but_fires_paper() -> None:
    """The exploratory plateau: the literal rule fires at 2w + m, the robust rule waits."""
    signal = [1.0] * 2000
    assert feed(DeltaQDetector(w=W, sigma=SIGMA, variant="paper"), signal)[0] == 2 * W + M
    det = DeltaQDetector(w=W, sigma=SIGMA)
    assert feed(det, signal) == []
    assert not det.armed


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("rate", [0.9, 0.99, 0.999])
def test_decay_is_silent(variant: str, rate: float) -> None:
    assert (
        feed(DeltaQDetector(w=W, sigma=SIGMA, variant=variant), [rate**t for t in range(3000)])
        == []
    )


def test_fires_on_a_plateau_after_the_warm_up() -> None:
    """Plateau, fall, rise again and stay: fires once the mean has held up for > sigma samples."""
    signal = [1.0] * 100 + [0.2] * 100 + [1.0] * 300
    det = DeltaQDetector(w=W, sigma=SIGMA, record=True)
    fired = feed(det, signal)
    assert fired, "a renewed plateau after the fall must fire"
    rise = next(s.index for s in det.samples if s.index > 200 and s.mean > 0.2 + 0.1 * 1.0)
    # held for more than sigma samples after the mean left the floor band, then flat
    assert fired[0] >= rise + SIGMA * M
    assert all(t > 200 for t in fired)


def test_a_single_late_value_fools_the_literal_rule_only() -> None:
    """A late exploratory discovery: one large ΔQ value on the converged floor.

    It lifts the window mean for exactly one window (sigma samples); the literal rule takes that
    flat, raised window for a plateau, the robust rule needs the mean held up for longer.
    """
    spike_at = 6 * W + 1
    signal = [1.0] * (3 * W) + [0.05] * (3 * W) + [3.0] + [0.05] * (3 * W)
    late = [t for t in feed(DeltaQDetector(w=W, sigma=SIGMA, variant="paper"), signal)]
    assert [t for t in late if t >= spike_at], "the literal rule fires on the spike's window"
    assert feed(DeltaQDetector(w=W, sigma=SIGMA), signal) == []


@settings(max_examples=80, deadline=None)
@given(
    params=hyp.detector_params(max_w=48),
    floor=st.floats(0.0, 0.5),
    extra=st.floats(0.0, 1e3),
    before=st.integers(0, 300),
    after=st.integers(0, 300),
)
def test_one_large_value_on_the_floor_never_fires(
    params: tuple[int, int, float], floor: float, extra: float, before: int, after: int
) -> None:
    """Whatever its size: an isolated value sits in exactly sigma windows, one fewer than needed."""
    w, sigma, tau = params
    spike = floor + extra
    signal = [1.0] * (3 * w) + [floor] * (3 * w + before) + [spike] + [floor] * (3 * w + after)
    assert feed(DeltaQDetector(w=w, sigma=sigma, tau=tau), signal) == []


def test_sustained_bursts_do_fire() -> None:
    """The same values, arriving faster than the window empties, keep the mean up: a failure."""
    signal = [1.0] * (3 * W) + [0.05] * (3 * W)
    for _ in range(20):
        signal += [3.0] + [0.05] * (W // 2 - 1)
    assert feed(DeltaQDetector(w=W, sigma=SIGMA), signal)


def test_a_slow_decay_still_at_its_lowest_does_not_fire() -> None:
    """A mean at its running minimum is still decreasing (the floor band), even if nearly flat."""
    signal = [1.0] * 100 + [0.5 * 0.9995**t + 0.2 for t in range(3000)]
    det = DeltaQDetector(w=W, sigma=SIGMA, record=True)
    assert feed(det, signal) == []
    assert det.armed
    assert feed(DeltaQDetector(w=W, sigma=SIGMA, variant="paper"), signal)


def test_warm_up_length_follows_plateau_drop() -> None:
    """A larger plateau_drop needs a deeper fall before any decision."""
    # fall to 0.6 of the plateau, stay, rise back and stay: arms only if plateau_drop <= 0.4
    signal = [1.0] * 200 + [0.6] * 200 + [1.0] * 400
    assert feed(DeltaQDetector(w=W, sigma=SIGMA, plateau_drop=0.3), signal)
    det = DeltaQDetector(w=W, sigma=SIGMA, plateau_drop=0.5)
    assert feed(det, signal) == []
    assert not det.armed


def test_reset_forgets_the_warm_up_and_the_floor() -> None:
    signal = [1.0] * 100 + [0.2] * 100 + [1.0] * 300
    det = DeltaQDetector(w=W, sigma=SIGMA)
    first = feed(det, signal)
    assert det.armed
    det.reset()
    assert not det.armed and det.count == 0
    assert feed(det, signal) == first


def test_conformance_checks() -> None:
    check_detector(lambda: DeltaQDetector(w=64, sigma=8))
    check_detector(lambda: DeltaQDetector(w=64, sigma=8, plateau_drop=0.05))


def test_reason_names_the_floor() -> None:
    det = DeltaQDetector(w=W, sigma=SIGMA)
    for x in [1.0] * 100 + [0.2] * 100 + [1.0] * 300:
        v = det.observe(UpdateStats(x, 1))
        if v is not None:
            assert "floor" in v.reason and "τ" in v.reason
            return
    pytest.fail("no verdict")


# -- parameters ---------------------------------------------------------------------------------


#: The methods whose ΔQ detector's rule is the option ``detector``.
RULED = ("asf", "agentwise", "asf-contract")


def test_default_variant_is_robust() -> None:
    assert DeltaQDetector().variant == "robust"
    assert set(VARIANTS) == {"paper", "robust", "plateau", "gated"}
    for method in RULED:
        assert get_method(method).resolve()["detector"] == "robust"
        assert [a.detector.variant for a in make_agents(world("b"), method)] == ["robust"] * 2


@pytest.mark.parametrize("bad", ["literal", "", "Paper", None, 1])
def test_unknown_variant_names_the_allowed_ones(bad: object) -> None:
    with pytest.raises(ValueError, match=r"variant must be one of robust, paper") as exc:
        DeltaQDetector(variant=bad)  # type: ignore[arg-type]
    assert repr(bad) in str(exc.value)
    for method in RULED:
        with pytest.raises(ValueError, match=r"detector must be one of robust, paper") as exc:
            make_agents(world("b"), method, {"detector": bad})
        assert repr(bad) in str(exc.value)


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.1, 1.5, math.nan])
def test_plateau_drop_out_of_range(bad: float) -> None:
    with pytest.raises(ValueError, match=r"plateau_drop must be"):
        DeltaQDetector(plateau_drop=bad)
    for method in RULED:
        with pytest.raises(ValueError, match=r"plateau_drop must be"):
            make_agents(world("b"), method, {"plateau_drop": bad})


@pytest.mark.parametrize("bad", ["0.25", True, None])
def test_plateau_drop_wrong_type(bad: object) -> None:
    with pytest.raises(TypeError, match=r"plateau_drop must be a real number"):
        DeltaQDetector(plateau_drop=bad)  # type: ignore[arg-type]
    for method in RULED:
        with pytest.raises(TypeError, match=r"plateau_drop must be a real number"):
            make_agents(world("b"), method, {"plateau_drop": bad})


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_make_agents_builds_the_chosen_rule(variant: str) -> None:
    p = {"detector": variant, "plateau_drop": 0.4, "w": 64, "sigma": 8, "tau": 0.2}
    for ag in make_agents(world("b"), "asf", p):
        det = ag.detector
        assert isinstance(det, DeltaQDetector)
        assert (det.variant, det.plateau_drop, det.w, det.sigma, det.tau) == (
            variant,
            0.4,
            64,
            8,
            0.2,
        )


def test_asf_without_expansion_is_single_agent_learning() -> None:
    """Where the robust rule stays silent (world a, short run), ASF is single-agent exactly."""
    env = world("a")
    runs = [
        run_trials(env, make_agents(env, m), 30, np.random.default_rng(7))
        for m in ("single", "asf")
    ]
    assert runs[1].expansions == []
    assert runs[0].steps_per_trial == runs[1].steps_per_trial


# -- the test worlds ----------------------------------------------------------------------------


def _reachable(lay: Layout, agent: int) -> set[int]:
    closed = set(lay.obstacles) | {g for j, g in enumerate(lay.goals) if j != agent}
    seen, todo = {lay.starts[agent]}, [lay.starts[agent]]
    while todo:
        r, c = lay.coords(todo.pop())
        for rr, cc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            cell = rr * lay.width + cc
            if 0 <= rr < lay.height and 0 <= cc < lay.width and cell not in closed | seen:
                seen.add(cell)
                todo.append(cell)
    return seen


def test_worlds_are_grouped() -> None:
    groups = [PAPER_WORLDS, NO_CONFLICT_WORLDS, PASSAGE_WORLDS, LARGE_WORLDS, MANY_AGENT_WORLDS]
    assert set(WORLDS) == set().union(*groups)
    assert sum(len(g) for g in groups) == len(WORLDS), "a world belongs to two groups"


@pytest.mark.parametrize("name", list(NO_CONFLICT_WORLDS))
def test_no_conflict_worlds_keep_agents_apart(name: str) -> None:
    """Every agent can reach its goal, and no two agents can ever reach a common cell."""
    lay = world(name).layout
    areas = [_reachable(lay, i) for i in range(lay.n_agents)]
    for i, area in enumerate(areas):
        assert lay.goals[i] in area
        for other in areas[i + 1 :]:
            assert not area & other


@pytest.mark.parametrize("name", list(PASSAGE_WORLDS))
def test_passage_worlds_share_one_cell_that_two_agents_need(name: str) -> None:
    """Two agents can each reach their goal only through one common cell (the passage)."""
    lay = world(name).layout
    needed = []
    for i in range(lay.n_agents):
        area = _reachable(lay, i)
        assert lay.goals[i] in area
        cut = set()
        for cell in area - {lay.starts[i], lay.goals[i]}:
            blocked = Layout(lay.height, lay.width, lay.obstacles | {cell}, lay.starts, lay.goals)
            if lay.goals[i] not in _reachable(blocked, i):
                cut.add(cell)
        needed.append(cut)
    shared = [
        (i, j)
        for i in range(len(needed))
        for j in range(i + 1, len(needed))
        if needed[i] & needed[j]
    ]
    assert shared, f"no cell that two agents both must cross in {name}"
