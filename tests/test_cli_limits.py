"""Limits of the command line, checked before anything runs (issue 8): one line, exit 2."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from asf import cli
from asf.experiments.parallel import available_cpus
from tests import extras


def _refused(
    argv: list[str], capsys: pytest.CaptureFixture[str], *words: str, started: bool = False
) -> str:
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse's own errors exit from inside the parser
        code = exc.code  # type: ignore[assignment]
    assert code == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    for w in words:
        assert w in lines[0], lines[0]
    if not started:
        assert captured.out == ""  # nothing started
    else:  # the command's first line at most: no run reported
        assert len(captured.out.splitlines()) <= 1
    return lines[0]


@pytest.mark.parametrize(
    ("option", "value", "words"),
    [
        ("--runs", str(10**12), ("--runs", "at most 1,000,000")),
        ("--trials", str(10**12), ("--trials", "at most 1,000,000")),
        ("--max-steps", str(10**12), ("--max-steps", "at most 1,000,000,000")),
        ("--greedy-cap", str(10**12), ("--greedy-cap", "at most")),
        ("--w", str(2**70), ("--w", "at most 9,223,372,036,854,775,807")),
        ("--seed", "9" * 5000, ("--seed", "expected an integer")),
    ],
)
def test_integers_beyond_their_range(
    option: str, value: str, words: tuple[str, ...], capsys: pytest.CaptureFixture[str]
) -> None:
    _refused(["run", "--world", "b", "--method", "asf", option, value], capsys, *words)


def test_region_w_beyond_the_machine_range(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "--world", "b", "--method", "region", "--region-w", str(2**63)]
    _refused(argv, capsys, "--region-w", "at most")


def test_a_plan_beyond_the_budget(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "--world", "b", "--method", "asf", "--runs", "1000000", "--trials", "1000"]
    line = _refused(argv, capsys, "--budget", "1,000,100,000,000")
    assert "lower --runs, --trials or --max-steps" in line
    # the budget is the user's to raise (checked, not run: --budget 1 refuses the smallest job)
    _refused(["run", "--world", "b", "--method", "asf", "--budget", "1"], capsys, "--budget 1")


@extras.needs("matplotlib")
def test_the_budget_counts_every_configuration(capsys: pytest.CaptureFixture[str]) -> None:
    # 9 configurations × 25 runs × (100 × 1000 + 100) = 22,522,500 joint steps, and the same
    # runs to 300 trials: 9 × 25 × (300 × 1000 + 100) = 67,522,500 more
    line = _refused(["reproduce", "--budget", "90044999"], capsys, "90,045,000")
    assert "more than --budget 90,044,999" in line
    line = _refused(["reproduce", "--horizon", "0", "--budget", "22522499"], capsys, "22,522,500")
    assert "more than --budget 22,522,499" in line


def test_more_workers_than_cpus(capsys: pytest.CaptureFixture[str]) -> None:
    cpus = available_cpus()
    argv = ["run", "--world", "b", "--method", "asf", "--workers", str(cpus + 1)]
    _refused(argv, capsys, f"--workers {cpus + 1}", f"at most {cpus}")


@pytest.mark.parametrize("kind", ["device", "fifo", "folder", "too large", "not utf-8"])
def test_layout_files_that_are_not_small_text_files(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if kind == "device":
        path = "/dev/zero"
        words: tuple[str, ...] = ("not a regular file",)
    elif kind == "fifo":
        path = str(tmp_path / "pipe")
        os.mkfifo(path)  # reading it would block for ever: it is refused before it is opened
        words = ("not a regular file",)
    elif kind == "folder":
        path, words = str(tmp_path), ("is a directory",)
    elif kind == "too large":
        big = tmp_path / "big.txt"
        big.write_text("\n".join(["." * 3000] * 3000))  # a 3000 × 3000 grid
        path, words = str(big), ("9,002,999 bytes", "more than allowed (4,194,304)")
    else:
        bad = tmp_path / "bad.txt"
        bad.write_bytes(b"0.a\n1.\xff")
        path, words = str(bad), ("not UTF-8",)
    _refused(["run", "--layout", path, "--method", "asf"], capsys, *words)


def test_a_layout_file_with_a_byte_order_mark_is_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bom.txt"
    path.write_bytes(b"\xef\xbb\xbf0.a\n1.b\n")
    out = tmp_path / "out"
    argv = ["run", "--layout", str(path), "--method", "single", "--runs", "1", "--trials", "2"]
    assert cli.main([*argv, "--workers", "1", "--out", str(out), "-q"]) == 0
    assert "\ufeff" not in (out / "results.json").read_text(encoding="utf-8")


def test_an_experiment_file_beyond_the_limits(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    exp = tmp_path / "exp.toml"
    exp.write_text('trials = 2000000\n[env]\nworld = "b"\n[methods.single]\n')
    _refused(["run", str(exp)], capsys, "trials must be an integer <= 1000000")
    exp.write_text('runs = 900000\n[env]\nworld = "b"\n[methods.single]\n')
    _refused(["run", str(exp)], capsys, "--budget")


def test_a_huge_radius_ends_at_once(tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = ["run", "--world", "b", "--method", "region", "--radius", str(10**9), "--runs", "1"]
    assert cli.main([*argv, "--trials", "2", "--workers", "1", "--out", str(out), "-q"]) == 0


def _run(out: Path, *extra: str) -> list[str]:
    return [
        "run",
        "--world",
        "a",
        "--method",
        "single",
        "--runs",
        "1",
        "--trials",
        "2",
        "--workers",
        "1",
        "--out",
        str(out),
        "-q",
        *extra,
    ]


def test_a_folder_with_results_needs_force_and_is_then_replaced_whole(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert cli.main(_run(out)) == 0
    (out / "mine.txt").write_text("notes")
    capsys.readouterr()
    _refused(_run(out), capsys, "already holds results", "--force")
    assert (out / "mine.txt").exists()
    assert cli.main(_run(out, "--force")) == 0
    assert sorted(p.name for p in out.iterdir()) == ["experiment.toml", "results.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no lock, no temporary left


def test_a_second_writer_of_one_folder_is_refused_naming_the_lock(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from asf.experiments import Output

    out = tmp_path / "out"
    with Output(out, command="another asf command"):
        line = _refused(_run(out, "--force"), capsys, ".out.lock", started=True)
        assert "another asf command" in line
        assert not out.exists()
    assert cli.main(_run(out)) == 0


def test_the_library_refuses_runs_and_trials_beyond_memory() -> None:
    from asf.experiments import RunSpec

    with pytest.raises(ValueError, match="runs must be an integer <= 1000000"):
        RunSpec(world="b", n_runs=10**8)
    with pytest.raises(ValueError, match="trials must be an integer <= 1000000"):
        RunSpec(world="b", n_trials=10**12)


def test_two_commands_on_one_out_one_runs_the_other_is_refused(tmp_path: Path) -> None:
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    lock = tmp_path / ".out.lock"
    long = [
        sys.executable,
        "-m",
        "asf.cli",
        "run",
        "--world",
        "passage-9x9",
        "--method",
        "full",
        "--runs",
        "50",
        "--trials",
        "300",
        "--workers",
        "1",
        "--out",
        str(out),
        "-q",
    ]
    first = subprocess.Popen(
        long, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + 30
        while not lock.exists():
            assert first.poll() is None, first.stderr.read() if first.stderr else ""
            assert time.monotonic() < deadline, "the first command never took the lock"
            time.sleep(0.05)
        second = subprocess.run(
            [*long, "--force"], stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60
        )
        assert second.returncode == 2
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and ".out.lock" in lines[0] and str(first.pid) in lines[0]
        assert first.poll() is None  # the first one goes on
    finally:
        first.terminate()
        first.wait(timeout=30)
    assert first.returncode == 143
    assert not lock.exists()


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["run", "x" * 300], ("is not an experiment file",)),
        (["compare", "y" * 300 + ".toml"], ("File name too long",)),
        (["run", "--world", "b", "--method", ""], ("unknown method ''",)),
    ],
)
def test_inputs_the_fuzz_suite_found(
    argv: list[str], words: tuple[str, ...], capsys: pytest.CaptureFixture[str]
) -> None:
    _refused(argv, capsys, *words)


def test_numpy_integers_are_detector_windows() -> None:
    import numpy as np

    from asf.detectors import DeltaQDetector, PerStateDeltaQDetector

    det = DeltaQDetector(w=np.int64(64), sigma=np.uint8(4))
    assert (det.w, det.sigma) == (64, 4) and type(det.sigma) is int
    assert PerStateDeltaQDetector(w=np.int16(32), sigma=np.int8(4)).sigma == 4
    with pytest.raises(TypeError, match="sigma must be an integer"):
        DeltaQDetector(sigma=True)
