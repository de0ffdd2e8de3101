"""The table of docs/peers.md from the sweep folder of ``studies/peers/compare.toml``.

Per maze and method: final steps (each run's mean over its last 10 % of episodes; the median over
runs, as the peer reports it, and the mean), collisions per episode over the same episodes, Q
entries stored per agent at the end (lazy storage), seconds per run (in its worker), and greedy
successes; then the peer's published figures (``../shared/peers/cq-learning.md``) beside them.

Run from the repository root: ``python studies/peers/tables.py [--folder sweeps/peers-compare]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from asf.experiments import Store, load, runs_table

#: The peer's figures: (episodes, final steps, collisions / episode, Q entries per agent, s/seed).
PEER = {
    "isr": {
        "CQ (peer)": (3000, "125.15 (7.2–173.5, bimodal)", 2.29, 222, 215.6),
        "independent (peer)": (10000, "13.35", 0.898, 172, 2.2),
        "joint state (peer)": (10000, "9.05", 0.038, 7396, 2.3),
    },
    "tunnel2goal": {
        "CQ (peer)": (10000, "13.47 (12.9–13.9)", 0.233, 142, 100.7),
        "independent (peer)": (10000, "21.69", 1.615, 100, 3.0),
        "joint state (peer)": (10000, "15.20", 0.016, 2500, 2.8),
    },
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folder", default="sweeps/peers-compare")
    folder = Path(parser.parse_args().folder)
    trials = load(folder)
    runs = runs_table(folder)
    with Store.read(folder) as store:
        seconds = store.durations()
    n_trials = trials.groupby("config")["trial"].max()
    last = trials[trials["trial"] > trials["config"].map(n_trials) * 0.9]
    per_run = last.groupby(["config", "run"]).agg(
        steps=("steps", "mean"), collisions=("collisions", "mean")
    )
    print(
        "| maze | method | episodes | final steps: median (mean) | collisions / episode "
        "| Q entries per agent | s per run | greedy successes |"
    )
    print("|---|---|---|---|---|---|---|---|")
    order = list(dict.fromkeys(runs["world"]))
    for maze in order:
        sel = runs[runs["world"] == maze]
        for config, g in sel.groupby("config", sort=False):
            pr = per_run.loc[config]
            steps = pr["steps"].tolist()
            print(
                f"| {maze} | `{g['method'].iloc[0]}` | {int(n_trials[config])} "
                f"| {statistics.median(steps):.2f} ({statistics.fmean(steps):.2f}) "
                f"| {pr['collisions'].astype(float).mean():.3f} "
                f"| {g['q_entries'].mean():.0f} "
                f"| {statistics.median(seconds[config]):.2f} "
                f"| {int(g['greedy_success'].sum())}/{len(g)} |"
            )
        for name, (eps, steps, coll, q, sec) in PEER.get(maze, {}).items():
            print(f"| {maze} | {name} | {eps} | {steps} | {coll} | {q} | {sec} | – |")


if __name__ == "__main__":
    main()
