"""Shared machinery of the region-limited study (a research script, not part of asf).

Methods are named by a spec string ``name[:key=value,...]``:

``single``, ``full``, ``asf``
    :func:`asf.experiments.make_agents` (``asf`` is the one-leap method with the project's default
    detector); keys are the method's parameters (``asf methods NAME``), e.g. ``asf:w=512``.
``region``
    :class:`asf.strategies.region.RegionFocus` driven by
    :class:`asf.detectors.per_state.PerStateDeltaQDetector`. Keys: ``w``, ``sigma``, ``tau``,
    ``drift`` (a number or ``none``), ``radius`` (neighbourhood, in moves), ``grow`` (0/1),
    ``keep`` (0/1: keep the other states' windows on an expansion, see :class:`KeepAgent`).
    Defaults: the detector's (w 128, sigma 16, tau 0.1, drift 0.5), radius 1, grow 1, keep 0.
``leap-ps``
    :class:`asf.strategies.OneLeapFocus` driven by the per-state detector (the first state that
    fails triggers the one leap); same keys as ``region``.
``leap-paper``, ``leap-default``
    :class:`asf.strategies.OneLeapFocus` driven by :class:`asf.detectors.DeltaQDetector` with
    ``variant="paper"`` (the literal rule) or the class's default variant; keys ``w``, ``sigma``
    (default 16), ``tau``.
``leap-g``
    :class:`asf.strategies.OneLeapFocus` driven by the per-state detector with ``localise=False``:
    the paper's global analysis plus the oscillation condition; keys ``w``, ``sigma``, ``tau``,
    ``drift``.

Any ``w`` may be written ``states*K``: K times the agent's number of local states, rounded up to
a multiple of ``sigma`` (a window that scales with the world).

Learning parameters are the paper's (α 0.3, γ 0.95, λ 0.5, ε0 0.3), dense storage, run ``r`` with
``numpy.random.default_rng(seed0 + r)`` and ``run_trials(..., greedy_cap=100)``.
"""

from __future__ import annotations

import csv
import json
import math
import statistics
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from asf.agent import Agent, ExpansionEvent
from asf.detectors import DeltaQDetector
from asf.detectors.base import ConvergenceDetector
from asf.detectors.per_state import PerStateDeltaQDetector
from asf.envs import GridWorld
from asf.envs.worlds import WORLDS
from asf.experiments import get_method, make_agents, run_trials
from asf.exploration import EpsilonGreedy
from asf.learners import QLambda
from asf.stats import Verdict
from asf.strategies import OneLeapFocus
from asf.strategies.base import JointState, StateFocus
from asf.strategies.region import RegionFocus, grid_neighbours

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"
sys.path.insert(0, str(HERE.parent))

from _common import machine  # type: ignore[import-not-found]  # noqa: E402

#: The issue's 9x9 world with one passage.
ONE_PASSAGE_9 = """
0.......b
.........
.........
.........
####.####
.........
.........
.........
1.......a
"""


def one_passage(n: int) -> str:
    """An ``n`` x ``n`` world like the issue's 9x9 one: a wall across the middle row with one
    passage in the middle; agent 0 starts top left for the bottom right, agent 1 bottom left for
    the top right, so they cross the passage in opposite directions."""
    if n < 5 or n % 2 == 0:
        raise ValueError(f"n must be odd and >= 5, got {n}")
    rows = [["."] * n for _ in range(n)]
    rows[n // 2] = ["#"] * n
    rows[n // 2][n // 2] = "."
    rows[0][0], rows[0][-1] = "0", "b"
    rows[-1][0], rows[-1][-1] = "1", "a"
    return "\n".join("".join(r) for r in rows)


#: Worlds of this study beyond asf.envs.WORLDS.
EXTRA_WORLDS: dict[str, str] = {
    "passage-9x9": ONE_PASSAGE_9,
    **{f"one-passage-{n}": one_passage(n) for n in (5, 7, 9, 11, 13)},
}


def layout_of(name: str) -> str:
    if name in EXTRA_WORLDS:
        return EXTRA_WORLDS[name]
    if name in WORLDS:
        return WORLDS[name]
    raise SystemExit(f"unknown world {name!r}; allowed: {', '.join([*WORLDS, *EXTRA_WORLDS])}")


def parse_spec(spec: str) -> tuple[str, dict[str, str]]:
    name, _, rest = spec.partition(":")
    kv: dict[str, str] = {}
    for item in filter(None, rest.split(",")):
        k, _, v = item.partition("=")
        kv[k] = v
    return name, kv


class KeepAgent(Agent):
    """An agent that, after an expansion, makes its per-state detector forget only the local
    states whose keys changed (:meth:`PerStateDeltaQDetector.forget`) instead of resetting it.
    ``keep=1`` in a method spec; measured against the plain :class:`asf.agent.Agent`."""

    def _expand(self, verdict: Verdict, joint: JointState | None) -> int | None:
        det = self.detector
        assert isinstance(det, PerStateDeltaQDetector)
        focus = self.focus
        if focus.exhausted:
            return None
        before = focus.n_keys
        refinement = focus.expand(verdict)
        if refinement is None:
            return None
        self.learner.refine(refinement)
        added = refinement.describe()
        states = added.get("states")
        det.forget(None if states == "all" else states)
        self.expansions.append(
            ExpansionEvent(
                self.index,
                self.trial,
                self.step,
                self.agent_steps,
                before,
                focus.n_keys,
                added,
                verdict.reason,
            )
        )
        return focus.key(joint) if joint is not None else None


def _window(kv: dict[str, str], default: int, n_states: int) -> int:
    """``w`` of a spec: an integer, or ``states*K`` -- K times the agent's local states, rounded
    up to a multiple of sigma (a window that scales with the world)."""
    text = kv.get("w", str(default))
    if text.startswith("states*"):
        sigma = int(kv.get("sigma", 16))
        return sigma * math.ceil(float(text[len("states*") :]) * n_states / sigma)
    return int(text)


def _per_state_detector(
    kv: dict[str, str], n_states: int, localise: bool = True
) -> PerStateDeltaQDetector:
    drift_text = kv.get("drift", "0.5")
    return PerStateDeltaQDetector(
        w=_window(kv, 128, n_states),
        sigma=int(kv.get("sigma", 16)),
        tau=float(kv.get("tau", 0.1)),
        drift=None if drift_text == "none" else float(drift_text),
        localise=localise,
    )


def _params(method: str, kv: dict[str, str]) -> dict[str, Any]:
    """Values of the registered ``method``'s parameters from ``key=value`` texts, converted to
    the types of the defaults."""
    defaults = get_method(method).resolve()
    kw: dict[str, Any] = {}
    for k, v in kv.items():
        if k not in defaults:
            raise SystemExit(f"unknown parameter {k!r} of {method}; allowed: {', '.join(defaults)}")
        default = defaults[k]
        if isinstance(default, bool):
            kw[k] = v in ("1", "true")
        elif isinstance(default, int):
            kw[k] = int(v)
        elif isinstance(default, float):
            kw[k] = float(v)
        else:
            kw[k] = v
    return kw


_KNOWN = {
    "region": {"w", "sigma", "tau", "drift", "radius", "grow", "keep"},
    "leap-ps": {"w", "sigma", "tau", "drift", "keep"},
    "leap-g": {"w", "sigma", "tau", "drift"},
    "leap-paper": {"w", "sigma", "tau"},
    "leap-default": {"w", "sigma", "tau"},
}


def build_agents(env: GridWorld, spec: str) -> list[Agent]:
    """Agents of one method spec (see the module docstring)."""
    name, kv = parse_spec(spec)
    if name in ("single", "full", "asf"):
        return make_agents(env, name, _params(name, kv))
    if name not in _KNOWN:
        raise SystemExit(f"unknown method {name!r}; allowed: single full asf {' '.join(_KNOWN)}")
    unknown = set(kv) - _KNOWN[name]
    if unknown:
        raise SystemExit(f"unknown keys {sorted(unknown)} for {name}; allowed: {_KNOWN[name]}")
    p = get_method("asf").resolve()  # the paper's learning parameters
    per_state = name in ("region", "leap-ps", "leap-g")
    agents: list[Agent] = []
    for i in range(env.n_agents):
        focus: StateFocus
        detector: ConvergenceDetector
        if name == "region":
            radius = int(kv.get("radius", 1))
            focus = RegionFocus(
                i,
                env.state_sizes,
                neighbours=grid_neighbours(env, radius, agent=i) if radius else None,
                grow=kv.get("grow", "1") == "1",
            )
        else:
            focus = OneLeapFocus(i, env.state_sizes)
        if per_state:
            detector = _per_state_detector(kv, env.state_sizes[i], localise=name != "leap-g")
        else:
            w, sigma, tau = (
                _window(kv, 256, env.state_sizes[i]),
                int(kv.get("sigma", 16)),
                float(kv.get("tau", 0.1)),
            )
            detector = (
                DeltaQDetector(w, sigma, tau, variant="paper")
                if name == "leap-paper"
                else DeltaQDetector(w, sigma, tau)
            )
        learner = QLambda(
            focus.n_keys,
            env.n_actions[i],
            alpha=p["alpha"],
            gamma=p["gamma"],
            lam=p["lam"],
            watkins=p["watkins"],
            trace_cutoff=p["trace_cutoff"],
            record_by_state=per_state,
            state_of_key=focus.local_state if per_state else None,
        )
        cls = KeepAgent if kv.get("keep", "0") == "1" else Agent
        agents.append(cls(i, learner, focus, detector, EpsilonGreedy(p["epsilon0"])))
    return agents


def one_run(job: tuple[str, str, int, int]) -> dict[str, Any]:
    """One run of one (world, method); a plain-data row."""
    world, spec, seed, trials = job
    env = GridWorld(layout_of(world))
    agents = build_agents(env, spec)
    t0 = time.perf_counter()
    res = run_trials(env, agents, trials, np.random.default_rng(seed), greedy_cap=100)
    seconds = time.perf_counter() - t0
    regions: list[list[int] | None] = []
    for ag in agents:
        f = ag.focus
        regions.append(sorted(f.region) if isinstance(f, RegionFocus) else None)
    return {
        "world": world,
        "method": spec,
        "seed": seed,
        "greedy_steps": res.greedy_steps,
        "last20_mean": statistics.fmean(res.steps_per_trial[-20:]),
        "total_steps": sum(res.steps_per_trial),
        "q_entries": sum(res.q_entries),
        "n_expansions": len(res.expansions),
        "first_trial": min((e.trial for e in res.expansions), default=None),
        "expansions": ";".join(f"{e.agent}@{e.trial}+{_n_states(e)}" for e in res.expansions),
        "region_sizes": ";".join("-" if r is None else str(len(r)) for r in regions),
        "regions": ";".join("-" if r is None else " ".join(map(str, r)) for r in regions),
        "seconds": round(seconds, 3),
        "steps_per_trial": res.steps_per_trial,
    }


def _n_states(e: ExpansionEvent) -> str:
    s = e.added.get("states")
    return "all" if s == "all" else str(len(s)) if isinstance(s, list) else "?"


def run_all(
    worlds: Sequence[str],
    specs: Sequence[str],
    runs: int,
    trials: int | dict[str, int],
    seed0: int = 0,
    workers: int = 2,
) -> list[dict[str, Any]]:
    """Every run of every (world, method), in a deterministic order."""
    jobs = [
        (w, s, seed0 + r, trials if isinstance(trials, int) else trials[w])
        for w in worlds
        for s in specs
        for r in range(runs)
    ]
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            return list(ex.map(one_run, jobs, chunksize=4))
    return [one_run(j) for j in jobs]


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    firsts = [r["first_trial"] for r in rows if r["first_trial"] is not None]
    return {
        "world": rows[0]["world"],
        "method": rows[0]["method"],
        "runs": len(rows),
        "expanded": sum(r["n_expansions"] > 0 for r in rows),
        "expansions": statistics.fmean(r["n_expansions"] for r in rows),
        "median_first": statistics.median(firsts) if firsts else None,
        "greedy_ok": sum(r["greedy_steps"] is not None for r in rows),
        "last20_mean": statistics.fmean(r["last20_mean"] for r in rows),
        "total_steps": statistics.fmean(r["total_steps"] for r in rows),
        "q_entries": statistics.fmean(r["q_entries"] for r in rows),
        "seconds": statistics.fmean(r["seconds"] for r in rows),
    }


def group(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    keys: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        keys.setdefault((r["world"], r["method"]), []).append(r)
    return [summarise(v) for v in keys.values()]


def table(summaries: list[dict[str, Any]], reference: str = "asf") -> str:
    """Markdown table; Q entries also as % of ``reference`` on the same world."""
    ref = {s["world"]: s["q_entries"] for s in summaries if s["method"] == reference}
    lines = [
        "| world | method | greedy ok | last-20 mean | total steps | Q entries | % of "
        f"{reference} | expanded runs | expansions/run | median first trial |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        pct = f"{100 * s['q_entries'] / ref[s['world']]:.0f}%" if s["world"] in ref else "–"
        med = "–" if s["median_first"] is None else f"{s['median_first']:g}"
        lines.append(
            f"| {s['world']} | `{s['method']}` | {s['greedy_ok']}/{s['runs']} | "
            f"{s['last20_mean']:.2f} | {s['total_steps']:.0f} | {s['q_entries']:.0f} | {pct} | "
            f"{s['expanded']}/{s['runs']} | {s['expansions']:.1f} | {med} |"
        )
    return "\n".join(lines) + "\n"


def write(
    tag: str,
    rows: list[dict[str, Any]],
    command: str,
    note: str = "",
    reference: str = "asf",
    steps: bool = False,
) -> str:
    """Write ``out/<tag>.csv`` (one row per run) and ``out/<tag>.md``; return the table.

    With ``steps``, also ``out/<tag>.steps.json``: the steps per trial of every run."""
    OUT.mkdir(exist_ok=True)
    with open(OUT / f"{tag}.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=[k for k in rows[0] if k != "steps_per_trial"])
        wr.writeheader()
        for r in rows:
            wr.writerow({k: v for k, v in r.items() if k != "steps_per_trial"})
    if steps:
        with open(OUT / f"{tag}.steps.json", "w") as fh:
            json.dump(
                [{k: r[k] for k in ("world", "method", "seed", "steps_per_trial")} for r in rows],
                fh,
            )
    md = table(group(rows), reference)
    with open(OUT / f"{tag}.md", "w") as fh:
        fh.write(f"# {tag}\n\nCommand: `{command}`\n\nMachine: {machine()}\n\n")
        if note:
            fh.write(note + "\n\n")
        fh.write(md)
    return md
