"""What the table scripts of studies/ share: one row per run of a sweep folder.

:func:`runs` is :func:`asf.experiments.runs_table` of the folder with, per run, what the docs'
tables need besides: total and last-20 steps (from :func:`asf.experiments.load`), the
configuration's resolved parameters and run settings, the Q entries summed over the agents, and
the run's expansion records (which agent, when, what it added: ``docs/results-format.md``).
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path
from typing import Any

import pandas as pd

from asf.experiments import load, runs_table
from asf.experiments.store import read_sweep

__all__ = ["fmt", "median", "runs", "sweep_dir"]

ROOT = Path(__file__).resolve().parent.parent


def sweep_dir(name: str) -> Path:
    """``sweeps/NAME`` of the repository (where ``studies/run_all.sh`` puts the folders)."""
    path = ROOT / "sweeps" / name
    if not path.is_dir():
        sys.exit(f"{path}: no such sweep folder; run: asf sweep studies/... --out {path}")
    return path


def runs(folder: str | Path, last: int = 20) -> pd.DataFrame:
    """One row per done run of the sweep folder ``folder``.

    Columns: those of :func:`asf.experiments.runs_table` (``world``, ``method``, ``run``,
    ``first_expansion``, ``n_expansions``, ``greedy_steps``, ..., ``config`` and the sweep's
    axes), then ``total_steps`` (all learning trials), ``last`` (mean steps of the last
    ``last`` trials), ``q_total`` (Q entries summed over the agents), ``params`` (every
    parameter of the method, resolved), ``storage``, ``trials``, ``n_agents`` and
    ``expansions`` (the run's expansion records, contractions included).
    """
    table = runs_table(folder)
    steps = load(folder)[["config", "run", "trial", "steps"]]
    n_trials = steps.groupby("config")["trial"].transform("max")
    per_run = steps.groupby(["config", "run"])["steps"]
    extra = pd.DataFrame(
        {
            "total_steps": per_run.sum(),
            "last": steps[steps["trial"] > n_trials - last]
            .groupby(["config", "run"])["steps"]
            .mean(),
        }
    ).reset_index()
    rows: list[dict[str, Any]] = []
    for entry in read_sweep(folder):
        config = entry.results.config
        for rec in entry.results.runs:
            rows.append(
                {
                    "config": entry.config,
                    "run": rec.run,
                    "q_total": sum(rec.q_entries),
                    "params": config["params"],
                    "storage": config["run"]["storage"],
                    "trials": config["run"]["n_trials"],
                    "n_agents": len(rec.q_entries),
                    "expansions": rec.expansions,
                }
            )
    mine = pd.DataFrame(rows)
    table = table.drop(columns=[c for c in mine if c in table and c not in ("config", "run")])
    out = table.merge(extra, on=["config", "run"]).merge(mine, on=["config", "run"])
    out["greedy_ok"] = out["greedy_steps"].notna()
    return out


def median(values: Any) -> float | None:
    """The median of the values that are not missing, ``None`` if there are none."""
    xs = [float(v) for v in values if not pd.isna(v)]
    return statistics.median(xs) if xs else None


def fmt(x: float | None, spec: str = "g") -> str:
    """``x`` formatted, ``–`` for ``None``."""
    return "–" if x is None else format(x, spec)
