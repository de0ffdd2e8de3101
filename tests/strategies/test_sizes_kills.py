"""The checks of component sizes (``_check_sizes``, behind every focus) at their edges."""

from __future__ import annotations

import pytest

from asf.strategies.component import MAX_JOINT_STATES, _check_sizes


def test_a_joint_space_of_exactly_max_joint_states_is_allowed() -> None:
    # (2**19)**3 * 32 = 2**62; every component below MAX_LOCAL_STATES (10**6)
    sizes = (2**19, 2**19, 2**19, 32)
    assert _check_sizes(sizes) == sizes and 2**57 * 32 == MAX_JOINT_STATES
    with pytest.raises(ValueError, match="too large for integer keys"):
        _check_sizes((2**19, 2**19, 2**19, 33))


def test_the_refusal_names_the_first_bad_size_or_none() -> None:
    with pytest.raises(ValueError, match=r"^sizes must be a non-empty sequence of positive "
                                         r"integers; 0 is not, got \[2, 0\]$"):  # fmt: skip
        _check_sizes([2, 0])
    with pytest.raises(ValueError, match=r"^sizes must be a non-empty sequence of positive "
                                         r"integers, got \[\]$"):  # fmt: skip
        _check_sizes([])
