"""The tables and region maps of docs/strategies.md from the region studies' sweep folders.

Reads ``sweeps/region-NAME`` for NAME in acceptance, options, window, wscale and contraction
(``asf sweep studies/region/NAME.toml --out sweeps/region-NAME``) and prints every table of the
page's *Measured results*, *From the command line* and *Contraction* sections as Markdown::

    python studies/region/tables.py > sweeps/region-tables.md

Q entries are summed over the agents at the end of a run and averaged over runs (the
command-line tables: per agent); *greedy ok*: runs whose greedy trial finished within the cap;
*last-20*: mean steps of the last 20 trials; *total*: steps over all trials; *median first*:
median over the runs that expanded of the first expansion's trial.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from asf.envs import world
from asf.experiments import load
from studies._common import fmt, median, runs, sweep_dir

NO_CONFLICT = ["a", "wall-5x5", "corridors-3x10", "corridors-5x12", "rooms-7x7", "wall-6x8"]
SIZES = ["b", "passage-7x7", "passage-9x9", "passage-11x11", "passage-13x13"]
KEEP = "studies.methods:region_keep"
LEAP_PS = "studies.methods:leap_ps"


def stats(g: pd.DataFrame) -> dict[str, Any]:
    return {
        "runs": len(g),
        "greedy": int(g["greedy_ok"].sum()),
        "last": float(g["last"].mean()),
        "total": float(g["total_steps"].mean()),
        "q": float(g["q_total"].mean()),
        "q_agent": float(g["q_entries"].mean()),
        "expanded": int((g["n_expansions"] > 0).sum()),
        "expansions": float(g["n_expansions"].mean()),
        "median": median(g["first_expansion"]),
        "contractions": float(g["n_contractions"].mean()),
    }


def variant(row: pd.Series) -> str:
    """The row's name in the options table."""
    p = row["params"]
    if row["method"] == "asf":
        return "one-leap"
    if row["method"] == KEEP:
        return "keep windows"
    if row["method"] != "region":
        return str(row["method"])
    if not p["grow"]:
        return "grow=False"
    return {1: "radius 1 (default)", 0: "radius 0", 2: "radius 2"}[p["radius"]]


def group(df: pd.DataFrame, key: Any) -> dict[Any, dict[str, Any]]:
    return {k: stats(g) for k, g in df.groupby(key, sort=False)}


def default_region(df: pd.DataFrame) -> pd.Series:
    """Rows of the method region with every parameter at its default."""
    return (df["method"] == "region") & df["params"].map(
        lambda p: (
            p.get("radius") == 1
            and p.get("grow") is True
            and p.get("region_w") == 128
            and p.get("region_sigma") == 16
            and p.get("drift") == 0.5
        )
    )


def acceptance(acc: pd.DataFrame) -> list[str]:
    both = acc[(acc["method"] == "asf") | default_region(acc)]
    s = group(both, ["world", "method"])
    out = ["| acceptance point | held | numbers |", "|---|---|---|"]

    def row(point: str, ok: bool, numbers: str) -> None:
        out.append(f"| {point} | {'yes' if ok else '**no**'} | {numbers} |")

    for w in ("b", "c"):
        r, o = s[(w, "region")], s[(w, "asf")]
        row(
            f"({w}) last-20 mean <= 1.1 x one-leap's",
            r["last"] <= 1.1 * o["last"],
            f"{r['last']:.2f} vs {o['last']:.2f} ({r['last'] / o['last']:.2f} x)",
        )
        row(
            f"({w}) greedy successes >= 24/25",
            r["greedy"] >= 24,
            f"{r['greedy']}/25 (one-leap {o['greedy']}/25)",
        )
        row(
            f"({w}) Q entries <= 50 % of one-leap's",
            r["q"] <= 0.5 * o["q"],
            f"{r['q']:.0f} vs {o['q']:.0f} ({100 * r['q'] / o['q']:.0f} %)",
        )
    r, o = s[("passage-9x9", "region")], s[("passage-9x9", "asf")]
    row(
        "(9x9) fewer total steps than one-leap",
        r["total"] < o["total"],
        f"{r['total']:.0f} vs {o['total']:.0f}; greedy successes {r['greedy']}/25 vs "
        f"{o['greedy']}/25",
    )
    row(
        "(9x9) Q entries <= 40 % of one-leap's",
        r["q"] <= 0.4 * o["q"],
        f"{r['q']:.0f} vs {o['q']:.0f} ({100 * r['q'] / o['q']:.0f} %)",
    )
    a = s[("a", "region")]
    row(
        "(a) region-limited rarely expands",
        a["expanded"] <= 1,
        f"expanded in {a['expanded']}/25 runs",
    )
    out += [
        "",
        "| world | method | greedy ok | last-20 mean | total steps | Q entries | % of asf "
        "| expanded runs | expansions/run | median first trial |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (w, m), x in s.items():
        pct = 100 * x["q"] / s[(w, "asf")]["q"]
        out.append(
            f"| {w} | `{m}` | {x['greedy']}/25 | {x['last']:.2f} | {x['total']:.0f} | "
            f"{x['q']:.0f} | {pct:.0f}% | {x['expanded']}/25 | {x['expansions']:.1f} | "
            f"{fmt(x['median'])} |"
        )
    return out


def region_maps(acc: pd.DataFrame, name: str = "b") -> list[str]:
    """Where the regions of the default region method grow on world ``name``: per cell, in
    tenths of the runs, how often it ended in the agent's region (union of the expanded
    states: the region only grows)."""
    lay = world(name).layout
    sel = acc[(acc["world"] == name) & default_region(acc)]
    out = ["```text"]
    for agent in range(lay.n_agents):
        counts = [0] * lay.n_cells
        sizes = []
        for es in sel["expansions"]:
            cells: set[int] = set()
            for e in es:
                if e["agent"] == agent and e.get("kind", "expand") == "expand":
                    st = e["added"]["states"]
                    cells |= set(range(lay.n_cells)) if st == "all" else set(st)
            sizes.append(len(cells))
            for c in cells:
                counts[c] += 1
        n = len(sel)
        rows = []
        for r in range(lay.height):
            line = ""
            for c in range(lay.width):
                cell = r * lay.width + c
                k = counts[cell]
                line += (
                    "#"
                    if cell in lay.obstacles
                    else "."
                    if k == 0
                    else "*"
                    if k == n
                    else str(min(9, 10 * k // n))
                )
            rows.append(line)
        out.append(
            f"agent {agent} (start {lay.coords(lay.starts[agent])}, goal "
            f"{lay.coords(lay.goals[agent])}, mean region {sum(sizes) / n:.1f} cells):\n\n"
            + "\n".join(rows)
            + "\n"
        )
    return [*out, "```"]


def options(opt: pd.DataFrame) -> list[str]:
    both = opt[
        (opt["method"].isin(["asf", KEEP]))
        | (opt["method"] == "region")
        & opt["params"].map(lambda p: p.get("region_w") == 128 and p.get("drift") == 0.5)
    ]
    both = both.assign(variant=both.apply(variant, axis=1))
    order = ["one-leap", "radius 1 (default)", "radius 0", "radius 2", "grow=False", "keep windows"]
    s = group(both, ["world", "variant"])
    out = [
        "| world | variant | greedy ok | last-20 mean | total steps "
        "| Q entries (% of one-leap) | expansions/run |",
        "|---|---|---|---|---|---|---|",
    ]
    for w in dict.fromkeys(both["world"]):
        ref = s[(w, "one-leap")]["q"]
        for v in order:
            x = s[(w, v)]
            exp = "" if v == "one-leap" else f"{x['expansions']:.1f}"
            out.append(
                f"| {w} | {v} | {x['greedy']}/25 | {x['last']:.2f} | {x['total']:.0f} | "
                f"{x['q']:.0f} ({100 * x['q'] / ref:.0f} %) | {exp} |"
            )
    return out


def window(both: pd.DataFrame) -> list[str]:
    key = both["params"].map(lambda p: (p["region_w"], p["drift"]))
    out = [
        f"| w | drift | false alarms ({', '.join(NO_CONFLICT)}) "
        "| b: greedy, last-20, first trial | c: greedy, last-20, first trial "
        "| passage-9x9: greedy, last-20, first trial |",
        "|---|---|---|---|---|---|",
    ]
    for (w, d), g in sorted(
        both.groupby(key), key=lambda kv: (kv[0][0], kv[0][1] is None, kv[0][1] or 0)
    ):
        s = group(g, "world")
        false = [s[x]["expanded"] for x in NO_CONFLICT]
        cells = [
            f"{s[x]['greedy']}/25, {s[x]['last']:.1f}, {fmt(s[x]['median'])}"
            for x in ("b", "c", "passage-9x9")
        ]
        out.append(
            f"| {w} | {'none' if d is None else d} | {sum(false)}/150 "
            f"({', '.join(map(str, false))}) | " + " | ".join(cells) + " |"
        )
    return out


def states_window(world_name: str, k: float, sigma: int = 16) -> int:
    """K times the world's local states, rounded up to a multiple of sigma."""
    n = world(world_name).state_sizes[0]
    return sigma * math.ceil(k * n / sigma)


def wscale(ws: pd.DataFrame) -> list[str]:
    def cell(g: pd.DataFrame) -> str:
        x = stats(g)
        return (
            f"{x['greedy']}/25, {fmt(x['median'])}, {x['total'] / 1000:.1f}k, {x['q'] / 1000:.0f}k"
        )

    rows: list[tuple[str, dict[str, pd.DataFrame]]] = []
    lit = ws[(ws["method"] == "asf") & ws["params"].map(lambda p: p.get("detector") == "paper")]
    w_lit = lit["params"].map(lambda p: p["w"])
    for w in (256, 512, 1024, 2048, 4096):
        sel = lit[w_lit == w]
        rows.append((f"`asf`, detector=paper, w={w}", dict(iter(sel.groupby("world")))))
    p = ws["params"]
    named = [
        (
            "`asf` (default detector, w=256)",
            (ws["method"] == "asf") & ws["params"].map(lambda q: q.get("detector") == "robust"),
        ),
        *(
            (
                f"`asf-oscillation`, w={w}",
                (ws["method"] == "asf-oscillation") & p.map(lambda q, w=w: q.get("w") == w),
            )
            for w in (128, 256, 512)
        ),
        ("`leap-ps` (region_w=128)", ws["method"] == LEAP_PS),
        *(
            (
                f"`region`, region_w={w}",
                (ws["method"] == "region") & p.map(lambda q, w=w: q.get("region_w") == w),
            )
            for w in (64, 128, 256)
        ),
    ]
    rows += [(name, dict(iter(ws[mask].groupby("world")))) for name, mask in named]
    for k in (10.24, 16, 24):
        per = {x: lit[(lit["world"] == x) & (w_lit == states_window(x, k))] for x in SIZES}
        rows.append((f"`asf`, detector=paper, w=states×{k:g}", per))
    head = ["5x5 (b)", "7x7", "9x9", "11x11", "13x13"]
    out = ["| method | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]
    for name, per in rows:
        out.append(f"| {name} | " + " | ".join(cell(per[x]) for x in SIZES) + " |")
    out.append("")
    out.append(
        "States×K windows: "
        + "; ".join(
            f"K={k:g}: " + ", ".join(str(states_window(x, k)) for x in SIZES)
            for k in (10.24, 16, 24)
        )
    )
    return out


def transient(folder: Path) -> list[str]:
    """Steps of the first five trials, mean over the runs whose first expansion came later
    (single-agent learning until then: the same for every method on the same seed)."""
    t = load(folder)
    late = t.groupby(["config", "run"])["expanded"].transform(lambda e: not e.iloc[:5].any())
    first5 = t[late & (t["trial"] <= 5)]
    per_run = first5.groupby(["world", "config", "run"])["steps"].sum().groupby("world").mean()
    trial1 = t[late & (t["trial"] == 1)].groupby("world")["steps"].mean()
    return [
        f"- {w}: {per_run[w]:.0f} steps over the first five trials "
        f"({per_run[w] / world(w).state_sizes[0]:.1f} per cell; trial 1: {trial1[w]:.0f})"
        for w in SIZES
    ]


def cli(acc: pd.DataFrame, ws: pd.DataFrame) -> list[str]:
    both = acc[(acc["world"] != "a") & ((acc["method"] == "asf") | default_region(acc))]
    s = group(both, ["world", "method"])
    out = [
        "| world | method | greedy | last-20 mean | total steps | Q entries per agent |",
        "|---|---|---|---|---|---|",
    ]
    for (w, m), x in s.items():
        share = "" if m == "asf" else f" ({100 * x['q'] / s[(w, 'asf')]['q']:.0f} %)"
        out.append(
            f"| {w} | {m} | {x['greedy']}/25 | {x['last']:.2f} | {x['total']:.0f} | "
            f"{x['q_agent']:.0f}{share} |"
        )
    sel = ws[
        ws["world"].isin(["passage-9x9", "passage-13x13"])
        & (
            (ws["method"] == "asf") & ws["params"].map(lambda q: q.get("detector") == "robust")
            | default_region(ws)
            | (ws["method"] == "asf-oscillation") & ws["params"].map(lambda q: q.get("w") == 512)
        )
    ]
    out += ["", "| world | method | greedy | last-20 mean | total steps |", "|---|---|---|---|---|"]
    for (w, m), x in group(sel, ["world", "method"]).items():
        out.append(f"| {w} | {m} | {x['greedy']}/25 | {x['last']:.2f} | {x['total']:.0f} |")
    return out


def contraction(con: pd.DataFrame) -> list[str]:
    out = []
    for m, g in con.groupby("method", sort=False):
        x = stats(g)
        dropped = g["expansions"].map(
            lambda es: sum(len(e["added"]["states"]) for e in es if e.get("kind") == "contract")
        )
        out.append(
            f"- {m}: greedy {x['greedy']}/25, last-20 {x['last']:.2f}, total {x['total']:.0f}, "
            f"Q entries per agent {x['q_agent']:.0f}, expansions/run {x['expansions']:.2f}, "
            f"contractions/run {x['contractions']:.2f}, local states dropped/run "
            f"{dropped.mean():.1f}"
        )
    return out


def main() -> None:
    acc = runs(sweep_dir("region-acceptance"))
    print("## Acceptance\n\n" + "\n".join(acceptance(acc)) + "\n")
    print("## Region maps, world (b)\n\n" + "\n".join(region_maps(acc)) + "\n")
    print("## Options\n\n" + "\n".join(options(runs(sweep_dir("region-options")))) + "\n")
    print("## Window and drift\n\n" + "\n".join(window(runs(sweep_dir("region-window")))))
    ws_dir = sweep_dir("region-wscale")
    ws = runs(ws_dir)
    print("\n## Window scaling (150 trials)\n")
    print(
        "Each cell: greedy successes, median first-expansion trial, mean total steps, mean Q "
        "entries (both agents).\n"
    )
    print("\n".join(wscale(ws)) + "\n")
    print("\n".join(transient(ws_dir)) + "\n")
    print("## From the command line\n\n" + "\n".join(cli(acc, ws)) + "\n")
    print("## Contraction\n\n" + "\n".join(contraction(runs(sweep_dir("region-contraction")))))


if __name__ == "__main__":
    main()
