"""Record the ΔQ detector's signals under single-agent learning (what Figure 1 shows).

For one world and seed, every agent learns with its own state only (the focus never expands) while
a recording :class:`~asf.detectors.DeltaQDetector` watches it; every sample (window mean of ΔQ,
its mean difference, the running references, whether the literal rule would pass) is written with
the trial it fell in, to ``out/signals-<world>-<seed>.csv``.

Example::

    python benchmarks/detector/signals.py --world a --seed 3
"""

from __future__ import annotations

import argparse
import csv
import math
from typing import Any

import numpy as np
from rates import OUT, make_params, method_params

from asf.agent import Agent
from asf.detectors.delta_q import DeltaQDetector
from asf.envs.worlds import world
from asf.experiments import make_agents, run_trials
from asf.stats import UpdateStats, Verdict


class Tap(DeltaQDetector):
    """A recording detector that also remembers the trial of every sample."""

    agent: Agent | None = None
    trials: list[int]

    def observe(self, stats: UpdateStats) -> Verdict | None:
        n = len(self.samples)
        v = super().observe(stats)
        if len(self.samples) > n:
            assert self.agent is not None
            self.trials.append(self.agent.trial)
        return v


def record(name: str, seed: int, params: dict[str, Any], trials: int) -> list[dict[str, Any]]:
    """Samples of every agent's detector, single-agent focus, one run.

    ``params``: every parameter of method ``asf`` (:func:`rates.make_params`); the learner and
    exploration take theirs, the recording detector ``w``, ``sigma`` and ``tau``.
    """
    env = world(name)
    agents = make_agents(env, "single", method_params("single", params))
    taps = []
    for ag in agents:
        tap = Tap(
            w=params["w"], sigma=params["sigma"], tau=params["tau"], variant="paper", record=True
        )
        tap.trials = []
        tap.agent = ag
        ag.detector = tap
        taps.append(tap)
    run_trials(env, agents, trials, np.random.default_rng(seed))
    rows = []
    for i, tap in enumerate(taps):
        max_mean = 0.0
        max_diff = 0.0
        for s, t in zip(tap.samples, tap.trials, strict=True):
            max_mean = max(max_mean, s.mean)
            if not math.isnan(s.diff):
                max_diff = max(max_diff, abs(s.diff))
            rows.append(
                {
                    "agent": i,
                    "trial": t,
                    "index": s.index,
                    "mean": s.mean,
                    "diff": s.diff,
                    "max_mean": max_mean,
                    "max_diff": max_diff,
                    "paper_fires": s.fired,
                }
            )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--world", default="a")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE")
    args = ap.parse_args()
    rows = record(args.world, args.seed, make_params(args.set), args.trials)
    OUT.mkdir(exist_ok=True)
    path = OUT / f"signals-{args.world}-{args.seed}.csv"
    with open(path, "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    print(f"{len(rows)} samples -> {path}")


if __name__ == "__main__":
    main()
