"""Per-agent-step cost of the expansion variants against the ``asf`` method (issue 12).

Runs the methods ``region``, ``agentwise``, ``region-agentwise`` and ``asf-contract`` and the
baseline ``asf`` with their default parameters (``make_agents`` + ``run_trials``, dense tables),
``--seeds`` runs of ``--trials`` trials each, on every world of ``--worlds``. The time includes
everything a run does: the per-step path, the expansions, and for ``asf-contract`` the
contraction checks and merges between trials. Cost is CPU time (``_common.clock``) divided by
the agent-steps of the run.

All methods run in this process, interleaved (one run of every method per repeat, the order
rotated each repeat), ``--repeats`` times. Reported: the median µs per agent-step, and the ratio
over ``asf`` computed within each repeat -- median [min .. max] over the repeats -- so that a
slow spell of the machine affects both sides of a ratio. Writes
``benchmarks/results/variants.md``::

    python benchmarks/bench_variants.py
    python benchmarks/bench_variants.py --worlds b --repeats 3     # a quick look
"""

from __future__ import annotations

import argparse
import gc
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from _common import CLOCKS, clock, load_note, machine, median, ratio_line, set_clock

from asf.envs import GridWorld
from asf.envs.worlds import WORLDS
from asf.experiments import make_agents, run_trials

RESULTS = Path(__file__).resolve().parent / "results"
BASELINE = "asf"
METHODS = ("asf", "region", "agentwise", "region-agentwise", "asf-contract")


def run_once(world: str, method: str, seeds: Sequence[int], trials: int) -> tuple[float, int, int]:
    """Seconds, agent-steps and focus changes (expansions + contractions) of one unit of work."""
    total = 0.0
    steps = 0
    changes = 0
    for seed in seeds:
        env = GridWorld(WORLDS[world])
        agents = make_agents(env, method)
        gc.collect()
        t0 = clock()
        run_trials(env, agents, trials, np.random.default_rng(seed))
        total += clock() - t0
        steps += sum(a.agent_steps for a in agents)
        changes += sum(len(a.expansions) for a in agents)
    return total, steps, changes


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worlds", nargs="+", default=["b", "passage-9x9", "distant-3"])
    ap.add_argument("--methods", nargs="+", default=list(METHODS[1:]))
    ap.add_argument("--seeds", type=int, default=3, help="runs per method and repeat")
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5, help="interleaved repeats (median)")
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="cpu")
    ap.add_argument("--out", type=Path, default=RESULTS / "variants.md")
    args = ap.parse_args(argv)
    for w in args.worlds:
        if w not in WORLDS:
            ap.error(f"unknown world {w!r}; choose from {sorted(WORLDS)}")
    set_clock(args.clock)
    methods = [BASELINE, *(m for m in args.methods if m != BASELINE)]
    seeds = list(range(args.seeds))
    lines = [
        "# Per-agent-step cost of the expansion variants against asf",
        "",
        f"Command: `python benchmarks/bench_variants.py --worlds {' '.join(args.worlds)} "
        f"--methods {' '.join(methods[1:])} --seeds {args.seeds} --trials {args.trials} "
        f"--repeats {args.repeats} --clock {args.clock}`",
        "",
        f"Machine: {machine()}; {load_note()}",
        "",
        "Ratio: the method's µs per agent-step over asf's in the same repeat, median "
        "[min .. max] over the repeats. Changes: expansions and contractions of all agents "
        "in one repeat's runs.",
        "",
        "| world | method | µs per agent-step (median) | ratio over asf | agent-steps | changes |",
        "|---|---|---|---|---|---|",
    ]
    for world in args.worlds:
        run_once(world, BASELINE, seeds[:1], 5)  # warm-up: imports, caches
        us: dict[str, list[float]] = {m: [] for m in methods}
        steps: dict[str, int] = {}
        changes: dict[str, int] = {}
        for rep in range(args.repeats):
            order = methods[rep % len(methods) :] + methods[: rep % len(methods)]
            for m in order:
                secs, steps[m], changes[m] = run_once(world, m, seeds, args.trials)
                us[m].append(secs / steps[m] * 1e6)
        for m in methods:
            ratios = [a / b for a, b in zip(us[m], us[BASELINE], strict=True)]
            lines.append(
                f"| {world} | {m} | {median(us[m]):.2f} | {ratio_line(ratios)} | {steps[m]} | "
                f"{changes[m]} |"
            )
            print(lines[-1], flush=True)
    args.out.parent.mkdir(exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
