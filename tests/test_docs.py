"""The documentation's examples run.

* Every ```` ```python ```` block of ``docs/*.md`` and ``README.md`` is executed; the blocks of one
  page run in order in one fresh namespace, so a page reads as one script. Blocks fenced with
  another language (```` ```text ````, ```` ```console ````, ```` ```bash ````, ...) are not run.
* The code cells of the tutorials (``docs/tutorials/*.md``, MyST notebooks that the documentation
  build executes) run here too, in the same way, so a broken tutorial fails the tests as well as
  the build.
* Every doctest in the docstrings of the ``asf`` modules runs, one test per module.
* Every public module has its page in the API reference (written by ``docs/conf.py``), and every
  public name of every module is documented on one of those pages.
* The intersphinx inventories the build reads offline exist and are what their script writes.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil
import re
import traceback
from pathlib import Path
from typing import Any

import pytest

import asf
from tests import extras

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
# docs/api/ holds the generated API pages (autodoc directives, no examples).
PAGES = [
    *sorted(p for p in DOCS.rglob("*.md") if DOCS / "api" not in p.parents),
    ROOT / "README.md",
]
TUTORIALS = sorted((DOCS / "tutorials").glob("*.md"))

# An opening fence (``` or longer, or ~~~), an info string, the body, the same fence closing it.
_FENCE = re.compile(
    r"^(?P<indent>[ \t]{0,3})(?P<fence>`{3,}|~{3,})[ \t]*(?P<info>[^\n`]*)\n"
    r"(?P<body>.*?)"
    r"^(?P=indent)(?P=fence)[ \t]*$",
    re.MULTILINE | re.DOTALL,
)


_CELL_LANGUAGES = ("ipython3", "python", "python3")


def _cell_body(body: str) -> tuple[int, str]:
    """A ``{code-cell}``'s source without its options (``:tags: [...]`` lines, or a ``---`` block),
    and how many lines those took."""
    lines = body.splitlines(keepends=True)
    skip = 0
    if lines and lines[0].strip() == "---":
        skip = next(i for i in range(1, len(lines)) if lines[i].strip() == "---") + 1
    else:
        while skip < len(lines) and lines[skip].startswith(":"):
            skip += 1
    return skip, "".join(lines[skip:])


def python_blocks(text: str) -> list[tuple[int, str]]:
    """The code of Markdown ``text`` that runs, as ``(first line, source)`` pairs.

    That is the fenced blocks whose info string is exactly the language ``python`` (or ``py``,
    ``python3``), and the notebook cells ``{code-cell} ipython3`` (or ``python``) of MyST
    notebooks, their options left out; ``{code-block} python`` directives and every other
    language are left alone.
    """
    blocks = []
    for m in _FENCE.finditer(text):
        words = m.group("info").split()
        line = text.count("\n", 0, m.start("body")) + 1
        if words and words[0] in ("python", "py", "python3"):
            blocks.append((line, m.group("body")))
        elif words[:1] == ["{code-cell}"] and words[1:2] and words[1] in _CELL_LANGUAGES:
            skip, source = _cell_body(m.group("body"))
            blocks.append((line + skip, source))
    return blocks


def _page_id(page: Path) -> str:
    return str(page.relative_to(ROOT))


PAGES_WITH_CODE = [p for p in PAGES if python_blocks(p.read_text(encoding="utf-8"))]


def test_block_extraction() -> None:
    text = (
        "# Title\n\n"
        "```python\nx = 1\n```\n\n"
        "```text\nnot python\n```\n\n"
        "````python\ny = '```'\n````\n\n"
        "```console\n$ asf run\n```\n\n"
        "```{code-block} python\nz = 3\n```\n\n"
        "```py\nw = 4\n```\n"
    )
    assert python_blocks(text) == [(4, "x = 1\n"), (12, "y = '```'\n"), (24, "w = 4\n")]


def test_cell_extraction() -> None:
    text = (
        "---\nfile_format: mystnb\n---\n\n"
        "```{code-cell} ipython3\nx = 1\n```\n\n"
        "```{code-cell} ipython3\n:tags: [hide-input]\n\ny = 2\n```\n\n"
        "```{code-cell} ipython3\n---\ntags: [hide-output]\n---\nz = 3\n```\n\n"
        "```{code-cell} bash\nls\n```\n\n"
        "```{code-block} python\nnot run\n```\n"
    )
    assert python_blocks(text) == [(6, "x = 1\n"), (11, "\ny = 2\n"), (19, "z = 3\n")]


def test_the_tutorial_pages_have_examples() -> None:
    # Guards the extraction: if these pages' examples were not found, nothing would be tested.
    found = {_page_id(p) for p in PAGES_WITH_CODE}
    for name in (
        "docs/quickstart.md",
        "docs/concepts.md",
        "docs/architecture.md",
        "docs/extending.md",
        "docs/environments.md",
        "docs/tutorials/first-experiment.md",
        "docs/tutorials/custom-detector.md",
        "README.md",
    ):
        assert name in found, f"no ```python block or code cell found in {name}"


@extras.needs("jupyter_client", "myst_nb")
@pytest.mark.parametrize("page", TUTORIALS, ids=_page_id)
def test_tutorials_are_executed_notebooks(page: Path) -> None:
    # myst-nb executes a page only if its front matter makes it a notebook, with a kernel that
    # exists; the build must fail on an error in a cell, and show the cells' output.
    import jupyter_client.kernelspec

    conf = _conf()
    text = page.read_text(encoding="utf-8")
    front = re.match(r"---\n(.*?)\n---\n", text, re.DOTALL)
    assert front, f"{_page_id(page)} has no front matter"
    assert re.search(r"^file_format: mystnb$", front.group(1), re.MULTILINE)
    kernel = re.search(r"^  name: (\S+)$", front.group(1), re.MULTILINE)
    assert kernel, f"{_page_id(page)} names no kernel"
    assert kernel.group(1) in jupyter_client.kernelspec.find_kernel_specs()
    assert "myst_nb" in conf.extensions
    assert conf.nb_execution_mode in ("cache", "force")
    assert conf.nb_execution_raise_on_error is True
    assert re.search(r"^```\{code-cell\} ipython3$", text, re.MULTILINE)
    assert "```python" not in text  # a plain block in a notebook would be shown, not run
    index = (DOCS / "index.md").read_text(encoding="utf-8")
    assert f"tutorials/{page.stem}\n" in index, f"{page.stem} is in no toctree of index.md"


#: Pages whose examples need an optional package without importing it (they run asf compare,
#: which draws); a page that imports one is skipped from its ImportError.
PAGE_NEEDS = {"docs/extending.md": ("matplotlib",)}


@pytest.mark.parametrize("page", PAGES_WITH_CODE, ids=_page_id)
def test_page_examples_run(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for module in PAGE_NEEDS.get(_page_id(page), ()):
        extras.need(module)
    monkeypatch.chdir(tmp_path)  # examples that write files write them here
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict[str, object] = {"__name__": "__docs__"}
    text = page.read_text(encoding="utf-8")
    for number, (line, source) in enumerate(python_blocks(text), start=1):
        filename = f"{_page_id(page)}:block-{number}"
        try:
            # Line numbers in tracebacks are those of the page.
            code = compile("\n" * (line - 1) + source, filename, "exec")
            exec(code, namespace)
        except Exception as exc:
            extras.skip_if_missing(exc)  # e.g. docs/pettingzoo.md without the pettingzoo extra
            pytest.fail(
                f"{_page_id(page)}: python block {number} (starting at line {line}) failed:\n"
                f"{traceback.format_exc()}",
                pytrace=False,
            )


# -- doctests ----------------------------------------------------------------------------------


def _importable(modname: str) -> bool:
    """Whether ``modname`` imports; ``False`` only when an optional extra it needs is absent."""
    try:
        importlib.import_module(modname)
    except ImportError as exc:
        if extras.missing_extra(exc) is None or extras.required():
            raise
        return False
    return True


def _modules() -> list[str]:
    names = ["asf"]
    for info in pkgutil.walk_packages(asf.__path__, prefix="asf."):
        names.append(info.name)
    return sorted(n for n in names if _importable(n))


#: The API reference documents every module: checking it needs every extra a module imports.
needs_every_module = extras.needs("sphinx", "myst_nb", "pettingzoo", "gymnasium", "numba")


def _doctests(modname: str) -> list[doctest.DocTest]:
    module = importlib.import_module(modname)
    tests = doctest.DocTestFinder(exclude_empty=True).find(module, modname)
    return [t for t in tests if t.examples]


MODULES_WITH_DOCTESTS = [m for m in _modules() if _doctests(m)]


def test_doctest_collection_is_complete() -> None:
    # Independent of DocTestFinder: every module whose source shows a ">>>" prompt has doctests.
    for modname in _modules():
        module = importlib.import_module(modname)
        source = inspect.getsource(module)
        if re.search(r"^\s*>>> ", source, re.MULTILINE):
            assert modname in MODULES_WITH_DOCTESTS, f"{modname} has >>> examples not collected"
    assert MODULES_WITH_DOCTESTS


class _Runner(doctest.DocTestRunner):
    """A doctest runner that keeps the first exception of a missing optional extra."""

    missing: BaseException | None = None

    def report_unexpected_exception(self, out: Any, test: Any, example: Any, exc_info: Any) -> None:
        if self.missing is None and extras.missing_extra(exc_info[1]) is not None:
            self.missing = exc_info[1]
        super().report_unexpected_exception(out, test, example, exc_info)


@pytest.mark.parametrize("modname", MODULES_WITH_DOCTESTS)
def test_docstring_examples(modname: str) -> None:
    runner = _Runner(optionflags=doctest.ELLIPSIS)
    out: list[str] = []
    for test in _doctests(modname):
        runner.run(test, out=out.append)
    result = runner.summarize(verbose=False)
    if result.failed and runner.missing is not None:
        extras.skip_if_missing(runner.missing)  # e.g. asf.experiments.report's figures
    assert result.failed == 0, (
        f"{result.failed} of {result.attempted} doctests failed in {modname}:\n" + "".join(out)
    )


# -- API reference ---------------------------------------------------------------------------------
# docs/conf.py writes docs/api/<module>.md for every public module at the start of a build; these
# tests run the same code, without Sphinx, and check its pages against an independent account of
# what is public.


def _conf():
    import importlib.util
    import sys

    if "asf_docs_conf" not in sys.modules:
        spec = importlib.util.spec_from_file_location("asf_docs_conf", DOCS / "conf.py")
        assert spec and spec.loader
        module = importlib.util.module_from_spec(spec)
        sys.modules["asf_docs_conf"] = module
        spec.loader.exec_module(module)
    return sys.modules["asf_docs_conf"]


@pytest.fixture(scope="module")
def api_pages() -> dict[str, str]:
    return _conf().api_pages()


def _public_modules() -> list[str]:
    """Modules with no part of their name starting with "_", unless ``__all__`` is empty."""
    out = []
    for modname in _modules():
        if any(part.startswith("_") for part in modname.split(".")):
            continue
        if getattr(importlib.import_module(modname), "__all__", None) == []:
            continue
        out.append(modname)
    return out


def _public_names(modname: str) -> list[str]:
    """``__all__``; without one, the classes and functions the module defines and the constants
    it documents with ``#:``."""
    from sphinx.pycode import ModuleAnalyzer

    module = importlib.import_module(modname)
    if hasattr(module, "__all__"):
        names = list(module.__all__)
    else:
        docs = ModuleAnalyzer.for_module(modname).find_attr_docs()
        names = [
            name
            for name, obj in vars(module).items()
            if not name.startswith("_")
            and (
                ((inspect.isclass(obj) or inspect.isfunction(obj)) and obj.__module__ == modname)
                or ("", name) in docs
            )
        ]
    return names


_DIRECTIVE = re.compile(
    r"^\.\. (?:auto(?:class|function|exception|data)|py:data):: (\S+)$", re.MULTILINE
)


def _resolve(path: str) -> object:
    module, _, name = path.rpartition(".")
    return getattr(importlib.import_module(module), name)


@needs_every_module
def test_every_public_module_has_an_api_page(api_pages: dict[str, str]) -> None:
    modules = _public_modules()
    assert {"asf", "asf.agent", "asf.experiments", "asf.experiments.replay"} <= set(modules)
    assert sorted(api_pages) == sorted(f"{m}.md" for m in modules)
    for modname in modules:
        page = api_pages[f"{modname}.md"]
        assert page.startswith(f"# `{modname}`\n"), modname
        assert f".. automodule:: {modname}\n   :no-members:" in page, modname


@needs_every_module
def test_every_public_name_is_documented(api_pages: dict[str, str]) -> None:
    # Each public name of each module is documented by exactly one directive, on some page, under
    # a name that imports the same object.
    documented: dict[str, str] = {}
    for page, text in api_pages.items():
        for target in _DIRECTIVE.findall(text):
            assert target not in documented, f"{target} documented twice"
            documented[target] = page
    for modname in _public_modules():
        module = importlib.import_module(modname)
        for name in _public_names(modname):
            obj = getattr(module, name)
            if inspect.ismodule(obj):
                continue
            hits = [
                target
                for target in documented
                if target.rpartition(".")[2] == name and _resolve(target) is obj
            ]
            assert hits, f"{modname}.{name} is documented on no API page"


@needs_every_module
def test_packages_say_where_their_names_are(api_pages: dict[str, str]) -> None:
    # A package's page documents each of its names, or has a row linking to the object's entry
    # on the page of the module that defines it.
    for modname in _public_modules():
        module = importlib.import_module(modname)
        if not hasattr(module, "__path__"):
            continue
        page = api_pages[f"{modname}.md"]
        rows = dict(re.findall(r"^\| \{py:\w+\}`~(\S+)` \| \{py:mod\}`(\S+)` \|$", page, re.M))
        for name in _public_names(modname):
            obj = getattr(module, name)
            if inspect.ismodule(obj) or re.search(
                rf"^\.\. (?:auto\w+|py:data):: {re.escape(modname)}\.{re.escape(name)}$",
                page,
                re.MULTILINE,
            ):
                continue
            linked = [
                (full, home)
                for full, home in rows.items()
                if full.rpartition(".")[2] == name and _resolve(full) is obj
            ]
            assert linked, f"the page of {modname} neither documents nor points to {name}"
            full, home = linked[0]
            assert f"{home}.md" in api_pages and full in api_pages[f"{home}.md"], (name, home)
        children = [m for m in _public_modules() if m.rpartition(".")[0] == modname]
        for child in children:  # the module tree: each page under its package's
            assert f"\n{child}\n" in page.split("```{toctree}")[-1], (modname, child)
    assert "api/asf\n" in (DOCS / "api.md").read_text(encoding="utf-8")


@needs_every_module
def test_objects_are_documented_by_the_name_users_import() -> None:
    # asf.strategies.ComponentFocus, not asf.strategies.component.ComponentFocus; a name its
    # subpackage does not export stays under its module (asf.experiments.replay.draw_replay).
    objects = {full for entries in _conf().api_objects().values() for _, full, _ in entries}
    assert "asf.strategies.ComponentFocus" in objects
    assert "asf.experiments.run_trials" in objects
    assert "asf.agent.Agent" in objects
    assert "asf.experiments.replay.draw_replay" in objects
    assert "asf.experiments.results.results_schema" in objects
    assert not any(".component.ComponentFocus" in full for full in objects)


@needs_every_module
def test_api_pages_are_written_and_stale_ones_removed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, api_pages: dict[str, str]
) -> None:
    conf = _conf()
    monkeypatch.setattr(conf, "API_DIR", tmp_path)
    (tmp_path / "asf.gone.md").write_text("# a module that no longer exists\n")
    conf.write_api_pages()
    assert sorted(p.name for p in tmp_path.glob("*.md")) == sorted(api_pages)
    assert (tmp_path / "asf.md").read_text(encoding="utf-8") == api_pages["asf.md"]


# -- intersphinx -----------------------------------------------------------------------------------


@extras.needs("sphinx")
def test_intersphinx_inventories_are_local_and_load() -> None:
    from sphinx.util.inventory import InventoryFile

    conf = _conf()
    assert {"python", "numpy", "attrs", "pandas", "pettingzoo", "gymnasium"} <= set(
        conf.intersphinx_mapping
    )
    for name, (url, inventory) in conf.intersphinx_mapping.items():
        assert url.startswith("https://"), name
        path = DOCS / inventory
        assert path.is_file(), f"{name}: {inventory} is missing (CI builds offline)"
        with path.open("rb") as f:
            data = InventoryFile.load(f, url, lambda base, uri: f"{base}/{uri}")
        entries = data.data if hasattr(data, "data") else data
        assert entries, f"{name}: {inventory} is empty"
    python = InventoryFile.load((DOCS / "_intersphinx/python.inv").open("rb"), "", lambda b, u: u)
    python = python.data if hasattr(python, "data") else python
    assert "collections.abc.Sequence" in python["py:class"]


@extras.needs("sphinx")
def test_curated_inventories_are_what_the_script_writes(tmp_path: Path) -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "make_inventories", DOCS / "_intersphinx/make_inventories.py"
    )
    assert spec and spec.loader
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    for name, (project, version, entries) in script.CURATED.items():
        script.write_inventory(tmp_path / name, project, version, entries)
        committed = (DOCS / "_intersphinx" / name).read_bytes()
        assert (tmp_path / name).read_bytes() == committed, f"run {spec.origin} ({name})"
