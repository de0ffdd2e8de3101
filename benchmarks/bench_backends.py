"""Throughput of the Ray backend against the process backend, on the same runs.

``--runs`` runs (default 1,000) of one configuration (world b, method asf, the default 100 trials)
go through :class:`asf.experiments.backends.ProcessBackend` with ``--workers`` processes and
through :class:`asf.experiments.backends.RayBackend` on a local Ray instance with as many CPUs
(or the cluster at ``--address``). The two alternate, ``--repeats`` times each (which one goes
first alternates too); each sample is the steady-state throughput in runs per second of wall-clock
time of one ``Backend.run`` call over every run. Ray's start-up (``ray.init`` and the first
results) is measured apart and not counted. The records of both backends are checked to be
identical, run by run. The issue's acceptance: Ray reaches at least 80 % of the process backend.

Run::

    python benchmarks/bench_backends.py                 # ~3 min on 2 CPUs
    python benchmarks/bench_backends.py --repeats 3 --runs 300
    ray start --head --num-cpus 2 && python benchmarks/bench_backends.py --address auto
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from typing import Any

from _common import load_note, machine, median, ratio_line

from asf.experiments import RunSpec
from asf.experiments.backends import Backend, Done, Job, ProcessBackend, RayBackend
from asf.experiments.results import RunRecord

TARGET = 0.8


def tree_cpu() -> float | None:
    """CPU seconds used so far by this process and every process under it, those still running
    and those already reaped (Linux's /proc; ``None`` elsewhere).

    A Ray instance started here is under this process (its raylet, object store, agents and
    workers); the process backend's workers are reaped at the end of each run and counted in
    this process's children's times.
    """
    tick = os.sysconf("SC_CLK_TCK")
    parent: dict[int, int] = {}
    ticks: dict[int, int] = {}
    try:
        names = os.listdir("/proc")
    except OSError:
        return None
    for name in names:
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as fh:
                stat = fh.read()
        except OSError:
            continue
        fields = stat[stat.rfind(b")") + 2 :].split()
        # after "pid (comm)": state ppid ... utime(14) stime(15) cutime(16) cstime(17)
        parent[int(name)] = int(fields[1])
        ticks[int(name)] = sum(int(x) for x in fields[11:15])
    me = os.getpid()
    if me not in ticks:
        return None
    children: dict[int, list[int]] = {}
    for pid, ppid in parent.items():
        children.setdefault(ppid, []).append(pid)
    total, todo = 0, [me]
    while todo:
        pid = todo.pop()
        total += ticks.get(pid, 0)
        todo.extend(children.get(pid, []))
    return total / tick


def timed_run(
    backend: Backend, jobs: list[Job]
) -> tuple[float, float | None, dict[int, RunRecord]]:
    """Runs per second (wall clock) of one ``backend.run`` over ``jobs``, CPU seconds per run of
    every process involved, and the records by run."""
    got: dict[int, RunRecord] = {}

    def on_done(d: Done) -> None:
        got[d.run] = d.record

    cpu0 = tree_cpu()
    start = time.perf_counter()
    backend.run(jobs, on_done)
    took = time.perf_counter() - start
    cpu1 = tree_cpu()
    assert len(got) == len(jobs), f"{backend.name}: {len(got)} of {len(jobs)} runs reported"
    cpu = None if cpu0 is None or cpu1 is None else (cpu1 - cpu0) / len(jobs)
    return len(jobs) / took, cpu, got


def bench(args: argparse.Namespace) -> dict[str, Any]:
    spec = RunSpec(world=args.world, method=args.method, n_runs=args.runs)
    jobs = [Job(f"{args.world}-{args.method}", spec, r) for r in range(args.runs)]
    process = ProcessBackend(args.workers)
    ray = RayBackend(workers=args.workers, address=args.address, batch=args.batch)

    start = time.perf_counter()
    ray.connect()
    connected = time.perf_counter() - start
    warm = jobs[: 2 * args.workers]
    first = time.perf_counter()
    ray.run(warm, lambda d: None)  # workers started and their imports done
    first_results = time.perf_counter() - first
    startup = {
        "connect_s": connected,
        "first_results_s": first_results,
        "total_s": connected + first_results,
        "how": "local instance (ray.init)" if args.address is None else f"cluster {args.address}",
    }
    print(
        f"ray start-up: {startup['total_s']:.2f} s ({connected:.2f} s ray.init, "
        f"{first_results:.2f} s to the first results)",
        file=sys.stderr,
    )

    samples: dict[str, list[float]] = {"process": [], "ray": []}
    cpu: dict[str, list[float]] = {"process": [], "ray": []}
    ratios: list[float] = []
    cpu_ratios: list[float] = []
    identical = True
    sides: dict[str, Callable[[], tuple[float, float | None, dict[int, RunRecord]]]] = {
        "process": lambda: timed_run(process, jobs),
        "ray": lambda: timed_run(ray, jobs),
    }
    for i in range(args.repeats):
        order = ["process", "ray"] if i % 2 == 0 else ["ray", "process"]
        out: dict[str, tuple[float, float | None, dict[int, RunRecord]]] = {}
        for name in order:
            out[name] = sides[name]()
            samples[name].append(out[name][0])
        identical = identical and out["process"][2] == out["ray"][2]
        ratios.append(out["ray"][0] / out["process"][0])
        line = (
            f"repeat {i + 1}/{args.repeats}: process {out['process'][0]:.1f} runs/s, "
            f"ray {out['ray'][0]:.1f} runs/s, ratio {ratios[-1]:.3f}"
        )
        p_cpu, r_cpu = out["process"][1], out["ray"][1]
        if p_cpu is not None and r_cpu is not None:
            cpu["process"].append(p_cpu)
            cpu["ray"].append(r_cpu)
            cpu_ratios.append(p_cpu / r_cpu)
            line += f"; CPU per run {1e3 * p_cpu:.1f} / {1e3 * r_cpu:.1f} ms"
        print(line, file=sys.stderr)
    start = time.perf_counter()
    ray.close()
    startup["shutdown_s"] = time.perf_counter() - start
    return {
        "machine": machine(),
        "load": load_note(),
        "clock": "wall",
        "world": args.world,
        "method": args.method,
        "runs": args.runs,
        "trials": spec.n_trials,
        "workers": args.workers,
        "repeats": args.repeats,
        "ray_batch": args.batch if args.batch is not None else "auto",
        "ray_task_seconds": RayBackend.TASK_SECONDS,
        "ray_startup": startup,
        "throughput": {name: {"median": median(xs), "samples": xs} for name, xs in samples.items()},
        "ratio_ray_process": {"median": median(ratios), "samples": ratios},
        "cpu_per_run_s": {
            name: {"median": median(xs), "samples": xs} for name, xs in cpu.items() if xs
        },
        "cpu_ratio_process_ray": (
            {"median": median(cpu_ratios), "samples": cpu_ratios} if cpu_ratios else None
        ),
        "records_identical": identical,
        "target": TARGET,
        "meets_target": median(ratios) >= TARGET,
    }


def report(s: dict[str, Any]) -> str:
    up = s["ray_startup"]
    lines = [
        f"machine: {s['machine']}",
        f"clock: {s['clock']}; {s['load']}",
        f"{s['runs']} runs of world {s['world']}, method {s['method']} ({s['trials']} trials); "
        f"{s['workers']} workers; {s['repeats']} repeats alternating the backends; "
        f"ray tasks: batch {s['ray_batch']} (target {s['ray_task_seconds']} s per task)",
        "",
        f"{'backend':<10} {'runs/s median':>14}   [min .. max]",
    ]
    for name, t in s["throughput"].items():
        xs = t["samples"]
        lines.append(f"{name:<10} {t['median']:>14.1f}   [{min(xs):.1f} .. {max(xs):.1f}]")
    r = s["ratio_ray_process"]
    lines += [
        "",
        f"ratio ray/process (paired): {ratio_line(r['samples'])}  "
        f"target >= {s['target']:.2f}: {'met' if s['meets_target'] else 'NOT met'}",
    ]
    if s["cpu_ratio_process_ray"] is not None:
        c = s["cpu_per_run_s"]
        lines += [
            f"CPU per run, every process (driver, workers, Ray's daemons): process "
            f"{1e3 * c['process']['median']:.1f} ms, ray {1e3 * c['ray']['median']:.1f} ms; "
            f"process/ray {ratio_line(s['cpu_ratio_process_ray']['samples'])} (~ the ray/process "
            "throughput ratio when nothing else runs)",
        ]
    lines += [
        f"records identical (every run, every repeat): {'yes' if s['records_identical'] else 'NO'}",
        f"ray start-up, not counted above: {up['total_s']:.2f} s ({up['how']}: "
        f"{up['connect_s']:.2f} s to connect, {up['first_results_s']:.2f} s to the first "
        f"results); shutdown {up['shutdown_s']:.2f} s",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--world", default="b", help="world (default b)")
    parser.add_argument("--method", default="asf", help="method (default asf)")
    parser.add_argument("--runs", type=int, default=1000, help="runs per sample (default 1000)")
    parser.add_argument("--repeats", type=int, default=5, help="samples per backend (default 5)")
    parser.add_argument("--workers", type=int, default=2, help="workers / Ray CPUs (default 2)")
    parser.add_argument(
        "--address", default=None, help="an existing Ray cluster (default: start a local one)"
    )
    parser.add_argument(
        "--batch", type=int, default=None, help="runs per Ray task (default: sized by run time)"
    )
    parser.add_argument("--json", metavar="PATH", help="also write the numbers as JSON")
    args = parser.parse_args(argv)
    for name in ("runs", "repeats", "workers"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    summary = bench(args)
    print(report(summary))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(summary, fh, indent=2)
    return 0 if summary["records_identical"] else 1


if __name__ == "__main__":
    sys.exit(main())
