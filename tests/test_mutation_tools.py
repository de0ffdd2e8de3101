"""The mutation-testing scripts of ``tests/mutation`` refuse what would fake a measurement.

``python -m tests.mutation.check`` re-runs surviving mutants against the kill tests. A run in
which pytest never ran a test (a usage error, or no test collected) must not count as a kill,
and a command line whose mutant names were swallowed by ``--tests`` must not silently fall back
to checking every survivor.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.mutation import check, run


@pytest.mark.parametrize(
    ("rc", "word"),
    [
        (0, "survived"),
        (1, "killed"),
        (2, "killed"),
        (3, "killed"),
        (None, "killed"),
        (4, "error"),
        (5, "error"),
    ],
)
def test_only_a_run_of_the_tests_gives_a_verdict(rc: int | None, word: str) -> None:
    # 1: a test failed; 2/3: collection broken or pytest crashed under the mutant (mutmut counts
    # both as kills); None: timed out. 4 (usage error) and 5 (no test collected) ran nothing.
    assert check.verdict(rc) == word


def workdir_with(tmp_path: Path, codes: dict[str, int | None]) -> Path:
    meta = tmp_path / "mutants" / "asf" / "m.py.meta"
    meta.parent.mkdir(parents=True)
    meta.write_text(json.dumps({"exit_code_by_key": codes}), "utf-8")
    return tmp_path


def test_mutant_names_after_tests_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    wd = workdir_with(tmp_path, {"asf.m.x_f__mutmut_1": 0})
    with pytest.raises(SystemExit) as exc:
        check.main(["--workdir", str(wd), "--tests", "tests/test_qtable.py", "asf.m.x_f__mutmut_1"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "no such test file: asf.m.x_f__mutmut_1" in err and "before --tests" in err


def test_a_name_that_matches_no_mutant_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    wd = workdir_with(tmp_path, {"asf.m.x_f__mutmut_1": 0})
    with pytest.raises(SystemExit) as exc:
        check.main(["--workdir", str(wd), "asf.m.x_g*", "--tests", "tests/test_qtable.py"])
    assert exc.value.code == 2
    assert "no mutant in" in capsys.readouterr().err


def test_counts_sort_exit_codes_into_columns() -> None:
    codes = {
        "a.b.x_f__mutmut_1": 1,
        "a.b.x_f__mutmut_2": 0,
        "a.b.x_f__mutmut_3": None,
        "a.b.x_f__mutmut_4": 33,
        "a.b.x_f__mutmut_5": 36,
        "a.c.x_g__mutmut_1": 3,
    }
    table = run.counts(codes)
    assert dict(table["a.b"]) == {
        "generated": 5,
        "killed": 1,
        "survived": 1,
        "not run": 1,
        "no tests": 1,
        "timeout": 1,
    }
    assert dict(table["a.c"]) == {"generated": 1, "killed": 1}


def test_recheck_forgets_survivors_and_no_test_verdicts_only(tmp_path: Path) -> None:
    codes = {"a.b.x_f__mutmut_1": 1, "a.b.x_f__mutmut_2": 0, "a.b.x_f__mutmut_3": 33,
             "a.b.x_f__mutmut_4": 36, "a.b.x_f__mutmut_5": None}  # fmt: skip
    wd = workdir_with(tmp_path, codes)
    assert run.forget_survivors(wd) == 2
    assert run.results(wd) == {**codes, "a.b.x_f__mutmut_2": None, "a.b.x_f__mutmut_3": None}
