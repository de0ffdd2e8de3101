"""asf never pickles or unpickles: no ``pickle`` (or a relative) anywhere in the code of ``asf/``.

The check reads every module's syntax tree, so that what counts is code, not prose: docstrings and
comments may mention the word (``multiprocessing`` pickles a task to send it to a worker, and the
docstrings that say what must be picklable are fine). It fails on

* importing ``pickle``, ``cPickle``, ``_pickle``, ``cloudpickle``, ``dill``, ``shelve``,
  ``marshal``, ``copyreg`` or ``joblib`` (as ``import x``, ``from x import ...``, or by name
  through ``importlib``/``__import__``);
* any name, attribute or keyword containing ``pickle`` (``pickle.loads``, ``ray.cloudpickle``,
  ``allow_pickle=True``), except the keyword ``allow_pickle=False``;
* any other string in the code that contains ``pickle`` (a module name imported indirectly).

:func:`pickle_uses` is tested on sources that must fail and sources that must pass, so the check
itself can fail.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import asf

PACKAGE = Path(asf.__file__).resolve().parent
#: Modules that serialise arbitrary objects (and so can run code when reading).
FORBIDDEN_MODULES = {
    "pickle",
    "cPickle",
    "_pickle",
    "cloudpickle",
    "dill",
    "shelve",
    "marshal",
    "copyreg",
    "joblib",
}


def _docstrings(tree: ast.AST) -> set[int]:
    """``id`` of every docstring node (first statement of a module, class or function)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if (
                body
                and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)
            ):
                out.add(id(body[0].value))
    return out


def _forbidden_module(name: str) -> bool:
    top = name.split(".")[0]
    return top in FORBIDDEN_MODULES or "pickle" in name.lower()


def pickle_uses(source: str, filename: str = "<source>") -> list[str]:
    """Every use of pickling in ``source``, as ``"file:line: what"`` (empty if there is none)."""
    tree = ast.parse(source, filename)
    docs = _docstrings(tree)
    found: list[str] = []

    def hit(node: ast.AST, what: str) -> None:
        found.append(f"{filename}:{getattr(node, 'lineno', '?')}: {what}")

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if _forbidden_module(alias.name):
                    hit(node, f"import {alias.name}")
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if _forbidden_module(module):
                hit(node, f"from {module} import ...")
            for alias in node.names:
                if "pickle" in alias.name.lower():
                    hit(node, f"from {module} import {alias.name}")
        elif isinstance(node, ast.keyword):
            if node.arg is not None and "pickle" in node.arg.lower():
                allowed = (
                    node.arg == "allow_pickle"
                    and isinstance(node.value, ast.Constant)
                    and node.value.value is False
                )
                if not allowed:
                    hit(node, f"keyword {node.arg}={ast.unparse(node.value)}")
        elif isinstance(node, ast.Name):
            if "pickle" in node.id.lower() or node.id in FORBIDDEN_MODULES:
                hit(node, f"name {node.id}")
        elif isinstance(node, ast.Attribute):
            if "pickle" in node.attr.lower():
                hit(node, f"attribute .{node.attr}")
        elif isinstance(node, ast.arg):
            if "pickle" in node.arg.lower():
                hit(node, f"argument {node.arg}")
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            if "pickle" in node.name.lower() or node.name in ("__reduce__", "__reduce_ex__"):
                hit(node, f"definition {node.name}")
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            if id(node) in docs:
                continue
            text = node.value
            if "pickle" in text.lower() or text.strip() in FORBIDDEN_MODULES:
                hit(node, f"string {text[:60]!r}")
    return found


def _sources() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_the_package_is_found() -> None:
    names = {p.name for p in _sources()}
    assert {"__init__.py", "saving.py", "qtable.py", "cli.py"} <= names


def test_asf_never_pickles() -> None:
    uses = []
    for path in _sources():
        uses += pickle_uses(path.read_text(encoding="utf-8"), str(path.relative_to(PACKAGE)))
    assert not uses, "pickling in asf:\n" + "\n".join(uses)


def test_the_saved_agents_reader_says_so() -> None:
    # The reader loads its arrays with allow_pickle=False (and refuses object arrays before).
    text = (PACKAGE / "saving.py").read_text(encoding="utf-8")
    assert "allow_pickle=False" in text
    assert "allow_pickle=True" not in text


@pytest.mark.parametrize(
    "source",
    [
        "import pickle",
        "import pickle as p",
        "import cPickle",
        "import dill",
        "import os, shelve",
        "import marshal",
        "from pickle import loads",
        "from pickle import *",
        "from ray import cloudpickle",
        "from ray.cloudpickle import dumps",
        "from copyreg import pickle as reg",
        "import joblib.numpy_pickle",
        "np.load(f, allow_pickle=True)",
        "np.load(f, allow_pickle=flag)",
        "np.save(f, a, allow_pickle=1)",
        "x = pickle.loads(data)",
        "import importlib\nm = importlib.import_module('pickle')",
        "m = __import__('pickle')",
        "m = __import__('marshal')",
        "obj = ray.cloudpickle.dumps(x)",
        "def save(data, pickler): ...",
        "class A:\n    def __reduce__(self): ...",
        "def f():\n    '''docstring'''\n    name = 'pick' + 'le'\n    return 'pickle'",
    ],
)
def test_the_check_fails_on_pickling(source: str) -> None:
    assert pickle_uses(source), source


@pytest.mark.parametrize(
    "source",
    [
        '"""A module that never uses pickle."""\nimport json',
        "# pickle is never used here\nx = 1",
        "np.load(f, allow_pickle=False)",
        "np.lib.format.read_array(f, allow_pickle=False)",
        "def f():\n    '''Arguments must pickle (multiprocessing sends them).'''\n    return 1",
        "class C:\n    '''Picklable by multiprocessing.'''",
        "import multiprocessing\npool = multiprocessing.get_context().Pool(2)",
        "import json\njson.loads(text)",
    ],
)
def test_the_check_passes_clean_code(source: str) -> None:
    assert not pickle_uses(source), pickle_uses(source)
