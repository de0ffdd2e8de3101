"""The figures as a library: returned figures, drawing into given Axes, the compare figure's
styles and expansion marks, and saving in several formats atomically."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests import extras

extras.need("matplotlib")

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from asf.experiments import RunSpec
from asf.experiments.parallel import make_results, run_many
from asf.experiments.plots import FORMATS, compare_figure, figure1, figure3, save_figure
from asf.experiments.reproduce import FIGURE1_WORLDS, reproduce_specs
from asf.experiments.results import Results

MAGIC = {"png": (b"\x89PNG",), "svg": (b"<?xml", b"<svg"), "pdf": (b"%PDF",)}


def _results(specs: list[RunSpec]) -> list[Results]:
    return [make_results(s, recs) for s, recs in zip(specs, run_many(specs), strict=True)]


@pytest.fixture(scope="module")
def paper() -> dict[tuple[str, str], Results]:
    """The reproduction's nine configurations, 2 runs x 5 trials."""
    specs = reproduce_specs(n_runs=2, n_trials=5)
    return {(r.world or "", r.method): r for r in _results(specs)}


@pytest.fixture(scope="module")
def on_b() -> dict[str, Results]:
    """ASF-Q (one of whose two runs expands) and single-agent on world b."""
    specs = [RunSpec(world="b", method=m, n_runs=2, n_trials=40) for m in ("asf", "single")]
    return dict(zip(("asf", "single"), _results(specs), strict=True))


@pytest.fixture(autouse=True)
def _close_figures() -> Iterator[None]:
    yield
    plt.close("all")


def _figure1_input(paper: dict[tuple[str, str], Results]) -> dict[str, Results]:
    return {w: paper[w, "single"] for w in FIGURE1_WORLDS}


def _by_gid(fig: Figure, prefix: str) -> dict[str, Any]:
    """The artists of ``fig`` whose id starts with ``prefix``, by the rest of the id."""
    found = fig.findobj(lambda a: str(a.get_gid() or "").startswith(prefix))
    return {str(a.get_gid())[len(prefix) :]: a for a in found}


# --- returned figures, given Axes ------------------------------------------------------------


def test_every_figure_returns_a_new_figure_without_pyplot(
    paper: dict[tuple[str, str], Results], on_b: dict[str, Results]
) -> None:
    before = plt.get_fignums()
    figs = [
        figure1(_figure1_input(paper)),
        figure3(paper),
        compare_figure(on_b, name="b"),
    ]
    for fig in figs:
        assert isinstance(fig, Figure)
        assert any(ax.get_lines() for ax in fig.axes)
    assert len({id(f) for f in figs}) == 3
    assert plt.get_fignums() == before


def test_figure3_draws_into_the_given_axes(paper: dict[tuple[str, str], Results]) -> None:
    fig, axes = plt.subplots(1, 3)
    before = plt.get_fignums()
    out = figure3(paper, ax=axes)
    assert out is fig
    assert plt.get_fignums() == before
    assert len(fig.axes) == 3
    for ax, title in zip(axes, ("(a)", "(b)", "(c)"), strict=True):
        assert len(ax.get_lines()) >= 3 and ax.get_title().startswith(title)
        assert ax.get_yscale() == "log"
    assert axes[-1].get_legend() is not None
    assert fig.get_suptitle() == ""  # the caller's figure: no suptitle of ours


def test_figure1_draws_into_a_2_by_n_array_of_axes(paper: dict[tuple[str, str], Results]) -> None:
    fig, axes = plt.subplots(2, 2)
    before = plt.get_fignums()
    assert figure1(_figure1_input(paper), ax=axes) is fig
    assert plt.get_fignums() == before
    assert all(ax.get_lines() for ax in axes.flat)
    assert "window mean" in axes[0, 0].get_ylabel()
    assert "difference" in axes[1, 0].get_ylabel()


def test_compare_figure_draws_into_the_given_axes(on_b: dict[str, Results]) -> None:
    fig, (left, right) = plt.subplots(1, 2)
    before = plt.get_fignums()
    assert compare_figure(on_b, name="b", ax=right) is fig
    assert plt.get_fignums() == before
    assert len(right.get_lines()) >= 2 and not left.get_lines()
    assert right.get_legend() is not None


def test_a_wrong_number_of_axes_is_refused_before_drawing(
    paper: dict[tuple[str, str], Results],
) -> None:
    _fig, axes = plt.subplots(1, 3)
    with pytest.raises(ValueError, match="needs 3 Axes, got 2"):
        figure3(paper, ax=axes[:2])
    with pytest.raises(ValueError, match="needs 4 Axes, got 3"):
        figure1(_figure1_input(paper), ax=axes)
    assert not any(ax.get_lines() or ax.collections for ax in axes)


def test_axes_of_two_figures_are_refused(paper: dict[tuple[str, str], Results]) -> None:
    _f1, a1 = plt.subplots()
    _f2, a2 = plt.subplots()
    two_worlds = {k: r for k, r in paper.items() if k[0] in "ab"}
    with pytest.raises(ValueError, match="one figure"):
        figure3(two_worlds, ax=[a1, a2])


# --- the compare figure ----------------------------------------------------------------------


def test_compare_figure_is_titled_with_the_world(on_b: dict[str, Results]) -> None:
    fig = compare_figure(on_b, name="passage-9x9")
    assert "passage-9x9" in fig.axes[0].get_title()


def test_five_methods_have_five_distinct_line_styles_and_markers(
    on_b: dict[str, Results],
) -> None:
    methods = ["asf", "region", "agentwise", "region-agentwise", "single"]
    same = on_b["asf"]  # identical curves: only the styles can tell them apart
    fig = compare_figure({m: same for m in methods}, name="b")
    lines = _by_gid(fig, "mean:")
    assert sorted(lines) == sorted(methods)
    styles = {(str(ln.get_linestyle()), ln.get_marker()) for ln in lines.values()}
    assert len(styles) == 5
    assert len({ln.get_color() for ln in lines.values()}) == 5
    legend = fig.axes[0].get_legend()
    assert legend is not None
    labels = [t.get_text() for t in legend.get_texts()]
    for m in methods:
        assert any(t.startswith(f"{m} (") and "Q entries per agent" in t for t in labels)


def test_expansions_are_marked_for_exactly_the_methods_that_expanded(
    on_b: dict[str, Results],
) -> None:
    asf, single = on_b["asf"], on_b["single"]
    firsts = [t for t in (r.first_expansion_trial for r in asf.runs) if t is not None]
    assert firsts, "the test's premise: some ASF-Q run expands"
    assert all(r.first_expansion_trial is None for r in single.runs)
    fig = compare_figure(on_b, name="b")
    rugs = _by_gid(fig, "expansions:")
    medians = _by_gid(fig, "median-expansion:")
    assert set(rugs) == set(medians) == {"asf"}
    assert sorted(rugs["asf"].get_xdata()) == sorted(firsts)
    mean = _by_gid(fig, "mean:")["asf"]
    assert rugs["asf"].get_marker() == mean.get_marker()
    assert rugs["asf"].get_color() == mean.get_color()
    assert medians["asf"].get_linestyle() == mean.get_linestyle()

    nothing = compare_figure({"single": single}, name="b")
    assert not _by_gid(nothing, "expansions:") and not _by_gid(nothing, "median-expansion:")


# --- saving ----------------------------------------------------------------------------------


def test_save_figure_writes_every_format_atomically(
    tmp_path: Path, on_b: dict[str, Results]
) -> None:
    fig = compare_figure(on_b, name="b")
    paths = save_figure(fig, tmp_path / "compare.png", formats=FORMATS)
    assert paths == [tmp_path / f"compare.{f}" for f in FORMATS]
    for f, p in zip(FORMATS, paths, strict=True):
        assert p.read_bytes().startswith(MAGIC[f]), f
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths)
    # Without a suffix; and the same figure gives the same bytes (no dates or versions inside).
    one, two = (
        save_figure(compare_figure(on_b, name="b"), tmp_path / name, formats=("svg", "pdf"))
        for name in ("one", "two")
    )
    assert one == [tmp_path / "one.svg", tmp_path / "one.pdf"]
    for p, q in zip(one, two, strict=True):
        assert p.read_bytes() == q.read_bytes()


def test_save_figure_defaults_to_the_suffix_or_png(tmp_path: Path) -> None:
    fig = Figure()
    fig.subplots().plot([1, 2])
    assert save_figure(fig, tmp_path / "a.svg") == [tmp_path / "a.svg"]
    assert save_figure(fig, tmp_path / "b") == [tmp_path / "b.png"]
    assert save_figure(fig, tmp_path / "c.v2", "pdf") == [tmp_path / "c.v2.pdf"]


def test_save_figure_rejects_unknown_formats(tmp_path: Path) -> None:
    fig = Figure()
    with pytest.raises(ValueError, match=r"'jpg'.*png, svg, pdf"):
        save_figure(fig, tmp_path / "f", formats=("png", "jpg"))
    with pytest.raises(ValueError, match="png, svg, pdf"):
        save_figure(fig, tmp_path / "f", formats=())
    assert not list(tmp_path.iterdir())


def test_a_failed_save_leaves_no_temporary_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fig = Figure()
    (tmp_path / "f.png").write_bytes(b"old")

    def broken(*_a: object, **_k: object) -> None:
        Path(str(_a[0])).write_bytes(b"half")
        raise RuntimeError("disk full")

    monkeypatch.setattr(fig, "savefig", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        save_figure(fig, tmp_path / "f.png")
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
    assert (tmp_path / "f.png").read_bytes() == b"old"


def test_a_figure_saved_later_is_the_figure_saved_at_once(
    tmp_path: Path, on_b: dict[str, Results]
) -> None:
    at_once = tmp_path / "at-once.png"
    fig = compare_figure(on_b, at_once, name="b")
    assert at_once.read_bytes().startswith(b"\x89PNG")
    (later,) = save_figure(compare_figure(on_b, name="b"), tmp_path / "later.png")
    assert later.read_bytes() == at_once.read_bytes()
    assert isinstance(fig, Figure)


def test_a_path_of_an_unknown_format_is_refused_before_drawing(
    tmp_path: Path, on_b: dict[str, Results]
) -> None:
    _fig, ax = plt.subplots()
    with pytest.raises(ValueError, match=r"\.png, \.svg, \.pdf"):
        compare_figure(on_b, tmp_path / "c.jpg", name="b", ax=ax)
    assert not ax.get_lines() and not list(tmp_path.iterdir())
