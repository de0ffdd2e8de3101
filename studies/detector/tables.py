"""The tables of docs/detector.md from the detector studies' sweep folders.

Reads ``sweeps/detector-named``, ``-heldout``, ``-sensitivity`` and ``-signals`` (written by
``asf sweep studies/detector/NAME.toml --out sweeps/detector-NAME``) and prints, as Markdown:
the named worlds' table with issue 3's acceptance checks, the held-out summary and per-world
table, the paper and robust rows of the ablation table, the sensitivity table and the robust
rule's warm-up lengths::

    python studies/detector/tables.py > sweeps/detector-tables.md

*Expanded*: runs in which some agent expanded; *median first*: median over those runs of the
trial of the first expansion; *greedy ok*: runs whose greedy trial finished within the cap;
*last-20*: mean steps per trial over the last 20 trials, averaged over runs; *total*: steps over
all trials, averaged over runs.
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path
from typing import Any

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from asf.envs.worlds import NO_CONFLICT_WORLDS
from asf.experiments.store import read_sweep
from studies._common import fmt, median, runs, sweep_dir

RULES = ("asf-paper", "asf")
KIND = {
    "a": "no conflict",
    "passage-4x6-near": "weak passage",
    "passage-3agents-7x5": "passage + a walled-off agent",
    **{w: "never meet" for w in NO_CONFLICT_WORLDS},
}
SHOWN = {"corridors-5x12": "corridors-5x12 (3 agents)"}


def label(df: pd.DataFrame) -> pd.Series:
    """``asf-paper`` for ASF-Q with the literal rule, else the method's name."""
    paper = df["params"].map(lambda p: p.get("detector") == "paper")
    return df["method"].where(~(paper & (df["method"] == "asf")), "asf-paper")


def stats(g: pd.DataFrame) -> dict[str, Any]:
    return {
        "runs": len(g),
        "expanded": int(g["first_expansion"].notna().sum()),
        "median": median(g["first_expansion"]),
        "greedy": int(g["greedy_ok"].sum()),
        "last": float(g["last"].mean()),
        "total": float(g["total_steps"].mean()),
    }


def by_world(df: pd.DataFrame) -> dict[str, dict[str, dict[str, Any]]]:
    """``world -> method label -> stats``, worlds in first-seen order."""
    df = df.assign(label=label(df))
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for (world, lab), g in df.groupby(["world", "label"], sort=False):
        out.setdefault(str(world), {})[str(lab)] = stats(g)
    return out


def cell(s: dict[str, Any], expands: bool, bold: bool = False) -> str:
    base = f"{s['greedy']} / {s['last']:.2f} / {s['total']:.0f}"
    if not expands:
        return base
    e = f"**{s['expanded']}**" if bold and s["expanded"] else str(s["expanded"])
    med = f" ({fmt(s['median'])})" if s["median"] is not None else ""
    return f"{e}{med} / {base}"


def named_table(res: dict[str, dict[str, dict[str, Any]]]) -> list[str]:
    out = [
        "| world | kind | single: greedy / last-20 / total | full: greedy / last-20 / total "
        "| asf-paper: expanded (median first) / greedy / last-20 / total "
        "| asf: expanded (median first) / greedy / last-20 / total |",
        "|---|---|---|---|---|---|",
    ]
    for w, per in res.items():
        quiet = KIND.get(w, "passage") in ("no conflict", "never meet")
        out.append(
            f"| {SHOWN.get(w, w)} | {KIND.get(w, 'passage')} | {cell(per['single'], False)} | "
            f"{cell(per['full'], False)} | {cell(per['asf-paper'], True, quiet)} | "
            f"{cell(per['asf'], True, quiet)} |"
        )
    return out


def acceptance(res: dict[str, dict[str, dict[str, Any]]], rule: str) -> list[str]:
    """Issue 3's acceptance points for ASF-Q with ``rule``."""
    checks = []
    a = res["a"][rule]
    checks.append(("(a) expands in <= 1/25", a["expanded"] <= 1, f"{a['expanded']}/25"))
    for w in ("b", "c"):
        s, single, full = res[w][rule], res[w]["single"], res[w]["full"]
        med = s["median"]
        checks += [
            (f"({w}) expands in >= 24/25", s["expanded"] >= 24, f"{s['expanded']}/25"),
            (f"({w}) median first in [5, 50]", med is not None and 5 <= med <= 50, fmt(med)),
            (f"({w}) greedy >= 24/25", s["greedy"] >= 24, f"{s['greedy']}/25"),
            (f"({w}) single greedy <= 15/25", single["greedy"] <= 15, f"{single['greedy']}/25"),
            (
                f"({w}) last-20 <= 1.1 x full's",
                s["last"] <= 1.1 * full["last"],
                f"{s['last']:.2f} vs 1.1 x {full['last']:.2f}",
            ),
            (
                f"({w}) total < full's",
                s["total"] < full["total"],
                f"{s['total']:.0f} vs {full['total']:.0f}",
            ),
        ]
    for w in NO_CONFLICT_WORLDS:
        if w in res:
            e = res[w][rule]["expanded"]
            checks.append((f"{w} (never meet) expands in <= 1/25", e <= 1, f"{e}/25"))
    return [f"- {'PASS' if ok else 'FAIL'} {c}: {v}" for c, ok, v in checks]


def agent_expanded(df: pd.DataFrame, world: str, agent: int) -> dict[str, int]:
    """Runs in which ``agent`` expanded on ``world``, per rule."""
    df = df.assign(label=label(df))
    sel = df[(df["world"] == world) & df["label"].isin(RULES)]
    return {
        str(lab): int(g["expansions"].map(lambda es: any(e["agent"] == agent for e in es)).sum())
        for lab, g in sel.groupby("label")
    }


def heldout(df: pd.DataFrame) -> tuple[list[str], list[str]]:
    """The held-out summary and the per-world table."""
    df = df.assign(set=df["layout"].map(lambda p: Path(p).parent.name.removeprefix("heldout-")))
    sets = dict(zip(df["world"], df["set"], strict=False))
    res = by_world(df)
    free = [w for w in res if w.startswith("free") or w == "open-7x7"]
    frozen = [w for w in free if sets[w] in ("3", "4", "manual2")]
    passage = [w for w in res if w not in free]
    conflict = [w for w in passage if res[w]["single"]["greedy"] <= 15]
    cope = [w for w in passage if w not in conflict]
    out = []
    for name, worlds in (
        ("never meet (or, open-7x7, never need to)", free),
        ("same, frozen-rule sets 3, 4, manual2", frozen),
    ):
        for rule in RULES:
            e = [res[w][rule]["expanded"] for w in worlds]
            out.append(
                f"- {name}, `{rule}`: {len(worlds)} worlds; runs that expanded {sum(e)} of "
                f"{25 * len(worlds)}; worlds with >= 2/25: {sum(x >= 2 for x in e)}; "
                f"max {max(e)}/25"
            )
    out.append(
        f"- passage worlds where single-agent learning fails (greedy <= 15/25): {len(conflict)}"
    )
    for rule in RULES:
        per = {w: res[w][rule]["expanded"] for w in conflict}
        meds = [res[w][rule]["median"] for w in conflict if res[w][rule]["median"] is not None]
        low = ", ".join(f"`{w}`: {k}/25" for w, k in per.items() if k < 24)
        g = [res[w][rule]["greedy"] for w in conflict]
        out.append(
            f"  - `{rule}`: worlds where >= 24/25 runs expand {sum(k >= 24 for k in per.values())}/"
            f"{len(conflict)} (median of medians: trial {fmt(median(meds))}"
            f"{'; ' + low if low else ''}); greedy ok {min(g)}-{max(g)} of 25"
        )
    g = [res[w]["full"]["greedy"] for w in conflict]
    out.append(f"  - full: greedy ok {min(g)}-{max(g)} of 25")
    for rule in RULES:
        e = [res[w][rule]["expanded"] for w in cope]
        meds = [res[w][rule]["median"] for w in cope if res[w][rule]["median"] is not None]
        out.append(
            f"- passage worlds where single-agent learning copes ({len(cope)}), `{rule}`: mean "
            f"runs that expanded {statistics.fmean(e):.1f}/25, median of medians "
            f"{fmt(median(meds))}"
        )
    table = ["| world | set | single | full | asf-paper | asf |", "|---|---|---|---|---|---|"]
    for w, per in res.items():
        table.append(
            f"| {w} | {sets[w]} | {cell(per['single'], False)} | {cell(per['full'], False)} | "
            f"{cell(per['asf-paper'], True)} | {cell(per['asf'], True)} |"
        )
    ablation = [
        f"| rule | never meet: runs that expanded (of {25 * len(free)}) "
        "| never meet: worlds with ≥ 2/25 | conflict: worlds with ≥ 24/25 expanding "
        "| conflict: median first-expansion trial (median over worlds) |",
        "|---|---|---|---|---|",
    ]
    for rule, name in (("asf-paper", "paper"), ("asf", "**robust**")):
        e = [res[w][rule]["expanded"] for w in free]
        c = [res[w][rule]["expanded"] for w in conflict]
        meds = [res[w][rule]["median"] for w in conflict if res[w][rule]["median"] is not None]
        ablation.append(
            f"| {name} | {sum(e)} | {sum(x >= 2 for x in e)}/{len(free)} | "
            f"{sum(x >= 24 for x in c)}/{len(conflict)} | {fmt(median(meds))} |"
        )
    return [*out, "", *ablation], table


DEFAULTS = {"w": 256, "sigma": 16, "tau": 0.1, "plateau_drop": 0.25}


def sensitivity(df: pd.DataFrame) -> list[str]:
    never = ["a", *NO_CONFLICT_WORLDS]
    out = [
        "| rule | parameter | false expansions: a + never-meet (of 150; per world) "
        "| b: expanded (median first) | c: expanded (median first) |",
        "|---|---|---|---|---|",
    ]
    keys = df["params"].map(lambda p: (p["detector"], *(p[k] for k in DEFAULTS)))

    def order(key: tuple[Any, ...]) -> tuple[Any, ...]:
        """Defaults first, then by parameter and value, the literal rule before the robust."""
        rule, *vals = key
        which = [i for i, (k, v) in enumerate(zip(DEFAULTS, vals, strict=True)) if v != DEFAULTS[k]]
        return (which[0] + 1 if which else 0, vals, rule != "paper")

    for key, g in sorted(df.groupby(keys), key=lambda kv: order(kv[0])):
        rule, *vals = key
        changed = [
            f"{k} = {v:g}" for k, v in zip(DEFAULTS, vals, strict=True) if v != DEFAULTS[k]
        ] or ["defaults"]
        s = {str(w): stats(gw) for w, gw in g.groupby("world")}
        false = [s[w]["expanded"] for w in never if w in s]
        out.append(
            f"| {rule} | {', '.join(changed)} | {sum(false)} "
            f"({', '.join(map(str, false))}) | "
            + " | ".join(f"{s[w]['expanded']} ({fmt(s[w]['median'])})" for w in ("b", "c"))
            + " |"
        )
    return out


def warmup(folder: Path, plateau_drop: float = 0.25) -> list[str]:
    """Trial in which the robust rule's warm-up ends: the first sample at which the window mean
    is at most (1 - plateau_drop) of its running maximum; per world, the median over runs and
    agents (single-agent learning: what ASF-Q sees before its first expansion)."""
    out = []
    for entry in read_sweep(folder):
        res = entry.results
        if res.config["params"]["detector"] != "robust":
            continue
        ends = []
        for rec in res.runs:
            for sig in rec.signals or []:
                top = 0.0
                for mean, trial in zip(sig["mean"], sig["trial"], strict=True):
                    top = max(top, mean)
                    if mean <= (1.0 - plateau_drop) * top:
                        ends.append(trial)
                        break
        out.append(
            f"- {res.name}: warm-up ends in trial {fmt(median(ends))} (median of "
            f"{len(ends)} run-agents; range {min(ends)}-{max(ends)})"
        )
    return out


def main() -> None:
    named = runs(sweep_dir("detector-named"))
    res = by_world(named)
    print("## The paper's worlds and our test worlds\n")
    print("\n".join(named_table(res)) + "\n")
    for w, agent in (("passage-3agents-7x5", 2),):
        print(f"Agent {agent} of {w} expanded in: {agent_expanded(named, w, agent)} runs\n")
    for rule in RULES:
        print(f"### Issue 3's acceptance with `{rule}`\n")
        print("\n".join(acceptance(res, rule)) + "\n")
    summary, table = heldout(runs(sweep_dir("detector-heldout")))
    print("## Held-out worlds\n")
    print("\n".join(summary) + "\n")
    print("## Sensitivity (first expansions on the named worlds)\n")
    print("\n".join(sensitivity(runs(sweep_dir("detector-sensitivity")))) + "\n")
    print("## The robust rule's warm-up\n")
    print("\n".join(warmup(sweep_dir("detector-signals"))) + "\n")
    print("## Held-out worlds, per world (greedy ok / last-20 / total)\n")
    print("\n".join(table))


if __name__ == "__main__":
    main()
