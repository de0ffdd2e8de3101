"""A pytest plugin for the mutation-testing run: a lighter hypothesis profile.

``mutmut run`` (configured in ``pyproject.toml``, ``[tool.mutmut]``) loads it with
``-p tests.mutation.profile``. Every surviving mutant runs every test that covers its function,
so the run's time is mostly hypothesis examples; the ``mutation`` profile draws 20 examples per
property instead of 60, from a fixed seed (``--hypothesis-seed=0`` in the same configuration), so
that two runs give the same verdicts. A mutant that survives here and would die under more
examples is counted as a survivor: the counts are conservative.

Registered before ``tests/conftest.py`` is imported, and selected through the
``HYPOTHESIS_PROFILE`` variable that ``conftest.py`` reads (unless one is already set).
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "mutation",
    max_examples=20,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    print_blob=True,
)
os.environ.setdefault("HYPOTHESIS_PROFILE", "mutation")
