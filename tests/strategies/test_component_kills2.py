"""ComponentFocus.load_state_dict's checks of a saved ``seen`` list, pinned (mutation testing
found them unpinned, tests/MUTANTS.md), and the default StateFocus.from_context passing a
method's parameters on to the class."""

from __future__ import annotations

import pytest

from asf.components import BuildContext
from asf.envs import world
from asf.strategies import AgentwiseFocus, ComponentFocus


def _focus() -> ComponentFocus:
    # agent 0 of two components of 2 local states: seen[s] may only name component 1
    return ComponentFocus(0, (2, 2))


def test_a_state_without_seen_is_refused_naming_the_class() -> None:
    with pytest.raises(ValueError, match=r"^the state of ComponentFocus lacks seen"):
        _focus().load_state_dict({})


def test_a_seen_list_of_the_wrong_length_is_refused_before_its_entries_are_read() -> None:
    # three entries for two own local states: a ValueError about the length, even though the
    # surplus third entry (5) is not a list at all
    with pytest.raises(ValueError, match=r"^seen must have 2 items, got 3"):
        _focus().load_state_dict({"seen": [[], [], 5]})


def test_a_seen_entry_longer_than_the_number_of_components_is_refused() -> None:
    # with 2 components a local state can see at most 2 of them; [1, 1, 1] names component 1
    # three times -- a corrupt entry, refused rather than deduplicated to (1,)
    focus = _focus()
    with pytest.raises(ValueError, match=r"seen\[0\] may have at most 2 items, got 3"):
        focus.load_state_dict({"seen": [[1, 1, 1], []]})
    assert focus.map.seen == ((), ())  # unchanged


def test_a_seen_component_out_of_range_is_refused_naming_the_entry() -> None:
    # component 2 does not exist (range(2)): the error names the offending element seen[0][1]
    with pytest.raises(ValueError, match=r"^seen\[0\]\[1\] must be in \[0, 1\], got 2"):
        _focus().load_state_dict({"seen": [[1, 2], []]})


def test_a_valid_seen_list_is_loaded() -> None:
    focus = _focus()
    focus.load_state_dict({"seen": [[1], []]})
    assert focus.map.seen == ((1,), ())
    assert focus.n_keys == 3  # 2 keys in own state 0 (component 1 seen), 1 key in state 1


def test_from_context_passes_the_parameters_to_the_class() -> None:
    # AgentwiseFocus keeps the default StateFocus.from_context: cls(agent, sizes, **params)
    focus = AgentwiseFocus.from_context(
        BuildContext(world("b"), 1), signal="td", min_samples=7, recheck=3
    )
    assert focus.agent == 1 and focus.sizes == (25, 25)
    assert (focus.signal, focus.min_samples, focus.recheck) == ("td", 7, 3)
