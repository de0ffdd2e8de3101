"""``asf.experiments.output``: an output folder that is either old or new, never a mix."""

from __future__ import annotations

import errno
import itertools
import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from asf.experiments import output
from asf.experiments.output import Output, OutputError, OutputLockedError, check_out

HOLDER = """
import sys
from asf.experiments.output import Output
with Output(sys.argv[1], force=True, command="holder") as o:
    (o.tmp / "new.txt").write_text("new")
    print("ready", flush=True)
    sys.stdin.read()
"""


def _fill(folder: Path, prefix: str, n: int = 3) -> set[str]:
    folder.mkdir(parents=True, exist_ok=True)
    names = {f"{prefix}-{i}.txt" for i in range(n)}
    for name in names:
        (folder / name).write_text(prefix)
    (folder / f"{prefix}-sub").mkdir()
    (folder / f"{prefix}-sub" / "deep.txt").write_text(prefix)
    return names | {f"{prefix}-sub"}


def _listing(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


def _siblings(out: Path) -> set[str]:
    """Everything asf leaves beside ``out`` (temporary, old and lock files)."""
    return {p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")}


def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


@pytest.fixture
def old_out(tmp_path: Path) -> tuple[Path, set[str]]:
    out = tmp_path / "out"
    return out, _fill(out, "old")


@pytest.fixture
def no_exchange(monkeypatch: pytest.MonkeyPatch) -> None:
    def unsupported(a: Path, b: Path) -> None:
        raise OSError(errno.EINVAL, "Invalid argument")

    monkeypatch.setattr(output, "_exchange", unsupported)


# -- commit -------------------------------------------------------------------------------------


def test_a_new_folder_appears_only_at_commit(tmp_path: Path) -> None:
    out = tmp_path / "new" / "out"  # the parent is created too
    with Output(out) as o:
        assert o.tmp.parent == out.parent and o.tmp.name.startswith(f".out.tmp-{os.getpid()}-")
        assert o.lock == out.parent / ".out.lock" and o.lock.exists()
        new = _fill(o.tmp, "new")
        assert not out.exists()
        assert o.commit() == out
        assert o.committed
    assert _listing(out) == new
    assert (out / "new-sub" / "deep.txt").read_text() == "new"
    assert _siblings(out) == set()


def test_an_existing_folder_is_replaced_wholly(old_out: tuple[Path, set[str]]) -> None:
    out, _old = old_out
    exchanged: list[tuple[Path, Path]] = []
    real = output._exchange

    def spy(a: Path, b: Path) -> None:
        real(a, b)
        exchanged.append((a, b))

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(output, "_exchange", spy)
        with Output(out, force=True) as o:
            new = _fill(o.tmp, "new")
            o.commit()
    assert len(exchanged) == 1 and exchanged[0][1] == out.resolve()
    assert _listing(out) == new  # the old files are gone, not merged
    assert _siblings(out) == set()


def test_the_fallback_replaces_wholly_too(
    old_out: tuple[Path, set[str]], no_exchange: None
) -> None:
    out, _old = old_out
    with Output(out, force=True) as o:
        new = _fill(o.tmp, "new")
        o.commit()
        assert o.committed
    assert _listing(out) == new
    assert _siblings(out) == set()


def test_exchange_swaps_two_folders(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    _fill(a, "a")
    _fill(b, "b")
    try:
        output._exchange(a, b)
    except OSError as e:  # pragma: no cover - depends on the kernel and filesystem
        if e.errno in output._NO_EXCHANGE:
            pytest.skip("RENAME_EXCHANGE is not supported here")
        raise
    assert (a / "b-0.txt").exists() and (b / "a-0.txt").exists()


def test_without_force_existing_results_are_refused_up_front(
    old_out: tuple[Path, set[str]],
) -> None:
    out, old = old_out
    with pytest.raises(OutputError, match=r"already holds results; pass --force") as err:
        with Output(out):
            pytest.fail("entered")  # pragma: no cover
    assert str(out) in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(OutputError, match="already holds results"):
        check_out(out)
    assert _listing(out) == old and _siblings(out) == set()


def test_an_empty_existing_folder_is_used_without_force(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    with Output(out) as o:
        (o.tmp / "r.json").write_text("{}")
        o.commit()
    assert _listing(out) == {"r.json"}


def test_a_symbolic_link_to_a_folder_is_followed(tmp_path: Path) -> None:
    real = tmp_path / "data" / "results"
    _fill(real, "old")
    link = tmp_path / "results"
    link.symlink_to(real)
    with Output(link, force=True) as o:
        assert o.path == real.resolve()
        (o.tmp / "new.txt").write_text("new")
        o.commit()
    assert link.is_symlink() and _listing(link) == {"new.txt"} and _listing(real) == {"new.txt"}


def test_commit_once_and_only_inside(tmp_path: Path) -> None:
    o = Output(tmp_path / "out")
    with pytest.raises(RuntimeError):
        o.commit()
    with o:
        o.commit()
        with pytest.raises(RuntimeError):
            o.commit()
    with pytest.raises(RuntimeError):
        o.commit()
    with pytest.raises(RuntimeError):
        o.tmp  # noqa: B018


# -- interruptions ------------------------------------------------------------------------------


@pytest.mark.parametrize("when", ["before", "after"])
def test_an_interrupted_exchange_leaves_old_or_new(
    old_out: tuple[Path, set[str]], monkeypatch: pytest.MonkeyPatch, when: str
) -> None:
    out, old = old_out
    real = output._exchange

    def interrupted(a: Path, b: Path) -> None:
        if when == "after":
            real(a, b)
        raise KeyboardInterrupt

    monkeypatch.setattr(output, "_exchange", interrupted)
    with pytest.raises(KeyboardInterrupt):
        with Output(out, force=True) as o:
            new = _fill(o.tmp, "new")
            o.commit()
    assert o.committed == (when == "after")
    assert _listing(out) == (new if when == "after" else old)
    assert _siblings(out) == set()  # no temporary folder, no lock


@pytest.mark.parametrize("interrupt_at", [1, 2, 3])
def test_an_interrupted_fallback_leaves_old_or_new(
    old_out: tuple[Path, set[str]],
    monkeypatch: pytest.MonkeyPatch,
    no_exchange: None,
    interrupt_at: int,
) -> None:
    """Interrupt before the first rename, between the two (out is missing), after the second."""
    out, old = old_out
    calls: list[int] = []

    def rename(a: Path, b: Path) -> None:
        calls.append(1)
        if len(calls) == interrupt_at:
            raise KeyboardInterrupt
        os.rename(a, b)

    def rename_then_interrupt(a: Path, b: Path) -> None:
        os.rename(a, b)
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(output, "_rename", rename if interrupt_at < 3 else rename_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        with Output(out, force=True) as o:
            new = _fill(o.tmp, "new")
            o.commit()
    assert _listing(out) == (new if interrupt_at == 3 else old)
    assert o.committed == (interrupt_at == 3)
    assert _siblings(out) == set()


def test_a_reader_never_sees_a_mix(tmp_path: Path) -> None:
    out = tmp_path / "out"
    _fill(out, "gen0")
    stop = threading.Event()
    seen: list[set[str]] = []
    missing = [0]

    def reader() -> None:
        while not stop.is_set():
            try:
                seen.append({n.split("-")[0] for n in os.listdir(out)})
            except FileNotFoundError:
                missing[0] += 1

    thread = threading.Thread(target=reader)
    thread.start()
    try:
        for gen in range(1, 40):
            with Output(out, force=True) as o:
                _fill(o.tmp, f"gen{gen}", n=5)
                o.commit()
    finally:
        stop.set()
        thread.join()
    assert seen and all(len(generations) <= 1 for generations in seen)
    assert missing[0] == 0  # with RENAME_EXCHANGE out never disappears
    assert _listing(out) == {f"gen39-{i}.txt" for i in range(5)} | {"gen39-sub"}


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt(), SystemExit(3)])
def test_leaving_without_commit_removes_tmp_and_lock_and_keeps_out(
    old_out: tuple[Path, set[str]], exc: BaseException
) -> None:
    out, old = old_out
    with pytest.raises(type(exc)):
        with Output(out, force=True) as o:
            _fill(o.tmp, "new")
            raise exc
    assert _listing(out) == old and (out / "old-sub" / "deep.txt").read_text() == "old"
    assert _siblings(out) == set()
    other = out.with_name("other")
    with Output(other):
        pass  # leaving normally without commit
    assert not other.exists() and _siblings(other) == set()


# -- the lock -----------------------------------------------------------------------------------


def test_a_second_writer_in_the_same_process_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with Output(out, command="asf compare --out out") as first:
        holder = json.loads(first.lock.read_text())
        assert holder["pid"] == os.getpid() and holder["command"] == "asf compare --out out"
        assert set(holder) == {"pid", "host", "started", "command"}
        for force in (False, True):  # force never takes a live lock
            with pytest.raises(OutputLockedError) as err:
                with Output(out, force=force):
                    pytest.fail("entered")  # pragma: no cover
            message = str(err.value)
            assert str(first.lock) in message and f"pid {os.getpid()}" in message
            assert "asf compare --out out" in message and holder["started"] in message
            assert "another --out" in message and "\n" not in message
            assert err.value.lock == first.lock and err.value.holder == holder
        assert first.lock.exists()  # the refused one did not remove it
        (first.tmp / "x").write_text("x")
        first.commit()
    assert _listing(out) == {"x"} and _siblings(out) == set()


@pytest.fixture
def holder_process(tmp_path: Path) -> Iterator[tuple[subprocess.Popen[str], Path]]:
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(out)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "ready\n"
        yield proc, out
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def test_a_writer_in_another_process_is_refused(
    holder_process: tuple[subprocess.Popen[str], Path],
) -> None:
    proc, out = holder_process
    with pytest.raises(OutputLockedError, match=rf"pid {proc.pid} .*running 'holder'") as err:
        with Output(out):
            pytest.fail("entered")  # pragma: no cover
    assert str(out.parent / ".out.lock") in str(err.value)
    assert any(n.startswith(f".out.tmp-{proc.pid}-") for n in _siblings(out))  # kept: alive
    assert proc.stdin is not None
    proc.stdin.close()  # the holder leaves its with block (without commit) and ends
    assert proc.wait(timeout=30) == 0
    assert _siblings(out) == set()
    with Output(out) as o:  # free again
        o.commit()


def test_a_killed_holder_leaves_a_stale_lock_that_is_taken_over(
    holder_process: tuple[subprocess.Popen[str], Path], caplog: pytest.LogCaptureFixture
) -> None:
    proc, out = holder_process
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert ".out.lock" in _siblings(out)
    assert any(n.startswith(f".out.tmp-{proc.pid}-") for n in _siblings(out))
    with caplog.at_level(logging.INFO, logger="asf"):
        with Output(out) as o:
            assert json.loads(o.lock.read_text())["pid"] == os.getpid()
            assert _siblings(out) == {".out.lock", o.tmp.name}  # the dead one's tmp is gone
            o.commit()
    assert "took over the stale lock file" in caplog.text and f"pid {proc.pid}" in caplog.text
    assert _siblings(out) == set()


@pytest.mark.parametrize("content", ["json", "", "garbage"])
def test_a_lock_file_nobody_holds_is_stale(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, content: str
) -> None:
    out = tmp_path / "out"
    lock = tmp_path / ".out.lock"
    pid = _dead_pid()
    text = {
        "json": json.dumps({"pid": pid, "host": "h", "started": "s", "command": "c"}),
        "": "",
        "garbage": "\x00{[",
    }[content]
    lock.write_text(text)
    with caplog.at_level(logging.WARNING, logger="asf"), Output(out) as o:
        assert json.loads(lock.read_text())["pid"] == os.getpid()
        o.commit()
    assert "took over the stale lock file" in caplog.text
    assert not lock.exists()


def test_a_lock_that_is_not_a_file_is_a_clear_error(tmp_path: Path) -> None:
    (tmp_path / ".out.lock").mkdir()
    with pytest.raises(OutputError, match=r"lock file .*\.out\.lock cannot be opened"):
        with Output(tmp_path / "out"):
            pytest.fail("entered")  # pragma: no cover


# -- stale siblings -----------------------------------------------------------------------------


def test_stale_siblings_of_dead_processes_are_cleaned_and_only_those(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    out = tmp_path / "out"
    dead, alive = _dead_pid(), os.getpid()
    removed = [f".out.tmp-{dead}-0123abcd", f".out.old-{dead}-89abcdef"]
    kept = [
        f".out.tmp-{alive}-0123abcd",  # a live process
        f".out.tmp-{dead}-0123abc",  # not the exact pattern
        f".out.tmp-{dead}-0123abcdX",
        f".out.tmp-{dead}-0123ABCD",
        f".outx.tmp-{dead}-0123abcd",  # another output's
        f".other.tmp-{dead}-0123abcd",
        ".out.k3j4h5g6",  # the old tempfile.mkdtemp names: nothing proves them dead
        f"out.tmp-{dead}-0123abcd",
    ]
    for name in removed + kept:
        _fill(tmp_path / name, "x")
    (tmp_path / f".out.tmp-{dead}-fedcba98").write_text("a file, not a folder")
    kept.append(f".out.tmp-{dead}-fedcba98")
    _fill(out, "old")
    with caplog.at_level(logging.INFO, logger="asf"), Output(out, force=True) as o:
        left = {p.name for p in tmp_path.iterdir()}
        assert left == {*kept, "out", ".out.lock", o.tmp.name}
    assert all(name in caplog.text for name in removed)
    assert _listing(out) == _fill(tmp_path / "check", "old")


def test_an_out_lost_in_the_fallback_window_is_restored(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """SIGKILL between the fallback's two renames: out is missing, the old folder aside."""
    out = tmp_path / "out"
    old = _fill(tmp_path / f".out.old-{_dead_pid()}-0123abcd", "old")
    with caplog.at_level(logging.WARNING, logger="asf"), Output(out, force=True):
        assert _listing(out) == old
    assert "restored" in caplog.text
    assert _siblings(out) == set()


# -- paths that cannot be output folders --------------------------------------------------------


def _bad(tmp_path: Path, case: str) -> tuple[Path | str, str]:
    if case == "file":
        (tmp_path / "f").write_text("x")
        return tmp_path / "f", "exists and is not a folder"
    if case == "under a file":
        (tmp_path / "f").write_text("x")
        return tmp_path / "f" / "out", "is not a folder"
    if case == "dangling link":
        (tmp_path / "l").symlink_to(tmp_path / "nowhere")
        return tmp_path / "l", "symbolic link to .*nowhere, which does not exist"
    if case == "link loop":
        (tmp_path / "l").symlink_to(tmp_path / "l")
        return tmp_path / "l", "symbolic link that cannot be followed"
    if case == "proc":
        return Path("/proc/self/out"), "pseudo-filesystem"
    if case == "sys":
        return Path("/sys/out"), "pseudo-filesystem"
    if case == "component over 255":
        return tmp_path / ("a" * 256) / "out", "is 256 bytes; at most 255"
    if case == "name over 255":
        return tmp_path / ("é" * 128), "is 256 bytes; at most 255"
    if case == "name without room for the suffix":
        return tmp_path / ("a" * 240), f"is 240 bytes; at most {output.MAX_NAME_BYTES}"
    if case == "root":
        return Path("/"), "the root folder"
    if case == "empty":
        return "", "not a usable path"
    raise AssertionError(case)


BAD = [
    "file",
    "under a file",
    "dangling link",
    "link loop",
    "proc",
    "sys",
    "component over 255",
    "name over 255",
    "name without room for the suffix",
    "root",
    "empty",
]


@pytest.mark.parametrize("case", BAD)
def test_a_path_that_cannot_be_an_output_folder_is_one_clear_line(
    tmp_path: Path, case: str
) -> None:
    out, problem = _bad(tmp_path, case)
    before = {p.name for p in tmp_path.iterdir()}
    for check in (lambda: check_out(out, force=True), lambda: Output(out, force=True).__enter__()):
        with pytest.raises(OutputError, match=problem) as err:
            check()
        message = str(err.value)
        assert "\n" not in message and message.startswith("--out ")
        assert str(out)[:60] in message
        assert isinstance(err.value, ValueError)
    assert {p.name for p in tmp_path.iterdir()} == before  # nothing created, nothing locked


def test_a_parent_that_cannot_be_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        if os.geteuid() == 0:  # root writes anyway: pretend access(2) says no (a read-only mount)
            real = os.access
            monkeypatch.setattr(
                os, "access", lambda p, mode, **kw: Path(p) != parent and real(p, mode, **kw)
            )
        for out in (parent / "out", parent / "missing" / "out"):
            with pytest.raises(OutputError, match=f"the folder {parent} is not writable") as err:
                with Output(out):
                    pytest.fail("entered")  # pragma: no cover
            assert str(out) in str(err.value) and "\n" not in str(err.value)
        assert list(parent.iterdir()) == []
    finally:
        parent.chmod(0o755)


def test_a_temporary_folder_that_cannot_be_made_is_a_clear_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = os.mkdir

    def mkdir(path: str | os.PathLike[str], mode: int = 0o777, **kw: object) -> None:
        if ".tmp-" in os.fspath(path):
            raise OSError(errno.EROFS, "Read-only file system")
        real(path, mode)

    monkeypatch.setattr(os, "mkdir", mkdir)
    out = tmp_path / "out"
    with pytest.raises(OutputError, match=r"cannot create the temporary folder .*Read-only"):
        with Output(out):
            pytest.fail("entered")  # pragma: no cover
    assert _siblings(out) == set()  # the lock was released


RACER = """
import sys, time
from asf.experiments.output import Output, OutputLockedError
go = float(sys.argv[2])
while time.time() < go:
    time.sleep(0.001)
try:
    with Output(sys.argv[1], force=True) as o:
        start = time.time()
        (o.tmp / "x").write_text("x")
        time.sleep(0.3)
        o.commit()
        print("ok", start, time.time())
except OutputLockedError as e:
    print("locked", e)
"""


@pytest.mark.parametrize("stale_lock", [False, True])
def test_racing_writers_never_overlap(tmp_path: Path, stale_lock: bool) -> None:
    """Processes started together on one out: one at a time writes, the others are refused."""
    out = tmp_path / "out"
    if stale_lock:  # they also race to take over a stale lock
        (tmp_path / ".out.lock").write_text(json.dumps({"pid": _dead_pid()}))
    go = str(time.time() + 0.6)
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", RACER, str(out), go], stdout=subprocess.PIPE, text=True
        )
        for _ in range(4)
    ]
    lines = [p.communicate(timeout=60)[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    spans = sorted(
        (float(a), float(b)) for kind, a, b in (line.split() for line in lines if line[:2] == "ok")
    )
    refused = [line for line in lines if line.startswith("locked")]
    assert spans and len(spans) + len(refused) == len(procs)
    assert all(end <= start for (_, end), (start, _) in itertools.pairwise(spans))
    assert all(".out.lock" in line for line in refused)
    assert _listing(out) == {"x"} and _siblings(out) == set()
