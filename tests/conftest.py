"""Test-suite configuration: hypothesis profiles; with every extra installed, no test may skip.

``default`` keeps the whole suite fast (tests that need more or fewer examples say so with their
own ``@settings``); ``thorough`` runs ten times as many examples. Pick one with the environment
variable ``HYPOTHESIS_PROFILE`` (``HYPOTHESIS_PROFILE=thorough python -m pytest``).
"""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, settings

from tests import extras

settings.register_profile(
    "default",
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    print_blob=True,
)
settings.register_profile(
    "thorough",
    parent=settings.get_profile("default"),
    max_examples=600,
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


# -- optional extras: skipped without them, required in CI (tests/extras.py) --------------------

_skipped: list[str] = []


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if report.skipped:
        _skipped.append(report.nodeid)


def pytest_collectreport(report: pytest.CollectReport) -> None:
    if report.skipped:
        _skipped.append(report.nodeid)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Under ``ASF_REQUIRE_EXTRAS=1`` (every extra installed, as in CI) any skipped test fails."""
    if extras.required() and _skipped and exitstatus == 0:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
        shown = ", ".join(_skipped[:5]) + (" ..." if len(_skipped) > 5 else "")
        print(f"\n{extras.REQUIRE}=1 but {len(_skipped)} test(s) skipped: {shown}")
