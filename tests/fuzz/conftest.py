"""The fuzz folder's process limits: an address-space cap, only when asked for.

With ``ASF_FUZZ_LIMIT_MEMORY=1`` the test process (and anything it forks) cannot map more than
``ASF_FUZZ_MEMORY_BYTES`` (default 2 GB): an allocation beyond that raises MemoryError, which
the fuzz tests count as a defect (a memory bomb). Without it nothing is changed, so CI is not
affected.
"""

from __future__ import annotations

import os
import resource
from collections.abc import Iterator

import pytest

MEMORY_BYTES = int(os.environ.get("ASF_FUZZ_MEMORY_BYTES", str(2 * 1024**3)))


@pytest.fixture(scope="session", autouse=True)
def _memory_cap() -> Iterator[None]:
    if os.environ.get("ASF_FUZZ_LIMIT_MEMORY") != "1":
        yield
        return
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = MEMORY_BYTES if hard == resource.RLIM_INFINITY else min(MEMORY_BYTES, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
