"""Mutation testing of the learning core: copy the tree, run mutmut there, count per module.

Usage (from the repository root, with the ``mutation`` extra installed)::

    python -m tests.mutation.run                      # every module of [tool.mutmut]
    python -m tests.mutation.run "asf.qtable*"        # mutant-name globs (run again, even if done)
    python -m tests.mutation.run --counts             # counts of the last run, no new run
    python -m tests.mutation.run --counts --survivors # ... and the survivors, one per line
    python -m tests.mutation.run --recheck            # survivors run again (after new tests)

The tree (without ``.git``, ``docs`` and caches) is copied to ``--workdir`` (default
``$TMPDIR/asf-mutation``), so ``mutmut``'s ``mutants/`` never lands in the checkout, and
``mutmut run --max-children WORKERS`` runs there with the configuration of ``pyproject.toml``
(``[tool.mutmut]``: the modules, the tests that go with them, a fixed hypothesis seed and the
lighter ``mutation`` profile of :mod:`tests.mutation.profile`). mutmut keeps its results in the
copy; a second run re-checks only what changed (mutmut re-runs the mutants of changed
functions, and the survivors of functions that new or edited test files cover). ``--recheck``
also forgets every survivor's and every "no tests" verdict first, so that all of them run again
against the suite as it is -- the measurement *after* new kill tests. Then the counts of every
module are printed: mutants generated, killed (a test failed, or timed out), survived, and those
no test reaches. ``tests/MUTANTS.md`` explains every survivor that is left.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
IGNORE = shutil.ignore_patterns(
    ".git", "mutants", "docs", "__pycache__", ".hypothesis", ".pytest_cache", "*.egg-info"
)
# mutmut's exit codes (mutmut.stats.status_by_exit_code)
STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", None: "not run"}
TIMEOUT = {36, 24, -24, 152, 255}
#: Where mutmut works (a copy of the tree), unless ``--workdir`` says otherwise.
DEFAULT_WORKDIR = Path(tempfile.gettempdir()) / "asf-mutation"
COLUMNS = ("generated", "killed", "timeout", "survived", "no tests", "not run")


def module_of(name: str) -> str:
    """``asf.qtable.xǁDenseTableǁcoarsen__mutmut_3`` -> ``asf.qtable``."""
    return name.rsplit(".", 1)[0]


def results(workdir: Path) -> dict[str, int | None]:
    """Exit code of every mutant of the last run in ``workdir`` (``None``: not run)."""
    out: dict[str, int | None] = {}
    for meta in sorted((workdir / "mutants").rglob("*.py.meta")):
        out.update(json.loads(meta.read_text("utf-8"))["exit_code_by_key"])
    return out


def counts(codes: dict[str, int | None]) -> dict[str, Counter[str]]:
    table: dict[str, Counter[str]] = {}
    for name, code in codes.items():
        c = table.setdefault(module_of(name), Counter())
        c["generated"] += 1
        c["timeout" if code in TIMEOUT else STATUS.get(code, "suspicious")] += 1
    return table


def print_counts(table: dict[str, Counter[str]]) -> None:
    width = max((len(m) for m in table), default=6)
    print(f"{'module':<{width}}  " + "  ".join(f"{c:>9}" for c in COLUMNS))
    total: Counter[str] = Counter()
    for module in sorted(table):
        total.update(table[module])
        print(f"{module:<{width}}  " + "  ".join(f"{table[module][c]:>9}" for c in COLUMNS))
    print(f"{'total':<{width}}  " + "  ".join(f"{total[c]:>9}" for c in COLUMNS))


def forget_survivors(workdir: Path) -> int:
    """Set every survived or "no tests" verdict in ``workdir`` to not run; how many."""
    n = 0
    for meta in sorted((workdir / "mutants").rglob("*.py.meta")):
        data = json.loads(meta.read_text("utf-8"))
        codes = data["exit_code_by_key"]
        again = [k for k, c in codes.items() if STATUS.get(c) in ("survived", "no tests")]
        for k in again:
            codes[k] = None
        if again:
            meta.write_text(json.dumps(data, indent=4), "utf-8")
            n += len(again)
    return n


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help="mutant-name globs (default: all)")
    parser.add_argument("--workdir", type=Path, default=DEFAULT_WORKDIR)
    parser.add_argument("--workers", type=int, default=2, help="mutmut --max-children")
    parser.add_argument("--counts", action="store_true", help="only print the last run's counts")
    parser.add_argument("--survivors", action="store_true", help="also list the survivors")
    parser.add_argument(
        "--recheck", action="store_true", help="run every survivor (and no-tests mutant) again"
    )
    args = parser.parse_args(argv)
    workdir: Path = args.workdir.resolve()
    if not args.counts:
        if ROOT in (workdir, *workdir.parents):
            parser.error("the work directory must be outside the checkout")
        workdir.mkdir(parents=True, exist_ok=True)
        for item in ROOT.iterdir():  # refresh the copy, keep mutmut's results (mutants/)
            if IGNORE(str(ROOT), [item.name]):
                continue
            target = workdir / item.name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            elif target.exists():
                target.unlink()
            if item.is_dir():
                shutil.copytree(item, target, ignore=IGNORE)
            else:
                shutil.copy2(item, target)
        if args.recheck:
            print(f"running {forget_survivors(workdir)} survivors again", flush=True)
        mutmut = shutil.which("mutmut") or "mutmut"
        cmd = [mutmut, "run", "--max-children", str(args.workers), *args.names]
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
        rc = subprocess.call(cmd, cwd=workdir, env=env)
        if rc:
            return rc
    codes = results(workdir)
    if not codes:
        print(f"no mutmut results in {workdir}", file=sys.stderr)
        return 1
    print_counts(counts(codes))
    if args.survivors:
        for name, code in sorted(codes.items()):
            if code == 0:
                print(name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
