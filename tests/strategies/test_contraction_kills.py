"""ContractingFocus pinned where mutation testing found it loose: its arguments (each refused with
a message that names it), what it hands to its inner focus, and its description."""

from __future__ import annotations

import pytest

from asf import OneLeapFocus
from asf.stats import UpdateStats
from asf.strategies.base import JointState
from asf.strategies.contraction import ContractingFocus


@pytest.mark.parametrize("name", ["min_visits", "min_children", "every"])
def test_each_count_argument_is_named_in_its_error(name: str) -> None:
    with pytest.raises(ValueError, match=rf"^{name} must be an integer >= 1, got 0$"):
        ContractingFocus(OneLeapFocus(0, (4, 4)), **{name: 0})
    with pytest.raises(TypeError, match=rf"^{name} must be an integer, got 1.5 \(float\)$"):
        ContractingFocus(OneLeapFocus(0, (4, 4)), **{name: 1.5})


def test_count_arguments_of_one_are_accepted() -> None:
    focus = ContractingFocus(OneLeapFocus(0, (4, 4)), min_visits=1, min_children=1, every=1)
    assert (focus.min_visits, focus.min_children, focus.every) == (1, 1, 1)


class _Recording(OneLeapFocus):
    """A one-leap focus that records what it observes."""

    def __init__(self, agent: int, sizes: tuple[int, ...]) -> None:
        super().__init__(agent, sizes)
        self.seen_calls: list[tuple[object, object]] = []

    def observe(self, joint: JointState, stats: UpdateStats) -> None:
        self.seen_calls.append((joint, stats))
        super().observe(joint, stats)


def test_observations_are_handed_to_the_inner_focus() -> None:
    inner = _Recording(0, (4, 4))
    focus = ContractingFocus(inner)
    stats = UpdateStats(0.5, 1)
    focus.observe((1, 2), stats)
    assert inner.seen_calls == [((1, 2), stats)]


def test_describe_is_the_inner_description_with_the_type_wrapped() -> None:
    inner = OneLeapFocus(0, (4, 4))
    out = ContractingFocus(inner).describe()
    assert out == {**inner.describe(), "type": f"ContractingFocus({inner.describe()['type']})"}
