"""The figure of docs/detector.md: the ΔQ detector's signals, and where each rule's test passes.

Reads ``sweeps/detector-signals`` (``asf sweep studies/detector/signals.toml --out
sweeps/detector-signals``: single-agent learning watched by ASF-Q's detector with either rule,
signals recorded) and, for one agent of one run per panel, plots the window mean of ΔQ
(eq. 3.5) against the ΔQ values seen, the literal rule's upper band ``τ · max mean``, the robust
rule's band ``floor + τ · max mean``, the end of the robust rule's warm-up (the mean at most
``1 - plateau_drop`` of its maximum) and the samples at which each rule's test passed (the
detectors' own ``fired`` flags). Writes ``docs/_static/detector-signals.png``::

    python studies/detector/plot_signals.py

The panels (``CASES``) were picked from the 25 runs of the sweep: on ``wall-6x8`` the first run
in which the literal rule fires on the exploratory plateau (before the warm-up ends), on
``corridors-3x10`` the first run in which it fires only in the converged tail, and run 0 of
world (b). ``--list`` prints, per world, run and agent, the trials in which each rule first
fires and the warm-up ends, to pick others.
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

#: (world, run, agent, title)
CASES = (
    ("wall-6x8", 1, 1, "wall-6x8 (never meet)"),
    ("corridors-3x10", 1, 0, "corridors-3x10 (never meet)"),
    ("b", 0, 0, "paper world (b) (shared passage)"),
)
TAU, PLATEAU_DROP = 0.1, 0.25


def signals(folder: Path) -> dict[tuple[str, str, int], list[dict[str, list[Any]]]]:
    """``(world, rule, run) -> per agent the recorded signal columns``."""
    out = {}
    for entry in read_sweep(folder):
        res = entry.results
        rule = res.config["params"]["detector"]
        for rec in res.runs:
            out[(res.name, rule, rec.run)] = rec.signals or []
    return out


def first(trials: np.ndarray, mask: np.ndarray) -> int | None:
    hits = np.flatnonzero(mask)
    return int(trials[hits[0]]) if len(hits) else None


def series(sig: dict[str, list[Any]]) -> dict[str, np.ndarray]:
    mean = np.asarray(sig["mean"], dtype=float)
    top = np.maximum.accumulate(mean)
    return {
        "index": np.asarray(sig["index"]),
        "trial": np.asarray(sig["trial"]),
        "mean": mean,
        "top": top,
        "floor": np.minimum.accumulate(mean),
        "fired": np.asarray(sig["fired"], dtype=bool),
        "armed": mean <= (1.0 - PLATEAU_DROP) * top,
    }


def listing(data: dict[tuple[str, str, int], list[dict[str, list[Any]]]]) -> None:
    for (world, rule, run), per_agent in sorted(data.items()):
        if rule != "paper":
            continue
        for agent, sig in enumerate(per_agent):
            p = series(sig)
            r = series(data[(world, "robust", run)][agent])
            print(
                f"{world} run {run} agent {agent}: literal fires first in trial "
                f"{first(p['trial'], p['fired'])}, warm-up ends {first(p['trial'], p['armed'])}, "
                f"robust fires first {first(r['trial'], r['fired'])}"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--list", action="store_true", help="list the runs instead of plotting")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "_static" / "detector-signals.png")
    args = ap.parse_args()
    data = signals(sweep_dir("detector-signals"))
    if args.list:
        listing(data)
        return
    fig, axes = plt.subplots(len(CASES), 1, figsize=(8.5, 8.0), constrained_layout=True)
    for ax, (world, run, agent, title) in zip(axes, CASES, strict=True):
        p = series(data[(world, "paper", run)][agent])
        r = series(data[(world, "robust", run)][agent])
        t = p["index"]
        ax.plot(t, p["mean"], color="k", lw=1.2, label="window mean of ΔQ (eq. 3.5)")
        ax.plot(t, TAU * p["top"], color="tab:blue", lw=0.9, ls="--", label="literal band: τ·max")
        ax.plot(
            t,
            p["floor"] + TAU * p["top"],
            color="tab:red",
            lw=0.9,
            ls="--",
            label="robust band: floor + τ·max",
        )
        ax.plot(
            t[p["fired"]],
            p["mean"][p["fired"]],
            "o",
            ms=4,
            mfc="none",
            color="tab:blue",
            label="literal rule's test passes",
        )
        ax.plot(
            t[r["fired"]],
            r["mean"][r["fired"]],
            "x",
            ms=6,
            color="tab:red",
            label="robust rule's test passes",
        )
        armed = np.flatnonzero(p["armed"])
        if len(armed):
            ax.axvline(t[armed[0]], color="tab:red", lw=0.8, alpha=0.5)
            ax.text(
                t[armed[0]], p["mean"].max() * 0.92, " warm-up ends", color="tab:red", fontsize=8
            )
        ticks, pos = [], []
        for k in (1, 2, 5, 10, 20, 30, 50, 70, 100):
            if k <= p["trial"][-1]:
                q = t[min(np.searchsorted(p["trial"], k), len(t) - 1)]
                if not pos or q - pos[-1] > 0.04 * (t[-1] - t[0]):
                    ticks.append(k)
                    pos.append(q)
        sec = ax.secondary_xaxis("top")
        sec.set_xticks(pos, [str(k) for k in ticks], fontsize=8)
        sec.set_xlabel("trial", fontsize=8)
        ax.set_title(f"{title}, run {run}, agent {agent}", fontsize=10)
        ax.set_ylabel("ΔQ window mean")
        ax.set_ylim(bottom=0)
    axes[-1].set_xlabel("ΔQ values seen by the detector (w = 256, σ = 16, τ = 0.1)")
    axes[0].legend(fontsize=7, loc="upper right")
    fig.savefig(args.out, dpi=110)
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
