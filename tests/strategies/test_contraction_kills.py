"""ContractingFocus's arguments: each refused with a message that names it (mutation kills)."""

from __future__ import annotations

import pytest

from asf import OneLeapFocus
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
