"""tests/extras.py: a missing extra skips with the reason, or fails where all are required."""

from __future__ import annotations

import importlib
import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

from tests import extras

ROOT = Path(__file__).resolve().parents[1]


def _absent(name: str) -> ModuleType:
    raise ModuleNotFoundError(f"No module named {name!r}", name=name)


@pytest.fixture
def no_matplotlib(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.import_module
    monkeypatch.setattr(
        importlib,
        "import_module",
        lambda name, *a: _absent(name) if name.startswith("matplotlib") else real(name, *a),
    )
    real_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name.startswith("matplotlib") else real_spec(name, *a),
    )


def test_need_returns_the_module_when_it_is_there() -> None:
    assert extras.need("pandas") is importlib.import_module("pandas")  # pandas is in dev


def test_need_skips_naming_the_extra(no_matplotlib: None, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(extras.REQUIRE, raising=False)
    with pytest.raises(pytest.skip.Exception, match=r"needs the 'plot' extra .*\.\[plot\]"):
        extras.need("matplotlib.pyplot")


def test_need_fails_where_extras_are_required(
    no_matplotlib: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(extras.REQUIRE, "1")
    with pytest.raises(ModuleNotFoundError, match="matplotlib"):
        extras.need("matplotlib")


def test_only_optional_packages_are_named() -> None:
    with pytest.raises(KeyError, match="not an optional package; known: matplotlib"):
        extras.need("numpy")
    with pytest.raises(KeyError, match="'attrs' is not an optional package"):
        extras.needs("attrs")


def test_needs_marks_a_test_skipped_only_when_a_package_is_missing(
    no_matplotlib: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(extras.REQUIRE, raising=False)
    mark = extras.needs("matplotlib", "pandas").mark
    assert mark.name == "skipif" and mark.args == (True,)
    assert mark.kwargs["reason"] == "needs the 'plot' extra (missing: matplotlib)"
    assert extras.needs("pandas").mark.args == (False,)
    monkeypatch.setenv(extras.REQUIRE, "1")
    assert extras.needs("matplotlib").mark.args == (False,)  # it runs, and its import fails it


def test_missing_extra_follows_the_cause_of_asf_s_own_import_errors() -> None:
    try:
        try:
            _absent("gymnasium")
        except ImportError as exc:
            raise ImportError("asf.envs.pettingzoo needs PettingZoo and Gymnasium") from exc
    except ImportError as err:
        assert extras.missing_extra(err) == "pettingzoo"
    assert extras.missing_extra(ModuleNotFoundError("x", name="numpy")) is None
    assert extras.missing_extra(ValueError("no import")) is None


SKIPPING = """
import pytest

def test_runs():
    pass

def test_skips():
    pytest.skip("a reason")
"""


@pytest.mark.parametrize(("required", "status"), [("1", 1), ("0", 0)])
def test_a_run_that_requires_every_extra_fails_on_any_skip(
    tmp_path: Path, required: str, status: int
) -> None:
    (tmp_path / "test_one.py").write_text(SKIPPING, encoding="utf-8")
    env = {**os.environ, extras.REQUIRE: required, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "tests.conftest", "-p", "no:cacheprovider"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == status, proc.stdout + proc.stderr
    assert ("1 test(s) skipped: test_one.py::test_skips" in proc.stdout) == (required == "1")
