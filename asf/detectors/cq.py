"""A statistical detector in the style of CQ-learning: Welch t-tests of immediate rewards.

CQ-learning (De Hauwere, Vrancx & Nowé, AAMAS 2010) lets each agent first learn alone and keep the
statistics of the immediate rewards it gets in every local state-action pair. Acting among other
agents, it keeps a sliding window of the rewards it gets in each pair and compares it with those
statistics by a Student t-test; a pair whose rewards differ significantly marks its local state as
one where the agent must look at the others. :class:`CQDetector` is that first test as a
:class:`~asf.detectors.ConvergenceDetector`: its verdict names the local state, so a focus that
honours :attr:`Verdict.states <asf.stats.Verdict.states>` (region-limited or
:class:`~asf.strategies.AgentwiseFocus`) expands only there; the paper's one-leap focus
ignores the states and leaps.

Differences from CQ-learning, on purpose:

* Welch's t-test (unequal variances) instead of Student's: the reward variance among others is
  not the variance alone. With a deterministic reference (variance 0, as in the grid world) the
  test asks whether the window's mean differs from the reference value by more than the window's
  own spread allows: ``k`` odd rewards in a window of ``n`` give ``t = sqrt(k (n-1) / (n-k))``
  whatever their size, so a single one never suffices (``t = 1``); with ``n = 16`` and
  ``significance = 0.01`` it takes 6. A window whose rewards all equal a value other than the
  reference is an exact rejection (``p = 0``).
* The reference. With ``reference`` a :class:`RewardReference` recorded while learning alone (use
  it as the detector of a solo phase: it records and never fires), the test is CQ-learning's.
  Without one, a documented proxy: the first ``reference_samples`` rewards of each pair after
  construction or :meth:`~CQDetector.reset` are its reference ("first phase"). The proxy detects a
  *change* of the reward distribution of a pair, not interference that is there from the start.
* No second test here: which other agent (and which joint states) explain the difference is the
  focus strategy's business (:mod:`asf.strategies.relevance`).

Statistics the detector reads
-----------------------------
The detector reads ``key``, ``action`` and ``reward`` of each update from its
:class:`~asf.stats.UpdateStats` (a learner that does not report them gives key ``-1``; the
detector ignores such updates and counts them in :attr:`CQDetector.n_ignored`), and maps the key
to the agent's own local state with ``state_of_key`` (pass ``focus.local_state``; ``None`` means
the keys *are* the local states, true for a single-agent focus only).

Cost per update: one dict lookup, a deque append/pop, a few float operations; the exact t tail is
computed only when ``|t|`` exceeds the normal quantile of the significance level (the t quantile is
never smaller).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import attrs

from asf._plain import as_float, as_floats, as_ints, as_list, fields
from asf._plain import as_int as _int
from asf._special import betainc
from asf._validate import in_open, positive_int
from asf.components import BuildContext, param
from asf.detectors.base import ConvergenceDetector
from asf.stats import UpdateStats, Verdict

__all__ = ["CQDetector", "RewardReference"]

Pair = tuple[int, int]


@attrs.define(eq=False)
class RewardReference(ConvergenceDetector):
    """Reward statistics per (local state, action) recorded while learning alone.

    As a detector it records ``(key, action, reward)`` of every update (the keys of a single-agent
    focus are the local states, or give ``state_of_key``) and never fires: make it the detector of
    the agents of a solo phase, then hand it to :class:`CQDetector` as ``reference``.

    Parameters
    ----------
    state_of_key : callable, optional
        Key -> own local state (default: the key is the state).

    Examples
    --------
    >>> ref = RewardReference()
    >>> for r in (-1.0, -1.0, -1.0):
    ...     ref.add(3, 0, r)
    >>> ref.get(3, 0)
    (3, -1.0, 0.0)
    >>> RewardReference.from_dict(ref.to_dict()).get(3, 0)
    (3, -1.0, 0.0)
    """

    state_of_key: Callable[[int], int] | None = attrs.field(default=None, repr=False)
    _sums: dict[Pair, list[float]] = attrs.field(init=False, factory=dict, repr=False)

    def add(self, state: int, action: int, reward: float) -> None:
        """Record one reward of ``(state, action)``."""
        rec = self._sums.get((state, action))
        if rec is None:
            self._sums[(state, action)] = [1.0, reward, reward * reward]
        else:
            rec[0] += 1.0
            rec[1] += reward
            rec[2] += reward * reward

    def get(self, state: int, action: int) -> tuple[int, float, float] | None:
        """``(n, mean, sample variance)`` of ``(state, action)``, or ``None`` if never seen."""
        rec = self._sums.get((state, action))
        if rec is None:
            return None
        n, s, q = rec
        return int(n), s / n, _variance(n, s, q)

    def pairs(self) -> list[Pair]:
        """Every recorded ``(state, action)``, sorted."""
        return sorted(self._sums)

    def observe(self, stats: UpdateStats) -> Verdict | None:
        key = stats.key
        if key < 0:
            return None
        state = key if self.state_of_key is None else self.state_of_key(key)
        self.add(state, stats.action, stats.reward)
        return None

    def reset(self) -> None:
        self._sums = {}

    def state_dict(self) -> dict[str, Any]:
        """:meth:`to_dict` (saved agents, :mod:`asf.saving`)."""
        return self.to_dict()

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self._sums = _reference_sums(state)

    def to_dict(self) -> dict[str, Any]:
        """Plain data: ``{"pairs": [[state, action, n, sum, sum_of_squares], ...]}``."""
        return {"pairs": [[s, a, *self._sums[(s, a)]] for s, a in self.pairs()]}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RewardReference:
        """Inverse of :meth:`to_dict`."""
        ref = cls()
        for row in data["pairs"]:
            s, a, n, total, sq = row
            if n < 1:
                raise ValueError(f"reference pair ({s}, {a}) has count {n}; counts must be >= 1")
            ref._sums[(int(s), int(a))] = [float(n), float(total), float(sq)]
        return ref

    @classmethod
    def from_samples(cls, samples: Iterable[tuple[int, int, float]]) -> RewardReference:
        """Build from ``(state, action, reward)`` triples."""
        ref = cls()
        for s, a, r in samples:
            ref.add(s, a, r)
        return ref


def _reference_sums(data: Mapping[str, Any]) -> dict[Pair, list[float]]:
    """The sums of a saved :meth:`RewardReference.to_dict`, checked."""
    st = fields(data, "RewardReference", ("pairs",))
    out: dict[Pair, list[float]] = {}
    for i, row in enumerate(as_list(st["pairs"], "pairs")):
        s, a, n, total, sq = as_list(row, f"pairs[{i}]", 5)
        pair = (_int(s, "state"), _int(a, "action"))
        count = as_float(n, "count", finite=True)
        if count < 1 or pair in out:
            raise ValueError(f"reference pair {pair} has count {count} or appears twice")
        out[pair] = [count, as_float(total, "sum"), as_float(sq, "sum of squares")]
    return out


def _pairs(rows: object, what: str, width: int) -> list[tuple[Pair, list[Any]]]:
    """``[[state, action, *rest], ...]`` as ``((state, action), rest)``, pairs unique."""
    out = []
    seen = set()
    for i, row in enumerate(as_list(rows, what)):
        s, a, *rest = as_list(row, f"{what}[{i}]", width)
        pair = (_int(s, f"{what}[{i}] state"), _int(a, f"{what}[{i}] action"))
        if pair in seen:
            raise ValueError(f"{what}: pair {pair} appears twice")
        seen.add(pair)
        out.append((pair, rest))
    return out


def _variance(n: float, s: float, q: float) -> float:
    if n < 2:
        return 0.0
    var = (q - s * s / n) / (n - 1)
    # Running sums of equal values can leave rounding noise; below this the values are equal.
    return var if var > 1e-12 * (1.0 + (s / n) ** 2) else 0.0


def welch_test(
    n1: int, mean1: float, var1: float, n2: int, mean2: float, var2: float
) -> tuple[float, float, float]:
    """Welch's two-sided t-test; returns ``(t, degrees of freedom, p-value)``.

    With both variances zero the test is exact: ``p = 0`` if the means differ, else 1.

    Examples
    --------
    >>> t, df, p = welch_test(10, 1.0, 1.0, 10, 0.0, 1.0)
    >>> round(t, 4), round(df, 1), round(p, 4)  # scipy.stats.ttest_ind(..., equal_var=False)
    (2.2361, 18.0, 0.0382)
    """
    if n1 < 1 or n2 < 1:
        raise ValueError(f"sample sizes must be >= 1, got {n1} and {n2}")
    a = var1 / n1
    b = var2 / n2
    se2 = a + b
    diff = mean1 - mean2
    if se2 <= 0.0:
        equal = abs(diff) <= 1e-12 * (1.0 + abs(mean1) + abs(mean2))
        return (0.0 if equal else math.copysign(math.inf, diff)), math.inf, (1.0 if equal else 0.0)
    t = diff / math.sqrt(se2)
    den = (a * a / (n1 - 1) if n1 > 1 and a else 0.0) + (b * b / (n2 - 1) if n2 > 1 and b else 0.0)
    df = se2 * se2 / den if den > 0.0 else math.inf
    return t, df, _t_two_sided(t, df)


def _t_two_sided(t: float, df: float) -> float:
    if math.isinf(t):
        return 0.0
    if math.isinf(df):
        return math.erfc(abs(t) / math.sqrt(2.0))
    return betainc(df / 2.0, 0.5, df / (df + t * t))


def _normal_quantile(p: float) -> float:
    """``z`` with ``P(|Z| > z) = p`` (bisection on erfc; construction time only)."""
    lo, hi = 0.0, 40.0
    for _ in range(200):
        mid = (lo + hi) / 2.0
        if math.erfc(mid / math.sqrt(2.0)) > p:
            lo = mid
        else:
            hi = mid
    return lo


def _check_reference(_inst: Any, _attr: Any, value: Any) -> None:
    if value is not None and not isinstance(value, RewardReference):
        raise TypeError(f"reference must be a RewardReference or None, got {value!r}")


def _check_callable(_inst: Any, _attr: Any, value: Any) -> None:
    if value is not None and not callable(value):
        raise TypeError(
            f"state_of_key must be callable (key -> local state) or None, got {value!r}"
        )


@attrs.define(eq=False)
class CQDetector(ConvergenceDetector):
    """Welch t-tests of each (local state, action)'s recent rewards against a reference.

    See the module docs for the test, the reference and what the statistics must carry.

    Parameters
    ----------
    state_of_key : callable, optional
        Key -> own local state (``focus.local_state``); ``None``: keys are local states.
    window : int, default 16
        Recent rewards per pair that are tested (>= 2).
    significance : float, default 0.001
        Two-sided level of each test, in ``(0, 1)``. Every update of a pair with a full window is
        a test, so keep it small when rewards are noisy.
    reference : RewardReference, optional
        Rewards recorded while learning alone (read once per pair after each reset; record it
        completely before the detector starts). Default: the first-phase proxy.
    reference_samples : int, default 16
        Without ``reference``: rewards of a pair that form its reference before it is tested.
    min_reference : int, default 2
        With ``reference``: pairs recorded fewer times are not tested.

    Attributes
    ----------
    flagged : dict[tuple[int, int], tuple[float, float]]
        Pairs whose test rejected since the last reset -> ``(t, p)`` of the first rejection.
    n_ignored : int
        Updates that carried no transition (no ``key``/``reward``), since the last reset.

    Examples
    --------
    Alone, action 1 in state 4 always costs -1; among others it starts to cost -2 (collisions).
    Single odd rewards are not significant; at ``significance=0.001`` it takes seven in a window
    of eight:

    >>> from typing import NamedTuple
    >>> class Stats(NamedTuple):  # UpdateStats with the transition (see the module docs)
    ...     abs_change: float
    ...     n_changed: int
    ...     by_state: None
    ...     td_error: float
    ...     key: int
    ...     action: int
    ...     reward: float
    >>> det = CQDetector(reference=RewardReference.from_samples([(4, 1, -1.0)] * 20), window=8)
    >>> [det.observe(Stats(0.1, 1, None, 0.0, 4, 1, -1.0)) for _ in range(20)].count(None)
    20
    >>> out = [det.observe(Stats(0.1, 1, None, 0.0, 4, 1, -2.0)) for _ in range(8)]
    >>> [v is not None for v in out]
    [False, False, False, False, False, False, True, True]
    >>> sorted(out[6].states), det.flagged[(4, 1)][1] < 0.001
    ([4], True)
    """

    state_of_key: Callable[[int], int] | None = attrs.field(
        default=None, validator=_check_callable, repr=False
    )
    window: int = param(
        16,
        validator=positive_int("window", 2),
        help="recent rewards per (state, action) pair that are tested (>= 2)",
    )
    significance: float = param(
        0.001,
        validator=in_open("significance", 0.0, 1.0),
        help="two-sided level of each test, in (0, 1)",
    )
    reference: RewardReference | None = attrs.field(
        default=None, validator=_check_reference, repr=False
    )
    reference_samples: int = param(
        16,
        validator=positive_int("reference_samples", 2),
        help="without a reference: rewards of a pair that form its reference before it is tested",
    )
    min_reference: int = param(
        2,
        validator=positive_int("min_reference", 1),
        help="with a reference: pairs recorded fewer times are not tested",
    )
    flagged: dict[Pair, tuple[float, float]] = attrs.field(init=False, factory=dict, repr=False)
    _z2: float = attrs.field(init=False, default=0.0, repr=False)
    _ref: dict[Pair, tuple[int, float, float]] = attrs.field(init=False, factory=dict, repr=False)
    _windows: dict[Pair, tuple[deque[float], list[float]]] = attrs.field(
        init=False, factory=dict, repr=False
    )
    _phase: dict[Pair, list[float]] = attrs.field(init=False, factory=dict, repr=False)
    # [updates with a transition, updates without]: a list, so that the per-update increments
    # do not go through attrs' validating __setattr__
    _counts: list[int] = attrs.field(init=False, factory=lambda: [0, 0], repr=False)

    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> CQDetector:
        """The detector of ``ctx.agent``, mapping keys to local states with its focus."""
        focus = ctx.need_focus()
        return cls(state_of_key=focus.local_state, **params)

    def __attrs_post_init__(self) -> None:
        self._z2 = _normal_quantile(self.significance) ** 2
        self.reset()

    def reset(self) -> None:
        self._windows = {}
        self._phase = {}
        self._ref = {}
        self.flagged = {}
        self._counts = [0, 0]

    @property
    def n_ignored(self) -> int:
        """Updates that carried no transition since the last reset."""
        return self._counts[1]

    def state_dict(self) -> dict[str, Any]:
        """The reference (if any), the reference cache, the windows, the first-phase sums, the
        rejections and the counters, as plain data (saved agents, :mod:`asf.saving`)."""
        return {
            "reference": None if self.reference is None else self.reference.to_dict(),
            "ref": [[*p, *v] for p, v in self._ref.items()],
            "windows": [[*p, list(w), *sums] for p, (w, sums) in self._windows.items()],
            "phase": [[*p, *v] for p, v in self._phase.items()],
            "flagged": [[*p, *v] for p, v in self.flagged.items()],
            "counts": list(self._counts),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        keys = ("reference", "ref", "windows", "phase", "flagged", "counts")
        st = fields(state, "CQDetector", keys)
        ref = st["reference"]
        reference = None
        if ref is not None:
            reference = RewardReference()
            reference._sums = _reference_sums(ref)
        cache = {}
        for p, (n, mean, var) in _pairs(st["ref"], "ref", 5):
            cache[p] = (_int(n, "ref count"), as_float(mean, "ref mean"), as_float(var, "var"))
        windows = {}
        for p, (w, s1, s2) in _pairs(st["windows"], "windows", 5):
            rewards = as_floats(w, "window", max_length=self.window)
            windows[p] = (deque(rewards), [as_float(s1, "sum"), as_float(s2, "sum")])
        phase = {}
        for p, rest in _pairs(st["phase"], "phase", 5):
            phase[p] = [as_float(x, "phase sum") for x in rest]
        flagged = {}
        for p, (t, pv) in _pairs(st["flagged"], "flagged", 4):
            flagged[p] = (as_float(t, "t"), as_float(pv, "p"))
        counts = as_ints(st["counts"], "counts", 2)
        self.reference = reference
        self._ref = cache
        self._windows = windows
        self._phase = phase
        self.flagged = flagged
        self._counts = counts

    def observe(self, stats: UpdateStats) -> Verdict | None:
        key = stats.key
        if key < 0:
            self._counts[1] += 1
            return None
        reward = stats.reward
        counts = self._counts
        counts[0] += 1
        action = stats.action
        state = key if self.state_of_key is None else self.state_of_key(key)
        pair = (state, action)
        if self.reference is None:
            phase = self._phase.get(pair)
            if phase is None:
                self._phase[pair] = [1.0, reward, reward * reward]
                return None
            if phase[0] < self.reference_samples:
                phase[0] += 1.0
                phase[1] += reward
                phase[2] += reward * reward
                return None
            n2, s2, q2 = phase
            ref = (int(n2), s2 / n2, _variance(n2, s2, q2))
        else:
            cached = self._ref.get(pair)
            if cached is None:
                got = self.reference.get(state, action)
                cached = (0, 0.0, 0.0) if got is None or got[0] < self.min_reference else got
                self._ref[pair] = cached
            if not cached[0]:
                return None
            ref = cached
        entry = self._windows.get(pair)
        if entry is None:
            entry = (deque(), [0.0, 0.0])
            self._windows[pair] = entry
        win, sums = entry
        win.append(reward)
        sums[0] += reward
        sums[1] += reward * reward
        if len(win) > self.window:
            old = win.popleft()
            sums[0] -= old
            sums[1] -= old * old
        n1 = len(win)
        if n1 < self.window:
            return None
        mean1 = sums[0] / n1
        var1 = _variance(n1, sums[0], sums[1])
        n2i, mean2, var2 = ref
        se2 = var1 / n1 + var2 / n2i
        diff = mean1 - mean2
        if se2 > 0.0:
            if diff * diff <= self._z2 * se2:
                return None  # not significant whatever the degrees of freedom
        elif abs(diff) <= 1e-12 * (1.0 + abs(mean1) + abs(mean2)):
            return None  # equal constants
        t, _df, p = welch_test(n1, mean1, var1, n2i, mean2, var2)
        if p > self.significance:
            return None
        self.flagged.setdefault(pair, (t, p))
        return Verdict(
            frozenset({state}),
            counts[0],
            f"rewards of (state {state}, action {action}): window mean {mean1:.4g} vs reference "
            f"{mean2:.4g} (n={n2i}), Welch t={t:.3g}, p={p:.2g}",
        )
