"""The ΔQ analysis per local state: where does learning not settle?

The paper's closing question (section 5) is how to find "the regions of the state space in need of
expansion", and its answer is to "monitor second-order information in Q-values, discriminating by
state". :class:`PerStateDeltaQDetector` does exactly that: it runs the analysis of eqs. 3.4-3.6
(:class:`~asf.detectors.DeltaQDetector`) separately on the changes at each of the agent's own local
states and names, in its :class:`~asf.stats.Verdict`, the states whose learning does not settle.

It reads :attr:`UpdateStats.by_state <asf.stats.UpdateStats.by_state>`, which
:class:`~asf.learners.QLambda` fills when built with ``record_by_state=True,
state_of_key=focus.local_state``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping
from typing import Any

import attrs

from asf._plain import as_bool, as_float, as_floats, as_list, fields
from asf._plain import as_int as _int
from asf._validate import as_int, in_open, in_open_closed, positive_int
from asf.components import param
from asf.detectors.base import ConvergenceDetector
from asf.detectors.delta_q import mean_difference
from asf.stats import UpdateStats, Verdict

__all__ = ["PerStateDeltaQDetector", "PerStateSample"]


@attrs.frozen
class PerStateSample:
    """One sample of one state's signals (recorded when ``record=True``).

    Attributes
    ----------
    step : int
        The detector's observation count when the sample was taken.
    state : int or None
        The local state (``None``: the whole agent, for updates without per-state statistics).
    index : int
        Number of ΔQ values of that state seen so far (the state's own time).
    mean : float
        Window mean of the state's ΔQ (eq. 3.5).
    diff : float
        Mean first-order difference of the window mean (eq. 3.6); ``nan`` before it exists.
    drift : float
        ``|sum of signed changes| / sum of absolute changes`` over the window, in ``[0, 1]``.
    fired : bool
        Whether the state failed the test at this sample.
    """

    step: int
    state: int | None
    index: int
    mean: float
    diff: float
    drift: float
    fired: bool


class _Track:
    """The ΔQ analysis of one state (eqs. 3.5-3.6 on that state's own clock)."""

    __slots__ = ("count", "max_diff", "max_mean", "means", "next_sample", "signed", "window")

    def __init__(self, w: int, sigma: int) -> None:
        self.window: deque[float] = deque(maxlen=w)
        self.signed: deque[float] = deque(maxlen=w)
        self.means: deque[float] = deque(maxlen=sigma + 1)
        self.count = 0
        self.next_sample = w + w // sigma
        self.max_mean = 0.0
        self.max_diff = 0.0


def _check_sigma(inst: PerStateDeltaQDetector, _attr: object, sigma: int) -> None:
    if inst.w % sigma:
        raise ValueError(f"w must be divisible by sigma, got w={inst.w}, sigma={sigma}")


def _check_drift(_inst: object, _attr: object, value: float | None) -> None:
    if value is not None:
        in_open_closed("drift", 0.0, 1.0)(None, None, value)


# Parameters are validated at construction only: no attrs __setattr__ hook, whose Python-level
# call would cost ~0.35 us on every observation's counter update (as DeltaQDetector).
@attrs.define(eq=False, on_setattr=attrs.setters.NO_OP)
class PerStateDeltaQDetector(ConvergenceDetector):
    """The paper's ΔQ analysis applied to the changes at each local state.

    For every own local state ``s`` the detector keeps the paper's analysis on ``s``'s own clock:

    * eq. 3.4 restricted to ``s``: an update that changed entries of ``s`` gives one value
      ``ΔQ_t(s) = abs_change(s) / n_changed(s)`` (from ``UpdateStats.by_state``); updates that
      did not touch ``s`` give none. The state's time counts its values.
    * eqs. 3.5-3.6 on these values with a window of ``w`` values of that state, sampled every
      ``m = w / sigma`` values, and the mean first-order difference over ``sigma`` samples.
    * the paper's failure test at each sample with a difference: ``|d| <= tau * max |d|`` and
      ``mean > tau * max mean``, maxima over the state's samples so far;
    * and, unless ``drift=None``, an **oscillation** condition: over the window the changes must
      go both ways, ``|Σ signed ΔQ| <= drift * Σ ΔQ``. The sign of an update's changes is the sign
      of its TD error (:attr:`UpdateStats.td_error`): in Q(λ) every traced entry moves by
      ``α δ e`` with ``e > 0``.

    Why the oscillation condition: the paper's non-convergence is "Q-values will oscillate
    significantly late into learning". Early in learning, while values are still falling from their
    initial 0 towards their (negative) fixed point, ΔQ(s) sits on a plateau too -- the exploratory
    plateau that makes the literal test fire in the first trials (issue 3; on a 9x9 world in every
    state of the agent's half by trial 2-3). In that transient nearly every change has the same
    sign (drift ~ 1); in a conflict state the values go up and down (drift well below 1). Changes
    whose sign is unknown (``td_error == 0``, a learner that does not report it) count as going
    both ways. The condition is not a complete test on its own: the window mixes the entries of
    all actions of the state, and at the end of the transient the greedy action's value can rise
    while explored ones still fall; the window width does the rest (below).

    A verdict names every state that failed the test at this observation
    (``Verdict.states``); that state's analysis then starts afresh (its evidence is consumed), so a
    state the focus cannot expand any further does not fire again at once.

    Without per-state statistics (``UpdateStats.by_state is None``, or ``localise=False``) the
    updates are analysed as one state and verdicts are unlocalised (``Verdict.states is None``):
    the detector is then the paper's global detector plus the oscillation condition.

    Window width per state
    ----------------------
    ``w`` counts ΔQ values *of the state*, not agent steps. A state receives a value from every
    update whose eligibility trace reaches it (about ten steps back at the paper's λ and γ), so a
    state on an agent's path collects hundreds of values in the first trials and states off the
    path only a few: rarely visited states are simply never judged. Measured on 13 worlds
    (``studies/region``, ``docs/strategies.md``): with ``w = 64`` the test also fires at
    stretches of mixed-sign learning in worlds without any conflict (13-20 of 25 runs on four of
    six such worlds); ``w = 128`` (the first decision after ``2w + m = 264`` values of the state)
    fires in 0-1 of 25 runs there and still finds the conflicts, at trials 17-39 on one-passage
    worlds from 5x5 to 13x13; larger windows expand later and learn more slowly. Unlike the global
    window, this one does not have to grow with the world: a path state's values come at about
    the same rate in a small and in a large world.

    Reset semantics
    ---------------
    :meth:`reset` forgets everything (the :class:`~asf.detectors.ConvergenceDetector` contract);
    :class:`~asf.agent.Agent` calls it after every expansion, which also drops the windows of the
    states that did not expand. :meth:`forget` drops only some states' windows. Measured: an agent
    that forgets only the states whose keys changed gets more expansions and larger tables for the
    same learning curves (the reset lets an expansion take effect before the neighbouring states
    are judged), so the plain reset is the recommended wiring.

    Parameters
    ----------
    w : int, default 128
        Window width in ΔQ values of one state (>= 2).
    sigma : int, default 16
        Samples per window; ``w`` must be divisible by it (paper: 16).
    tau : float, default 0.1
        Relative width of the tolerance bands, in ``(0, 1)``.
    drift : float or None, default 0.5
        Largest ``|Σ signed ΔQ| / Σ ΔQ`` over the window for the changes to count as oscillating,
        in ``(0, 1]``; ``None`` leaves the condition out (the literal per-state paper test).
    localise : bool, default True
        Analyse each state separately; ``False`` analyses all updates as one (global verdicts).
    record : bool, default False
        Keep every sample in :attr:`samples` (for plots).

    Examples
    --------
    State 3 keeps changing by the same amount in both directions (a plateau of ΔQ that
    oscillates), state 5 converges; only state 3 is named, after ``2w + m`` of its values:

    >>> from asf.stats import UpdateStats
    >>> det = PerStateDeltaQDetector(w=16, sigma=4)
    >>> verdicts = []
    >>> for t in range(1, 200):
    ...     by_state = {3: (0.5, 1), 5: (0.5 * 0.9 ** t, 1)}
    ...     stats = UpdateStats(1.0, 2, by_state=by_state, td_error=(-1.0) ** t)
    ...     v = det.observe(stats)
    ...     if v is not None:
    ...         verdicts.append((t, sorted(v.states)))
    >>> verdicts[:2]
    [(36, [3]), (72, [3])]
    """

    w: int = param(
        128,
        converter=as_int,
        validator=positive_int("w", 2),
        help="window in ΔQ values (of one local state)",
    )
    sigma: int = param(
        16,
        converter=as_int,
        validator=[positive_int("sigma"), _check_sigma],
        help="samples per window (w must be divisible by it)",
    )
    tau: float = param(
        0.1,
        validator=in_open("tau", 0.0, 1.0),
        help="relative width τ of the detector's tolerance bands, in (0, 1)",
    )
    drift: float | None = param(
        0.5,
        validator=_check_drift,
        help="oscillation condition |Σ sign(δ)ΔQ| <= drift·ΣΔQ over the window, in (0, 1]; "
        "none: no oscillation condition",
    )
    localise: bool = param(
        True,
        validator=attrs.validators.instance_of(bool),
        help="analyse each local state on its own (false: all updates as one signal)",
    )
    record: bool = attrs.field(default=False, validator=attrs.validators.instance_of(bool))
    samples: list[PerStateSample] = attrs.field(init=False, factory=list, repr=False)
    # Internal state is assigned on the per-step path: no validators to run on assignment.
    _tracks: dict[int | None, _Track] = attrs.field(
        init=False, factory=dict, repr=False, on_setattr=attrs.setters.NO_OP
    )
    _count: int = attrs.field(init=False, default=0, repr=False, on_setattr=attrs.setters.NO_OP)

    @property
    def wants_state_stats(self) -> bool:  # type: ignore[override]
        """Per-state statistics are read when the analysis is localised."""
        return self.localise

    def __attrs_post_init__(self) -> None:
        if self.drift is not None:
            self.drift = float(self.drift)
        self.reset()

    @property
    def m(self) -> int:
        """Sampling period ``w / sigma``, in values of one state."""
        return self.w // self.sigma

    @property
    def count(self) -> int:
        """Observations since the last reset."""
        return self._count

    def tracked_states(self) -> frozenset[int | None]:
        """States with an analysis in progress (``None`` stands for the unlocalised one)."""
        return frozenset(self._tracks)

    def reset(self) -> None:
        self._tracks = {}
        self._count = 0
        self.samples = []

    def forget(self, states: Iterable[int] | None) -> None:
        """Drop the analysis of ``states`` (``None``: of every state), keep the others."""
        if states is None:
            self._tracks.clear()
            return
        for s in states:
            self._tracks.pop(s, None)

    def state_dict(self) -> dict[str, Any]:
        """Every state's analysis, the observation count and the recorded samples, as plain
        data (saved agents, :mod:`asf.saving`)."""
        return {
            "count": self._count,
            "tracks": [
                [
                    s,
                    {
                        "window": list(t.window),
                        "signed": list(t.signed),
                        "means": list(t.means),
                        "count": t.count,
                        "next_sample": t.next_sample,
                        "max_mean": t.max_mean,
                        "max_diff": t.max_diff,
                    },
                ]
                for s, t in self._tracks.items()
            ],
            "samples": [
                [x.step, x.state, x.index, x.mean, x.diff, x.drift, x.fired] for x in self.samples
            ],
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        st = fields(state, type(self).__name__, ("count", "tracks", "samples"))
        tracks: list[tuple[int | None, dict[str, Any]]] = []
        seen: set[int | None] = set()
        keys = ("window", "signed", "means", "count", "next_sample", "max_mean", "max_diff")
        for i, item in enumerate(as_list(st["tracks"], "tracks")):
            s, rec = as_list(item, f"tracks[{i}]", 2)
            state_id = None if s is None else _int(s, f"tracks[{i}] state")
            if state_id in seen:
                raise ValueError(f"tracks[{i}]: state {state_id} appears twice")
            seen.add(state_id)
            r = fields(rec, f"tracks[{i}]", keys)
            checked = {
                "window": as_floats(r["window"], "window", max_length=self.w),
                "signed": as_floats(r["signed"], "signed", max_length=self.w),
                "means": as_floats(r["means"], "means", max_length=self.sigma + 1),
                "count": _int(r["count"], "count"),
                "next_sample": _int(r["next_sample"], "next_sample"),
                "max_mean": as_float(r["max_mean"], "max_mean"),
                "max_diff": as_float(r["max_diff"], "max_diff"),
            }
            tracks.append((state_id, checked))
        samples = []
        for i, row in enumerate(as_list(st["samples"], "samples")):
            step, s, index, mean, diff, drift, fired = as_list(row, f"samples[{i}]", 7)
            samples.append(
                PerStateSample(
                    _int(step, "step"),
                    None if s is None else _int(s, "state"),
                    _int(index, "index"),
                    as_float(mean, "mean"),
                    as_float(diff, "diff"),
                    as_float(drift, "drift"),
                    as_bool(fired, "fired"),
                )
            )
        self._restore(tracks, _int(st["count"], "count"), samples)

    def _restore(
        self,
        tracks: Iterable[tuple[int | None, Mapping[str, Any]]],
        count: int,
        samples: list[PerStateSample],
    ) -> None:
        """Set the whole state from values already checked: ``tracks`` in insertion order, as
        ``(state, {"window", "signed", "means", "count", "next_sample", "max_mean",
        "max_diff"})`` (:meth:`load_state_dict` checks them; the compiled engine hands back its
        own, skipping the checks, as it does for :class:`~asf.detectors.DeltaQDetector`)."""
        out: dict[int | None, _Track] = {}
        for state_id, r in tracks:
            t = _Track(self.w, self.sigma)
            t.window.extend(r["window"])
            t.signed.extend(r["signed"])
            t.means.extend(r["means"])
            t.count = r["count"]
            t.next_sample = r["next_sample"]
            t.max_mean = r["max_mean"]
            t.max_diff = r["max_diff"]
            out[state_id] = t
        self._tracks = out
        self._count = count
        self.samples = samples

    def observe(self, stats: UpdateStats) -> Verdict | None:
        self._count += 1
        delta = stats.td_error
        sign = (delta > 0.0) - (delta < 0.0)
        by_state = stats.by_state if self.localise else None
        if by_state is None:
            n = stats[1]
            if not n:
                return None
            reason = self._push(None, stats[0] / n, sign)
            return None if reason is None else Verdict(None, self._count, reason)
        fired: list[int] = []
        reasons: list[str] = []
        tracks = self._tracks
        for s, (change, n) in by_state.items():
            if not n:
                continue
            # the hot path, inlined: one value into the state's window
            dq = change / n
            track = tracks.get(s)
            if track is None:
                track = tracks[s] = _Track(self.w, self.sigma)
            track.window.append(dq)
            track.signed.append(sign * dq)
            track.count += 1
            if track.count == track.next_sample:
                track.next_sample += self.w // self.sigma
                reason = self._sample(s, track)
                if reason is not None:
                    fired.append(s)
                    reasons.append(reason)
        if not fired:
            return None
        return Verdict(frozenset(fired), self._count, "; ".join(reasons))

    def _push(self, state: int | None, dq: float, sign: int) -> str | None:
        track = self._tracks.get(state)
        if track is None:
            track = self._tracks[state] = _Track(self.w, self.sigma)
        track.window.append(dq)
        track.signed.append(sign * dq)
        track.count += 1
        if track.count != track.next_sample:
            return None
        track.next_sample += self.w // self.sigma
        return self._sample(state, track)

    def _sample(self, state: int | None, track: _Track) -> str | None:
        """Take one sample of ``state``'s signals; the reason if the state fails the test."""
        total = sum(track.window)
        mean = total / self.w
        drift = abs(sum(track.signed)) / total if total > 0.0 else 1.0
        means = track.means
        means.append(mean)
        if mean > track.max_mean:
            track.max_mean = mean
        fired = False
        diff = math.nan
        if len(means) == self.sigma + 1:
            diff = mean_difference(means, self.sigma)
            if abs(diff) > track.max_diff:
                track.max_diff = abs(diff)
            fired = (
                abs(diff) <= self.tau * track.max_diff
                and mean > self.tau * track.max_mean
                and (self.drift is None or drift <= self.drift)
            )
        if self.record:
            self.samples.append(
                PerStateSample(self._count, state, track.count, mean, diff, drift, fired)
            )
        if not fired:
            return None
        where = "all states" if state is None else f"state {state}"
        reason = (
            f"{where}: mean ΔQ {mean:.4g} above τ·max {self.tau * track.max_mean:.4g}, "
            f"mean difference {diff:.3g} within ±τ·max {self.tau * track.max_diff:.3g}, "
            f"drift {drift:.2f}"
        )
        del self._tracks[state]
        return reason
