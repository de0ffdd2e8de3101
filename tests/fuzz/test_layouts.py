"""Target 1: ``Layout.parse`` and ``GridWorld(text)`` on generated text.

Texts come from the layout alphabet (``.#``, digits, letters a-j) with newlines, CR, a BOM,
spaces and random unicode mixed in, from well-formed grids with agents and goals placed at random
(so that many are accepted), and from huge grids near and over ``MAX_SIDE`` / ``MAX_CELLS``
built without hypothesis drawing every character. Either the text is accepted or it is refused
with ValueError / TypeError; nothing else.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from hypothesis import given
from hypothesis import strategies as st

from asf.envs import MAX_CELLS, MAX_SIDE, GridWorld, Layout
from tests.fuzz._harness import FUZZ, Target, report

PARSE = Target("layouts: Layout.parse")
WORLD = Target("layouts: GridWorld(text)")
DOCUMENTED = (ValueError, TypeError)

LAYOUT_CHARS = ".#0123456789abcdefghij"
NOISE = "\n\r \t\ufeff\u00a0\u2028\x00\x85é０"  # newlines, CR, BOM, spaces, unicode look-alikes


@pytest.fixture(scope="module", autouse=True)
def _report() -> Iterator[None]:
    yield
    report([PARSE, WORLD])


@st.composite
def grids(draw: st.DrawFn) -> str:
    """A rectangular grid, agents and goals placed at random, with optional damage."""
    h = draw(st.integers(1, 12))
    w = draw(st.integers(1, 12))
    cells = [draw(st.sampled_from(".....#")) for _ in range(h * w)]
    n = draw(st.integers(0, 4))
    for i in range(n):
        for ch in (str(i), "abcdefghij"[i]):
            if draw(st.integers(0, 19)) > 0:  # sometimes the agent or goal is missing
                cells[draw(st.integers(0, h * w - 1))] = ch
    rows = ["".join(cells[r * w : (r + 1) * w]) for r in range(h)]
    if draw(st.integers(0, 3)) == 0:  # damage: a ragged row, a stray character
        r = draw(st.integers(0, h - 1))
        rows[r] = rows[r] + draw(st.text(st.sampled_from(LAYOUT_CHARS + NOISE), max_size=3))
    sep = draw(st.sampled_from(["\n", "\r\n", "\r", "\n\n", "\r\n\r\n", " \n"]))
    text = sep.join(rows)
    if draw(st.booleans()):
        text = draw(st.sampled_from(["", "\ufeff", "\n", " ", "\ufeff\ufeff", "\r\n"])) + text
    if draw(st.booleans()):
        text += draw(st.sampled_from(["", "\n", "\r\n", "\n\n\n", "  ", "\t", "\x00"]))
    return text


@st.composite
def huge_grids(draw: st.DrawFn) -> str:
    """Big grids: lines up to a little over MAX_SIDE, areas up to a little over MAX_CELLS."""
    w = draw(st.sampled_from([1, 2, 1000, MAX_SIDE - 1, MAX_SIDE, MAX_SIDE + 1, 3 * MAX_SIDE]))
    h_max = max(1, min(3000, (MAX_CELLS + 2 * MAX_SIDE) // w))
    h = draw(st.sampled_from([1, 2, 3, 100, h_max // 2, h_max, h_max + 1]))
    fill = draw(st.sampled_from([".", ".", "#", "é"]))
    row = fill * w
    rows = [row] * h
    edits = [("0", 0, 0), ("a", h - 1, w - 1)]
    if draw(st.booleans()):
        edits += [("1", h // 2, 0), ("b", 0, w - 1)]
    for ch, r, c in edits:
        rows[r] = rows[r][:c] + ch + rows[r][c + 1 :]
    return draw(st.sampled_from(["\n", "\r\n"])).join(rows)


texts = st.one_of(
    st.text(st.sampled_from(LAYOUT_CHARS + NOISE), max_size=200),
    st.text(max_size=100),  # any unicode
    grids(),
    grids().map(lambda t: t.replace(".", " ")),
    st.builds(lambda a, b: a + b, grids(), st.text(max_size=5)),
)


def _parse_and_build(text: str) -> None:
    PARSE.classify(lambda: Layout.parse(text), DOCUMENTED, text)
    WORLD.classify(lambda: GridWorld(text), DOCUMENTED, text)


mistyped = st.sampled_from([None, 0, b"0.a", ["0a"], 1.5, bytearray(b"0a")])
#: About 2 in 100 examples are huge grids (each takes up to a second to build).
all_texts = st.integers(0, 99).flatmap(
    lambda k: huge_grids() if k < 2 else mistyped if k < 4 else texts
)


@FUZZ
@given(text=all_texts)
def _fuzz_texts(text: str) -> None:
    _parse_and_build(text)


def test_generated_layouts_are_accepted_or_refused_with_documented_errors() -> None:
    _fuzz_texts()
    PARSE.assert_no_defects()
    WORLD.assert_no_defects()
