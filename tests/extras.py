"""Tests that need an optional extra: import it, or skip with the reason when it is absent.

The suite runs with the test extra alone (``pip install -e ".[dev]"``): a test module that needs
matplotlib, PettingZoo, Ray, numba or Sphinx starts with ``need("matplotlib")`` and is skipped,
saying which extra to install, when the package is missing. CI installs every extra and sets
``ASF_REQUIRE_EXTRAS=1``: there a missing package fails the run instead of skipping, and
``tests/conftest.py`` fails a run in which any test was skipped at all.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
from types import ModuleType

import pytest

#: The extra (``pyproject.toml``'s optional dependencies) that provides each optional package.
EXTRA_OF = {
    "matplotlib": "plot",
    "PIL": "plot",
    "pandas": "data",
    "pettingzoo": "pettingzoo",
    "gymnasium": "pettingzoo",
    "ray": "ray",
    "numba": "fast",
    "sphinx": "docs",
    "myst_nb": "docs",
    "jupyter_client": "docs",
}

#: Set to ``1`` where every extra is installed (CI): nothing may skip.
REQUIRE = "ASF_REQUIRE_EXTRAS"


def required() -> bool:
    """Whether a missing extra fails instead of skipping (``ASF_REQUIRE_EXTRAS=1``)."""
    return os.environ.get(REQUIRE) == "1"


def _extra(module: str) -> str:
    """The extra that provides ``module``; ``KeyError`` for a package that is not optional."""
    top = module.partition(".")[0]
    if top not in EXTRA_OF:
        raise KeyError(f"{module!r} is not an optional package; known: {', '.join(EXTRA_OF)}")
    return EXTRA_OF[top]


def need(module: str) -> ModuleType:
    """Import ``module`` (a key of :data:`EXTRA_OF`), or skip the calling test module.

    Call it at module level, before importing what needs the package. Under
    ``ASF_REQUIRE_EXTRAS=1`` a missing package raises the ``ImportError`` instead.
    """
    extra = _extra(module)
    try:
        return importlib.import_module(module)
    except ImportError as err:
        if required():
            raise
        pytest.skip(
            f"needs the {extra!r} extra (pip install -e '.[{extra}]'): {err}",
            allow_module_level=True,
        )


def needs(*modules: str) -> pytest.MarkDecorator:
    """A mark for one test that needs ``modules``: skip it, with the reason, when one is missing.

    Under ``ASF_REQUIRE_EXTRAS=1`` nothing is skipped: the test runs and its import fails it.
    """
    wanted = {module: _extra(module) for module in modules}
    missing = [m for m in modules if importlib.util.find_spec(m.partition(".")[0]) is None]
    extras = sorted({wanted[m] for m in missing})
    reason = f"needs the {', '.join(map(repr, extras))} extra (missing: {', '.join(missing)})"
    return pytest.mark.skipif(bool(missing) and not required(), reason=reason)


def missing_extra(err: BaseException) -> str | None:
    """The extra whose absence raised ``err`` (an import error or one it was raised from), if any.

    asf's own modules re-raise a missing optional package as an ``ImportError`` that names the
    extra; the ``ModuleNotFoundError`` behind it says which package it was.
    """
    seen: BaseException | None = err
    while seen is not None:
        if isinstance(seen, ModuleNotFoundError) and seen.name:
            extra = EXTRA_OF.get(seen.name.partition(".")[0])
            if extra is not None:
                return extra
        seen = seen.__cause__ or seen.__context__
    return None


def skip_if_missing(err: BaseException) -> None:
    """Skip the running test if ``err`` comes of a missing extra (and extras are not required)."""
    extra = missing_extra(err)
    if extra is not None and not required():
        pytest.skip(f"needs the {extra!r} extra (pip install -e '.[{extra}]'): {err}")
