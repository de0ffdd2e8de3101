"""The paper's ΔQ convergence detector (eqs. 3.4-3.6), literal and robust decision rules."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping
from typing import Any

import attrs

from asf._plain import as_bool, as_float, as_floats, as_list, fields
from asf._plain import as_int as _int
from asf._validate import MAX_INT, as_int, in_open, positive_int
from asf.components import param
from asf.detectors.base import ConvergenceDetector
from asf.stats import UpdateStats, Verdict

__all__ = ["VARIANTS", "DeltaQDetector", "DeltaQSample"]

#: Decision rules of :class:`DeltaQDetector` and what they are (docs/detector.md has the
#: measurements behind them).
VARIANTS: dict[str, str] = {
    "robust": "no decision before the mean leaves its initial plateau; the upper band is centred "
    "on the floor the mean has reached and the mean must stay above it for longer than one "
    "window (default)",
    "paper": "the literal reading of section 3.3, references from the first sample on",
    "plateau": "after the mean's first fall, fire on a positive plateau: no downward trend of "
    "log mean over trend_windows windows while every mean stays above plateau_level of the max",
    "gated": "the plateau test, once some (state, action) of the agent has been paid two "
    "different rewards: a sign that something outside its own state moves its outcomes",
}


def mean_difference(means: Iterable[float], sigma: int) -> float:
    """Eq. 3.6 as written: the sum of the ``sigma`` first-order differences of ``sigma + 1``
    consecutive window means, divided by ``sigma`` (not the telescoped ``(last - first) / sigma``,
    whose rounding differs)."""
    it = iter(means)
    prev = next(it)
    acc = 0.0
    for x in it:
        acc += x - prev
        prev = x
    return acc / sigma


@attrs.frozen
class DeltaQSample:
    """One sample of the detector's signals (recorded when ``record=True``).

    Attributes
    ----------
    index : int
        Number of ΔQ values seen when the sample was taken (the detector's time).
    mean : float
        Window mean of ΔQ, eq. 3.5.
    diff : float
        Mean first-order difference of the window mean, eq. 3.6; ``nan`` before it exists.
    fired : bool
        Whether the failure test of the detector's variant passed at this sample.
    """

    index: int
    mean: float
    diff: float
    fired: bool


def _check_sigma(inst: DeltaQDetector, _attr: object, sigma: int) -> None:
    if inst.w % sigma:
        raise ValueError(f"w must be divisible by sigma, got w={inst.w}, sigma={sigma}")


def _windows(value: Any) -> Any:
    """An integer number of windows as a float (``2`` and ``2.0`` are the same setting)."""
    if isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _check_trend_windows(inst: DeltaQDetector, _attr: object, value: object) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ValueError(f"trend_windows must be a positive number of windows, got {value!r}")
    samples = value * inst.sigma
    if not math.isfinite(samples) or samples > MAX_INT:
        raise ValueError(
            f"trend_windows x sigma must be at most 2**63 - 1 samples, got {value!r} x {inst.sigma}"
        )
    if round(samples) < 1:
        raise ValueError(
            f"trend_windows x sigma must be at least one sample, got {value!r} x {inst.sigma}"
        )


def _check_variant(_inst: object, _attr: object, variant: object) -> None:
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)}; got {variant!r}")


# Parameters are validated at construction only: no attrs __setattr__ hook, whose Python-level
# call would cost ~0.35 us on every per-step counter update.
@attrs.define(eq=False, on_setattr=attrs.setters.NO_OP)
class DeltaQDetector(ConvergenceDetector):
    """The paper's detector: sliding-window mean of ΔQ and its mean first-order difference.

    Signals (section 3.3), the same for every variant:

    * eq. 3.4: every update that changed at least one entry gives one value
      ``ΔQ_t = abs_change / n_changed``; an update that changed nothing gives none (eq. 3.4 is
      0/0 there). The detector's time counts these values.
    * eq. 3.5: once ``w`` values exist, the mean of the last ``w`` is sampled every
      ``m = w / sigma`` values; sample ``k >= 1`` is taken at value ``w + k m`` and averages values
      ``k m + 1 ... k m + w``.
    * eq. 3.6: from sample ``k = sigma + 1`` on (value ``2w + m``), the mean first-order difference
      ``d_k = (1/σ) Σ_{j=k-σ+1..k} (mean_j - mean_{j-1})``.

    Decision rule, ``variant="paper"`` (the literal reading): at every sample with a ``d_k``,
    "the mean difference falls within a zero-centred tolerance band with width τ of its absolute
    maximum value, while the mean is still situated above a similar band":
    ``|d_k| <= τ · max_j |d_j|`` and ``mean_k > τ · max_j mean_j``, maxima running over the
    samples so far, current included. We read "a band of width τ of the maximum" as the band
    ``[-τ M, τ M]``.

    Decision rule, ``variant="robust"`` (the default): the same difference band, and three changes
    that remove the literal rule's false alarms (docs/detector.md measures both):

    1. *Warm-up that ends on the signal, not on a clock*: no decision until the window mean has
       fallen to ``(1 - plateau_drop)`` of its running maximum. During the first, exploratory
       trials ΔQ sits on a high plateau while nothing has converged yet; the running maxima that
       scale both bands are then set by that plateau alone (``max |d|`` stays tiny), so the
       literal rule passes on the first flat stretch. Both regimes the paper describes start by
       a decrease, so a decision is only meaningful after one.
    2. *The upper band is centred on the floor, not on zero*: ``mean_k - min_j mean_j >
       τ · max_j mean_j`` -- the paper's band, same width, shifted to the lowest mean reached so
       far. With a constant learning rate and persistent exploration ΔQ does not decay to zero
       but to a floor; a mean at (or just above) its lowest so far is still settling, not stuck:
       a failure to converge shows as the mean rising again.
    3. *The mean must hold above that band for longer than one window* (``sigma + 1``
       consecutive samples). A burst of a few large ΔQ values (late exploratory discoveries)
       lifts the window mean for exactly ``w`` values -- at most ``sigma`` samples -- so no
       single burst can pass; a failure to converge keeps the mean up.

    Decision rule, ``variant="plateau"`` (experimental, not the default): a test for the
    paper's second failure case, "reach a positive plateau", instead of waiting for a rise.

    1. The same warm-up as ``robust``: no decision before the mean has fallen to
       ``(1 - plateau_drop)`` of its running maximum.
    2. *Level*: each of the last ``L + 1`` window means, ``L = round(trend_windows · sigma)``
       samples (``trend_windows`` windows), is at least ``plateau_level`` times the running
       maximum of the mean: the level stays well above zero relative to the signal's own
       amplitude.
    3. *No downward trend*: the least-squares slope of ``log mean`` over those ``L + 1`` samples
       is ``>= 0``. A converging learner's ΔQ decays towards zero, geometrically at the end, so
       its log-mean trends down; a learner that does not settle keeps a stationary, noisy level.

    Both tests are ratios (to the maximum, or of logs with centred abscissae), so the rule does
    not depend on the scale of ΔQ (the rewards, the learning rate): multiplying the ΔQ stream by
    a constant does not change it up to rounding. A single burst in a converged tail cannot pass:
    it stays in the window for ``w`` values (``sigma`` samples), while the level test spans
    ``trend_windows · sigma + 1`` samples, some of them taken before the burst, on a mean near
    zero, far below ``plateau_level`` of the maximum.

    Measured with ``trend_windows = 2`` (25 runs x 100 trials, paper parameters, w = 256):
    first expansion median trial 22 on (b) and 21 on (c) at goal reward +10 (``robust``: 31
    and 35.5), greedy success 25/25 and 24/25; on worlds where the agents never meet, false
    expansions in 0-0.5 % of runs at +10 and 3-4 % at +100 on small worlds (``robust``: 0 %
    and 20-62 %), but about 15 % at both rewards on large (up to 13 x 13) never-meet worlds,
    whose exploratory plateau lasts several windows before ΔQ decays (``robust``: 1-3 % at +10,
    about 40 % at +100). The difference
    ``d_k`` is computed and recorded as for every variant but does not enter the decision. Cost:
    two bounded deques of ``L + 1`` values (means and their logarithms), ``O(L)`` work per
    sample (amortised ``O(L / m)`` per value).

    Decision rule, ``variant="gated"``: the plateau test, gated by a *reward-consistency test*:
    it fires only once some ``(key, action)`` of the agent has been paid, at two of its updates,
    two different rewards (the update's :class:`~asf.stats.UpdateStats` ``key``, ``action`` and
    ``reward``; updates that changed nothing are skipped, as for ΔQ). An agent alone in a
    deterministic world is paid the same reward for the same state and action every time; a
    different one means that something outside its own state -- another agent, in a collision --
    changed the outcome, which is what a larger focus can learn (CQ-learning's reward test asks
    the same question with statistics). ΔQ cannot tell a large table's exploratory plateau from
    a non-convergence plateau; the gate can, so the plateau test may be short:
    ``trend_windows = 1.25`` (20 samples). Scale-free as the plateau rule (rewards are compared
    for equality only). In a world with random rewards the gate opens at once and the rule is
    the plain plateau test. Memory: the last reward of every ``(key, action)`` updated, at most
    the Q-table's entries; reset with the rest (after an expansion the keys change meaning).
    docs/detector.md measures it: first expansion median trial 20 on (b) and 12 on (c), no false
    expansion on any never-meet world measured, held-out ones included, at goal rewards +10
    and +100; but on larger passage worlds it switches in trial 3-5, when the values one leap
    copies are still exploratory, and greedy success falls (passage-7x7 19/25, passage-9x9 1/25,
    against the robust rule's 24 and 21), so it is not the default.

    Parameters
    ----------
    w : int, default 256
        Window width in ΔQ values. Paper: 256.
    sigma : int, default 16
        Samples per window; ``w`` must be divisible by it. Paper: 16.
    tau : float, default 0.1
        Relative width of the tolerance bands, in ``(0, 1)``. Paper: 0.1.
    variant : {"robust", "paper", "plateau", "gated"}, default "robust"
        Decision rule (:data:`VARIANTS`); all use the same signals.
    plateau_drop : float, default 0.25
        ``robust``, ``plateau`` and ``gated``: relative fall of the window mean below its running
        maximum that ends the warm-up, in ``(0, 1)``.
    trend_windows : float, default 1.25
        ``plateau`` and ``gated``: span of the level and trend tests, in windows
        (``round(trend_windows · sigma)`` samples, plus one; at least one sample).
    plateau_level : float, default 0.5
        ``plateau`` and ``gated``: lowest window mean, relative to its running maximum, that
        still counts as a positive plateau, in ``(0, 1)``.
    record : bool, default False
        Keep every sample in :attr:`samples` (for plotting Figure 1).

    Notes
    -----
    Cost per observation does not grow with the Q-table or with time: a bounded deque of ``w``
    values, a sum over it every ``m`` values (``sigma`` additions per observation, amortised),
    and a handful of running scalars; only ``record=True`` keeps a growing list.

    The robust rule never judges a ΔQ signal that has not fallen ``plateau_drop`` below its
    maximum: a learner whose ΔQ never decreases at all is never expanded. In every world
    measured (docs/detector.md), the mean falls within the first trials, conflict or not.
    Its floor is the running minimum of the window mean; a single unusually low ΔQ value moves
    that mean by at most ``1/w`` of its level.

    Examples
    --------
    The literal rule fires on a positive plateau of ΔQ as soon as the difference exists, at value
    ``2w + m``; a decaying ΔQ does not fire:

    >>> from asf.stats import UpdateStats
    >>> det = DeltaQDetector(w=32, sigma=4, variant="paper")
    >>> [t for t in range(1, 100) if det.observe(UpdateStats(2.0, 2))][:3]
    [72, 80, 88]
    >>> det.reset()
    >>> [t for t in range(1, 1000) if det.observe(UpdateStats(0.99 ** t, 1))]
    []

    The robust rule ignores that plateau (nothing has decreased yet), stays silent on decay too,
    and fires when the mean, after decreasing, rises again and stays up:

    >>> det = DeltaQDetector(w=32, sigma=4)
    >>> signal = [1.0] * 100 + [0.2] * 100 + [1.0] * 200
    >>> [t for t, x in enumerate(signal, 1) if det.observe(UpdateStats(x, 1))][:2]
    [264, 272]
    """

    w: int = param(
        256,
        converter=as_int,
        validator=positive_int("w", 2),
        help="ΔQ detector window w, in ΔQ values",
    )
    sigma: int = param(
        16,
        converter=as_int,
        validator=[positive_int("sigma"), _check_sigma],
        help="samples per window σ (w must be divisible by it)",
    )
    tau: float = param(
        0.1,
        validator=in_open("tau", 0.0, 1.0),
        help="relative width τ of the detector's tolerance bands, in (0, 1)",
    )
    variant: str = param(
        "robust",
        validator=_check_variant,
        choices=tuple(VARIANTS),
        help="decision rule: robust (no decision before the mean's fall, a floor-centred band "
        "held for a window), paper (the literal reading of section 3.3), plateau (a positive "
        "plateau after the first fall) or gated (the plateau test once a state-action was "
        "paid two different rewards)",
    )
    plateau_drop: float = param(
        0.25,
        validator=in_open("plateau_drop", 0.0, 1.0),
        help="robust, plateau and gated rules: no decision before the window mean fell this "
        "fraction below its maximum, in (0, 1)",
    )
    trend_windows: float = param(
        1.25,
        converter=_windows,
        validator=_check_trend_windows,
        help="plateau and gated rules: span of their level and trend tests, in windows (> 0)",
    )
    plateau_level: float = param(
        0.5,
        validator=in_open("plateau_level", 0.0, 1.0),
        help="plateau and gated rules: lowest window mean, relative to its maximum, still on a "
        "plateau, in (0, 1)",
    )
    record: bool = attrs.field(default=False, validator=attrs.validators.instance_of(bool))
    samples: list[DeltaQSample] = attrs.field(init=False, factory=list, repr=False)
    _window: deque[float] = attrs.field(init=False, repr=False)
    _means: deque[float] = attrs.field(init=False, repr=False)
    _count: int = attrs.field(init=False, default=0, repr=False)
    _next_sample: int = attrs.field(init=False, default=0, repr=False)
    _max_mean: float = attrs.field(init=False, default=0.0, repr=False)
    _max_diff: float = attrs.field(init=False, default=0.0, repr=False)
    _min_mean: float = attrs.field(init=False, default=math.inf, repr=False)
    _armed: bool = attrs.field(init=False, default=False, repr=False)
    _held: int = attrs.field(init=False, default=0, repr=False)
    _logs: deque[float] = attrs.field(init=False, repr=False)
    _lows: deque[float] = attrs.field(init=False, repr=False)
    _gated: bool = attrs.field(init=False, default=False, repr=False)
    _rewards: dict[tuple[int, int], float] = attrs.field(init=False, factory=dict, repr=False)
    _inconsistent: int = attrs.field(init=False, default=0, repr=False)

    def __attrs_post_init__(self) -> None:
        self.reset()

    @property
    def m(self) -> int:
        """Sampling period ``w / sigma``."""
        return self.w // self.sigma

    @property
    def count(self) -> int:
        """Number of ΔQ values observed since the last reset."""
        return self._count

    @property
    def armed(self) -> bool:
        """``robust``: whether the warm-up is over (the mean has left its initial plateau)."""
        return self._armed

    def reset(self) -> None:
        self._window = deque(maxlen=self.w)
        self._means = deque(maxlen=self.sigma + 1)
        self._count = 0
        self._next_sample = self.w + self.w // self.sigma
        self._max_mean = 0.0
        self._max_diff = 0.0
        self._min_mean = math.inf
        self._armed = False
        self._held = 0
        span = round(self.trend_windows * self.sigma) + 1
        self._logs = deque(maxlen=span)
        self._lows = deque(maxlen=span)
        self._gated = self.variant == "gated"
        self._rewards = {}
        self._inconsistent = 0
        self.samples = []

    def state_dict(self) -> dict[str, Any]:
        """The window, the window means, the counters and running extremes, and the recorded
        samples, as plain data (saved agents, :mod:`asf.saving`)."""
        return {
            "window": list(self._window),
            "means": list(self._means),
            "count": self._count,
            "next_sample": self._next_sample,
            "max_mean": self._max_mean,
            "max_diff": self._max_diff,
            "min_mean": self._min_mean,
            "armed": self._armed,
            "held": self._held,
            "samples": [[x.index, x.mean, x.diff, x.fired] for x in self.samples],
        } | self._rule_state()

    def _rule_state(self) -> dict[str, Any]:
        """What the plateau and gated rules keep besides the common state."""
        out: dict[str, Any] = {}
        if self.variant in ("plateau", "gated"):
            out["trend"] = list(self._lows)
        if self._gated:
            out["rewards"] = [[k, a, r] for (k, a), r in self._rewards.items()]
            out["inconsistent"] = self._inconsistent
        return out

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        keys = ("window", "means", "count", "next_sample", "max_mean", "max_diff", "min_mean")
        st = fields(
            state,
            type(self).__name__,
            (*keys, "armed", "held", "samples"),
            ("trend", "rewards", "inconsistent"),
        )
        window = as_floats(st["window"], "window", max_length=self.w)
        means = as_floats(st["means"], "means", max_length=self.sigma + 1)
        samples = []
        for i, row in enumerate(as_list(st["samples"], "samples")):
            index, mean, diff, fired = as_list(row, f"samples[{i}]", 4)
            samples.append(
                DeltaQSample(
                    _int(index, "index"),
                    as_float(mean, "mean"),
                    as_float(diff, "diff"),
                    as_bool(fired, "fired"),
                )
            )
        span = round(self.trend_windows * self.sigma) + 1
        rewards = {}
        for i, row in enumerate(as_list(st.get("rewards", []), "rewards")):
            key, action, reward = as_list(row, f"rewards[{i}]", 3)
            rewards[_int(key, "key"), _int(action, "action")] = as_float(reward, "reward")
        self._restore(
            window,
            means,
            _int(st["count"], "count"),
            _int(st["next_sample"], "next_sample"),
            as_float(st["max_mean"], "max_mean"),
            as_float(st["max_diff"], "max_diff"),
            as_float(st["min_mean"], "min_mean"),
            as_bool(st["armed"], "armed"),
            _int(st["held"], "held"),
            as_floats(st.get("trend", []), "trend", max_length=span),
            rewards,
            _int(st.get("inconsistent", 0), "inconsistent"),
            samples,
        )

    def _restore(
        self,
        window: list[float],
        means: list[float],
        count: int,
        next_sample: int,
        max_mean: float,
        max_diff: float,
        min_mean: float,
        armed: bool,
        held: int,
        trend: list[float],
        rewards: dict[tuple[int, int], float],
        inconsistent: int,
        samples: list[DeltaQSample],
    ) -> None:
        """Set the whole state from values already checked (:meth:`load_state_dict` checks
        them; the compiled engine hands back its own, skipping the checks, which cost more than
        a short run's steps)."""
        self.reset()
        self._window.extend(window)
        self._means.extend(means)
        self._count = count
        self._next_sample = next_sample
        self._max_mean = max_mean
        self._max_diff = max_diff
        self._min_mean = min_mean
        self._armed = armed
        self._held = held
        for x in trend:
            self._push_trend(x)
        self._rewards = rewards
        self._inconsistent = inconsistent
        self.samples = samples

    def observe(self, stats: UpdateStats) -> Verdict | None:
        n = stats[1]
        if not n:
            return None
        if self._gated:
            pair = (stats.key, stats.action)
            last = self._rewards.get(pair)
            if last is not None and last != stats.reward:
                self._inconsistent += 1
            self._rewards[pair] = stats.reward
        self._window.append(stats[0] / n)
        self._count += 1
        if self._count != self._next_sample:
            return None
        self._next_sample += self.w // self.sigma
        return self._sample()

    def _sample(self) -> Verdict | None:
        mean = sum(self._window) / self.w
        means = self._means
        means.append(mean)
        if mean > self._max_mean:
            self._max_mean = mean
        paper = self.variant == "paper"
        if self.variant in ("plateau", "gated"):
            return self._plateau_sample(mean)
        if not paper:
            if mean < self._min_mean:
                self._min_mean = mean
            if not self._armed and mean <= (1.0 - self.plateau_drop) * self._max_mean:
                self._armed = True
            if mean - self._min_mean > self.tau * self._max_mean:
                self._held += 1
            else:
                self._held = 0
        fired = False
        diff = math.nan
        if len(means) == self.sigma + 1:
            diff = mean_difference(means, self.sigma)
            if abs(diff) > self._max_diff:
                self._max_diff = abs(diff)
            flat = abs(diff) <= self.tau * self._max_diff
            if paper:
                fired = flat and mean > self.tau * self._max_mean
            else:
                fired = flat and self._armed and self._held > self.sigma
        if self.record:
            self.samples.append(DeltaQSample(self._count, mean, diff, fired))
        if not fired:
            return None
        if paper:
            reason = (
                f"mean ΔQ {mean:.4g} above τ·max {self.tau * self._max_mean:.4g}, "
                f"mean difference {diff:.3g} within ±τ·max {self.tau * self._max_diff:.3g}"
            )
        else:
            floor = self._min_mean
            reason = (
                f"mean ΔQ {mean:.4g} held above floor {floor:.4g} + τ·max "
                f"{self.tau * self._max_mean:.4g} for {self._held} samples, "
                f"mean difference {diff:.3g} within ±τ·max {self.tau * self._max_diff:.3g}"
            )
        return Verdict(None, self._count, reason)

    def _push_trend(self, mean: float) -> None:
        self._lows.append(mean)
        self._logs.append(math.log(mean) if mean > 0.0 else -math.inf)

    def _plateau_sample(self, mean: float) -> Verdict | None:
        """The ``plateau`` and ``gated`` rules at one sample (the mean is already in ``_means``,
        the maximum updated)."""
        means = self._means
        if not self._armed and mean <= (1.0 - self.plateau_drop) * self._max_mean:
            self._armed = True
        self._push_trend(mean)
        diff = math.nan
        if len(means) == self.sigma + 1:
            diff = mean_difference(means, self.sigma)
            if abs(diff) > self._max_diff:
                self._max_diff = abs(diff)
        fired = False
        slope = math.nan
        lows = self._lows
        gate_open = not self._gated or self._inconsistent > 0
        if gate_open and self._armed and len(lows) == lows.maxlen and self._max_mean > 0.0:
            level = self.plateau_level * self._max_mean
            if min(lows) >= level:
                n = len(lows)
                half = (n - 1) / 2.0
                # least-squares slope of log mean per sample: sum((i - half) y) / sum((i - half)^2)
                slope = sum((i - half) * y for i, y in enumerate(self._logs)) / (
                    n * (n * n - 1) / 12.0
                )
                fired = slope >= 0.0
        if self.record:
            self.samples.append(DeltaQSample(self._count, mean, diff, fired))
        if not fired:
            return None
        reason = (
            f"mean ΔQ {mean:.4g} on a plateau: the last {len(lows)} means all above "
            f"{self.plateau_level:g}·max {self.plateau_level * self._max_mean:.4g}, no downward "
            f"trend of log mean (slope {slope:.3g} per sample >= 0)"
        )
        if self._gated:
            reason += f"; {self._inconsistent} update(s) paid differently for the same state-action"
        return Verdict(None, self._count, reason)
