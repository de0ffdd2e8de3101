"""Sphinx configuration of the asf documentation (MyST Markdown pages and notebooks, via myst-nb).

Build (as CI does, ``.ci/run``)::

    python -m sphinx -n -W --keep-going -b html docs <out>/html

``-n`` (nitpicky) makes every unresolved cross-reference a warning and ``-W`` every warning an
error. References to Python, numpy, attrs, pandas, matplotlib, PettingZoo and Gymnasium resolve
offline, through the inventories in ``docs/_intersphinx/`` (``make_inventories.py`` there says
where each came from and rebuilds them).

The API reference has one page per public module, written to ``docs/api/`` at the start of every
build from a walk of the package (:func:`api_pages`): a module added to asf gets its page without
editing anything here. The tutorials (``docs/tutorials/``) are notebooks in MyST Markdown,
executed at every build; a cell that raises fails the build.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
if str(ROOT) not in sys.path:  # import the checkout even if asf is not installed
    sys.path.insert(0, str(ROOT))

from asf import __version__  # noqa: E402

project = "asf"
author = "asf developers"
copyright = "2005 paper: L. Buşoniu, B. De Schutter, R. Babuška; code: asf developers"
release = __version__
version = ".".join(__version__.split(".")[:2])

extensions = [
    "myst_nb",  # MyST Markdown pages (it brings myst_parser) and executed notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.intersphinx",
    "sphinx.ext.viewcode",  # a [source] link on every documented object
]

root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "_intersphinx", "**/.ipynb_checkpoints"]

# -- MyST ---------------------------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3  # "page.md#a-heading" links

# -- myst-nb: the tutorials are executed at every build -------------------------------------------
# Pages with ``file_format: mystnb`` front matter are notebooks; every other page is plain MyST.
# "cache": executed once per build directory (jupyter-cache), again when a cell changes; a fresh
# build directory, as in CI, executes everything.
nb_execution_mode = "cache"
nb_execution_raise_on_error = True  # a cell that raises fails the build
nb_execution_show_tb = True  # ... and the log shows its traceback
nb_execution_timeout = 120  # seconds per cell
nb_execution_in_temp = True  # files the examples write go to a temporary folder, not docs/
nb_merge_streams = True

# -- intersphinx: offline, from the inventories in docs/_intersphinx/ ----------------------------
# Each entry: the site the links point to, and the inventory file of that site committed here
# (CI has no network). docs/_intersphinx/make_inventories.py rebuilds them and says how.
_INV = "_intersphinx"
intersphinx_mapping = {
    "python": ("https://docs.python.org/3", f"{_INV}/python.inv"),
    "numpy": ("https://numpy.org/doc/stable", f"{_INV}/numpy.inv"),
    "attrs": ("https://www.attrs.org/en/stable", f"{_INV}/attrs.inv"),
    "pandas": ("https://pandas.pydata.org/docs", f"{_INV}/pandas.inv"),
    "matplotlib": ("https://matplotlib.org/stable", f"{_INV}/matplotlib.inv"),
    "pettingzoo": ("https://pettingzoo.farama.org", f"{_INV}/pettingzoo.inv"),
    "gymnasium": ("https://gymnasium.farama.org", f"{_INV}/gymnasium.inv"),
}

# -- nitpicky ------------------------------------------------------------------------------------
nitpicky = True
# Names that have no documentation page anywhere, so no reference to them can resolve. Each is
# listed with the reason; everything else must resolve.
nitpick_ignore = [
    # numpy's private protocol classes, which ``numpy.typing.ArrayLike`` expands to in signatures;
    # numpy documents ArrayLike itself only.
    ("py:class", "numpy._typing._array_like._SupportsArray"),
    ("py:class", "numpy._typing._nested_sequence._NestedSequence"),
    ("py:class", "numpy._typing._array_like._Buffer"),
]

# -- autodoc + napoleon (numpydoc-style docstrings) ------------------------------------------
autodoc_default_options = {
    "members": True,
    "show-inheritance": True,
    "member-order": "bysource",
}
autodoc_typehints = "signature"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = False
autoclass_content = "class"

napoleon_google_docstring = False
napoleon_numpy_docstring = True
# "Attributes" sections as :ivar: fields: autodoc already documents NamedTuple fields and
# ``#:``-commented attributes as objects, and a second ``.. attribute::`` of the same name from
# napoleon would be a duplicate object description.
napoleon_use_ivar = True
napoleon_use_rtype = False
# The interface modules (asf/*/base.py) document their contract under these headings; they are
# not numpydoc sections, and a reStructuredText section title inside a docstring is an error, so
# napoleon renders them as rubrics.
napoleon_custom_sections = ["Override", "Invariants a subclass must keep", "Factories"]
# Types of "Parameters" entries ("sequence of int, optional") are left to Sphinx, which splits
# them at brackets, commas, "of" and "or" and cross-references each word, finding short names
# ("GridWorld") anywhere in asf. (napoleon_preprocess_types would turn "list[int]" into one
# unresolvable name and lose the short-name search.) The plain-English words the docstrings use
# for types are resolved by _resolve_missing below, from TYPE_WORDS.
napoleon_preprocess_types = False

# -- HTML ----------------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"asf {release}"
html_static_path: list[str] = []
html_theme_options = {"navigation_with_keys": True}


# -- module-level constants ---------------------------------------------------------------------
# Subpackages such as ``asf.envs`` re-export constants (``ACTIONS``, ``PAPER_WORLDS``, ...) whose
# ``#:`` doc-comments live in the submodule that defines them. autodoc reads doc-comments from the
# module it documents only, so ``autodata`` of the public name ``asf.envs.ACTIONS`` would show the
# docstring of the value's *type* ("dict() -> new empty dictionary"). ``_constant_doc`` supplies
# the doc-comment from the module that defines the constant.

_MISSING = object()


def _attr_docs(modname: str) -> dict[tuple[str, str], list[str]]:
    from sphinx.pycode import ModuleAnalyzer

    try:
        return dict(ModuleAnalyzer.for_module(modname).find_attr_docs())
    except Exception:
        return {}


def _defining_doc(fullname: str, obj: object) -> list[str] | None:
    """The ``#:`` doc-comment of constant ``fullname`` (bound to ``obj``) in some asf module.

    The module of ``fullname`` is asked first, then the modules under it, then every asf module:
    equal small values (``1``, ``"png"``) are one object, and the nearest module that binds the
    name to it is the one that defines it.
    """
    modname, _, name = fullname.rpartition(".")
    candidates = sorted(m for m in sys.modules if m == "asf" or m.startswith("asf."))
    candidates.sort(key=lambda m: (m != modname, not m.startswith(modname + ".")))
    for candidate in candidates:
        module = sys.modules.get(candidate)
        if module is None or getattr(module, name, _MISSING) is not obj:
            continue
        doc = _attr_docs(candidate).get(("", name))
        if doc:
            return list(doc)
    return None


def _constant_doc(app, what, name, obj, options, lines):
    if what == "data":
        doc = _defining_doc(name, obj)
        if doc:
            lines[:] = doc


# -- the API reference: one page per public module ----------------------------------------------
# A module is public when no part of its name starts with "_" and it does not declare
# ``__all__ = []`` (nothing public: the numba kernels, the command line's report glue). Its public
# names are its ``__all__``; a module without ``__all__`` (asf.envs.pettingzoo,
# asf.experiments.replay) makes public the classes and functions it defines and the constants it
# documents with ``#:``. Each object is documented once, on the page of the module that defines
# it, under the name users import it by: ``asf.strategies.ComponentFocus`` (the subpackage
# exports it), not ``asf.strategies.component.ComponentFocus``. A package's page shows its
# docstring, where each of its names is documented, and the pages of its modules.

#: Descriptions of names that have no docstring or ``#:`` comment to show.
API_DESCRIPTIONS = {
    "asf.__version__": ("str", "The version of asf, a string such as ``'0.1.0'``."),
}

API_DIR = DOCS / "api"


def public_modules() -> list[str]:
    """Every public module of asf, packages included, sorted by name."""
    import asf

    names = ["asf"] + [info.name for info in pkgutil.walk_packages(asf.__path__, prefix="asf.")]
    out = []
    for name in sorted(names):
        if any(part.startswith("_") for part in name.split(".")):
            continue
        if getattr(importlib.import_module(name), "__all__", None) == []:
            continue
        out.append(name)
    return out


def public_names(modname: str) -> list[str]:
    """The public names of module ``modname`` (see above), in ``__all__`` or definition order."""
    module = importlib.import_module(modname)
    if hasattr(module, "__all__"):
        names = list(module.__all__)
    else:
        docs = _attr_docs(modname)
        names = [
            name
            for name, obj in vars(module).items()
            if not name.startswith("_")
            and (
                ((inspect.isclass(obj) or inspect.isroutine(obj)) and obj.__module__ == modname)
                or ("", name) in docs
            )
        ]
    return names


def _kind(obj: object) -> str:
    """The py-domain object type autodoc documents ``obj`` as."""
    if inspect.isclass(obj):
        return "exception" if issubclass(obj, BaseException) else "class"
    if inspect.isroutine(obj):
        return "function"
    return "data"


_ROLE = {"class": "class", "exception": "exc", "function": "func", "data": "data"}


def _is_package(modname: str) -> bool:
    return hasattr(importlib.import_module(modname), "__path__")


def _home(modname: str, name: str, obj: object, public: set[str]) -> str:
    """The public module whose page documents ``modname.name``."""
    if inspect.isclass(obj) or inspect.isroutine(obj):
        home = getattr(obj, "__module__", None) or modname
        while home and home not in public:  # defined in a private module: its public parent
            home = home.rpartition(".")[0]
        if home and home.startswith("asf"):
            return home
        return modname
    # A constant: documented by the module that lists it, unless it is a package re-exporting it
    # from one of its modules.
    if _is_package(modname):
        for sub in public:
            if sub.startswith(modname + ".") and name in public_names(sub):
                if getattr(importlib.import_module(sub), name, _MISSING) is obj:
                    return sub
    return modname


def _documented_name(modname: str, name: str, obj: object) -> str:
    """``package.name`` if the module's subpackage exports the object, else ``module.name``."""
    parent = modname.rpartition(".")[0]
    if parent and parent != "asf":
        package = importlib.import_module(parent)
        if name in getattr(package, "__all__", ()) and getattr(package, name, _MISSING) is obj:
            return f"{parent}.{name}"
    return f"{modname}.{name}"


def api_objects() -> dict[str, list[tuple[str, str, str]]]:
    """Per public module, the objects its page documents: ``(name, documented name, kind)``."""
    from sphinx.pycode import ModuleAnalyzer

    modules = public_modules()
    public = set(modules)
    out: dict[str, list[tuple[str, str, str]]] = {m: [] for m in modules}
    for modname in modules:
        module = importlib.import_module(modname)
        try:
            order = ModuleAnalyzer.for_module(modname).tagorder
        except Exception:
            order = {}
        entries = []
        for position, name in enumerate(public_names(modname)):
            obj = getattr(module, name)
            if inspect.ismodule(obj) or _home(modname, name, obj, public) != modname:
                continue
            entries.append((order.get(name, len(order) + position), name, obj))
        for _, name, obj in sorted(entries, key=lambda e: e[0]):
            out[modname].append((name, _documented_name(modname, name, obj), _kind(obj)))
    return out


def _autodoc(fullname: str, kind: str, obj: object) -> list[str]:
    if fullname in API_DESCRIPTIONS:
        type_, text = API_DESCRIPTIONS[fullname]
        return [f".. py:data:: {fullname}", f"   :type: {type_}", "", f"   {text}", ""]
    lines = [f".. auto{kind}:: {fullname}"]
    if kind == "data" and isinstance(obj, (dict, list, set, frozenset, tuple)) and len(obj) > 3:
        lines.append("   :no-value:")  # long literals: the text says what they hold
    return [*lines, ""]


def api_pages() -> dict[str, str]:
    """The API pages, ``{file name under docs/api/: Markdown text}``, one per public module."""
    objects = api_objects()
    documented = {
        (name, full): (kind, home)
        for home, entries in objects.items()
        for name, full, kind in entries
    }
    pages = {}
    for modname, entries in objects.items():
        module = importlib.import_module(modname)
        text = [
            f"# `{modname}`",
            "",
            "```{eval-rst}",
            f".. automodule:: {modname}",
            "   :no-members:",
            "```",
            "",
        ]
        own = {name for name, _, _ in entries}
        reexports = []
        for name in public_names(modname):
            obj = getattr(module, name)
            if name in own or inspect.ismodule(obj):
                continue
            # the entry documenting this object: the one inside this package if there are two
            matches = [
                full
                for (n, full) in documented
                if n == name and getattr(_import_parent(full), name, _MISSING) is obj
            ]
            matches.sort(key=lambda full: not full.startswith(modname + "."))
            full = matches[0]
            kind, home = documented[name, full]
            reexports.append(f"| {{py:{_ROLE[kind]}}}`~{full}` | {{py:mod}}`{home}` |")
        if reexports:
            text += [
                f"Importable from `{modname}` and documented on the page of the module that"
                " defines them:",
                "",
                f"| `{modname}.` name | defined and documented in |",
                "|---|---|",
                *reexports,
                "",
            ]
        if entries:
            text += ["```{eval-rst}"]
            for name, full, kind in entries:
                text += _autodoc(full, kind, getattr(module, name))
            text += ["```", ""]
        children = [m for m in objects if m.rpartition(".")[0] == modname]
        if children and _is_package(modname):
            text += ["## Modules", "", "```{toctree}", ":maxdepth: 1", "", *children, "```", ""]
        pages[f"{modname}.md"] = "\n".join(text)
    return pages


def _import_parent(fullname: str) -> object:
    return importlib.import_module(fullname.rpartition(".")[0])


def write_api_pages(app=None) -> None:
    """Write :func:`api_pages` to ``docs/api/`` (files unchanged are not touched); remove the
    pages of modules that are gone."""
    API_DIR.mkdir(exist_ok=True)
    pages = api_pages()
    for name, text in pages.items():
        path = API_DIR / name
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
    for path in API_DIR.glob("asf*.md"):
        if path.name not in pages:
            path.unlink()


# -- references Sphinx does not resolve by itself ---------------------------------------------
# Called for every reference that neither the Python domain nor intersphinx resolved; whatever
# this leaves unresolved is a warning of the nitpicky build, so a typo still fails it.

#: Words the docstrings use in types, and what they stand for: a name to link to, or ``None`` for
#: a word of the numpydoc type syntax that is no type ("int, optional", "bool, default True").
TYPE_WORDS: dict[str, str | None] = {
    "optional": None,
    "default": None,
    "sequence": "collections.abc.Sequence",
    "sequences": "collections.abc.Sequence",
    "mapping": "collections.abc.Mapping",
    "iterable": "collections.abc.Iterable",
    "iterables": "collections.abc.Iterable",
    "callable": "collections.abc.Callable",
    "path-like": "os.PathLike",
    "path": "os.PathLike",
    "Path": "pathlib.Path",
    "DataFrame": "pandas.DataFrame",  # annotations of modules that import pandas lazily
    "Axes": "matplotlib.axes.Axes",  # ... and matplotlib, under TYPE_CHECKING
    "Figure": "matplotlib.figure.Figure",
    "matplotlib Axes": "matplotlib.axes.Axes",
    "text stream": "io.TextIOBase",
    "shape": None,  # "ndarray of int, shape (height, width)"
    "method": None,  # "mapping of method to Results": a method's name
    "key": None,  # "mapping of key to ...": a focus key
}

#: Parts of numpydoc types that are values, not types: defaults ("int, default 0") and sets of
#: allowed values (``{"dense", "lazy"}``, which Sphinx splits at the comma), shown as they are.
_NOT_A_TYPE = re.compile(
    r"""^(default\b.*|\{?\s*(".*"|'.*'|-?[0-9][0-9.e+-]*|None|True|False)\s*\}?)$"""
)

_TO = re.compile(r"\s*\bto\b\s*")

#: Private paths at which annotations find public objects of other projects, and the public
#: names those projects document them by.
EXTERNAL_ALIASES = {
    "numpy.random._generator.Generator": "numpy.random.Generator",
    "gymnasium.spaces.space.Space": "gymnasium.spaces.Space",
}


def _unlink_shapes(app, doctree) -> None:
    """The dimensions of numpydoc shapes are names, not types: ``ndarray, shape (height, width)``
    shows ``height`` and ``width`` as text (Sphinx would look them up as classes)."""
    from sphinx.addnodes import pending_xref

    for node in list(doctree.findall(pending_xref)):
        parent = node.parent
        if node.get("refdomain") != "py" or parent is None:
            continue
        before = "".join(child.astext() for child in parent.children[: parent.index(node)])
        if re.search(r"\bshape \([^)]*$", before):
            node.replace_self(node.children)


def _documented_names() -> dict[int, str]:
    """``id(object) -> the name its API page documents it by``, for classes and functions."""
    out = {}
    for modname, entries in api_objects().items():
        module = importlib.import_module(modname)
        for name, full, kind in entries:
            if kind != "data":
                out[id(getattr(module, name))] = full
    return out


def _import_path(path: str) -> object:
    """The object at dotted ``path`` (``asf.experiments.parallel.run_many``), or _MISSING."""
    parts = path.split(".")
    for i in range(len(parts) - 1, 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr, _MISSING)
        return obj
    return _MISSING


def _resolve_missing(app, env, node, contnode):
    from docutils import nodes
    from sphinx.ext import intersphinx
    from sphinx.util.nodes import make_refnode

    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"]
    domain = env.domains["py"]
    objtypes = domain.objtypes_for_role(node["reftype"]) or []

    def resolve(name: str):
        entry = domain.objects.get(name)
        if entry is not None and entry.objtype in objtypes:
            return make_refnode(
                app.builder, node["refdoc"], entry.docname, entry.node_id, contnode, name
            )
        retry = node.deepcopy()
        retry["reftarget"] = name
        return intersphinx.missing_reference(app, env, retry, contnode)

    if target in TYPE_WORDS:
        full = TYPE_WORDS[target]
        return contnode if full is None else resolve(full)
    if _NOT_A_TYPE.match(target):
        return contnode
    if _TO.search(target):  # "mapping of str to int": Sphinx splits at "of" but not at "to"
        parts: list = []
        for i, part in enumerate(_TO.split(target)):
            if i:
                parts.append(nodes.Text(" to "))
            if not part:  # "mapping of method to (str, str)": Sphinx split the tuple off
                continue
            sub = node.deepcopy()
            sub["reftarget"] = part
            text = nodes.Text(part)
            found = app.emit_firstresult("missing-reference", env, sub, text) or (
                domain.resolve_xref(
                    env, node["refdoc"], app.builder, node["reftype"], part, sub, text
                )
            )
            if found is None:
                return None
            parts.append(found)
        return nodes.inline("", "", *parts)
    if target in EXTERNAL_ALIASES:
        return resolve(EXTERNAL_ALIASES[target])
    if target.startswith("np."):  # an annotation left unevaluated: "np.random.Generator"
        return resolve("numpy." + target[3:])
    if target.startswith("asf."):
        # An object named by the module that defines it, documented by the name users import it
        # by: asf.experiments.parallel.run_many is documented as asf.experiments.run_many.
        if target in _DOCUMENTED_PATHS:
            return resolve(_DOCUMENTED_PATHS[target])
        obj = _import_path(target)
        if obj is not _MISSING:
            documented = _DOCUMENTED.get(id(obj))
            if documented is None:
                owner, _, attr = target.rpartition(".")
                documented_owner = _DOCUMENTED.get(id(_import_path(owner)))
                if documented_owner:
                    documented = f"{documented_owner}.{attr}"  # a method or attribute
            if documented and documented != target:
                return resolve(documented)
        return _documented_attribute(node, target)
    # A short name in a docstring: the packages above the current module export it
    # (``load`` in asf.experiments.tidy is asf.experiments.load), or else it is the only object
    # of asf with that name, which is how Sphinx finds short names in types.
    module = node.get("py:module") or ""
    cls = node.get("py:class")
    while module:
        for prefix in filter(None, [f"{module}.{cls}" if cls else None, module]):
            found = (
                resolve(f"{prefix}.{target}") if f"{prefix}.{target}" in domain.objects else None
            )
            if found is not None:
                return found
        module = module.rpartition(".")[0]
    if not cls and node["reftype"] in ("meth", "attr"):
        # ``:meth:`update``` in the docstring of the module that defines the class
        here = [
            f"{full}.{target}"
            for _, full, kind in _API_OBJECTS.get(node.get("py:module") or "", ())
            if kind in ("class", "exception") and f"{full}.{target}" in domain.objects
        ]
        if len(here) == 1:
            return resolve(here[0])
    matches = {
        name
        for name, entry in domain.objects.items()
        if name.endswith("." + target) and entry.objtype in objtypes and not entry.aliased
    }
    if len(matches) == 1:
        return resolve(matches.pop())
    return _documented_attribute(node, target)


def _documented_attribute(node, target: str):
    """``:attr:`samples``` of a class that has it, as an instance attribute its docstring lists
    under "Attributes" (napoleon makes those fields, which are no link targets): plain text."""
    from docutils import nodes

    if node["reftype"] != "attr":
        return None
    owner, _, attr = target.rpartition(".")
    context = ".".join(filter(None, [node.get("py:module"), node.get("py:class")]))
    paths = [owner, f"{node.get('py:module')}.{owner}"] if owner else [context]
    for path in paths:
        cls = _import_path(path)
        if not inspect.isclass(cls):
            continue
        documented = any(
            re.search(rf"^\s*{re.escape(attr)}\s*:", inspect.getdoc(c) or "", re.MULTILINE)
            or attr in getattr(c, "__annotations__", {})
            for c in cls.__mro__
        )
        if documented or isinstance(getattr(cls, attr, None), property):
            return nodes.literal(attr, attr)
    return None


_DOCUMENTED: dict[int, str] = {}  # _documented_names()
_API_OBJECTS: dict[str, list[tuple[str, str, str]]] = {}  # api_objects()
#: ``defining module.name -> documented name`` of every object of the API pages.
_DOCUMENTED_PATHS: dict[str, str] = {}


def _signature_defaults(app, what, name, obj, options, signature, return_annotation):
    """Functions as defaults in signatures by name (``clock=monotonic``), not by repr, which is
    no Python syntax (``<built-in function monotonic>``) and breaks the signature's parsing."""
    if signature:
        signature = re.sub(
            r"<(?:built-in )?function ([\w.]+)(?: at 0x[0-9a-f]+)?>", r"\1", signature
        )
    return signature, return_annotation


def _prepare(app) -> None:
    write_api_pages()
    _DOCUMENTED.update(_documented_names())
    _API_OBJECTS.update(api_objects())
    for modname, entries in _API_OBJECTS.items():
        _DOCUMENTED_PATHS.update({f"{modname}.{name}": full for name, full, _ in entries})


def setup(app):
    app.connect("builder-inited", _prepare)
    app.connect("missing-reference", _resolve_missing)
    app.connect("autodoc-process-signature", _signature_defaults)
    app.connect("doctree-read", _unlink_shapes)
    app.connect("autodoc-process-docstring", _constant_doc)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
