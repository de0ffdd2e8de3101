"""A one-line progress display for long commands (``asf run``, ``asf compare``, ``asf reproduce``).

Standard library only: the core of asf depends on numpy and attrs, and a progress bar is not
worth a third dependency. :class:`Progress` counts finished runs and redraws one line, in place
(with ``\\r``), on a terminal::

    world a [########............] 10/25 runs  7.1 s elapsed, ~10.7 s left

and replaces it, when closed, with a final line of totals::

    world a: 25/25 runs, 17.8 s

Nothing at all is written when the stream is not a terminal (a file, a pipe, a CI log), unless
asked for with ``enabled=True``; ``enabled=False`` (the command line's ``--quiet``) silences it
whatever the stream. A disabled display still counts, so callers can read :attr:`Progress.n`.

:func:`format_duration` writes the durations of the line ("0.4 s", "1 min 15 s", "1 h 1 min").
"""

from __future__ import annotations

import math
import numbers
import shutil
import sys
import threading
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any, TextIO

__all__ = ["Progress", "format_duration"]

#: Characters of the bar between the brackets.
BAR_WIDTH = 20


def format_duration(seconds: float) -> str:
    """A duration for people: tenths of a second below a minute, then minutes, then hours.

    Below one minute the duration is rounded to a tenth of a second; from one minute on it is
    truncated to whole seconds (below an hour) or whole minutes (from an hour on), so that it is
    never overstated and always has two units.

    Parameters
    ----------
    seconds : float
        A finite duration, at least 0.

    Returns
    -------
    str
        ``"12.3 s"``, ``"1 min 15 s"`` or ``"1 h 1 min"``.

    Raises
    ------
    TypeError
        If ``seconds`` is not a real number (``bool`` is refused).
    ValueError
        If ``seconds`` is negative, infinite or nan.

    Examples
    --------
    >>> format_duration(0.4)
    '0.4 s'
    >>> format_duration(59.4)
    '59.4 s'
    >>> format_duration(75)
    '1 min 15 s'
    >>> format_duration(3700)
    '1 h 1 min'
    >>> format_duration(90000)
    '25 h 0 min'
    """
    value: Any = seconds  # checked at run time, whatever the annotation says
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"seconds must be a real number, got {value!r} ({type(value).__name__})")
    s = float(value)
    if not (math.isfinite(s) and s >= 0):
        raise ValueError(f"seconds must be a finite number >= 0, got {seconds!r}")
    if s < 59.95:  # still below "60.0 s" once rounded to a tenth
        return f"{s:.1f} s"
    whole = max(60, math.floor(s))
    if whole < 3600:
        minutes, secs = divmod(whole, 60)
        return f"{minutes} min {secs} s"
    hours, rest = divmod(whole, 3600)
    return f"{hours} h {rest // 60} min"


def _check_count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer >= 0, got {value!r} ({type(value).__name__})")
    if value < 0:
        raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
    return int(value)


def _is_tty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, OSError, ValueError):  # no isatty, or a closed stream
        return False


class Progress:
    """Finished runs out of a total, as one line redrawn in place on a terminal.

    Parameters
    ----------
    total : int
        Number of runs to do, at least 0 (``bool`` is refused).
    desc : str, default ""
        What is being run, at the start of the line ("world a", "compare").
    stream : text stream, optional
        Where the line is written; ``sys.stderr`` (as it is when the display is created) by
        default.
    enabled : bool, optional
        ``True``: always write; ``False``: write nothing at all, not even the final line (the
        command line's ``--quiet``). By default the display is enabled only if ``stream`` is a
        terminal (its ``isatty()`` is true), so that files and pipes get no ``\\r`` lines.
    min_interval : float, default 0.1
        Least time between two redraws, in seconds: updates that come faster are counted but
        not drawn. The first update and the update that reaches ``total`` are always drawn.
    clock : callable, default time.monotonic
        Current time in seconds; tests pass a fake clock.

    Attributes
    ----------
    n : int
        Runs counted so far (also when the display is disabled, and also beyond ``total``: the
        line shows at most ``total``).
    total : int
        The ``total`` given.
    desc : str
    enabled : bool
        Whether anything is written (``enabled`` resolved against the stream).
    closed : bool
        Whether :meth:`close` (or the end of a ``with`` block) has finished the display.

    Raises
    ------
    TypeError
        If ``total`` is not an integer, or ``min_interval`` is not a real number.
    ValueError
        If ``total`` is negative, or ``min_interval`` is negative or nan.

    Notes
    -----
    The line reads ``desc [bar] n/total runs  elapsed, ~left``. The time left is the mean time
    per finished run times the runs still to do, so it is shown only once a run has finished
    (and no longer once all have). The line is cut to the terminal's width minus one column
    (``shutil.get_terminal_size``), so it never wraps onto a second line, which ``\\r`` could
    not redraw.

    Used as a context manager, the display is closed at the end of the block. If the block
    raises, the line shows the runs actually done and is ended with a newline, so that the
    error message starts on a line of its own; no final "all done" line is written.

    A write that fails (a closed stream, a broken pipe) disables the display instead of
    interrupting the runs it reports on.

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> with Progress(3, desc="demo", stream=out, enabled=True, clock=lambda: 0.0) as bar:
    ...     for _ in range(3):
    ...         bar.update()
    >>> out.getvalue().rsplit("\\r", 1)[-1].strip()
    'demo: 3/3 runs, 0.0 s'
    >>> quiet = Progress(2, stream=out, enabled=False)
    >>> quiet.update(2)
    >>> quiet.n, quiet.total
    (2, 2)
    """

    def __init__(
        self,
        total: int,
        *,
        desc: str = "",
        stream: TextIO | None = None,
        enabled: bool | None = None,
        min_interval: float = 0.1,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total: int = _check_count("total", total)
        interval: Any = min_interval  # checked at run time, whatever the annotation says
        if isinstance(interval, bool) or not isinstance(interval, numbers.Real):
            raise TypeError(
                f"min_interval must be a number of seconds >= 0, got {interval!r} "
                f"({type(interval).__name__})"
            )
        if not float(interval) >= 0:  # also refuses nan
            raise ValueError(f"min_interval must be a number of seconds >= 0, got {interval!r}")
        self.desc: str = str(desc)
        self.n: int = 0
        self.closed: bool = False
        self._stream: TextIO = sys.stderr if stream is None else stream
        self.enabled: bool = _is_tty(self._stream) if enabled is None else bool(enabled)
        self._min_interval = float(min_interval)
        self._clock = clock
        self._start = clock()
        self._last_draw: float | None = None  # clock time of the last redraw; None: none yet
        self._drawn_width = 0  # characters of the line now on the terminal (0: no line)
        self._lock = threading.Lock()

    # -- counting --------------------------------------------------------------------------------

    def update(self, n: int = 1) -> None:
        """Count ``n`` more finished runs, and redraw the line unless it was redrawn just now.

        Parameters
        ----------
        n : int, default 1
            Runs finished since the last update, at least 0.

        Raises
        ------
        TypeError, ValueError
            If ``n`` is not an integer >= 0.
        """
        k = _check_count("n", n)
        with self._lock:
            self.n += k
            if not self.enabled or self.closed:
                return
            now = self._clock()
            due = (
                self._last_draw is None
                or self.n >= self.total
                or now - self._last_draw >= self._min_interval
            )
            if due:
                self._draw(self._bar_line(now), now)

    def refresh(self) -> None:
        """Redraw the line now, whatever the throttle (for example to show ``0/total`` at once)."""
        with self._lock:
            if self.enabled and not self.closed:
                now = self._clock()
                self._draw(self._bar_line(now), now)

    def close(self) -> None:
        """Finish the display: replace the line by ``desc: n/total runs, elapsed`` and a newline.

        Calling it again does nothing. A disabled display writes nothing.
        """
        self._finish(complete=True)

    # -- context manager -------------------------------------------------------------------------

    def __enter__(self) -> Progress:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._finish(complete=exc_type is None)

    def __repr__(self) -> str:
        return (
            f"Progress(n={self.n}, total={self.total}, desc={self.desc!r}, "
            f"enabled={self.enabled}, closed={self.closed})"
        )

    # -- rendering -------------------------------------------------------------------------------

    @property
    def elapsed(self) -> float:
        """Seconds since the display was created (by its clock)."""
        return max(0.0, self._clock() - self._start)

    def _bar_line(self, now: float) -> str:
        shown = min(self.n, self.total)
        fraction = 1.0 if self.total == 0 else shown / self.total
        filled = math.floor(fraction * BAR_WIDTH)
        bar = "#" * filled + "." * (BAR_WIDTH - filled)
        elapsed = max(0.0, now - self._start)
        text = f"[{bar}] {shown}/{self.total} runs  {format_duration(elapsed)} elapsed"
        if 0 < shown < self.total:
            left = elapsed / shown * (self.total - shown)
            text += f", ~{format_duration(left)} left"
        return f"{self.desc} {text}" if self.desc else text

    def _final_line(self) -> str:
        shown = min(self.n, self.total)
        text = f"{shown}/{self.total} runs, {format_duration(self.elapsed)}"
        return f"{self.desc}: {text}" if self.desc else text

    def _fit(self, line: str) -> str:
        columns = shutil.get_terminal_size().columns
        return line[: max(1, columns - 1)]

    def _write(self, text: str) -> None:
        try:
            self._stream.write(text)
            self._stream.flush()
        except (OSError, ValueError):  # closed stream, broken pipe: stop drawing, keep counting
            self.enabled = False

    def _draw(self, line: str, now: float) -> None:
        line = self._fit(line)
        pad = " " * max(0, self._drawn_width - len(line))  # wipe the rest of a longer line
        self._write("\r" + line + pad)
        self._drawn_width = len(line)
        self._last_draw = now

    def _finish(self, complete: bool) -> None:
        with self._lock:
            if self.closed:
                return
            self.closed = True
            if not self.enabled:
                return
            if complete:
                line = self._fit(self._final_line())
                pad = " " * max(0, self._drawn_width - len(line))
                self._write("\r" + line + pad + "\n")
            elif self._drawn_width:
                # Interrupted: show the runs actually done, and end the line for the error.
                now = self._clock()
                self._draw(self._bar_line(now), now)
                self._write("\n")
            self._drawn_width = 0
