"""One benchmark command: asf's speed and memory against its baselines, in one table and one file.

::

    python benchmarks/run.py               # about 5 minutes on 2 cores
    python benchmarks/run.py --quick       # fewer repeats, for a look

prints a table and writes ``benchmarks/results.json`` with (medians of repeats, each ratio taken
in the same process or the same command as its baseline, interleaved):

``p1_ratio_vs_minimal_loop``
    agent-steps per second of the Python engine (``make_agents`` + ``run_trials``), single-agent
    focus with the ΔQ detector on world (b), over the hand-written minimal loop
    (``minimal_qlambda.py``); the trajectories are checked identical.
``p1c_ratio_compiled_vs_numba_loop``
    the compiled engine (``asf.engine.run_trials_compiled``) over the plain numba whole loop of the
    same algorithm (``minimal_numba.py``), per method (single, full, asf with the literal rule,
    which the loops implement), world (b); trajectories checked identical.
``p1c_region_over_asf``
    the compiled engine's agent-steps per second for region (its per-state detector) over asf's
    (the literal rule), world (b), interleaved.
``p2_step_cost_large_over_small``
    seconds per agent-step at a joint table of 10^6 keys (3 agents on 10 x 10, method full;
    dense for the Python engine, lazy for the compiled one) over a 125-entry one (world (b),
    method single), for each engine; beside it the mean number of live traces per update, and
    the same ratio with one live trace (lam = 0): the algorithm's part of the growth and ours.
``p3_peak_rss_mb_4_agents_10x10``
    peak resident memory of one run of 4 agents on 10 x 10, one-leap with the literal rule (it
    expands), lazy storage, in a fresh process.
``p4_paper_suite_seconds``
    ``asf reproduce`` with its defaults, wall seconds, for each engine (compile or cache load
    included), and ``p4_speedup_2_workers``: 1 worker over 2 (default engine).
``p5_sweep_1000_runs_speedup``
    ``asf sweep`` of 1,000 runs of ASF-Q on world (b), 100 trials each: the Python engine's
    wall seconds over the compiled engine's (start-up, the store, compile or cache load
    included).

The machine's CPU count and load average are written beside them; no number here is a limit.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from _common import load_note, machine
from bench_step import literal_detectors, time_minimal
from minimal_numba import run_minimal_numba, warm_up

from asf.engine import compiled_reason, run_trials_compiled
from asf.envs import PAPER_WORLDS, GridWorld, paper_world
from asf.experiments import make_agents, run_trials

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benchmarks" / "results.json"
LARGE = "0........a\n1........b\n" + "..........\n" * 7 + "2........c\n"  # 3 agents, 10 x 10


def median(xs: list[float]) -> float:
    return float(statistics.median(xs))


def _asf_runs(
    world: str, method: str, seeds: list[int], trials: int, compiled: bool, literal: bool = True
) -> tuple:
    """(seconds, agent-steps, per-seed (steps, expansions)) of asf on ``seeds``; agents built
    outside the timed part, with ``literal`` the literal rule for ΔQ detectors (what the loops
    implement), else the method's own detector."""
    gc.collect()
    total, steps, out = 0.0, 0, []
    run = run_trials_compiled if compiled else run_trials
    for seed in seeds:
        env = paper_world(world)
        agents = make_agents(env, method)
        if literal:
            literal_detectors(agents)
        t0 = time.perf_counter()
        res = run(env, agents, trials, np.random.default_rng(seed))
        total += time.perf_counter() - t0
        steps += sum(a.agent_steps for a in agents)
        out.append((res.steps_per_trial, [(e.agent, e.trial, e.step) for e in res.expansions]))
    return total, steps, out


def _numba_runs(world: str, method: str, seeds: list[int], trials: int) -> tuple:
    gc.collect()
    total, steps, out = 0.0, 0, []
    for seed in seeds:
        t0 = time.perf_counter()
        per_trial, n, expansions = run_minimal_numba(PAPER_WORLDS[world], method, trials, seed)
        total += time.perf_counter() - t0
        steps += n
        out.append((per_trial, sorted(expansions, key=lambda e: (e[1], e[2], e[0]))))
    return total, steps, out


def p1(repeats: int, seeds: list[int]) -> dict[str, Any]:
    """Python engine over the minimal pure-Python loop, single-agent focus with the ΔQ detector."""
    rates: dict[str, list[float]] = {"asf": [], "minimal": []}
    same = True
    _asf_runs("b", "single", seeds[:1], 5, False)
    time_minimal("b", "single", seeds[:1], 5, 1000)
    for rep in range(repeats):
        order = ("asf", "minimal") if rep % 2 == 0 else ("minimal", "asf")
        got = {}
        for name in order:
            if name == "asf":
                secs, n, out = _asf_runs("b", "single", seeds, 100, False)
            else:
                secs, n, out = time_minimal("b", "single", seeds, 100, 1000)
            rates[name].append(n / secs)
            got[name] = out
        same &= got["asf"] == got["minimal"]
    paired = [a / b for a, b in zip(rates["asf"], rates["minimal"], strict=True)]
    return {
        "ratio": median(paired),
        "asf_agent_steps_per_s": median(rates["asf"]),
        "minimal_agent_steps_per_s": median(rates["minimal"]),
        "identical_trajectories": same,
    }


def p1c(repeats: int, seeds: list[int]) -> dict[str, Any]:
    """The compiled engine over the plain numba loop, per method, world (b)."""
    out: dict[str, Any] = {}
    warm_up()
    for method in ("single", "full", "asf"):
        _asf_runs("b", method, seeds[:1], 3, True)  # compile or load the kernels
        rates: dict[str, list[float]] = {"engine": [], "loop": []}
        same = True
        for rep in range(repeats):
            order = ("engine", "loop") if rep % 2 == 0 else ("loop", "engine")
            got = {}
            for name in order:
                if name == "engine":
                    secs, n, res = _asf_runs("b", method, seeds, 100, True)
                else:
                    secs, n, res = _numba_runs("b", method, seeds, 100)
                rates[name].append(n / secs)
                got[name] = res
            same &= got["engine"] == got["loop"]
        paired = [a / b for a, b in zip(rates["engine"], rates["loop"], strict=True)]
        out[method] = {
            "ratio": median(paired),
            "engine_agent_steps_per_s": median(rates["engine"]),
            "loop_agent_steps_per_s": median(rates["loop"]),
            "identical_trajectories": same,
        }
    # region (RegionFocus + PerStateDeltaQDetector, its own detector) against asf, both compiled
    rates = {"region": [], "asf": []}
    _asf_runs("b", "region", seeds[:1], 3, True, False)
    for rep in range(repeats):
        for method in ("region", "asf") if rep % 2 == 0 else ("asf", "region"):
            secs, n, _ = _asf_runs("b", method, seeds, 100, True, method == "asf")
            rates[method].append(n / secs)
    out["region_over_asf"] = {
        "ratio": median([a / b for a, b in zip(rates["region"], rates["asf"], strict=True)]),
        "engine_agent_steps_per_s": median(rates["region"]),
    }
    return out


def _run_cost(
    env_factory: Any,
    method: str,
    trials: int,
    seed: int,
    compiled: bool,
    storage: str = "dense",
    params: dict[str, Any] | None = None,
) -> tuple:
    """(seconds, agent-steps) of one run, agents built outside the timed part."""
    env = env_factory()
    agents = make_agents(env, method, params, storage=storage)
    if compiled and compiled_reason(env, agents) is not None:
        raise RuntimeError(compiled_reason(env, agents))
    run = run_trials_compiled if compiled else run_trials
    gc.collect()
    t0 = time.perf_counter()
    run(env, agents, trials, np.random.default_rng(seed), max_steps=300)
    return time.perf_counter() - t0, sum(a.agent_steps for a in agents)


def _per_step(
    env_factory: Any, method: str, trials: tuple[int, int], compiled: bool, **kw: Any
) -> float:
    """Seconds per agent-step at the margin: the extra time of the longer of two runs of the same
    seed over its extra agent-steps. A run's fixed costs (building arrays, compiling) cancel."""
    s1, n1 = _run_cost(env_factory, method, trials[0], 0, compiled, **kw)
    s2, n2 = _run_cost(env_factory, method, trials[1], 0, compiled, **kw)
    return (s2 - s1) / (n2 - n1)


def _live_traces(env_factory: Any, method: str, trials: int, seed: int, **kw: Any) -> float:
    """Mean number of live traces after an update (the Python engine's QLambda, patched at
    class level for the one run)."""
    from asf.learners.qlambda import QLambda

    live: list[int] = []
    real = QLambda.update

    def counting(self: QLambda, *a: Any, **k: Any) -> Any:
        out = real(self, *a, **k)
        live.append(len(self._traces))
        return out

    env = env_factory()
    agents = make_agents(env, method, kw.get("params"), storage=kw.get("storage", "dense"))
    QLambda.update = counting  # type: ignore[method-assign]
    try:
        run_trials(env, agents, trials, np.random.default_rng(seed), max_steps=300)
    finally:
        QLambda.update = real  # type: ignore[method-assign]
    return statistics.fmean(live)


def _loop_per_step(layout: str, method: str, trials: tuple[int, int], lam: float) -> float:
    """:func:`_per_step` of the plain numba loop (``minimal_numba.py``)."""
    cost = []
    for n_trials in trials:
        t0 = time.perf_counter()
        _, steps, _ = run_minimal_numba(layout, method, n_trials, 0, max_steps=300, lam=lam)
        cost.append((time.perf_counter() - t0, steps))
    return (cost[1][0] - cost[0][0]) / (cost[1][1] - cost[0][1])


def p2(repeats: int) -> dict[str, Any]:
    """Per-step cost at a 10^6-key joint table over a 125-entry table, each engine.

    Marginal costs (two run lengths of the same seed), the two tables' runs interleaved. The
    Python engine's large table is dense (its rows are Python lists either way); the compiled
    engine's is lazy, as a dense 10^6-key table costs seconds to convert per run. The same
    ratios with lam = 0 (one live trace per update) separate asf's part of the growth (memory
    traffic, hashing) from the algorithm's (more live traces per update on the larger table);
    the plain numba loop's ratios on the same tables say what the machine's memory costs.
    """
    small = ("single", lambda: paper_world("b"))
    large = ("full", lambda: GridWorld(LARGE))
    cases = {
        "python": (False, "dense", (20, 60), (3, 30)),
        "compiled": (True, "lazy", (50, 1000), (3, 60)),
    }
    _run_cost(small[1], "asf", 3, 0, True, "lazy")  # compile, or load the cache, first
    out: dict[str, Any] = {}
    for name, (compiled, storage, t_small, t_large) in cases.items():
        for suffix, params in (("", None), ("_one_trace", {"lam": 0.0})):
            kw = {"storage": storage, "params": params}
            ratios = []
            for _ in range(repeats):
                a = _per_step(small[1], small[0], t_small, compiled, **kw)
                b = _per_step(large[1], large[0], t_large, compiled, **kw)
                ratios.append(b / a)
            out[name + suffix] = median(ratios)
    warm_up()
    # the plain numba loop (dense arrays) on the same two tables: what the machine's memory does
    for suffix, lam in (("", 0.5), ("_one_trace", 0.0)):
        ratios = []
        for _ in range(repeats):
            a = _loop_per_step(PAPER_WORLDS["b"], "single", (50, 1000), lam)
            b = _loop_per_step(LARGE, "full", (3, 60), lam)
            ratios.append(b / a)
        out["numba_loop" + suffix] = median(ratios)
    out["live_traces_small"] = _live_traces(small[1], small[0], 60, 0)
    out["live_traces_large"] = _live_traces(large[1], large[0], 30, 0)
    out["table_keys_large"] = 10**6
    return out


def p3(compiled: bool) -> dict[str, float]:
    """Peak RSS (MB) of one 4-agent 10 x 10 one-leap lazy run, in a fresh process: its own
    high-water mark (``VmHWM``, reset by exec; ``ru_maxrss`` would start at the parent's), and
    the same process's high-water mark before that run (``before``: after the imports and, for
    the compiled engine, a 2-trial run of world (b) that loads numba and its compiled code)."""
    run = "run_trials_compiled" if compiled else "run_trials"
    code = (
        "import sys, resource, numpy as np, attrs\n"
        "sys.path.insert(0, 'benchmarks')\n"
        "from bench_memory import LAYOUTS\n"
        "from bench_step import literal_detectors\n"
        "from asf.envs import GridWorld, paper_world\n"
        "from asf.experiments import make_agents, run_trials\n"
        "from asf.engine import run_trials_compiled\n"
        "def hwm():\n"
        "    lines = [ln for ln in open('/proc/self/status') if ln.startswith('VmHWM')]\n"
        "    return lines[0].split()[1] if lines else "
        "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "if %r:\n"
        "    small = paper_world('b')\n"
        "    run_trials_compiled(small, make_agents(small, 'asf'), 2, np.random.default_rng(0))\n"
        "print(hwm())\n"
        "env = GridWorld(LAYOUTS[4])\n"
        "agents = make_agents(env, 'asf', storage='lazy')\n"
        "literal_detectors(agents)\n"
        f"{run}(env, agents, 30, np.random.default_rng(0), max_steps=1000)\n"
        "print(hwm())\n"
    ) % compiled
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    before, after = (int(x) for x in done.stdout.split()[-2:])
    unit = 1024 if sys.platform != "darwin" else 2**20
    return {"peak": after / unit, "before": before / unit}


def _asf_seconds(argv: list[str], workers: int) -> float:
    """Wall seconds of one ``asf`` command in a fresh process (start-up included)."""
    cmd = [sys.executable, "-c", "import sys; from asf.cli import main; sys.exit(main())"]
    t0 = time.perf_counter()
    subprocess.run(
        [*cmd, *argv, "--workers", str(workers)], cwd=ROOT, check=True, stdout=subprocess.DEVNULL
    )
    return time.perf_counter() - t0


def _reproduce(engine: str, workers: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        argv = ["reproduce", "--out", str(Path(tmp) / "r"), "-q", "--engine", engine]
        return _asf_seconds(argv, workers)


def p4(repeats: int, python_repeats: int) -> dict[str, Any]:
    workers = min(2, os.cpu_count() or 1)
    compiled = [_reproduce("auto", workers) for _ in range(repeats)]
    python = [_reproduce("python", workers) for _ in range(python_repeats)]
    one = [_reproduce("auto", 1) for _ in range(repeats)]
    return {
        "python_seconds": median(python),
        "compiled_seconds": median(compiled),
        "compiled_speedup": median(python) / median(compiled),
        "one_worker_seconds": median(one),
        "speedup_2_workers": median(one) / median(compiled),
        "workers": workers,
    }


#: The sweep of p5: 1,000 runs of ASF-Q on world (b), the paper's 100 trials each.
SWEEP_1000 = 'runs = 1000\ntrials = 100\n[env]\nworld = "b"\n[methods.asf]\n'


def _sweep(engine: str, workers: int) -> float:
    """Wall seconds of ``asf sweep`` on :data:`SWEEP_1000` into a fresh store."""
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "sweep.toml"
        spec.write_text(SWEEP_1000, encoding="utf-8")
        argv = ["sweep", str(spec), "--out", str(Path(tmp) / "s"), "-q", "--engine", engine]
        return _asf_seconds(argv, workers)


def p5(repeats: int) -> dict[str, Any]:
    """A 1,000-run sweep of world (b) (``asf sweep``, start-up, store and compile or cache load
    included), each engine, the machine's workers (at most 2); repeats interleaved."""
    workers = min(2, os.cpu_count() or 1)
    python, compiled = [], []
    for _ in range(repeats):
        python.append(_sweep("python", workers))
        compiled.append(_sweep("auto", workers))
    return {
        "python_seconds": median(python),
        "compiled_seconds": median(compiled),
        "speedup": median(python) / median(compiled),
        "workers": workers,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats (3, and 1 for p4)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    reps = 3 if args.quick else 5
    seeds = list(range(8))
    t0 = time.perf_counter()
    res: dict[str, Any] = {"machine": machine(), "cpus": os.cpu_count(), "load": load_note()}
    print("p3 ...", file=sys.stderr)
    res["p3"] = {"python": p3(False), "compiled": p3(True)}
    res["p3_peak_rss_mb_4_agents_10x10"] = {k: v["peak"] for k, v in res["p3"].items()}
    print("p1 ...", file=sys.stderr)
    res["p1"] = p1(reps, seeds)
    print("p1c ...", file=sys.stderr)
    res["p1c"] = p1c(reps, seeds)
    res["p1c_region_over_asf"] = res["p1c"].pop("region_over_asf")
    print("p2 ...", file=sys.stderr)
    res["p2"] = p2(max(1, reps - 2))
    print("p4 ...", file=sys.stderr)
    res["p4"] = p4(1 if args.quick else 3, 1)
    print("p5 ...", file=sys.stderr)
    res["p5"] = p5(1 if args.quick else 3)
    res["p5_sweep_1000_runs_speedup"] = res["p5"]["speedup"]
    res["p1_ratio_vs_minimal_loop"] = res["p1"]["ratio"]
    res["p1c_ratio_compiled_vs_numba_loop"] = {m: v["ratio"] for m, v in res["p1c"].items()}
    res["p2_step_cost_large_over_small"] = {k: res["p2"][k] for k in ("python", "compiled")}
    res["p4_paper_suite_seconds"] = {
        "python": res["p4"]["python_seconds"],
        "compiled": res["p4"]["compiled_seconds"],
    }
    res["p4_speedup_2_workers"] = res["p4"]["speedup_2_workers"]
    res["load_after"] = load_note()
    res["seconds"] = time.perf_counter() - t0
    args.out.write_text(json.dumps(res, indent=1) + "\n", encoding="utf-8")
    rows = [
        (
            "p1_ratio_vs_minimal_loop",
            f"{res['p1']['ratio']:.2f}",
            f"asf {res['p1']['asf_agent_steps_per_s'] / 1e3:.0f}k vs minimal "
            f"{res['p1']['minimal_agent_steps_per_s'] / 1e3:.0f}k agent-steps/s",
        ),
    ]
    region = res["p1c_region_over_asf"]
    for m, v in res["p1c"].items():
        rows.append(
            (
                f"p1c_ratio_compiled_vs_numba_loop[{m}]",
                f"{v['ratio']:.2f}",
                f"engine {v['engine_agent_steps_per_s'] / 1e6:.2f}M vs loop "
                f"{v['loop_agent_steps_per_s'] / 1e6:.2f}M agent-steps/s",
            )
        )
    rows.append(
        (
            "p1c_region_over_asf[compiled]",
            f"{region['ratio']:.2f}",
            f"region {region['engine_agent_steps_per_s'] / 1e6:.2f}M agent-steps/s (its own "
            "per-state detector; asf with the literal rule)",
        )
    )
    p2r = res["p2"]
    for engine in ("python", "compiled"):
        rows.append(
            (
                f"p2_step_cost_large_over_small[{engine}]",
                f"{p2r[engine]:.2f}",
                f"live traces per update {p2r['live_traces_small']:.1f} -> "
                f"{p2r['live_traces_large']:.1f}; with one trace (lam=0) "
                f"{p2r[engine + '_one_trace']:.2f}"
                + (
                    f" (large table lazy; the plain numba loop: {p2r['numba_loop']:.2f}, "
                    f"{p2r['numba_loop_one_trace']:.2f})"
                    if engine == "compiled"
                    else ""
                ),
            )
        )
    for engine, mb in res["p3"].items():
        rows.append(
            (
                f"p3_peak_rss_mb_4_agents_10x10[{engine}]",
                f"{mb['peak']:.0f}",
                f"one run, lazy, literal rule; {mb['before']:.0f} MB before it "
                + ("(numba and its compiled code)" if engine == "compiled" else "(imports)"),
            )
        )
    p4r = res["p4"]
    rows.append(("p4_paper_suite_seconds[python]", f"{p4r['python_seconds']:.1f}", ""))
    rows.append(
        (
            "p4_paper_suite_seconds[compiled]",
            f"{p4r['compiled_seconds']:.1f}",
            f"{p4r['compiled_speedup']:.1f}x faster",
        )
    )
    rows.append(
        (
            "p4_speedup_2_workers",
            f"{p4r['speedup_2_workers']:.2f}",
            f"1 worker {p4r['one_worker_seconds']:.1f} s",
        )
    )
    p5r = res["p5"]
    rows.append(
        (
            "p5_sweep_1000_runs_speedup",
            f"{p5r['speedup']:.1f}",
            f"python {p5r['python_seconds']:.1f} s, compiled {p5r['compiled_seconds']:.1f} s, "
            f"{p5r['workers']} workers",
        )
    )
    width = max(len(r[0]) for r in rows)
    print(f"{res['machine']}; {res['load']}")
    for name, value, note in rows:
        print(f"{name:<{width}}  {value:>8}  {note}")
    print(f"-> {args.out} ({res['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
