"""docs/detector.md, "Rule, window and reward scale": one command runs the sweep, prints the table.

::

    python studies/detector/window.py [--workers N]     # from the repository root

runs ``asf sweep studies/detector/window.toml --out sweeps/detector-window`` (resumed if the
folder exists: finished runs are kept) and prints, as Markdown, per decision rule and window:
on (b) and (c) the runs that expanded with the median first-expansion trial and the greedy
successes, and on the five named never-meet worlds the runs that expanded (false expansions),
once per reward scale of the sweep. ``--no-run`` only reads the folder.

``--moonshot`` also runs ``studies/detector/moonshot.toml`` (into ``sweeps/detector-moonshot``)
and prints the false-expansion rates of each rule on its four sets of never-meet worlds (5 x 5
to 13 x 13) at both reward scales, then each rule against the issue's goal: a switch by trial
22 on (b) and 15 on (c) (median first expansion, w = 256, goal +10), at most 5 % false
expansions on every set at both scales, greedy success at least 24/25 on (b) and (c), and on
each named passage world of the moonshot sweep at least the robust rule's (or 24/25).

Each cell is what ``asf run`` gives for the same configuration, e.g. the robust rule at w = 192
with a goal reward of +100 on (b)::

    asf run --world b --method asf --w 192 --rules goal_reward=100
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pandas as pd

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from asf.envs.worlds import NO_CONFLICT_WORLDS  # noqa: E402
from studies._common import fmt, median, runs  # noqa: E402

SWEEP = ROOT / "studies" / "detector" / "window.toml"
FOLDER = ROOT / "sweeps" / "detector-window"
MOONSHOT = ROOT / "studies" / "detector" / "moonshot.toml"
MOONSHOT_FOLDER = ROOT / "sweeps" / "detector-moonshot"
#: The issue's goal for a rule: switch by these trials, at most this share of false expansions,
#: at least this many greedy successes of 25.
GOAL_SWITCH = {"b": 22, "c": 15}
GOAL_FALSE = 0.05
GOAL_GREEDY = 24
#: The sets of never-meet worlds of the moonshot sweep, by folder under studies/worlds.
SETS = {
    "fresh-tuning": "fresh, tuned on",
    "fresh-heldout": "fresh, held out",
    "fresh-3": "fresh, drawn after freezing",
    "heldout": "detector study's held-out",
}
CONFLICT = ("b", "c")
#: Decision rules in the order of the table (others after them, in order of appearance).
ORDER = ("paper", "robust", "plateau", "gated")


def cells(df: pd.DataFrame) -> dict[tuple[str, int, str], dict[str, Any]]:
    """``(rule, w, rules) -> numbers`` of one table row's cells for one reward scale.

    ``df`` is :func:`studies._common.runs` of the folder. Numbers: for each conflict world
    ``"<w>_runs"``, ``"<w>_expanded"``, ``"<w>_median"`` (first-expansion trial over the runs
    that expanded) and ``"<w>_greedy"``; over the never-meet worlds ``never_runs`` and
    ``never_expanded`` (runs in which some agent expanded: false expansions) and
    ``never_worlds`` (``world -> runs expanded``).
    """
    out: dict[tuple[str, int, str], dict[str, Any]] = {}
    rule = df["params"].map(lambda p: p["detector"])
    w = df["params"].map(lambda p: int(p["w"]))
    scale = df["rules"].fillna("") if "rules" in df else pd.Series("", index=df.index)
    for (r, win, sc), g in df.groupby([rule, w, scale], sort=False):
        row: dict[str, Any] = {}
        for world in CONFLICT:
            gw = g[g["world"] == world]
            row[f"{world}_runs"] = len(gw)
            row[f"{world}_expanded"] = int(gw["first_expansion"].notna().sum())
            row[f"{world}_median"] = median(gw["first_expansion"])
            row[f"{world}_greedy"] = int(gw["greedy_ok"].sum())
        never = g[g["world"].isin(list(NO_CONFLICT_WORLDS))]
        row["never_runs"] = len(never)
        row["never_expanded"] = int(never["first_expansion"].notna().sum())
        row["never_worlds"] = {
            str(k): int(v["first_expansion"].notna().sum())
            for k, v in never.groupby("world", sort=False)
        }
        out[str(r), int(win), str(sc)] = row
    return out


def _scale_label(rules: str) -> str:
    return rules.replace("goal_reward=", "goal +") if rules else "default rewards"


def _rules_in_order(keys: Any) -> list[str]:
    """The rules of ``keys`` (tuples, rule first): :data:`ORDER`, then others as they come."""
    seen = list(dict.fromkeys(k[0] for k in keys))
    return sorted(seen, key=lambda r: (ORDER.index(r) if r in ORDER else len(ORDER), seen.index(r)))


def table(df: pd.DataFrame) -> list[str]:
    """The Markdown table: one row per rule and window, a group of columns per reward scale."""
    got = cells(df)
    scales = list(dict.fromkeys(k[2] for k in got))
    rules = _rules_in_order(got)
    windows = sorted({k[1] for k in got})
    head = ["rule", "w"]
    for sc in scales:
        lab = _scale_label(sc)
        head += [
            f"{lab}: (b) expanded (median first)",
            f"{lab}: (c) expanded (median first)",
            f"{lab}: greedy (b) / (c)",
            f"{lab}: never meet, runs that expanded",
        ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rules:
        for win in windows:
            row = [r, str(win)]
            for sc in scales:
                c = got.get((r, win, sc))
                if c is None:
                    row += ["–"] * 4
                    continue
                for world in CONFLICT:
                    row.append(
                        f"{c[f'{world}_expanded']}/{c[f'{world}_runs']} "
                        f"({fmt(c[f'{world}_median'])})"
                    )
                row.append(f"{c['b_greedy']} / {c['c_greedy']}")
                n, e = c["never_runs"], c["never_expanded"]
                pct = 100 * e / n if n else 0.0
                row.append(f"{e}/{n} ({pct:.1f} %)")
            lines.append("| " + " | ".join(row) + " |")
    return lines


def _set_of(layout: str) -> str:
    folder = Path(layout).parent.name
    return "heldout" if folder.startswith("heldout-") else folder


def _never_meet(df: pd.DataFrame) -> pd.DataFrame:
    """The moonshot sweep's never-meet part (its layout files)."""
    return df[df["layout"].notna()] if "layout" in df else df.iloc[:0]


def _passages(df: pd.DataFrame) -> pd.DataFrame:
    """The moonshot sweep's conflict part (the named passage worlds)."""
    return df[df["layout"].isna()] if "layout" in df else df


def passage_greedy(df: pd.DataFrame) -> dict[tuple[str, str], dict[str, tuple[int, int, Any]]]:
    """``(rule, rules) -> world -> (greedy successes, runs, median first expansion)`` on the
    moonshot sweep's passage worlds."""
    df = _passages(df)
    rule = df["params"].map(lambda p: p["detector"])
    out: dict[tuple[str, str], dict[str, tuple[int, int, Any]]] = {}
    for (r, sc, world), g in df.groupby([rule, df["rules"], df["world"]], sort=False):
        out.setdefault((str(r), str(sc)), {})[str(world)] = (
            int(g["greedy_ok"].sum()),
            len(g),
            median(g["first_expansion"]),
        )
    return out


def passage_table(df: pd.DataFrame) -> list[str]:
    """Greedy successes (median first expansion) per rule and reward scale on each passage
    world."""
    got = passage_greedy(df)
    if not got:
        return []
    worlds = list(dict.fromkeys(w for per in got.values() for w in per))
    head = ["rule", "rewards", *worlds]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in _rules_in_order(got):
        for (r2, sc), per in got.items():
            if r2 != r:
                continue
            row = [r, _scale_label(sc)]
            for w in worlds:
                ok, n, med = per.get(w, (0, 0, None))
                row.append(f"{ok}/{n} ({fmt(med)})")
            lines.append("| " + " | ".join(row) + " |")
    return lines


def false_rates(df: pd.DataFrame) -> dict[tuple[str, str, str], tuple[int, int, str]]:
    """``(rule, rules, set) -> (runs that expanded, runs, worst world "name e/n")`` over the
    moonshot sweep's never-meet worlds."""
    df = _never_meet(df)
    rule = df["params"].map(lambda p: p["detector"])
    group = df["layout"].map(_set_of)
    out = {}
    for (r, sc, st), g in df.groupby([rule, df["rules"], group], sort=False):
        per = g.groupby("world")["first_expansion"].apply(lambda x: int(x.notna().sum()))
        worst = str(per.idxmax())
        out[str(r), str(sc), str(st)] = (
            int(per.sum()),
            len(g),
            f"{worst} {int(per.max())}/{int((g['world'] == worst).sum())}",
        )
    return out


def moonshot_table(df: pd.DataFrame) -> list[str]:
    """False expansions per rule, reward scale and set of never-meet worlds."""
    got = false_rates(df)
    scales = list(dict.fromkeys(k[1] for k in got))
    rules = _rules_in_order(got)
    sets = [s for s in SETS if any(k[2] == s for k in got)]
    head = ["rule", "rewards", *(f"{SETS[s]} ({_n_worlds(df, s)} worlds)" for s in sets)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rules:
        for sc in scales:
            row = [r, _scale_label(sc)]
            for st in sets:
                e, n, worst = got[r, sc, st]
                row.append(f"{100 * e / n:.1f} % ({worst})" if e else "0.0 %")
            lines.append("| " + " | ".join(row) + " |")
    return lines


def _n_worlds(df: pd.DataFrame, which: str) -> int:
    df = _never_meet(df)
    return int(df.loc[df["layout"].map(_set_of) == which, "world"].nunique())


def goal_check(window: pd.DataFrame, moon: pd.DataFrame, w: int = 256) -> list[str]:
    """Each rule at window ``w`` against the issue's goal, one line per rule."""
    got = cells(window)
    rates = false_rates(moon)
    kept = passage_greedy(moon)
    out = []
    for (r, win, sc), c in got.items():
        if win != w or sc != "goal_reward=10":
            continue
        parts, ok = [], True
        for world, limit in GOAL_SWITCH.items():
            med = c[f"{world}_median"]
            good = med is not None and med <= limit and c[f"{world}_expanded"] >= GOAL_GREEDY
            ok &= good
            parts.append(f"({world}) switch {fmt(med)} (goal ≤ {limit}) {'✓' if good else '✗'}")
            greedy = c[f"{world}_greedy"]
            ok &= greedy >= GOAL_GREEDY
            parts.append(f"greedy {greedy}/25 {'✓' if greedy >= GOAL_GREEDY else '✗'}")
        worst = max(
            (
                (e / n, f"{st} {_scale_label(s2)}")
                for (r2, s2, st), (e, n, _) in rates.items()
                if r2 == r
            ),
            default=(0.0, "–"),
        )
        good = worst[0] <= GOAL_FALSE
        ok &= good
        parts.append(
            f"worst false-expansion rate {100 * worst[0]:.1f} % ({worst[1]}; goal ≤ 5 %) "
            f"{'✓' if good else '✗'}"
        )
        mine = kept.get((r, "goal_reward=10"), {})
        base = kept.get(("robust", "goal_reward=10"), {})
        lost = [
            f"{w} {mine[w][0]}/{mine[w][1]} (robust {base[w][0]})"
            for w in mine
            if w in base and mine[w][0] < min(base[w][0], GOAL_GREEDY)
        ]
        ok &= not lost
        parts.append(
            "greedy kept on the passage worlds (at least robust's, or 24/25) "
            + ("✓" if not lost else "✗: " + ", ".join(lost))
        )
        out.append(
            f"- `{r}`: {'meets the goal' if ok else 'does not meet the goal'}: " + ", ".join(parts)
        )
    return out


def of_sweep(df: pd.DataFrame, sweep: Path) -> pd.DataFrame:
    """The rows of the configurations of the sweep file ``sweep`` only (a folder keeps the
    configurations of earlier versions of the file too)."""
    from asf.experiments import load_sweep

    cwd = Path.cwd()
    try:
        os.chdir(ROOT)  # the sweep files name study methods as studies.methods:NAME
        keys = set(load_sweep(sweep).keys)
    finally:
        os.chdir(cwd)
    return df[df["config"].isin(keys)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--no-run", action="store_true", help="only read the sweep folder")
    p.add_argument("--out", type=Path, default=FOLDER, help="the sweep folder")
    p.add_argument("--moonshot", action="store_true", help="also the never-meet sets' table")
    args = p.parse_args(argv)
    todo = [(SWEEP, args.out)] + ([(MOONSHOT, MOONSHOT_FOLDER)] if args.moonshot else [])
    if not args.no_run:
        for sweep, folder in todo:
            cmd = [sys.executable, "-m", "asf", "sweep", str(sweep), "--out", str(folder)]
            subprocess.run([*cmd, "--workers", str(args.workers), "-q"], check=True, cwd=ROOT)
    window = of_sweep(runs(args.out), SWEEP)
    print("\n".join(table(window)))
    if args.moonshot:
        moon = of_sweep(runs(MOONSHOT_FOLDER), MOONSHOT)
        print()
        print("\n".join(moonshot_table(moon)))
        print()
        print("\n".join(passage_table(moon)))
        print()
        print("\n".join(goal_check(window, moon)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
