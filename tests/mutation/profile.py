"""A pytest plugin for the mutation-testing run: a lighter hypothesis profile.

``mutmut run`` (configured in ``pyproject.toml``, ``[tool.mutmut]``) loads it with
``-p tests.mutation.profile``. Every surviving mutant runs every test that covers its function,
so the run's time is mostly hypothesis examples; the ``mutation`` profile draws 20 examples per
property instead of 60, from a fixed seed (``--hypothesis-seed=0`` in the same configuration), so
that two runs give the same verdicts. A mutant that survives here and would die under more
examples is counted as a survivor: the counts are conservative. A failing example is not
shrunk (no ``Phase.shrink``): a mutant is killed by the first failure, and shrinking it cost up
to the whole timeout per killed mutant (25 s of CPU for each of the per-state detector's
``load_state_dict`` mutants). No example database either: what one mutant's failure found is not
replayed against the next, so a verdict does not depend on the order mutants run in.

Registered before ``tests/conftest.py`` is imported, and selected through the
``HYPOTHESIS_PROFILE`` variable that ``conftest.py`` reads (unless one is already set).
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, Phase, settings

settings.register_profile(
    "mutation",
    max_examples=20,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    print_blob=True,
    phases=(Phase.explicit, Phase.generate),
    database=None,
)
os.environ.setdefault("HYPOTHESIS_PROFILE", "mutation")
