"""The figures of asf as a library: Figures 1 and 3 of the paper and the comparison of methods.

Needs the ``plot`` extra (matplotlib). matplotlib is imported only when a figure is drawn, so the
rest of asf works without it; :func:`require_matplotlib` raises :class:`PlotDependencyError` with
the install command when it is missing. No pyplot, no global state, no display needed: a figure
function either creates a :class:`matplotlib.figure.Figure` of its own or draws into the Axes it
is given, and returns the figure.

Every figure function takes

- ``path`` (optional): also save the figure there, in the format of the suffix (one of
  :data:`FORMATS`), atomically;
- ``ax`` (optional, keyword): draw into these Axes of a figure of yours instead of creating one
  (one Axes for :func:`compare_figure`; one per panel, in a sequence, for the multi-panel
  :func:`figure1` and :func:`figure3`). The figure-wide parts of a figure of asf's own (the
  suptitle, a legend below the panels) then go into the panels: the legend to the right of
  the last panel, no suptitle.

:func:`save_figure` saves any figure in several of :data:`FORMATS` at once.

Examples
--------
>>> import matplotlib.pyplot as plt                                   # doctest: +SKIP
>>> fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.5))         # doctest: +SKIP
>>> compare_figure(results_b, name="b", ax=left)                       # doctest: +SKIP
>>> compare_figure(results_c, name="c", ax=right)                      # doctest: +SKIP
>>> save_figure(fig, "compare-bc", formats=("png", "pdf"))             # doctest: +SKIP
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from asf.experiments.results import Results
from asf.experiments.summary import METHOD_LABELS, ConfigStats, config_stats

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "FORMATS",
    "PlotDependencyError",
    "compare_figure",
    "figure1",
    "figure3",
    "require_matplotlib",
    "save_figure",
]

#: The formats :func:`save_figure` and the ``path`` of the figure functions write.
FORMATS = ("png", "svg", "pdf")


def parse_formats(given: str | Sequence[str]) -> list[str]:
    """Figure formats from command-line text: ``"png,pdf"`` or ``["png", "svg,pdf"]``.

    Returns them lower-cased, in order, each once.

    Raises
    ------
    ValueError
        Naming the unknown formats and :data:`FORMATS`, or saying that none was given.

    Examples
    --------
    >>> parse_formats(["PNG", "svg,png"])
    ['png', 'svg']
    """
    texts = [given] if isinstance(given, str) else list(given)
    fmts = [f.strip().lower() for text in texts for f in text.split(",") if f.strip()]
    bad = [f for f in fmts if f not in FORMATS]
    if not fmts or bad:
        raise ValueError(
            f"--format: unknown format {', '.join(bad) or repr(' '.join(texts))}; allowed: "
            f"{', '.join(FORMATS)} (comma-separated)"
        )
    return list(dict.fromkeys(fmts))


#: Resolution of the PNG files (and of anything rasterised in the others), dots per inch.
DPI = 200
#: Metadata left out of the files so that they depend on the figure only (not on the date or
#: matplotlib's version).
_METADATA: dict[str, dict[str, None]] = {
    "png": {"Software": None},
    "svg": {"Creator": None, "Date": None},
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None},
}

_STYLE: dict[str, dict[str, Any]] = {
    "single": {"color": "#1f77b4", "linestyle": "-", "lw": 2.6, "zorder": 2},
    "full": {"color": "#d62728", "linestyle": "--", "lw": 1.4, "zorder": 3},
    "asf": {"color": "#2ca02c", "linestyle": "-", "lw": 1.3, "zorder": 4},
}
_RC: dict[Any, Any] = {
    "font.size": 8.5,
    "axes.titlesize": 9,
    "axes.labelsize": 8.5,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "figure.titlesize": 10,
}
_SHORT_TITLES = {
    "a": "(a) no conflict",
    "b": "(b) symmetric passage",
    "c": "(c) asymmetric passage",
}
#: Width of the figures in inches: a page's text width, so that they are read at their size.
PAGE_WIDTH = 7.2

#: The compare figure's methods, in order: the Okabe-Ito colour-blind-safe palette (black in
#: place of its yellow, too light on white), and a line style and a marker each, so that the
#: methods stay apart in greyscale too.
_COMPARE_COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
_COMPARE_LINESTYLES: tuple[Any, ...] = (
    "-",
    "--",
    ":",
    "-.",
    (0, (5, 1.5, 1, 1.5, 1, 1.5)),
    (0, (8, 2.5)),
    (0, (3, 1, 3, 1, 1, 1)),
)
_COMPARE_MARKERS = ("o", "s", "^", "D", "v", "P", "X")
#: Height, in axes fraction, of one method's row in the compare figure's expansion strip.
_STRIP_ROW = 0.045


class PlotDependencyError(ImportError):
    """matplotlib is not installed."""


def require_matplotlib() -> None:
    """Raise :class:`PlotDependencyError` unless matplotlib can be imported."""
    try:
        import matplotlib  # noqa: F401
        from matplotlib.figure import Figure  # noqa: F401
    except ImportError as exc:
        raise PlotDependencyError(
            f"figures need matplotlib ({exc}); install it with: pip install 'asf-marl[plot]'"
        ) from None


_STYLED_FIGURE: Any = None


def _styled_figure_class() -> Any:
    """The class of asf's own figures: a Figure always drawn with asf's rc settings.

    Parts of a figure are laid out when it is drawn (tick labels, how many ticks fit), from the
    rc settings of that moment; drawing under :data:`_RC` each time makes a figure look the same
    whenever and however it is saved (:func:`save_figure`, ``fig.savefig``, a notebook).
    """
    global _STYLED_FIGURE
    if _STYLED_FIGURE is None:
        import matplotlib
        from matplotlib.figure import Figure

        class _StyledFigure(Figure):
            def draw(self, renderer: Any) -> None:
                with matplotlib.rc_context(_RC):
                    super().draw(renderer)

        _StyledFigure.__module__ = __name__
        _StyledFigure.__qualname__ = "_StyledFigure"
        _STYLED_FIGURE = _StyledFigure
    return _STYLED_FIGURE


def __getattr__(name: str) -> Any:
    # Unpickling one of asf's figures looks its class up here before any figure was drawn.
    if name == "_StyledFigure":
        return _styled_figure_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _figure(width: float, height: float) -> Any:
    require_matplotlib()
    return _styled_figure_class()(figsize=(width, height), layout="constrained")


# --- saving ----------------------------------------------------------------------------------


def _check_format(fmt: str) -> str:
    f = str(fmt).lower().removeprefix(".")
    if f not in FORMATS:
        raise ValueError(f"unknown figure format {fmt!r}; the formats are {', '.join(FORMATS)}")
    return f


def _format_of(path: str | os.PathLike[str]) -> str:
    """The format named by ``path``'s suffix."""
    suffix = Path(path).suffix.lower().removeprefix(".")
    if suffix not in FORMATS:
        raise ValueError(
            f"cannot tell the format of {os.fspath(path)!r} from its suffix; "
            f"name the file with one of {', '.join('.' + f for f in FORMATS)}"
        )
    return suffix


def _write(fig: Any, path: Path, fmt: str, dpi: int = DPI) -> Path:
    """Save ``fig`` as ``fmt`` to ``path`` through a temporary file in the same folder."""
    import matplotlib

    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with matplotlib.rc_context({"svg.hashsalt": "asf"}):
            fig.savefig(tmp, format=fmt, dpi=dpi, metadata=_METADATA[fmt])
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def save_figure(
    fig: Figure,
    path: str | os.PathLike[str],
    formats: str | Iterable[str] | None = None,
) -> list[Path]:
    """Save ``fig`` in each of ``formats``; return the paths written, in the order of ``formats``.

    Each file is written atomically (to a temporary name in the same folder, then renamed), so
    a reader never sees half a file and a failure leaves no temporary file behind. The files
    hold no date or version metadata, so a figure drawn again from the same results gives the
    same bytes.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        Any figure (asf's or yours).
    path : path-like
        The file, with or without a suffix: a suffix that is one of :data:`FORMATS` is replaced
        by each format's (``figure.png`` with ``formats=("png", "pdf")`` writes ``figure.png``
        and ``figure.pdf``); any other suffix is kept (``run.v2`` -> ``run.v2.png``).
    formats : str or iterable of str, optional
        Some of :data:`FORMATS` (``"png"``, ``"svg"``, ``"pdf"``). Default: the format of
        ``path``'s suffix if it is one of them, else ``("png",)``.

    Raises
    ------
    ValueError
        If a format is not one of :data:`FORMATS` (the message names them), or none is given;
        nothing is written then.
    """
    path = Path(path)
    suffix = path.suffix.lower().removeprefix(".")
    has_format = suffix in FORMATS
    if formats is None:
        formats = (suffix,) if has_format else ("png",)
    elif isinstance(formats, str):
        formats = (formats,)
    fmts = list(dict.fromkeys(_check_format(f) for f in formats))
    if not fmts:
        raise ValueError(f"no figure format given; the formats are {', '.join(FORMATS)}")
    base = path.with_suffix("") if has_format else path
    return [_write(fig, base.with_name(f"{base.name}.{f}"), f) for f in fmts]


def _finish(fig: Figure, path: str | os.PathLike[str] | None) -> Figure:
    """Save ``fig`` to ``path`` (if given) in the format of its suffix; return ``fig``."""
    if path is not None:
        _write(fig, Path(path), _format_of(path))
    return fig


# --- given Axes ------------------------------------------------------------------------------


def _flat_axes(ax: Any) -> list[Any]:
    from matplotlib.axes import Axes

    if isinstance(ax, Axes):
        return [ax]
    if isinstance(ax, (str, bytes)) or not isinstance(ax, Iterable):
        raise TypeError(
            f"ax must be matplotlib Axes or a sequence of them, not {type(ax).__name__}"
        )
    out: list[Any] = []
    for a in ax:
        out.extend(_flat_axes(a))
    return out


def _root_figure(ax: Any) -> Any:
    try:
        return ax.get_figure(root=True)
    except TypeError:  # matplotlib < 3.10: ax.figure is the root figure or a subfigure
        fig = ax.figure
        while getattr(fig, "figure", fig) is not fig:
            fig = fig.figure
        return fig


def _given_axes(ax: Any, n: int, what: str) -> tuple[list[Any], Any]:
    """``ax`` as a flat list of exactly ``n`` Axes of one figure, and that figure."""
    require_matplotlib()
    axes = _flat_axes(ax)
    if len(axes) != n:
        raise ValueError(f"{what}: it needs {n} Axes, got {len(axes)}")
    figs = {id(_root_figure(a)): _root_figure(a) for a in axes}
    if len(figs) != 1:
        raise ValueError("the Axes given as ax must belong to one figure")
    return axes, next(iter(figs.values()))


# --- figure 3 --------------------------------------------------------------------------------


def figure3(
    results: Mapping[tuple[str, str], Results],
    path: str | os.PathLike[str] | None = None,
    *,
    ax: Axes | Iterable[Axes] | None = None,
) -> Figure:
    """Figure 3: mean steps per trial against trial, per world, for each method.

    One panel per world, one line per method: the mean over runs of the steps of each trial, a
    band from the 25th to the 75th percentile over runs, a logarithmic step axis, and ASF-Q's
    mean first-expansion trial as a dotted line with every run's first expansion as a tick.

    Parameters
    ----------
    results : mapping
        ``(world, method) -> Results``; worlds and methods in the mapping's order.
    path : path-like, optional
        Also save the figure there; the suffix (``.png``, ``.svg`` or ``.pdf``) names the format.
    ax : sequence of Axes, optional
        One Axes per world, in the order of the worlds: draw into them instead of creating a
        figure (the legend then goes to the right of the last panel, and there is no suptitle).

    Returns
    -------
    matplotlib.figure.Figure
        The new figure, or the figure of ``ax``.

    Raises
    ------
    ValueError
        If ``ax`` is not one Axes per world, or ``path``'s suffix is not one of :data:`FORMATS`
        (both checked before anything is drawn).
    """
    worlds: dict[str, dict[str, Results]] = {}
    for (w, m), res in results.items():
        worlds.setdefault(w, {})[m] = res
    n = len(worlds)
    if path is not None:
        _format_of(path)
    given = None
    if ax is not None:
        given = _given_axes(ax, n, f"figure 3 draws one panel per world ({n})")
    require_matplotlib()
    import matplotlib
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator, ScalarFormatter

    n_runs = next(iter(results.values())).n_runs
    with matplotlib.rc_context(_RC):
        if given is None:
            fig = _figure(max(PAGE_WIDTH, 2.4 * n), 3.1)
            axes = fig.subplots(1, n, sharey=True, squeeze=False)[0]
        else:
            axes, fig = given
        ylo, yhi = np.inf, 1.0
        for ax_w, (w, by_method) in zip(axes, worlds.items(), strict=True):
            n_trials = 1
            for m, res in by_method.items():
                steps = np.array([r.steps_per_trial for r in res.runs], dtype=float)
                n_trials = max(n_trials, steps.shape[1])
                trials = np.arange(1, steps.shape[1] + 1)
                mean = steps.mean(axis=0)
                lo, hi = np.percentile(steps, [25, 75], axis=0)
                style = _STYLE.get(m, {})
                color = str(style.get("color", "k"))
                ax_w.fill_between(trials, lo, hi, color=color, alpha=0.15, lw=0)
                ax_w.plot(trials, mean, **style)
                ylo, yhi = min(ylo, float(lo.min())), max(yhi, float(hi.max()), float(mean.max()))
                if m == "asf":
                    st = config_stats(res)
                    if st.mean_first is not None:
                        _mark_switches(ax_w, st, color, steps.shape[1])
                    else:
                        ax_w.text(
                            0.97,
                            0.97,
                            f"ASF-Q never switches (0/{st.n_runs} runs):\n"
                            "the same runs as single-agent",
                            transform=ax_w.transAxes,
                            ha="right",
                            va="top",
                            fontsize=7.5,
                            color=color,
                        )
            ax_w.set_title(_SHORT_TITLES.get(w, w))
            ax_w.set_xlabel("trial")
            ax_w.set_xlim(1, n_trials)
            ax_w.grid(True, which="major", alpha=0.3)
        ticks = [
            t
            for t in (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000)
            if ylo * 0.8 <= t <= yhi * 1.4
        ]
        # The panels of a figure of our own share their step axis; given ones get it each.
        for ax_y in axes[:1] if given is None else axes:
            ax_y.set_yscale("log")
            ax_y.set_ylim(max(ylo * 0.8, 0.8), yhi * 1.4)
            ax_y.yaxis.set_major_locator(FixedLocator(ticks))
            ax_y.yaxis.set_major_formatter(ScalarFormatter())
            ax_y.yaxis.set_minor_locator(NullLocator())
            ax_y.yaxis.set_minor_formatter(NullFormatter())
        axes[0].set_ylabel("steps to complete the trial")
        methods = list(dict.fromkeys(m for (_w, m) in results))
        handles: list[Any] = [
            Line2D([], [], label=f"{METHOD_LABELS.get(m, m)}, mean", **_STYLE.get(m, {}))
            for m in methods
        ]
        handles.append(Patch(color="0.5", alpha=0.3, lw=0, label="25–75 % of runs"))
        if "asf" in methods:
            handles.append(
                Line2D(
                    [],
                    [],
                    color=_STYLE["asf"]["color"],
                    marker="|",
                    ls=":",
                    ms=7,
                    label="ASF-Q first expansion:\nmean (dotted), each run (ticks)",
                )
            )
        if given is None:
            fig.legend(
                handles=handles,
                loc="outside lower center",
                ncol=3,
                frameon=False,
                handlelength=2.2,
                columnspacing=1.2,
            )
            fig.suptitle(
                f"Steps per trial of single-agent, full-state and ASF Q-learning "
                f"({n_runs} runs each, log scale)"
            )
        else:
            axes[-1].legend(
                handles=handles,
                loc="upper left",
                bbox_to_anchor=(1.02, 1),
                frameon=False,
                handlelength=2.2,
            )
        return _finish(fig, path)


def _mark_switches(ax: Any, st: ConfigStats, color: str, n_trials: int) -> None:
    """ASF-Q's mean first-expansion trial (dotted line, label) and each run's (ticks)."""
    assert st.mean_first is not None
    ax.axvline(st.mean_first, color=color, lw=1.0, ls=":", zorder=1)
    ax.plot(
        st.first_expansions,
        np.full(len(st.first_expansions), 0.0),
        "|",
        color=color,
        ms=7,
        mew=1.2,
        transform=ax.get_xaxis_transform(),
        clip_on=False,
    )
    right = st.mean_first > 0.6 * n_trials
    ax.annotate(
        f"ASF-Q switches:\nmean trial {st.mean_first:.1f}\n({st.n_expanded}/{st.n_runs} runs)",
        xy=(st.mean_first, 0.98),
        xycoords=("data", "axes fraction"),
        xytext=(-3 if right else 3, 0),
        textcoords="offset points",
        ha="right" if right else "left",
        va="top",
        fontsize=7.5,
        color=color,
        bbox={"fc": "white", "ec": "none", "alpha": 0.75, "pad": 1.0},
        zorder=6,
    )


def _signals(res: Results, agent: int) -> list[dict[str, list[Any]]]:
    out = []
    for r in res.runs:
        if r.signals is None:
            raise ValueError(
                f"results of {res.method!r} on {res.name!r} hold no detector signals; "
                "run them with record_signals=True (asf run --record-signals)"
            )
        out.append(r.signals[agent])
    return out


def _as_array(xs: Sequence[Any]) -> np.ndarray:
    return np.array([np.nan if x is None else x for x in xs], dtype=float)


def _padded(sigs: Sequence[Mapping[str, list[Any]]], column: str) -> np.ndarray:
    """``column`` of every run as rows of one array, shorter runs padded with NaN."""
    k = max(len(s[column]) for s in sigs)
    out = np.full((len(sigs), k), np.nan)
    for i, s in enumerate(sigs):
        out[i, : len(s[column])] = _as_array(s[column])
    return out


def _run_band(ax: Any, x: np.ndarray, rows: np.ndarray, color: str, **kw: Any) -> None:
    """25th-75th percentile over runs, where at least half of the runs have a value."""
    enough = np.sum(~np.isnan(rows), axis=0) >= max(2, (rows.shape[0] + 1) // 2)
    if not enough.any():
        return
    lo, hi = np.nanpercentile(rows[:, enough], [25, 75], axis=0)
    ax.fill_between(x[enough], lo, hi, color=color, alpha=0.15, lw=0, **kw)


def figure1(
    results: Mapping[str, Results],
    path: str | os.PathLike[str] | None = None,
    *,
    ax: Axes | Iterable[Axes] | None = None,
    agent: int = 0,
    example_run: int = 0,
) -> Figure:
    """Figure 1: the ΔQ detector's window mean and mean difference over time.

    One column per world (the paper: single-agent learning on (a), where learning converges, and
    (b), where it does not), rows: the window mean of ΔQ (eq. 3.5) and its mean first-order
    difference (eq. 3.6), against the detector's time (agent ``agent``'s ΔQ values). The example
    run is drawn as a line, the 25th-75th percentile over all runs as a band; the grey areas are
    the paper's tolerance bands (τ times the running maximum of the mean, ± τ times that of the
    absolute difference), and red dots mark the samples where the detector's failure test passed
    (``fired`` of its samples, whatever decision rule the detector was configured with).

    Parameters
    ----------
    results : mapping
        ``world -> Results`` recorded with signals, of a method whose detector is never reset
        (single-agent or full-state: their samples fall at the same detector times in every run).
    path : path-like, optional
        Also save the figure there; the suffix (``.png``, ``.svg`` or ``.pdf``) names the format.
    ax : sequence of Axes, optional
        ``2 × len(results)`` Axes, row by row as ``subplots(2, n)`` returns them (a 2-D array of
        them or a flat sequence): the window means of the worlds, then their differences. Draw
        into them instead of creating a figure (the legend then goes to the right of the last
        window-mean panel, and there is no suptitle).
    agent : int, default 0
        The agent whose signals are shown (the paper: the left-hand agent, 0).
    example_run : int, default 0
        The run drawn as a line.

    Returns
    -------
    matplotlib.figure.Figure
        The new figure, or the figure of ``ax``.

    Raises
    ------
    ValueError
        If the results hold no signals or their detector was reset, ``ax`` is not two Axes per
        world, or ``path``'s suffix is not one of :data:`FORMATS` (all checked before anything
        is drawn).
    """
    n = len(results)
    all_sigs = {w: _signals(res, agent) for w, res in results.items()}
    for w, res in results.items():
        if any(any(s["segment"]) for s in all_sigs[w]):
            raise ValueError(
                f"the detector of {res.method!r} on {res.name!r} was reset during the runs; "
                "figure 1 needs runs without expansion (single-agent or full-state)"
            )
    if path is not None:
        _format_of(path)
    given = None
    if ax is not None:
        given = _given_axes(ax, 2 * n, f"figure 1 draws two panels per world ({n})")
    require_matplotlib()
    import matplotlib
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    c = _STYLE["single"]["color"]
    fired_c = "#d62728"
    with matplotlib.rc_context(_RC):
        if given is None:
            fig = _figure(max(PAGE_WIDTH, 3.4 * n), 4.9)
            axes = fig.subplots(2, n, sharex="col", squeeze=False)
        else:
            fig = given[1]
            axes = np.empty((2, n), dtype=object)
            axes.flat[:] = given[0]
        tau = 0.1
        sigs: list[dict[str, list[Any]]] = []
        for col, (w, res) in enumerate(results.items()):
            sigs = all_sigs[w]
            tau = float(res.params.get("tau", 0.1))
            ex = sigs[example_run]
            x = _as_array(ex["index"])
            mean = _as_array(ex["mean"])
            diff = _as_array(ex["diff"])
            fired = np.array(ex["fired"], dtype=bool)
            n_fired = sum(any(s["fired"]) for s in sigs)
            ax_m, ax_d = axes[0, col], axes[1, col]
            longest = max(sigs, key=lambda s: len(s["index"]))
            xall = _as_array(longest["index"])
            if len(sigs) > 1:
                _run_band(ax_m, xall, _padded(sigs, "mean"), c)
                _run_band(ax_d, xall, _padded(sigs, "diff"), c)
            run_max = np.maximum.accumulate(mean)
            ax_m.fill_between(x, 0, tau * run_max, color="0.55", alpha=0.35, lw=0)
            ax_m.plot(x, mean, color=c, lw=1.3)
            ax_m.plot(x[fired], mean[fired], "o", color=fired_c, ms=3.5, zorder=5)
            absmax = np.fmax.accumulate(np.abs(np.nan_to_num(diff, nan=0.0)))
            have = ~np.isnan(diff)
            ax_d.fill_between(
                x[have], -tau * absmax[have], tau * absmax[have], color="0.55", alpha=0.35, lw=0
            )
            ax_d.plot(x, diff, color=c, lw=1.3)
            ax_d.plot(x[fired], diff[fired], "o", color=fired_c, ms=3.5, zorder=5)
            ax_d.axhline(0, color="0.3", lw=0.6)
            ax_m.set_ylim(bottom=0)
            ax_m.set_xlim(left=0)
            if given is not None:  # a figure of our own shares the x axis of a column
                ax_d.set_xlim(ax_m.get_xlim())
            ax_m.set_title(
                f"{_SHORT_TITLES.get(w, w)}, {METHOD_LABELS.get(res.method, res.method)}\n"
                f"detector's test passes in {n_fired} of {len(sigs)} runs",
                pad=14,
            )
            ax_d.set_xlabel(f"ΔQ values of agent {agent} (≈ its learning steps)")
            ax_m.grid(True, alpha=0.3)
            ax_d.grid(True, alpha=0.3)
            _trial_axis(ax_m, ex)
        axes[0, 0].set_ylabel("window mean of ΔQ  (eq. 3.5)")
        axes[1, 0].set_ylabel("mean difference  (eq. 3.6)")
        handles = [
            Line2D([], [], color=c, lw=1.3, label=f"run {example_run}"),
            Patch(color=c, alpha=0.2, lw=0, label=f"25–75 % of {len(sigs)} runs"),
            Patch(
                color="0.55",
                alpha=0.5,
                lw=0,
                label=f"the paper's bands: τ × running max, τ = {tau:g}",
            ),
            Line2D(
                [], [], color=fired_c, marker="o", ls="", ms=3.5, label="the detector's test passes"
            ),
        ]
        if given is None:
            fig.legend(handles=handles, loc="outside lower center", ncol=2, frameon=False)
            fig.suptitle(f"The ΔQ convergence measures of agent {agent} (top axis: trial)")
        else:
            axes[0, -1].legend(
                handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1), frameon=False
            )
        return _finish(fig, path)


def _trial_axis(ax: Any, sig: Mapping[str, list[Any]]) -> None:
    """Trial numbers on the top edge of ``ax`` at the detector times where those trials ran."""
    idx, trials = sig["index"], sig["trial"]
    if not idx:
        return
    span = idx[-1] - idx[0]
    pos: list[float] = []
    lab: list[str] = []
    for t in (1, 2, 3, 5, 10, 20, 30, 50, 100, 200, 300, 500, 1000):
        j = next((i for i, tt in enumerate(trials) if tt >= t), None)
        if j is None or (j == 0 and trials[0] > t):
            continue
        if pos and idx[j] - pos[-1] < 0.07 * span:
            continue
        pos.append(idx[j])
        lab.append(str(t))
    top = ax.secondary_xaxis("top")
    top.set_xticks(pos, lab)
    top.tick_params(labelsize=7.5, pad=1)


# --- comparing methods -----------------------------------------------------------------------


def _method_style(i: int) -> dict[str, Any]:
    """Colour, line style and marker of the ``i``-th method of a compare figure.

    The first seven methods get seven colours, line styles and markers; past seven the colours
    repeat and the line style shifts against the marker, so every (line style, marker) pair of
    the first 49 methods is distinct.
    """
    k = len(_COMPARE_MARKERS)
    return {
        "color": _COMPARE_COLORS[i % len(_COMPARE_COLORS)],
        "linestyle": _COMPARE_LINESTYLES[(i + i // k) % len(_COMPARE_LINESTYLES)],
        "marker": _COMPARE_MARKERS[i % k],
    }


def _log_step_ticks(lo: float, hi: float) -> list[int]:
    return [t for t in (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000) if lo <= t <= hi]


def compare_figure(
    results: Mapping[str, Results],
    path: str | os.PathLike[str] | None = None,
    *,
    name: str,
    ax: Axes | None = None,
) -> Figure:
    """Mean steps per trial (log scale) of several methods on one world, and their expansions.

    One line per method, the mean over runs of the steps of each trial, with a light band from
    the 25th to the 75th percentile over runs. Each method has its own colour (a colour-blind-safe
    palette), line style and marker (about ten markers per line, staggered between methods), so
    the figure reads in greyscale too, with up to seven methods. Methods that expanded get a row
    in a strip at the bottom of the axes, with the trial of each run's first expansion as the
    method's (open) marker, and their median first-expansion trial as a vertical line of the
    method's style; methods that never expanded get neither. The legend, below the axes, gives
    each method's mean number of Q entries per agent at the end.

    The artists carry ids (``Artist.get_gid()``): ``"mean:<method>"`` for the mean lines,
    ``"expansions:<method>"`` for the strip's markers, ``"median-expansion:<method>"`` for the
    median lines.

    Parameters
    ----------
    results : mapping of method to Results
        In the order the methods are to be listed; all on one world.
    path : path-like, optional
        Also save the figure there; the suffix (``.png``, ``.svg`` or ``.pdf``) names the format.
    name : str
        The world's name (or the layout file's), in the title.
    ax : Axes, optional
        Draw into it instead of creating a figure.

    Returns
    -------
    matplotlib.figure.Figure
        The new figure, or the figure of ``ax``.

    Raises
    ------
    ValueError
        If ``results`` is empty, or ``path``'s suffix is not one of :data:`FORMATS` (checked
        before anything is drawn).
    """
    if not results:
        raise ValueError("no results to compare")
    if path is not None:
        _format_of(path)
    given = None if ax is None else _given_axes(ax, 1, "the compare figure has one panel")
    require_matplotlib()
    import matplotlib
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator, ScalarFormatter
    from matplotlib.transforms import ScaledTranslation

    stats = {m: config_stats(r) for m, r in results.items()}
    expanding = [m for m, st in stats.items() if st.first_expansions]
    n_cols = 1 if len(results) == 1 else 2
    n_legend_rows = -(-(len(results) + bool(expanding)) // n_cols)
    with matplotlib.rc_context(_RC):
        if given is None:
            fig = _figure(PAGE_WIDTH, 3.0 + 0.17 * n_legend_rows)
            ax = fig.subplots()
        else:
            ax, fig = given[0][0], given[1]
        assert ax is not None
        strip = _STRIP_ROW * len(expanding) + 0.015 if expanding else 0.0
        row = {m: strip - 0.0075 - _STRIP_ROW * (j + 0.5) for j, m in enumerate(expanding)}
        ylo, yhi, n_max = np.inf, 1.0, 1
        handles: list[Any] = []
        for i, (m, res) in enumerate(results.items()):
            style = _method_style(i)
            color = style["color"]
            st = stats[m]
            steps = np.array([r.steps_per_trial for r in res.runs], dtype=float)
            n_trials = steps.shape[1]
            n_max = max(n_max, n_trials)
            trials = np.arange(1, n_trials + 1)
            mean = steps.mean(axis=0)
            lo, hi = np.percentile(steps, [25, 75], axis=0)
            ylo = min(ylo, float(lo.min()), float(mean.min()))
            yhi = max(yhi, float(hi.max()), float(mean.max()))
            ax.fill_between(trials, lo, hi, color=color, alpha=0.1, lw=0, zorder=1)
            every = max(1, round(n_trials / 10))
            (line,) = ax.plot(
                trials,
                mean,
                **style,
                lw=1.4,
                ms=4.5,
                markevery=(i * every // len(results), every),
                zorder=3 + 0.01 * i,
                gid=f"mean:{m}",
                label=f"{m} ({st.q_after:.0f} Q entries per agent)",
            )
            handles.append(line)
            if st.median_first is not None:
                ax.plot(
                    st.first_expansions,
                    np.full(len(st.first_expansions), row[m]),
                    ls="",
                    marker=style["marker"],
                    color=color,
                    mfc="none",
                    ms=4.5,
                    mew=1.0,
                    alpha=0.85,
                    transform=ax.get_xaxis_transform(),
                    clip_on=False,
                    zorder=4,
                    gid=f"expansions:{m}",
                )
                ax.axvline(
                    st.median_first,
                    color=color,
                    linestyle=style["linestyle"],
                    lw=0.9,
                    alpha=0.65,
                    zorder=2,
                    gid=f"median-expansion:{m}",
                )
        # Steps on a log axis, with room at the bottom for the expansion strip: the lowest
        # value sits at the strip's top edge.
        top = yhi * 1.4
        bottom = max(ylo * 0.8, 0.8)
        data_bottom = bottom
        if strip:
            a, b = np.log10(bottom), np.log10(top)
            bottom = float(10 ** ((a - strip * b) / (1 - strip)))
            ax.add_patch(
                Rectangle(
                    (0, 0),
                    1,
                    strip,
                    transform=ax.transAxes,
                    facecolor="0.93",
                    edgecolor="none",
                    zorder=0,
                    gid="expansion-strip",
                )
            )
            handles.append(
                Line2D(
                    [],
                    [],
                    color="0.35",
                    marker="o",
                    mfc="none",
                    ms=4.5,
                    ls="--",
                    lw=1.0,
                    label="first expansion: each run (strip), median (line)",
                )
            )
        ax.set_yscale("log")
        ax.set_ylim(bottom, top)
        ax.yaxis.set_major_locator(FixedLocator(_log_step_ticks(data_bottom, top)))
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.yaxis.set_minor_locator(NullLocator())
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_xlim(1, n_max)
        ax.set_xlabel("trial")
        ax.set_ylabel("steps to complete the trial")
        ax.grid(True, which="major", alpha=0.3)
        handles.append(Patch(color="0.5", alpha=0.25, lw=0, label="25–75 % of runs"))
        # Below the axes, clear of the tick labels and the axis label whatever the axes' size.
        below = ScaledTranslation(0, -0.42, fig.dpi_scale_trans)
        ax.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, 0),
            bbox_transform=ax.transAxes + below,
            ncol=n_cols,
            frameon=False,
            handlelength=3.2,
            columnspacing=1.5,
        )
        first = next(iter(results.values()))
        ax.set_title(
            f"{name}: mean steps per trial over {first.n_runs} runs (band: 25–75 % of runs)"
        )
        return _finish(fig, path)
