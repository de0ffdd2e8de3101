"""``asf report DIR``: the command line of :func:`asf.experiments.report.write_report`.

:func:`add_report_parser` adds the subcommand to the ``asf`` parser and :func:`cmd_report` runs
it. Bad input (a missing folder, one with nothing to report, an unknown format, an ``--out`` that
holds other files) prints one line ``asf report: error: ...`` on stderr and returns 2, as the
other subcommands do; nothing is written then.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

__all__: list[str] = []

#: Exit status for bad input (as argparse's and the other subcommands').
EXIT_USAGE = 2
#: Largest ``--bootstrap`` (the resampling draws ``N × runs`` integers per interval).
MAX_BOOT = 10_000_000
#: Largest integer ``--last`` and ``--seed`` take.
MAX_INT = 2**63 - 1


def _int(name: str, minimum: int, maximum: int = MAX_INT) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") from None
        if not minimum <= value <= maximum:
            raise argparse.ArgumentTypeError(
                f"must be an integer from {minimum} to {maximum:,}, got {value:,}"
            )
        return value

    parse.__name__ = name
    return parse


def _confidence(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text[:40]!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(
            f"must be a level between 0 and 1 (exclusive), such as 0.95; got {text!r}"
        )
    return value


def add_report_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``report`` to ``subparsers`` (what ``add_subparsers`` returned); return its parser."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "report",
        help="per configuration of a sweep or results folder: mean and 95 %% interval of the "
        "metrics, report.csv, report.md and figures",
        description="Read a sweep folder (asf sweep) or a results folder or file (asf run, "
        "compare, reproduce) and write, per configuration, the number of runs and the mean "
        "over runs with a confidence interval of the final steps and return (each run's mean "
        "over its last N trials), the first-expansion trial, the expansion rate, the greedy "
        "success rate and the Q entries per agent: report.csv, report.md and figures (a line "
        "with a band per metric when one parameter varies, a heatmap when two do). Means get a "
        "percentile bootstrap interval over runs, rates a Wilson score interval. Needs pandas "
        "and matplotlib.",
    )
    p.add_argument("dir", metavar="DIR", help="a sweep folder, a results folder or a results file")
    p.add_argument(
        "--out",
        metavar="OUT",
        default=None,
        help="the report folder, replaced as a whole (default: DIR/report; a folder holding "
        "anything but a report is refused)",
    )
    p.add_argument(
        "--last",
        type=_int("last", 1),
        default=20,
        metavar="N",
        help="final trials of each run averaged for the final steps and return (default: 20)",
    )
    p.add_argument(
        "--confidence",
        type=_confidence,
        default=0.95,
        metavar="C",
        help="level of the intervals (default: 0.95)",
    )
    p.add_argument(
        "--bootstrap",
        type=_int("bootstrap", 1, MAX_BOOT),
        default=2000,
        metavar="N",
        help="bootstrap resamples per interval (default: 2000)",
    )
    p.add_argument(
        "--seed",
        type=_int("seed", 0),
        default=0,
        metavar="S",
        help="seed of the resampling (default: 0; the same seed gives the same intervals)",
    )
    p.add_argument(
        "--format",
        nargs="+",
        default=["png"],
        metavar="FMT",
        help="figure formats, among png, svg, pdf (several: DIR --format png pdf, or png,pdf; "
        "default: png)",
    )
    return p


def _formats(given: Sequence[str]) -> list[str]:
    from asf.experiments.plots import parse_formats

    return parse_formats(given)


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _fail(message: object) -> int:
    print(f"asf report: error: {_one_line(message)}", file=sys.stderr)
    return EXIT_USAGE


def cmd_report(args: argparse.Namespace) -> int:
    """Run ``asf report`` with the parsed ``args``; return the exit status (0, or 2)."""
    from asf.experiments.output import OutputError, OutputLockedError
    from asf.experiments.report import write_report
    from asf.experiments.results import ResultsFormatError

    try:
        formats = _formats(args.format)
    except ValueError as exc:
        return _fail(exc)
    try:
        rep = write_report(
            args.dir,
            args.out,
            last=args.last,
            confidence=args.confidence,
            n_boot=args.bootstrap,
            seed=args.seed,
            formats=formats,
        )
    except FileNotFoundError as exc:
        return _fail(exc if not exc.filename else f"{exc.filename}: {exc.strerror or exc}")
    except (OutputError, OutputLockedError, ResultsFormatError, ValueError, ImportError) as exc:
        return _fail(exc)
    except OSError as exc:
        where = exc.filename or args.out or Path(args.dir) / "report"
        return _fail(f"cannot read or write {str(where)!r}: {exc.strerror or exc}")
    table = rep.table
    print(
        f"asf report: {len(table)} configurations, {int(table['n_runs'].sum())} runs from "
        f"{args.dir}"
    )
    for note in rep.notes:
        print(f"  note: {note}")
    names = [p.name for p in rep.paths]
    print(f"wrote {len(names)} files to {rep.out}/: {', '.join(names)}")
    return 0
