"""The tables of docs/agentwise.md from the agentwise studies' sweep folders.

Reads ``sweeps/agentwise-measurements`` (``asf sweep studies/agentwise/measurements.toml --out
sweeps/agentwise-measurements``) and prints, as Markdown, the
measurements table (every world, storage, ΔQ rule and per-agent method), the ablations, the
command-line table and the baselines::

    python studies/agentwise/tables.py > sweeps/agentwise-tables.md

*No distant*: runs in which no agent came to see an agent it can never meet (agents whose
reachable cells, around the obstacles, are disjoint); one leap sees everyone once it expands.
*Tables >= 5x*: runs whose Q tables (all agents) are at least 5 times smaller than one leap's in
the run of the same index (the same seed), storage and ΔQ rule. The CQ detector has no ΔQ rule:
its rows are compared with one leap under each rule.
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path
from typing import Any

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from asf.envs import Layout
from studies._common import fmt, median, runs, sweep_dir

CQ = "studies.methods:agentwise_cq"
WORLD_ORDER = ["distant-3", "distant-3-first", "distant-3-long", "distant-3-snake", "passages-4"]


def reachable(lay: Layout, start: int) -> set[int]:
    seen, todo = {start}, [start]
    while todo:
        r, c = lay.coords(todo.pop())
        for rr, cc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            nxt = rr * lay.width + cc
            if (
                0 <= rr < lay.height
                and 0 <= cc < lay.width
                and nxt not in lay.obstacles
                and nxt not in seen
            ):
                seen.add(nxt)
                todo.append(nxt)
    return seen


def far_pairs(layout_text: str) -> set[tuple[int, int]]:
    """``(i, j)`` of agents that can never meet."""
    lay = Layout.parse(layout_text)
    cells = [reachable(lay, s) for s in lay.starts]
    n = lay.n_agents
    return {(i, j) for i in range(n) for j in range(n) if i != j and not cells[i] & cells[j]}


def label(row: pd.Series) -> str:
    p, m = row["params"], row["method"]
    if m == CQ:
        return "agentwise-cq"
    if m == "agentwise" and not p["control_time"]:
        return "agentwise-nt"
    if m == "agentwise" and p["signal"] == "td":
        return "agentwise-td"
    return str(m)


def prepare(df: pd.DataFrame, layouts: dict[str, str]) -> pd.DataFrame:
    far = {w: far_pairs(t) for w, t in layouts.items()}

    def distant(row: pd.Series) -> bool:
        pairs = far[row["world"]]
        for e in row["expansions"]:
            if e.get("kind", "expand") != "expand":
                continue
            comps = e["added"].get("components", [])
            if row["method"] in ("asf",):
                comps = [j for j in range(row["n_agents"]) if j != e["agent"]]
            if any((e["agent"], j) in pairs for j in comps):
                return True
        return False

    return df.assign(
        label=df.apply(label, axis=1),
        rule=df["params"].map(lambda p: p.get("detector")),
        distant=df.apply(distant, axis=1),
    )


def mean(xs: Any) -> float:
    xs = list(xs)
    return statistics.fmean(xs) if xs else float("nan")


def measurements(df: pd.DataFrame) -> list[str]:
    out = [
        "| ΔQ rule | world | storage | method | no distant | tables ≥ 5x | entries asf / method "
        "| greedy ok | greedy steps | total steps | median first (asf) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    worlds = [w for w in WORLD_ORDER if w in set(df["world"])]
    for rule in ("paper", "robust"):
        for w in worlds:
            for storage in ("dense", "lazy"):
                sel = df[(df["world"] == w) & (df["storage"] == storage)]
                base = sel[(sel["label"] == "asf") & (sel["rule"] == rule)].set_index("run")
                if base.empty:
                    continue
                b_ok = base[base["greedy_ok"]]
                for m in ("agentwise", "agentwise-cq"):
                    mine = sel[
                        (sel["label"] == m) & ((sel["rule"] == rule) | (m == "agentwise-cq"))
                    ]
                    if mine.empty:
                        continue
                    n = len(mine)
                    small = sum(
                        base.loc[r, "q_total"] >= 5 * q
                        for r, q in zip(mine["run"], mine["q_total"], strict=True)
                    )
                    ok = mine[mine["greedy_ok"]]
                    out.append(
                        f"| {rule} | {w} | {storage} | {m} | {n - mine['distant'].sum()}/{n} | "
                        f"{small}/{n} | {base['q_total'].mean() / mine['q_total'].mean():.3g} | "
                        f"{len(ok)}/{n} ({len(b_ok)}/{len(base)}) | "
                        f"{mean(ok['greedy_steps']):.2f} ({mean(b_ok['greedy_steps']):.2f}) | "
                        f"{mine['total_steps'].mean():.0f} ({base['total_steps'].mean():.0f}) | "
                        f"{fmt(median(mine['first_expansion']))} "
                        f"({fmt(median(base['first_expansion']))}) |"
                    )
    return out


def ablations(df: pd.DataFrame) -> list[str]:
    out = [
        "| world | storage | ΔQ rule | agentwise | agentwise-nt | agentwise-td |",
        "|---|---|---|---|---|---|",
    ]
    for (w, storage, rule), g in df[
        df["label"].str.startswith("agentwise") & df["rule"].notna()
    ].groupby(["world", "storage", "rule"]):
        cells = []
        for m in ("agentwise", "agentwise-nt", "agentwise-td"):
            x = g[g["label"] == m]
            cells.append(f"{len(x) - int(x['distant'].sum())}/{len(x)}")
        out.append(f"| {w} | {storage} | {rule} | " + " | ".join(cells) + " |")
    return out


def cli(df: pd.DataFrame) -> list[str]:
    out = [
        "| world | storage | method | far agent ever added | greedy | last-20 mean "
        "| total steps | Q entries per agent |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for w, storage, methods in (
        ("distant-3", "dense", ("asf", "agentwise", "region-agentwise")),
        ("passages-4", "lazy", ("asf", "agentwise")),
    ):
        sel = df[
            (df["world"] == w)
            & (df["storage"] == storage)
            & ((df["rule"] == "robust") | (df["label"] == "region-agentwise"))
        ]
        ref = sel[sel["label"] == "asf"]["q_entries"].mean()
        for m in methods:
            x = sel[sel["label"] == m]
            q = x["q_entries"].mean()
            ratio = "" if m == "asf" else f" ({ref / q:.1f}× smaller)"
            out.append(
                f"| {w} | {storage} | {m} | {int(x['distant'].sum())}/{len(x)} runs | "
                f"{int(x['greedy_ok'].sum())}/{len(x)} | {x['last'].mean():.2f} | "
                f"{x['total_steps'].mean():.0f} | {q:,.0f}{ratio} |"
            )
    return out


def main() -> None:
    from asf.envs.worlds import WORLDS

    root = Path(__file__).resolve().parents[1] / "worlds" / "agentwise"
    layouts = {
        **{w: WORLDS[w] for w in ("distant-3", "passages-4")},
        **{p.stem: p.read_text() for p in root.glob("*.txt")},
    }
    df = prepare(runs(sweep_dir("agentwise-measurements")), layouts)
    print("## Measurements\n\n" + "\n".join(measurements(df)) + "\n")
    print("## Ablations: runs with no distant agent seen\n\n" + "\n".join(ablations(df)) + "\n")
    print("## From the command line\n\n" + "\n".join(cli(df)) + "\n")
    base = df[df["method"].isin(["single", "full"])]
    print("## Baselines (distant-3)\n")
    for m, g in base.groupby("method"):
        print(
            f"- {m}: greedy {int(g['greedy_ok'].sum())}/{len(g)}, last-20 {g['last'].mean():.1f}"
            f", total {g['total_steps'].mean():.0f}"
        )


if __name__ == "__main__":
    main()
