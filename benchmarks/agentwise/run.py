"""Per-agent incremental focus against one-leap ASF-Q on worlds with far agents (research script).

For every world, method and storage backend: ``--runs`` runs of ``--trials`` trials, run ``r`` with
``numpy.random.default_rng(seed0 + r)``, then a greedy trial capped at 100 steps
(``run_trials(greedy_cap=100)``). Paper parameters throughout. Per run it records the steps, the
greedy trial, the Q entries of every agent, every expansion (agent, trial, agents added, in how many
local states, why), and whether any agent came to see an agent it never meets (``distant``).

Examples
--------
The acceptance measurement (``docs/agentwise.md``)::

    python benchmarks/agentwise/run.py --worlds distant-3 distant-3-first \\
        --methods asf agentwise agentwise-nt agentwise-td agentwise-cq asf-cq \\
        --storage dense lazy --tag distant

Outputs: ``benchmarks/agentwise/out/<tag>.csv`` (one row per run) and ``<tag>.md`` (summary).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, cast

import numpy as np

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from _common import machine  # noqa: E402
from wiring import METHODS, build_agents, resolve_params  # noqa: E402
from worlds import DISTANT, WORLDS  # noqa: E402

from asf.experiments import run_trials  # noqa: E402
from asf.qtable import Storage  # noqa: E402

FIELDS = [
    "world",
    "method",
    "storage",
    "seed",
    "total_steps",
    "last20_mean",
    "greedy_steps",
    "q_entries",
    "q_entries_per_agent",
    "n_expansions",
    "first_expansion_trial",
    "distant",
    "expansions",
    "declines",
    "seconds",
]


def one_run(
    world: str, method: str, storage: str, seed: int, trials: int, detector: str | None
) -> dict[str, Any]:
    """Run once; return the CSV row."""
    t0 = time.perf_counter()
    # The ΔQ decision rule (method asf's parameter "detector"): pass it only when asked for.
    options: dict[str, Any] = {} if detector is None else {"detector": detector}
    env, agents = build_agents(
        WORLDS[world], method, seed, params=options, storage=cast(Storage, storage)
    )
    res = run_trials(env, agents, trials, np.random.default_rng(seed), greedy_cap=100)
    far = DISTANT[world]
    distant = False
    described = []
    for e in res.expansions:
        comps = e.added.get("components", [])
        states = e.added.get("states", "all")
        if method in ("asf", "asf-cq"):
            comps = [j for j in range(env.n_agents) if j != e.agent]
        if any((e.agent, j) in far for j in comps):
            distant = True
        n_states = "all" if states == "all" else len(states)
        described.append(
            f"{e.agent}@{e.trial}+{','.join(map(str, comps))}"
            f"[{n_states}]{'' if e.added.get('choice') != 'fallback' else '(fallback)'}"
        )
    declines = 0
    for ag in agents:
        decisions = getattr(ag.focus, "decisions", ())
        declines += sum(1 for d in decisions if d["choice"] != "relevance")
    steps = res.steps_per_trial
    return {
        "world": world,
        "method": method,
        "storage": storage,
        "seed": seed,
        "total_steps": sum(steps),
        "last20_mean": statistics.fmean(steps[-20:]),
        "greedy_steps": "" if res.greedy_steps is None else res.greedy_steps,
        "q_entries": sum(res.q_entries),
        "q_entries_per_agent": " ".join(map(str, res.q_entries)),
        "n_expansions": len(res.expansions),
        "first_expansion_trial": res.expansions[0].trial if res.expansions else "",
        "distant": int(distant),
        "expansions": " ".join(described),
        "declines": declines,
        "seconds": round(time.perf_counter() - t0, 3),
    }


def summarise(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One summary line per world, method and storage; entries relative to 'asf' if present."""
    out = []
    keys = sorted({(r["world"], r["storage"]) for r in rows})
    methods = list(dict.fromkeys(r["method"] for r in rows))
    for world, storage in keys:
        base = {
            r["seed"]: r["q_entries"]
            for r in rows
            if r["world"] == world and r["storage"] == storage and r["method"] == "asf"
        }
        for method in methods:
            sel = [
                r
                for r in rows
                if r["world"] == world and r["storage"] == storage and r["method"] == method
            ]
            if not sel:
                continue
            ratios = [base[r["seed"]] / r["q_entries"] for r in sel if r["seed"] in base]
            first = [r["first_expansion_trial"] for r in sel if r["first_expansion_trial"] != ""]
            out.append(
                {
                    "world": world,
                    "storage": storage,
                    "method": method,
                    "runs": len(sel),
                    "no distant": sum(1 for r in sel if not r["distant"]),
                    "greedy ok": sum(1 for r in sel if r["greedy_steps"] != ""),
                    "greedy steps (mean of ok)": _mean(
                        [r["greedy_steps"] for r in sel if r["greedy_steps"] != ""]
                    ),
                    "total steps": _mean([r["total_steps"] for r in sel]),
                    "last-20 mean": _mean([r["last20_mean"] for r in sel]),
                    "Q entries (mean)": _mean([r["q_entries"] for r in sel]),
                    "asf / this (min, median)": (
                        f"{min(ratios):.1f}, {statistics.median(ratios):.1f}" if ratios else "–"
                    ),
                    "expansions (mean)": _mean([r["n_expansions"] for r in sel]),
                    "median first": statistics.median(first) if first else "–",
                }
            )
    return out


def _mean(xs: Sequence[float]) -> float | str:
    return round(statistics.fmean(xs), 2) if xs else "–"


def markdown(title: str, command: str, summary: Sequence[dict[str, Any]]) -> str:
    """The summary as a Markdown page."""
    lines = [f"# {title}", "", f"Command: `{command}`", "", f"Machine: {machine()}", ""]
    lines += [f"Parameters: `{json.dumps(resolve_params())}` (before `--detector`)", ""]
    if summary:
        head = list(summary[0])
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "---|" * len(head))
        for row in summary:
            lines.append("| " + " | ".join(str(row[h]) for h in head) + " |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worlds", nargs="+", default=["distant-3"], choices=sorted(WORLDS))
    ap.add_argument("--methods", nargs="+", default=["asf", "agentwise"], choices=list(METHODS))
    ap.add_argument("--storage", nargs="+", default=["dense"], choices=["dense", "lazy"])
    ap.add_argument("--runs", type=int, default=25)
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--tag", default="distant")
    ap.add_argument(
        "--detector",
        choices=["paper", "robust"],
        default=None,
        help="ΔQ decision rule (method asf's parameter 'detector'); default: its default",
    )
    args = ap.parse_args(argv)
    jobs = [
        (w, m, s, args.seed0 + r, args.trials, args.detector)
        for w in args.worlds
        for m in args.methods
        for s in args.storage
        for r in range(args.runs)
    ]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(one_run, *zip(*jobs, strict=True)))
    OUT.mkdir(exist_ok=True)
    with open(OUT / f"{args.tag}.csv", "w", newline="", encoding="utf-8") as fh:
        wr = csv.DictWriter(fh, FIELDS)
        wr.writeheader()
        wr.writerows(rows)
    command = "python benchmarks/agentwise/run.py " + " ".join(
        sys.argv[1:] if argv is None else argv
    )
    summary = summarise(rows)
    (OUT / f"{args.tag}.md").write_text(markdown(args.tag, command, summary), encoding="utf-8")
    print(json.dumps(summary, indent=1, ensure_ascii=False))
    print(f"{len(rows)} runs in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
