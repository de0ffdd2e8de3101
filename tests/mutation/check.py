"""Re-check surviving mutants against the tests as they are now, the way mutmut runs them.

Usage (from the repository root, after ``python -m tests.mutation.run`` has left its work copy)::

    python -m tests.mutation.check                          # every survivor, the default tests
    python -m tests.mutation.check "asf.detectors.cq.*"     # survivors matching mutant-name globs
    python -m tests.mutation.check NAME ... --tests tests/detectors/test_cq_kills.py
    python -m tests.mutation.check --out after.txt          # also write the verdicts to a file

The checkout's ``tests/`` directory is first copied over the work copy's (``WORKDIR/tests`` and
``WORKDIR/mutants/tests``; ``--no-sync`` skips it), then for each mutant pytest runs the selected
test files inside ``WORKDIR/mutants`` with ``MUTANT_UNDER_TEST`` set to the mutant's name -- the
trampoline mutmut uses to switch one mutant on -- with mutmut's fixed hypothesis seed and the
``mutation`` profile (:mod:`tests.mutation.profile`). A failing (or timed-out) run kills the
mutant; a run in which pytest never ran the tests (exit 4, a usage error, or 5, no test
collected) is ``error``, never a kill, and makes the command exit 1; so do tests that fail with
no mutant switched on (checked first). One line per mutant is
printed: ``killed NAME RC``, ``error NAME RC`` or ``survived NAME``; the first line
of ``--out`` records the test files (``# tests: ...``) for :mod:`tests.mutation.report`.

The default tests are the files written to kill survivors: every ``test_boundaries.py`` and
``test_*kills*.py`` under ``tests/``. mutmut's own results are not changed; a full
``python -m tests.mutation.run`` remains the measurement.
"""

from __future__ import annotations

import argparse
import fnmatch
import os
import shutil
import subprocess
import sys
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from tests.mutation.run import DEFAULT_WORKDIR, IGNORE, ROOT, results

DEFAULT_PATTERNS = ("test_boundaries.py", "test_*kills*.py")


def default_tests(root: Path = ROOT) -> list[str]:
    """The kill tests of the checkout, as paths relative to ``root``."""
    found = {p for pat in DEFAULT_PATTERNS for p in (root / "tests").rglob(pat)}
    return sorted(str(p.relative_to(root)) for p in found)


def sync_tests(workdir: Path, root: Path = ROOT) -> None:
    """Copy the checkout's ``tests/`` over the work copy's (and its ``mutants/``)."""
    for dest in (workdir / "tests", workdir / "mutants" / "tests"):
        shutil.copytree(root / "tests", dest, ignore=IGNORE, dirs_exist_ok=True)


def run_one(workdir: Path, name: str, tests: list[str], timeout: float) -> tuple[str, int | None]:
    """pytest with mutant ``name`` switched on; its exit code (``None`` on a timeout)."""
    env = dict(os.environ, MUTANT_UNDER_TEST=name)  # "": no mutant, the original code
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider"]
    cmd += ["-p", "tests.mutation.profile", "--hypothesis-seed=0", *tests]
    try:
        done = subprocess.run(
            cmd, cwd=workdir / "mutants", env=env, capture_output=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        return name, None
    return name, done.returncode


#: pytest's exit codes that mean it never ran the tests (usage error, no test collected): such a
#: run says nothing about the mutant. 2 (collection interrupted, e.g. by a mutant that breaks an
#: import) and 3 (internal error) count as kills, as mutmut counts them.
NOT_TESTED = {4, 5}


def verdict(rc: int | None) -> str:
    """``survived`` (exit 0), ``error`` (pytest never ran the tests) or ``killed`` (else, or a
    timeout: ``None``)."""
    if rc == 0:
        return "survived"
    return "error" if rc in NOT_TESTED else "killed"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help="mutant-name globs (default: every survivor)")
    parser.add_argument("--workdir", type=Path, default=DEFAULT_WORKDIR, help="mutmut's work copy")
    parser.add_argument("--tests", nargs="+", help="test files (default: the kill tests)")
    parser.add_argument("--workers", type=int, default=2, help="mutants checked at once")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds per mutant")
    parser.add_argument("--out", type=Path, help="also write the verdicts here")
    parser.add_argument("--no-sync", action="store_true", help="do not copy tests/ over")
    args = parser.parse_args(argv)
    tests = args.tests or default_tests()
    missing = [t for t in tests if not (ROOT / t).is_file()]
    if missing:
        parser.error(
            f"--tests: no such test file: {', '.join(missing)} (paths relative to {ROOT}; "
            "mutant names go before --tests)"
        )
    codes = results(args.workdir)
    survivors = sorted(n for n, c in codes.items() if c == 0)
    pats = args.names or ["*"]
    names = [n for n in survivors if any(fnmatch.fnmatchcase(n, p) for p in pats)]
    names += [p for p in args.names if p in codes and p not in names]  # named non-survivors
    unmatched = [p for p in args.names if not any(fnmatch.fnmatchcase(n, p) for n in codes)]
    if unmatched:
        parser.error(f"no mutant in {args.workdir} matches: {', '.join(unmatched)}")
    if not args.no_sync:
        sync_tests(args.workdir)
    # the tests must pass with no mutant switched on, or every mutant would look killed (the
    # work copy's sources can be older than the checkout's tests)
    base = run_one(args.workdir, "", tests, args.timeout)[1]
    if base != 0:
        print(
            f"the tests fail (exit {base}) with no mutant switched on in {args.workdir}: its "
            "sources are not those the tests were written for; refresh it with "
            "python -m tests.mutation.run",
            file=sys.stderr,
        )
        return 1
    out = open(args.out, "w", encoding="utf-8") if args.out else None
    if out:
        out.write("# tests: " + " ".join(tests) + "\n")
    tally: Counter[str] = Counter()
    with ThreadPoolExecutor(max(1, args.workers)) as pool:
        for name, rc in pool.map(lambda n: run_one(args.workdir, n, tests, args.timeout), names):
            word = verdict(rc)
            tally[word] += 1
            line = f"{word} {name}" + ("" if rc == 0 else f" {rc}")
            print(line, flush=True)
            if out:
                out.write(line + "\n")
    if out:
        out.close()
    print(
        f"{tally['killed']} of {len(names)} killed, {tally['error']} not tested "
        "(pytest could not run the tests: usage error or no test collected)",
        file=sys.stderr,
    )
    return 1 if tally["error"] else 0


if __name__ == "__main__":
    sys.exit(main())
