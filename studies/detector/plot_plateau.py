"""The plateau figure of docs/detector.md: why the robust rule switches late on (b) and (c).

Reads ``sweeps/detector-plateau`` (``asf sweep studies/detector/plateau.toml --out
sweeps/detector-plateau``: single-agent learning watched by ASF-Q's detector with the robust and
the gated rule, signals recorded, goal rewards +10 and +100) and plots, for agent 0 of run 0 of
each panel (no run picked), the window mean of ΔQ (eq. 3.5) against the trial, its running
floor, the robust rule's band ``floor + τ·max``, the gated rule's level ``plateau_level·max``,
and the samples at which each rule's test passed (the detectors' own ``fired`` flags). Writes
``docs/_static/detector-plateau.png``::

    python studies/detector/plot_plateau.py

On (b) and (c) the mean falls onto a plateau within the first trials and stays there; the
floor under it keeps sinking slowly, so the robust band rises with it and the robust rule fires
only once noise lifts the mean a tenth of the maximum above a floor that has stopped sinking.
The gated rule tests the plateau itself, once a state-action was paid two different rewards.
On a world where the agents never meet the mean decays; under a goal reward of +100 the
discovery of the goal's value makes late rises that outlast a window.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from asf.experiments.store import read_sweep
from studies._common import ROOT, sweep_dir

#: (world, rules, title, the paper's switch trial or None)
PANELS = (
    ("b", "goal_reward=10", "world (b), goal +10", 20),
    ("c", "goal_reward=10", "world (c), goal +10", 10),
    ("wall-6x8", "goal_reward=10", "wall-6x8 (never meet), goal +10", None),
    ("wall-6x8", "goal_reward=100", "wall-6x8 (never meet), goal +100", None),
)
RUN, AGENT = 0, 0


def signals(folder: Path) -> dict[tuple[str, str, str], tuple[dict[str, Any], dict[str, float]]]:
    """``(world, rules, rule) -> (agent 0's signals in run 0, the detector's parameters)``."""
    out = {}
    for entry in read_sweep(folder):
        res = entry.results
        params = res.config["params"]
        rules = res.config["env"].get("rules", "")
        rec = next(r for r in res.runs if r.run == RUN)
        out[(res.name, rules, params["detector"])] = ((rec.signals or [])[AGENT], params)
    return out


def first_trial(trial: np.ndarray, fired: np.ndarray) -> int | None:
    hits = np.flatnonzero(fired)
    return int(trial[hits[0]]) if len(hits) else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "_static" / "detector-plateau.png")
    args = ap.parse_args()
    data = signals(sweep_dir("detector-plateau"))
    fig, axes = plt.subplots(2, 2, figsize=(10.0, 6.6), constrained_layout=True)
    for ax, (world, rules, title, paper) in zip(axes.flat, PANELS, strict=True):
        rob, params = data[(world, rules, "robust")]
        plat, _ = data[(world, rules, "gated")]
        trial = np.asarray(rob["trial"])
        mean = np.asarray(rob["mean"], dtype=float)
        assert np.array_equal(mean, np.asarray(plat["mean"], dtype=float)), "same signals"
        top = np.maximum.accumulate(mean)
        floor = np.minimum.accumulate(mean)
        tau, level = params["tau"], params["plateau_level"]
        ax.plot(trial, mean, color="k", lw=1.1, label="window mean of ΔQ")
        ax.plot(trial, floor, color="0.5", lw=0.9, ls=":", label="running floor (lowest mean)")
        ax.plot(trial, floor + tau * top, color="tab:red", lw=0.9, ls="--", label="robust band")
        ax.plot(
            trial, level * top, color="tab:green", lw=0.9, ls="--", label="gated: plateau level"
        )
        r_f = np.asarray(rob["fired"], dtype=bool)
        p_f = np.asarray(plat["fired"], dtype=bool)
        ax.plot(trial[r_f], mean[r_f], "x", ms=5, color="tab:red", label="robust rule fires")
        ax.plot(
            trial[p_f],
            mean[p_f],
            "o",
            ms=4,
            mfc="none",
            color="tab:green",
            label="gated rule fires",
        )
        if paper is not None:
            ax.axvline(paper, color="tab:purple", lw=0.9, ls=":")
            ax.text(paper, mean.max() * 0.93, f" paper: ~{paper}", color="tab:purple", fontsize=8)
        fr, fp = first_trial(trial, r_f), first_trial(trial, p_f)
        ax.set_title(f"{title}: first fires robust {fr or '–'}, gated {fp or '–'}", fontsize=9)
        ax.set_xscale("log")
        ax.set_xlim(1, 100)
        ax.set_ylim(bottom=0)
        ax.set_xlabel("trial (log scale)", fontsize=8)
        ax.set_ylabel("ΔQ window mean", fontsize=8)
    axes.flat[2].legend(fontsize=7, loc="upper right")
    fig.suptitle(
        f"Agent {AGENT}, run {RUN}, single-agent learning (w = 256, σ = 16, τ = 0.1, "
        "plateau level 0.5, span 1.25 windows)",
        fontsize=10,
    )
    fig.savefig(args.out, dpi=110)
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
