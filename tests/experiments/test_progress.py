"""The progress line of long commands: what it shows, when it redraws, and when it stays silent."""

from __future__ import annotations

import io
import math
import os
import re
import shutil
import sys

import pytest
from hypothesis import given
from hypothesis import strategies as st

from asf.experiments.progress import BAR_WIDTH, Progress, format_duration


class TTY(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


class BrokenPipe(TTY):
    def write(self, s: str) -> int:
        raise BrokenPipeError("the reader went away")


class Clock:
    """A clock that only moves when told to."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def terminal(monkeypatch: pytest.MonkeyPatch, columns: int) -> None:
    monkeypatch.setattr(
        shutil, "get_terminal_size", lambda *a, **k: os.terminal_size((columns, 24))
    )


@pytest.fixture
def wide(monkeypatch: pytest.MonkeyPatch) -> None:
    # Whatever terminal the tests run in, the lines are not cut.
    terminal(monkeypatch, 300)


def frames(out: str) -> list[str]:
    """The successive drawings of the line: what follows each ``\\r``."""
    assert out == "" or out.startswith("\r"), repr(out)
    return out.split("\r")[1:]


def counts(out: str) -> list[tuple[int, int]]:
    return [(int(a), int(b)) for a, b in re.findall(r"(\d+)/(\d+) runs", out)]


def make(total: int = 25, **kw: object) -> tuple[Progress, TTY, Clock]:
    out, clock = TTY(), Clock()
    kwargs: dict[str, object] = {"desc": "world a", "stream": out, "clock": clock}
    kwargs.update(kw)
    return Progress(total, **kwargs), out, clock  # type: ignore[arg-type]


# -- format_duration -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("seconds", "text"),
    [
        (0, "0.0 s"),
        (0.4, "0.4 s"),
        (12.34, "12.3 s"),
        (59.94, "59.9 s"),
        (59.96, "1 min 0 s"),  # not "60.0 s"
        (60, "1 min 0 s"),
        (75, "1 min 15 s"),
        (75.9, "1 min 15 s"),
        (3599.9, "59 min 59 s"),
        (3600, "1 h 0 min"),
        (3700, "1 h 1 min"),
        (90000, "25 h 0 min"),
    ],
)
def test_format_duration(seconds: float, text: str) -> None:
    assert format_duration(seconds) == text


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf])
def test_format_duration_refuses_impossible_durations(bad: float) -> None:
    with pytest.raises(ValueError, match=r"seconds must be a finite number >= 0"):
        format_duration(bad)


@pytest.mark.parametrize("bad", [True, "3", None])
def test_format_duration_refuses_non_numbers(bad: object) -> None:
    with pytest.raises(TypeError, match=r"seconds must be a real number"):
        format_duration(bad)  # type: ignore[arg-type]


# -- the line ------------------------------------------------------------------------------------


@pytest.mark.usefixtures("wide")
def test_line_shows_bar_count_elapsed_and_time_left() -> None:
    p, out, clock = make(25)
    clock.t = 6.0
    p.update(12)
    # 12 runs in 6 s: 0.5 s per run, 13 to go.
    filled = math.floor(12 / 25 * BAR_WIDTH)
    bar = "#" * filled + "." * (BAR_WIDTH - filled)
    assert filled == 9
    assert frames(out.getvalue()) == [f"world a [{bar}] 12/25 runs  6.0 s elapsed, ~6.5 s left"]


@pytest.mark.usefixtures("wide")
def test_time_left_in_minutes() -> None:
    p, out, clock = make(10)
    clock.t = 120.0
    p.update()
    assert frames(out.getvalue())[-1].endswith("1/10 runs  2 min 0 s elapsed, ~18 min 0 s left")


@pytest.mark.usefixtures("wide")
def test_no_time_left_before_a_run_finished_nor_after_all_did() -> None:
    p, out, clock = make(4, min_interval=0.0)
    clock.t = 3.0
    p.update(0)
    p.update(4)
    first, last = frames(out.getvalue())
    assert first == f"world a [{'.' * BAR_WIDTH}] 0/4 runs  3.0 s elapsed"
    assert last == f"world a [{'#' * BAR_WIDTH}] 4/4 runs  3.0 s elapsed"


@pytest.mark.usefixtures("wide")
def test_without_desc_the_line_starts_with_the_bar() -> None:
    p, out, _ = make(2, desc="")
    p.update()
    p.close()
    first, final = frames(out.getvalue())
    assert first.startswith("[" + "#" * (BAR_WIDTH // 2) + ".")
    assert final.rstrip() == "1/2 runs, 0.0 s"


@pytest.mark.usefixtures("wide")
def test_refresh_draws_at_once() -> None:
    p, out, _ = make(3)
    p.refresh()
    assert counts(out.getvalue()) == [(0, 3)]


# -- throttling ----------------------------------------------------------------------------------


@pytest.mark.usefixtures("wide")
def test_updates_within_min_interval_are_counted_but_drawn_once() -> None:
    p, out, clock = make(100, min_interval=0.1)
    p.update()  # the first update is always drawn
    for i in range(50):
        clock.t = 0.001 * (i + 1)  # all within 0.1 s of the first drawing
        p.update()
    assert p.n == 51
    assert counts(out.getvalue()) == [(1, 100)]
    clock.t = 0.15
    p.update()
    assert counts(out.getvalue()) == [(1, 100), (52, 100)]
    clock.t = 0.2  # 0.05 s after the last drawing
    p.update()
    assert counts(out.getvalue()) == [(1, 100), (52, 100)]


@pytest.mark.usefixtures("wide")
def test_the_final_state_is_drawn_even_within_min_interval() -> None:
    p, out, clock = make(3, min_interval=10.0)
    p.update()
    clock.t = 0.01
    p.update()
    clock.t = 0.02
    p.update()
    assert counts(out.getvalue()) == [(1, 3), (3, 3)]


# -- closing -------------------------------------------------------------------------------------


@pytest.mark.usefixtures("wide")
def test_close_replaces_the_bar_by_the_totals_once() -> None:
    p, out, clock = make(25)
    clock.t = 5.0
    p.update(24)
    clock.t = 12.3
    p.update()
    p.close()
    text = out.getvalue()
    assert text.endswith("\n") and text.count("\n") == 1
    *bars, final = frames(text)
    assert final.rstrip() == "world a: 25/25 runs, 12.3 s"
    assert len(final) - 1 >= len(bars[-1].rstrip())  # the longer bar is wiped, not left behind
    assert p.closed
    p.close()
    p.update()  # counted, not drawn, after closing
    assert out.getvalue() == text
    assert p.n == 26


@pytest.mark.usefixtures("wide")
def test_context_manager_closes() -> None:
    out, clock = TTY(), Clock()
    with Progress(2, desc="c", stream=out, clock=clock) as p:
        assert isinstance(p, Progress)
        p.update(2)
        clock.t = 1.5
    assert p.closed
    assert frames(out.getvalue())[-1].rstrip() == "c: 2/2 runs, 1.5 s"


@pytest.mark.usefixtures("wide")
def test_an_exception_ends_the_line_without_claiming_completion() -> None:
    out, clock = TTY(), Clock()
    with pytest.raises(RuntimeError, match="boom"):
        with Progress(5, desc="w", stream=out, clock=clock, min_interval=10.0) as p:
            p.update()
            clock.t = 1.0
            p.update(2)  # throttled: not drawn
            raise RuntimeError("boom")
    text = out.getvalue()
    assert text.endswith("\n") and text.count("\n") == 1
    assert "5/5" not in text
    assert "w:" not in text  # no final "w: n/total runs, ..." line
    assert counts(text)[-1] == (3, 5)  # the line shows the runs actually done
    assert p.closed and p.n == 3
    p.close()
    assert out.getvalue() == text


def test_an_exception_before_any_drawing_writes_nothing() -> None:
    out = TTY()
    with pytest.raises(KeyboardInterrupt):
        with Progress(5, stream=out):
            raise KeyboardInterrupt
    assert out.getvalue() == ""


@pytest.mark.usefixtures("wide")
def test_count_beyond_total_is_clamped_in_the_line_only() -> None:
    p, out, _ = make(25)
    p.update(30)
    p.close()
    assert p.n == 30
    assert counts(out.getvalue()) == [(25, 25), (25, 25)]
    assert f"[{'#' * BAR_WIDTH}]" in out.getvalue()


@pytest.mark.usefixtures("wide")
def test_zero_total() -> None:
    p, out, _ = make(0)
    p.close()
    assert out.getvalue() == "\rworld a: 0/0 runs, 0.0 s\n"


# -- when it is silent ---------------------------------------------------------------------------


def test_disabled_writes_nothing_but_counts() -> None:
    out, clock = TTY(), Clock()
    p = Progress(10, desc="q", stream=out, enabled=False, clock=clock)
    p.refresh()
    for _ in range(12):
        clock.t += 1.0
        p.update()
    p.close()
    assert out.getvalue() == ""
    assert (p.n, p.total, p.enabled) == (12, 10, False)
    with pytest.raises(ValueError):
        with Progress(3, stream=out, enabled=False) as q:
            q.update(2)
            raise ValueError
    assert out.getvalue() == ""
    assert q.n == 2


def test_not_a_terminal_writes_nothing_by_default() -> None:
    out, clock = io.StringIO(), Clock()
    with Progress(3, stream=out, clock=clock) as p:
        p.update(3)
    assert out.getvalue() == ""
    assert p.n == 3 and not p.enabled


def test_a_terminal_is_written_to_by_default() -> None:
    out = TTY()
    with Progress(3, stream=out) as p:
        p.update(3)
    assert p.enabled
    assert counts(out.getvalue())[-1] == (3, 3)


def test_enabled_true_writes_to_a_non_terminal() -> None:
    out = io.StringIO()
    with Progress(1, stream=out, enabled=True) as p:
        p.update()
    assert counts(out.getvalue())[-1] == (1, 1)


def test_default_stream_is_stderr(monkeypatch: pytest.MonkeyPatch) -> None:
    err = TTY()
    monkeypatch.setattr(sys, "stderr", err)
    with Progress(2, desc="e") as p:
        p.update(2)
    assert counts(err.getvalue())[-1] == (2, 2)


def test_a_failing_stream_disables_the_display_instead_of_raising() -> None:
    p = Progress(3, stream=BrokenPipe())
    before = p.enabled
    p.update()
    assert (before, p.enabled) == (True, False)
    p.update(2)
    p.close()
    assert p.n == 3


# -- terminal width ------------------------------------------------------------------------------


def test_line_is_cut_to_the_terminal_width(monkeypatch: pytest.MonkeyPatch) -> None:
    terminal(monkeypatch, 30)
    p, out, clock = make(25, desc="a rather long description", min_interval=0.0)
    for i in range(25):
        clock.t = 10.0 * (i + 1)
        p.update()
    p.close()
    text = out.getvalue()
    assert text.endswith("\n") and text.count("\n") == 1
    drawn = frames(text[:-1])
    assert len(drawn) == 26
    assert all(len(f) <= 29 for f in drawn)  # one column spare: never wraps
    full = (
        f"a rather long description [{'.' * BAR_WIDTH}] 1/25 runs  10.0 s elapsed, ~4 min 0 s left"
    )
    assert drawn[0] == full[:29]


def test_cut_line_still_shows_the_count_on_a_normal_terminal(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    terminal(monkeypatch, 60)
    p, out, clock = make(25)
    clock.t = 6.0
    p.update(12)
    (line,) = frames(out.getvalue())
    assert len(line) == 59
    assert line.startswith("world a [") and "12/25 runs" in line


# -- bad arguments -------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [-1, -25])
def test_negative_total_is_refused(bad: int) -> None:
    with pytest.raises(ValueError, match=rf"total must be an integer >= 0, got {bad}"):
        Progress(bad)


@pytest.mark.parametrize("bad", [True, False, 2.5, 3.0, "3", None])
def test_non_integer_total_is_refused(bad: object) -> None:
    with pytest.raises(TypeError, match=r"total must be an integer >= 0, got .*\(\w+\)"):
        Progress(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize(("bad", "error"), [(-1, ValueError), (1.5, TypeError), (True, TypeError)])
def test_bad_update_is_refused_and_not_counted(bad: object, error: type[Exception]) -> None:
    p = Progress(3, enabled=False)
    with pytest.raises(error, match=r"n must be an integer >= 0"):
        p.update(bad)  # type: ignore[arg-type]
    assert p.n == 0


@pytest.mark.parametrize(
    ("bad", "error"), [(-0.1, ValueError), (math.nan, ValueError), ("1", TypeError)]
)
def test_bad_min_interval_is_refused(bad: object, error: type[Exception]) -> None:
    with pytest.raises(error, match=r"min_interval must be a number of seconds >= 0"):
        Progress(3, min_interval=bad)  # type: ignore[arg-type]


# -- property ------------------------------------------------------------------------------------


@given(
    total=st.integers(0, 30),
    steps=st.lists(st.tuples(st.integers(0, 8), st.floats(0.0, 0.3)), max_size=30),
    min_interval=st.sampled_from([0.0, 0.1, 1.0]),
    columns=st.integers(20, 120),
)
def test_shown_count_never_exceeds_total_and_ends_at_the_sum(
    total: int, steps: list[tuple[int, float]], min_interval: float, columns: int
) -> None:
    with pytest.MonkeyPatch.context() as mp:
        terminal(mp, columns)
        out, clock = TTY(), Clock()
        with Progress(total, stream=out, clock=clock, min_interval=min_interval) as p:
            for k, dt in steps:
                clock.t += dt
                p.update(k)
    expected = sum(k for k, _ in steps)
    assert p.n == expected
    text = out.getvalue()
    drawn = frames(text[:-1])
    assert text.endswith("\n") and all(len(f) < columns for f in drawn)
    # Lines cut short may lose their count; every count shown is within the total, in order.
    shown = [c for c, t in counts(text)]
    assert all(c <= total for c in shown)
    assert shown == sorted(shown)
    assert drawn[-1].rstrip() == f"{min(expected, total)}/{total} runs, {format_duration(clock.t)}"
