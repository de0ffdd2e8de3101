"""Per-step cost of the relevance statistics and of the CQ detector (docs/agentwise.md, *Cost*).

Runs ``--runs`` runs of ``--trials`` trials on ``distant-3`` with detectors that never fire (so no
expansion cost is mixed in) and reports microseconds per agent-step for: the single-agent
baseline (``QLambda``, which reports each update's transition to the components that read it),
``AgentwiseFocus`` observing every update (window 4096, and no window), and the CQ detector.
The cases run in this process, interleaved, ``--repeats`` times (median reported), timed by the
clock of ``_common.clock`` (CPU time by default: on a shared machine it does not count waiting
for a core). Writes
``benchmarks/results/agentwise-cost.md``::

    python benchmarks/bench_agentwise_cost.py
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from _common import CLOCKS, clock, load_note, machine, median, set_clock

from asf.agent import Agent
from asf.detectors import NeverDetector
from asf.detectors.base import ConvergenceDetector
from asf.detectors.cq import CQDetector
from asf.envs import GridWorld
from asf.envs.worlds import WORLDS
from asf.experiments import run_trials
from asf.exploration import EpsilonGreedy
from asf.learners import QLambda
from asf.strategies import SingleAgentFocus
from asf.strategies.agentwise import AgentwiseFocus
from asf.strategies.base import StateFocus

RESULTS = Path(__file__).resolve().parent / "results"
CASES = {
    "single-agent focus (baseline)": ("single", False),
    "AgentwiseFocus observing (window 4096)": ("agentwise", False),
    "AgentwiseFocus observing (no window)": ("agentwise-nowindow", False),
    "single-agent focus + CQDetector": ("single", True),
}


def measure(world: str, case: str, runs: int, trials: int) -> tuple[float, int]:
    """Microseconds per agent-step and the number of agent-steps."""
    focus_kind, cq = CASES[case]
    env = GridWorld(WORLDS[world])
    total = 0.0
    steps = 0
    for seed in range(runs):
        agents = []
        for i in range(env.n_agents):
            focus: StateFocus
            if focus_kind.startswith("agentwise"):
                window = None if focus_kind.endswith("nowindow") else 4096
                focus = AgentwiseFocus(i, env.state_sizes, window=window)
            else:
                focus = SingleAgentFocus(i, env.state_sizes)
            detector: ConvergenceDetector = CQDetector(focus.local_state) if cq else NeverDetector()
            agents.append(Agent(i, QLambda(focus.n_keys, 5), focus, detector, EpsilonGreedy(0.3)))
        t0 = clock()
        run_trials(env, agents, trials, np.random.default_rng(seed))
        total += clock() - t0
        steps += sum(a.agent_steps for a in agents)
    return total / steps * 1e6, steps


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--world", default="distant-3", choices=sorted(WORLDS))
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5, help="interleaved repeats (median)")
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="cpu")
    ap.add_argument("--out", type=Path, default=RESULTS / "agentwise-cost.md")
    args = ap.parse_args(argv)
    set_clock(args.clock)
    lines = [
        "# Per-step cost of AgentwiseFocus and CQDetector",
        "",
        f"Command: `python benchmarks/bench_agentwise_cost.py --world {args.world} --runs "
        f"{args.runs} --trials {args.trials} --repeats {args.repeats} --clock {args.clock}`",
        "",
        f"Machine: {machine()}; {load_note()}",
        "",
        "| case | µs per agent-step (median) | against the baseline | agent-steps |",
        "|---|---|---|---|",
    ]
    times: dict[str, list[float]] = {case: [] for case in CASES}
    steps: dict[str, int] = {}
    for _ in range(args.repeats):
        for case in CASES:
            us, steps[case] = measure(args.world, case, args.runs, args.trials)
            times[case].append(us)
    base = median(times[next(iter(CASES))])
    for case in CASES:
        us = median(times[case])
        lines.append(f"| {case} | {us:.2f} | {us / base:.2f}× | {steps[case]} |")
        print(lines[-1])
    args.out.parent.mkdir(exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
