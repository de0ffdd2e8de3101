"""Measure the ΔQ detector's expansion rates on named worlds (a research script, not a test).

For every world and method it runs ``--runs`` independent runs of ``--trials`` trials, run ``r``
with ``numpy.random.default_rng(seed0 + r)``, agents from :func:`asf.experiments.make_agents`, and
a final greedy trial capped at 100 steps (``run_trials(greedy_cap=100)``), and reports per world
and method: runs that expanded, median first-expansion trial, greedy successes, mean steps over
the last 20 trials, total steps over all trials.

Examples
--------
The paper's literal rule against the default on the paper's worlds::

    python benchmarks/detector/rates.py --worlds a b c --methods asf \\
        --set detector=paper --tag paper
    python benchmarks/detector/rates.py --worlds a b c --methods single full asf

Outputs go to ``benchmarks/detector/out/<tag>.csv`` (one row per run) and ``<tag>.md`` (the
summary table); ``--layout-file`` runs worlds from a JSON ``{name: layout}`` file instead.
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
from typing import Any

import numpy as np

from asf.envs.gridworld import GridWorld
from asf.envs.worlds import WORLDS
from asf.experiments import get_method, make_agents, run_trials

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"


def parse_value(name: str, default: Any, text: str) -> Any:
    """Convert ``text`` to the type of a parameter whose default is ``default``."""
    if isinstance(default, bool):
        if text.lower() not in ("true", "false", "1", "0"):
            raise ValueError(f"{name} must be true or false, got {text!r}")
        return text.lower() in ("true", "1")
    if isinstance(default, int):
        return int(text)
    if isinstance(default, float):
        return float(text)
    return text


def make_params(settings: Sequence[str]) -> dict[str, Any]:
    """Every parameter of the method ``asf`` (learner, ΔQ detector, exploration; the paper's
    defaults), with ``name=value`` overrides (e.g. ``detector=paper``, ``w=512``)."""
    method = get_method("asf")
    defaults = method.resolve()
    kw: dict[str, Any] = {}
    for s in settings:
        name, _, value = s.partition("=")
        if name not in defaults:
            raise SystemExit(f"unknown parameter {name!r}; allowed: {', '.join(defaults)}")
        kw[name] = parse_value(name, defaults[name], value)
    try:
        method.make_agents(GridWorld(WORLDS["a"]), kw)  # the components' validators check kw
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    return method.resolve(kw)


def method_params(method: str, params: dict[str, Any]) -> dict[str, Any]:
    """The entries of ``params`` that ``method`` has (``single`` and ``full`` have no detector)."""
    names = {mp.name for mp in get_method(method).parameters()}
    return {k: v for k, v in params.items() if k in names}


def one_run(job: tuple[str, str, str, dict[str, Any], int, int]) -> dict[str, Any]:
    """One run; returns a plain-data row."""
    name, layout, method, params, seed, trials = job
    env = GridWorld(layout)
    agents = make_agents(env, method, method_params(method, params))
    res = run_trials(env, agents, trials, np.random.default_rng(seed), greedy_cap=100)
    first = min((e.trial for e in res.expansions), default=None)
    return {
        "world": name,
        "method": method,
        "seed": seed,
        "expanded": bool(res.expansions),
        "first_trial": first,
        "expansions": ";".join(f"{e.agent}@{e.trial}" for e in res.expansions),
        "agents_expanded": [any(e.agent == i for e in res.expansions) for i in range(env.n_agents)],
        "greedy_steps": res.greedy_steps,
        "last20_mean": statistics.fmean(res.steps_per_trial[-20:]),
        "total_steps": sum(res.steps_per_trial),
        "steps_per_trial": res.steps_per_trial,
    }


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate the rows of one (world, method)."""
    firsts = [r["first_trial"] for r in rows if r["first_trial"] is not None]
    per_agent = [sum(x) for x in zip(*(r["agents_expanded"] for r in rows), strict=True)]
    return {
        "world": rows[0]["world"],
        "method": rows[0]["method"],
        "runs": len(rows),
        "expanded": sum(r["expanded"] for r in rows),
        "per_agent": per_agent,
        "median_first": statistics.median(firsts) if firsts else None,
        "greedy_ok": sum(r["greedy_steps"] is not None for r in rows),
        "last20_mean": statistics.fmean(r["last20_mean"] for r in rows),
        "total_steps": statistics.fmean(r["total_steps"] for r in rows),
    }


def run_all(
    worlds: dict[str, str],
    methods: Sequence[str],
    params: dict[str, Any],
    runs: int,
    trials: int,
    seed0: int = 0,
    workers: int = 2,
) -> list[dict[str, Any]]:
    """Every run of every (world, method), in a deterministic order."""
    jobs = [
        (name, layout, m, dict(params), seed0 + r, trials)
        for name, layout in worlds.items()
        for m in methods
        for r in range(runs)
    ]
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            return list(ex.map(one_run, jobs, chunksize=5))
    return [one_run(j) for j in jobs]


def table(summaries: list[dict[str, Any]], label: str = "") -> str:
    """Markdown table of summaries."""
    head = (
        "| world | method | expanded | per agent | median first | greedy ok | last-20 mean "
        "| total steps |\n|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for s in summaries:
        med = "–" if s["median_first"] is None else f"{s['median_first']:g}"
        lines.append(
            f"| {s['world']} | {s['method']}{label} | {s['expanded']}/{s['runs']} | "
            f"{'/'.join(map(str, s['per_agent']))} | {med} | "
            f"{s['greedy_ok']}/{s['runs']} | {s['last20_mean']:.2f} | {s['total_steps']:.0f} |"
        )
    return head + "\n".join(lines) + "\n"


def group(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Summaries per (world, method), in first-seen order."""
    keys: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        keys.setdefault((r["world"], r["method"]), []).append(r)
    return [summarise(v) for v in keys.values()]


def write(tag: str, rows: list[dict[str, Any]], params: dict[str, Any], argv: Sequence[str]) -> str:
    """Write ``out/<tag>.csv`` and ``out/<tag>.md``; return the table."""
    OUT.mkdir(exist_ok=True)
    with open(OUT / f"{tag}.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=[k for k in rows[0] if k != "steps_per_trial"])
        wr.writeheader()
        for r in rows:
            row = {k: v for k, v in r.items() if k != "steps_per_trial"}
            row["agents_expanded"] = "".join("1" if x else "0" for x in r["agents_expanded"])
            wr.writerow(row)
    md = table(group(rows))
    with open(OUT / f"{tag}.md", "w") as fh:
        fh.write(f"# {tag}\n\nCommand: `python benchmarks/detector/rates.py {' '.join(argv)}`\n\n")
        fh.write(f"Parameters: `{json.dumps(params)}`\n\n{md}")
    return md


def main(argv: Sequence[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worlds", nargs="+", default=["a", "b", "c"], help="names from WORLDS")
    ap.add_argument("--layout-file", help="JSON file {name: layout}; replaces --worlds")
    ap.add_argument("--methods", nargs="+", default=["asf"], choices=["single", "full", "asf"])
    ap.add_argument("--runs", type=int, default=25)
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0, help="run r uses seed + r")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="NAME=VALUE",
        help="parameters of method asf (single/full take theirs)",
    )
    ap.add_argument("--tag", default=None, help="output file stem (default: no files)")
    args = ap.parse_args(argv)
    params = make_params(args.set)
    if args.layout_file:
        worlds = json.loads(Path(args.layout_file).read_text())
    else:
        unknown = [w for w in args.worlds if w not in WORLDS]
        if unknown:
            raise SystemExit(f"unknown worlds {unknown}; allowed: {', '.join(WORLDS)}")
        worlds = {w: WORLDS[w] for w in args.worlds}
    t0 = time.perf_counter()
    rows = run_all(worlds, args.methods, params, args.runs, args.trials, args.seed, args.workers)
    md = write(args.tag, rows, params, argv) if args.tag else table(group(rows))
    print(md)
    print(f"({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
