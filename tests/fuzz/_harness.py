"""What every fuzz target shares: settings, the hang guard, outcome counts and the report.

A target's example body runs through :func:`classify`: it returns ``"accepted"`` when the body
returns, ``"error"`` when it raises one of the documented exceptions, and ``"defect"`` for
anything else -- another exception, a :class:`Hang` (the example took more than
:data:`HANG_SECONDS`), a ``MemoryError`` (under ``ASF_FUZZ_LIMIT_MEMORY=1``, more than 2 GB), a
``KeyboardInterrupt`` or ``SystemExit``. Defects are counted, their inputs kept (the first few,
shortened) and the test asserts at the end that there are none, naming them; the run goes on
after a defect so that the counts of a long run are complete.
"""

from __future__ import annotations

import json
import os
import signal
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, settings

#: Examples per target: ``ASF_FUZZ_EXAMPLES``, small by default so that CI stays fast.
EXAMPLES = int(os.environ.get("ASF_FUZZ_EXAMPLES", "100"))
#: An example that takes longer than this is a hang.
HANG_SECONDS = int(os.environ.get("ASF_FUZZ_HANG_SECONDS", "60"))
#: How many defects of each kind (exception type) per target keep their input (for the report).
KEEP = 5

FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=False,
    database=None,  # counts are of fresh examples, and nothing is written into the checkout
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.filter_too_much,
        HealthCheck.large_base_example,
        HealthCheck.function_scoped_fixture,
    ],
    print_blob=False,
)


class Hang(BaseException):
    """Raised by SIGALRM in an example that runs too long (a BaseException: nothing catches it)."""


@contextmanager
def hang_guard(seconds: int = HANG_SECONDS) -> Iterator[None]:
    def _alarm(_signum: int, _frame: object) -> None:
        raise Hang(f"no result after {seconds} s")

    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


class Target:
    """The outcome counts of one fuzz target and the inputs of its defects."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.counts: Counter[str] = Counter()
        self.kinds: Counter[str] = Counter()  # accepted / error:<type> / defect:<type>
        self.defects: list[dict[str, str]] = []
        self.seconds = 0.0

    def record(
        self,
        outcome: str,
        kind: str,
        case: Any = None,
        exc: BaseException | None = None,
        reason: str = "",
    ) -> None:
        self.counts[outcome] += 1
        self.kinds[kind] += 1
        if outcome == "defect" and self.kinds[kind] <= KEEP:  # the first few of each kind
            self.defects.append(
                {
                    "input": _short(repr(case), 400),
                    "error": _short(f"{type(exc).__name__}: {exc}" if exc else reason or kind, 300),
                    "where": _short("".join(traceback.format_tb(exc.__traceback__)[-3:]))
                    if exc
                    else "",
                }
            )

    def classify(
        self,
        body: Callable[[], Any],
        documented: tuple[type[BaseException], ...],
        case: Any,
        check: Callable[[Any], str | None] | None = None,
    ) -> str:
        """Run ``body()`` under the hang guard and count its outcome; return it.

        ``check(result)`` may return a reason why an accepted result is a defect after all.
        """
        start = time.perf_counter()
        try:
            with hang_guard():
                result = body()
        except documented as exc:
            self.record("error", f"error: {type(exc).__name__}")
            return "error"
        except BaseException as exc:  # classifying every outcome is the point
            self.record("defect", f"defect: {type(exc).__name__}", case, exc)
            return "defect"
        finally:
            self.seconds += time.perf_counter() - start
        reason = check(result) if check else None
        if reason:
            self.record("defect", f"defect: {reason.split(':')[0]}", case, reason=reason)
            return "defect"
        self.record("accepted", "accepted")
        return "accepted"

    def summary(self) -> dict[str, Any]:
        return {
            "target": self.name,
            "examples": sum(self.counts.values()),
            "accepted": self.counts["accepted"],
            "error": self.counts["error"],
            "defect": self.counts["defect"],
            "kinds": dict(sorted(self.kinds.items())),
            "seconds": round(self.seconds, 2),
            "defects": self.defects,
        }

    def assert_no_defects(self) -> None:
        assert self.counts["defect"] == 0, (
            f"{self.name}: {self.counts['defect']} defect(s) in {sum(self.counts.values())} "
            f"examples; first: {json.dumps(self.defects, indent=1)}"
        )


def report(targets: list[Target]) -> None:
    """Append one JSON line per target to ``ASF_FUZZ_REPORT`` (when set)."""
    path = os.environ.get("ASF_FUZZ_REPORT")
    if not path:
        return
    with Path(path).open("a", encoding="utf-8") as f:
        for t in targets:
            if t.counts:
                f.write(json.dumps(t.summary(), sort_keys=True) + "\n")


def _short(text: str, limit: int = 600) -> str:
    return text if len(text) <= limit else text[: limit - 20] + f"... ({len(text)} chars)"
