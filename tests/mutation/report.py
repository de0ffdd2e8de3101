"""Regenerate ``tests/MUTANTS.md`` from mutmut's results, the re-checks and the reasons.

Usage (from the repository root)::

    python -m tests.mutation.check --out after.txt       # re-check the survivors first
    python -m tests.mutation.report --after after.txt    # then rewrite tests/MUTANTS.md
    python -m tests.mutation.report --after old.txt new.txt --reasons more.tsv --dry-run

Sources, all overridable by a flag:

* ``--workdir`` (default ``$TMPDIR/asf-mutation``, as for :mod:`tests.mutation.run`): mutmut's
  work copy. Its results give the counts *before* (what the suite as mutmut ran it killed), the
  survivors and the mutants no test reaches; the changed line of each is read from its
  ``mutants/`` (the mutated function against its ``__mutmut_orig``).
* ``--after``: output files of :mod:`tests.mutation.check`, later files overriding earlier ones.
  A survivor they report ``killed`` counts as killed *after*; their ``# tests:`` lines name
  those tests in the counts' preamble.
* ``--before``: an earlier run's work copy (or a snapshot of its ``mutants/*.meta``), whose
  counts fill the *before* columns; without it, *before* is this run without the re-checks.
* ``--md`` (default ``tests/MUTANTS.md``): the file itself. Its header (up to ``## Counts``), its
  closing ``## Status of this measurement`` section and the category and reason of every mutant
  it lists are kept, so reasons written by hand survive a regeneration.
* ``--reasons``: tab-separated ``name, category, reason`` lines (``#`` comments) that set or
  change a mutant's category (``message``, ``equivalent``, ``performance``, ``tolerance``,
  ``unreachable``, ``open``) and reason.

A survivor found in none of them is *message* when the change sits in a validator's name
argument (checked by pattern), else *open*.
"""

from __future__ import annotations

import argparse
import ast
import difflib
import re
import sys
from collections import Counter
from datetime import date
from pathlib import Path

from tests.mutation.run import DEFAULT_WORKDIR, ROOT, STATUS, counts, module_of, results

NO_TESTS = {code for code, status in STATUS.items() if status == "no tests"}
CATEGORIES = ("equivalent", "performance", "tolerance", "unreachable", "message", "open")
TITLES = {
    "message": "Message text",
    "equivalent": "Equivalent",
    "performance": "Performance only",
    "tolerance": "Rounding-noise tolerances",
    "unreachable": "Unreachable",
    "open": "Open (not killed, not shown equivalent)",
}
EXPLAINED = ("message", "equivalent", "performance", "tolerance", "unreachable")
SECTION = {v: k for k, v in TITLES.items()}
VALIDATORS = (
    r"(fields|as_list|as_ints|as_int|as_float|as_floats|_int|as_bool|positive_int|resolve_class"
    r"|in_open|in_closed|in_half_open|in_open_closed|one_of|_check_components|_pairs)"
)


def changed_lines(workdir: Path, codes: dict[str, int | None]) -> dict[str, str]:
    """``name -> "- old | + new"`` for every mutant named in ``codes``."""
    root = workdir / "mutants"
    cache: dict[Path, dict[str, str]] = {}

    def functions(path: Path) -> dict[str, str]:
        if path not in cache:
            src = path.read_text(encoding="utf-8")
            lines = src.splitlines()
            cache[path] = {
                node.name: "\n".join(lines[node.lineno - 1 : node.end_lineno])
                for node in ast.walk(ast.parse(src))
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            }
        return cache[path]

    out = {}
    for name in codes:
        module, _, fn = name.rpartition(".")
        path = root / (module.replace(".", "/") + ".py")
        if not path.exists():
            path = root / module.replace(".", "/") / "__init__.py"
        funcs = functions(path)
        orig = funcs.get(fn.rsplit("__mutmut_", 1)[0] + "__mutmut_orig")
        mut = funcs.get(fn)
        parts = []
        if orig and mut:
            diff = difflib.unified_diff(
                orig.splitlines()[1:], mut.splitlines()[1:], lineterm="", n=0
            )
            for d in diff:
                if not d.startswith(("---", "+++", "@@")):
                    parts.append(d[0] + " " + d[1:].strip())
        out[name] = " | ".join(parts)
    return out


def auto_category(diff: str) -> tuple[str, str] | None:
    """``("message", reason)`` when only a validator's name argument changes."""
    minus = " ".join(d[2:] for d in diff.split(" | ") if d.startswith("- "))
    plus = " ".join(d[2:] for d in diff.split(" | ") if d.startswith("+ "))
    if not re.search(VALIDATORS + r"\(", minus):
        return None
    sm, sp = re.findall(r'"[^"]*"', minus), re.findall(r'"[^"]*"', plus)
    if sm != sp and len(sm) == len(sp):
        return "message", "the name a validator writes into its error message"
    tm = [t.strip() for t in minus.split(",")]
    tp = [t.strip() for t in plus.split(",")]
    diffs = [(a, b) for a, b in zip(tm, tp, strict=False) if a != b]
    first = diffs[0][0] if diffs else (tm[len(tp)] if len(tm) > len(tp) else "")
    if first.split("(")[-1].startswith(('"', 'f"', "what")):
        return "message", "the name argument of a validator dropped: only its error message changes"
    return None


def shown(diff: str) -> str:
    """A changed line as MUTANTS.md shows it (inside backticks, cut at 220 characters)."""
    return diff.replace("`", "'")[:220]


def parse_md(text: str) -> tuple[str, str, dict[str, tuple[str, str, str | None]]]:
    """The header, the closing section and ``name -> (category, reason, changed line)`` of a
    MUTANTS.md: the line (as :func:`shown`) its reason was written for."""
    header = text.split("\n## Counts", 1)[0].rstrip("\n")
    status = "## Status of this measurement"
    footer = ""
    if "\n" + status in text:
        footer = status + text.split("\n" + status, 1)[1]
    listed: dict[str, tuple[str, str, str | None]] = {}
    category = None
    name = None
    for line in text.splitlines():
        m = re.match(r"^## (.*?) \(\d+\)$", line)
        if line.startswith("## "):
            category = SECTION.get(m.group(1)) if m else None
            continue
        m = re.match(r"^\* `([^`]+)`(?: -- (.*))?$", line)
        if category and m:
            name = m.group(1)
            listed[name] = (category, m.group(2) or "", None)
        elif category and name and (d := re.match(r"^  `(.*)`$", line)):
            listed[name] = (*listed[name][:2], d.group(1))
            name = None
    return header, footer.rstrip("\n"), listed


def read_after(paths: list[Path]) -> tuple[dict[str, str], list[str]]:
    verdicts: dict[str, str] = {}
    tests: list[str] = []
    for path in paths:
        for line in path.read_text(encoding="utf-8").splitlines():
            if line.startswith("# tests:"):
                tests += [t for t in line.split(":", 1)[1].split() if t not in tests]
            elif len(parts := line.split()) >= 2 and parts[0] in ("killed", "survived"):
                verdicts[parts[1]] = parts[0]
    return verdicts, tests


def read_reasons(paths: list[Path]) -> dict[str, tuple[str, str]]:
    out = {}
    for path in paths:
        for line in path.read_text(encoding="utf-8").splitlines():
            if line.strip() and not line.startswith("#"):
                name, cat, reason = line.split("\t")
                if cat not in CATEGORIES:
                    raise SystemExit(f"{path}: unknown category {cat!r} for {name}")
                out[name] = (cat, reason)
    return out


def rate(row: Counter[str] | dict[str, int]) -> str:
    """Killed over the mutants that are neither equivalent, performance-only, unreachable nor
    message-only (tolerances and mutants no test reaches count as not killed)."""
    rest = row["k"] + row["s"] + row["nt"] - row["eq"] - row["msg"]
    return f"{100.0 * row['k'] / rest:.1f} %" if rest else "-"


def render(
    workdir: Path, after: list[Path], md: Path, reasons: list[Path], before: Path | None = None
) -> str:
    codes = results(workdir)
    verdicts, tests = read_after(after)
    for name, word in verdicts.items():  # a survivor the re-check killed counts as killed
        if word == "killed" and codes.get(name) == 0:
            codes[name] = 1
    now = counts(codes)
    # before: another run's results (a snapshot of its ``mutants/``), else this run before the
    # re-checks
    was = counts(results(before)) if before is not None else counts(results(workdir))
    header, footer, listed = parse_md(md.read_text(encoding="utf-8"))
    # a reason from a TSV file holds for the mutant as it is (no changed line to compare)
    listed.update({n: (cat, why, None) for n, (cat, why) in read_reasons(reasons).items()})
    surv = {n: c for n, c in codes.items() if c == 0}
    notests = {n: c for n, c in codes.items() if c in NO_TESTS}
    diffs = changed_lines(workdir, {**surv, **notests})
    groups: dict[str, list[tuple[str, str, str]]] = {}
    for name in sorted(surv):
        entry = listed.get(name)
        if entry and entry[2] is not None and entry[2] != shown(diffs[name]):
            entry = None  # explained for another change (an edit renumbers a function's mutants)
        if entry and entry[0] != "open":
            cat, reason = entry[:2]
        else:
            cat, reason = auto_category(diffs[name]) or ("open", entry[1] if entry else "")
        groups.setdefault(cat, []).append((name, diffs[name], reason))
    by_module: dict[str, Counter[str]] = {}
    for cat, items in groups.items():
        for name, _, _ in items:
            by_module.setdefault(module_of(name), Counter())[cat] += 1
    new_tests = ", ".join(f"`{t}`" for t in tests)
    out = [header, "", "## Counts", ""]
    out.append(
        f"Measured on {date.today().isoformat()} (mutmut 3, 2 workers, the configuration of "
        "`pyproject.toml`). *Before*: "
        + (
            f"the run in `{before.name}` (see the status section at the end)"
            if before is not None
            else "the suite as mutmut ran it"
        )
        + "; *after*: this run"
        + (
            f", each survivor re-run with `python -m tests.mutation.check` ({new_tests})"
            if tests
            else ""
        )
        + ". *Not run*: mutants the measurement did not reach. *No tests*: no test of the "
        "selection calls the function; counted as not killed. Killed includes timeouts.\n"
    )
    out.append(
        "| module | generated | killed before | survived before | not run before | killed after "
        "| survived after | no tests | not run | of which message / equivalent / performance / "
        "tolerance / unreachable | open | killed of the rest |"
    )
    out.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    tot: Counter[str] = Counter()
    for mod in sorted(now.keys() | was.keys()):
        b, a = was.get(mod, Counter()), now.get(mod, Counter())
        cc = by_module.get(mod, Counter())
        row = {
            "gen": a["generated"], "kb": b["killed"] + b["timeout"], "sb": b["survived"],
            "nrb": b["not run"], "k": a["killed"] + a["timeout"], "s": a["survived"],
            "nt": a["no tests"], "nr": a["not run"],
        }  # fmt: skip
        row["ex"] = sum(cc[c] for c in EXPLAINED)
        row["eq"] = cc["equivalent"] + cc["performance"] + cc["unreachable"]
        row["msg"] = cc["message"]
        row["op"] = cc["open"]
        tot.update(row)
        split = " / ".join(str(cc[c]) for c in EXPLAINED)
        out.append(
            f"| `{mod}` | {row['gen']} | {row['kb']} | {row['sb']} | {row['nrb']} | {row['k']} | "
            f"{row['s']} | {row['nt']} | {row['nr']} | {split} | {row['op']} | "
            f"{rate(row)} |"
        )
    out.append(
        f"| **total** | {tot['gen']} | {tot['kb']} | {tot['sb']} | {tot['nrb']} | {tot['k']} | "
        f"{tot['s']} | {tot['nt']} | {tot['nr']} | {tot['ex']} | {tot['op']} | {rate(tot)} |"
    )
    ran = tot["k"] + tot["s"] + tot["nt"]
    out.append("")
    out.append(
        f"Of the {ran} mutants that ran or reach no test ({tot['nr']} were never run), "
        f"{tot['k']} are killed, {tot['s']} survive and {tot['nt']} reach no test of the "
        f"selection. Of the survivors, {tot['ex']} are explained (message, equivalent, "
        f"performance, tolerance, unreachable) and {tot['op']} open. Over the "
        f"{ran - tot['eq']} that are not equivalent (equivalent, performance only, unreachable) "
        f"the kill rate is {100.0 * tot['k'] / max(1, ran - tot['eq']):.1f} %; counting a "
        f"change of message text only as equivalent too, as issue 14 does (the last column), "
        f"{rate(tot)} of the {ran - tot['eq'] - tot['msg']} left."
    )
    out.append("")
    for cat in CATEGORIES:
        items = groups.get(cat, [])
        if not items:
            continue
        out.append(f"## {TITLES[cat]} ({len(items)})\n")
        for name, diff, reason in items:
            out.append(f"* `{name}`" + (f" -- {reason}" if reason else ""))
            out.append(f"  `{shown(diff)}`")
        out.append("")
    if notests:
        out.append(f"## Not reached by the selected tests ({len(notests)})\n")
        out.append(
            "mutmut found no test of the selection that calls these functions (they are "
            "exercised elsewhere, e.g. by the compiled engine's tests, or not at all):\n"
        )
        for name in sorted(notests):
            out.append(f"* `{name}`: `{diffs[name].replace('`', chr(39))[:200]}`")
        out.append("")
    if footer:
        out.append(footer)
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workdir", type=Path, default=DEFAULT_WORKDIR, help="mutmut's work copy")
    parser.add_argument("--after", type=Path, nargs="*", default=[], help="check outputs")
    parser.add_argument("--md", type=Path, default=ROOT / "tests" / "MUTANTS.md")
    parser.add_argument("--reasons", type=Path, nargs="*", default=[], help="TSV of reasons")
    parser.add_argument("--before", type=Path, help="an earlier run's work copy (or snapshot)")
    parser.add_argument("--dry-run", action="store_true", help="print instead of writing")
    args = parser.parse_args(argv)
    text = render(args.workdir, args.after, args.md, args.reasons, args.before)
    if args.dry_run:
        sys.stdout.write(text)
    else:
        args.md.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
