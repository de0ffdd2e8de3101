"""Experiment files in TOML: read with the standard library, write with a small emitter.

Reading goes through :mod:`tomllib` (Python 3.11 and later) or its backport ``tomli`` (Python
3.10); every problem with a file -- bad syntax, bytes that are not UTF-8, a file too large, a path
that is not a regular file -- is a :class:`TomlError` whose message names the file (and, for bad
syntax, the line and column). Writing needs no dependency: :func:`dumps` emits the plain data asf
writes,

* tables (any :class:`~collections.abc.Mapping` with ``str`` keys), emitted as ``[a]``,
  ``[a.b]`` sections after the top-level keys;
* ``str``, ``int`` (64-bit signed, as TOML requires), ``float`` (``inf``, ``-inf`` and ``nan``
  included, written with :func:`repr` so that every value reads back exactly) and ``bool``;
  numpy booleans, integers and floats are written as the Python values they convert to;
* lists (or tuples) of those, nested lists, and lists of tables: a non-empty list whose items are
  all tables is an array of tables (``[[runs]]``); tables anywhere else inside a list are
  written inline (``{ a = 1 }``).

``None`` has no TOML spelling: leave such keys out of the document. Every refused value is
reported with its key path (``methods.asf.params.window``, ``runs[2].seed``).

Examples
--------
>>> text = dumps({"seed": 7, "methods": {"asf": {"alpha": 0.1, "tags": ["a", "b"]}}},
...              header="an experiment")
>>> print(text, end="")
# an experiment
<BLANKLINE>
seed = 7
<BLANKLINE>
[methods.asf]
alpha = 0.1
tags = ["a", "b"]
>>> loads(text)
{'seed': 7, 'methods': {'asf': {'alpha': 0.1, 'tags': ['a', 'b']}}}
>>> dumps({"methods": {"asf": {"window": None}}})  # doctest: +ELLIPSIS
Traceback (most recent call last):
    ...
ValueError: methods.asf.window: None cannot be written to TOML ...; None values must be left out...
"""

from __future__ import annotations

import math
import os
import re
import secrets
import stat
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[import-not-found, unused-ignore]

__all__ = ["MAX_BYTES", "TomlError", "dump", "dumps", "load", "loads"]

#: Largest file :func:`load` reads, in bytes (1 MiB); larger files are refused unread.
MAX_BYTES = 1 << 20

_INT_MIN = -(2**63)
_INT_MAX = 2**63 - 1

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
# Characters a basic string cannot hold as they are: quote, backslash, control characters (all of
# them, tab included, are escaped) and lone surrogates (not Unicode scalar values; refused).
_NEEDS_ESCAPE = re.compile('["\\\\\x00-\x1f\x7f\ud800-\udfff]')
_SURROGATE = re.compile("[\ud800-\udfff]")
# Characters a comment cannot hold (TOML 1.0: control characters other than tab).
_NOT_IN_COMMENT = re.compile("[\x00-\x08\x0a-\x1f\x7f\ud800-\udfff]")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f"}
_ESCAPES["\r"] = "\\r"
_POSITION = re.compile(r"\(at line (\d+), column (\d+)\)")

KeyPath: TypeAlias = "tuple[str | int, ...]"


class TomlError(ValueError):
    """A TOML file or text cannot be read; the message says where and why.

    Attributes
    ----------
    path : str or None
        The file, or ``None`` for text given to :func:`loads`.
    lineno, colno : int or None
        Line and column (from 1) of a syntax error, as the parser reports them; ``None`` for
        other problems.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | None = None,
        lineno: int | None = None,
        colno: int | None = None,
    ) -> None:
        super().__init__(message)
        self.path = path
        self.lineno = lineno
        self.colno = colno


# -- reading -------------------------------------------------------------------------------------


def _parse(text: str, path: str | None) -> dict[str, Any]:
    where = f"{path}: " if path is not None else ""
    try:
        doc: dict[str, Any] = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        lineno: int | None = getattr(exc, "lineno", None)
        colno: int | None = getattr(exc, "colno", None)
        if lineno is None and (m := _POSITION.search(str(exc))):
            lineno, colno = int(m.group(1)), int(m.group(2))
        raise TomlError(
            f"{where}invalid TOML: {exc}", path=path, lineno=lineno, colno=colno
        ) from exc
    return doc


def loads(text: str) -> dict[str, Any]:
    """Parse TOML ``text``.

    Parameters
    ----------
    text : str
        A TOML document.

    Returns
    -------
    dict
        The document, as :mod:`tomllib` decodes it.

    Raises
    ------
    TomlError
        If ``text`` is not valid TOML; the message gives the line and column.

    Examples
    --------
    >>> loads('name = "asf"\\n[params]\\nwindow = 20\\n')
    {'name': 'asf', 'params': {'window': 20}}
    >>> loads("a = 1\\nb = \\n")
    Traceback (most recent call last):
        ...
    asf._toml.TomlError: invalid TOML: Invalid value (at line 2, column 5)
    """
    return _parse(text, None)


def _file_kind(mode: int) -> str:
    for test, kind in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return kind
    return "not a regular file"


def _check_stat(st: os.stat_result, name: str, max_bytes: int) -> None:
    if not stat.S_ISREG(st.st_mode):
        raise TomlError(
            f"{name}: not a regular file ({_file_kind(st.st_mode)}); cannot read it as TOML",
            path=name,
        )
    if st.st_size > max_bytes:
        raise TomlError(
            f"{name}: file is {st.st_size} bytes, larger than the limit of {max_bytes} bytes",
            path=name,
        )


def load(path: str | os.PathLike[str], *, max_bytes: int = MAX_BYTES) -> dict[str, Any]:
    """Read and parse the TOML file ``path``.

    The path is checked before anything is read: it must be a regular file (symbolic links are
    followed) of at most ``max_bytes`` bytes. A FIFO, a device or a directory is refused without
    being opened for reading, and at most ``max_bytes + 1`` bytes are ever read.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    max_bytes : int, optional
        Largest size accepted, in bytes; :data:`MAX_BYTES` (1 MiB) by default.

    Returns
    -------
    dict
        The document.

    Raises
    ------
    OSError
        If the file cannot be opened or read (:class:`FileNotFoundError` if it does not exist).
    TomlError
        If the path is not a regular file, the file is larger than ``max_bytes``, it is not
        UTF-8 or not valid TOML; the message names the file (and the line and column of a syntax
        error).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = dump({"seed": 7, "params": {"window": 20}}, pathlib.Path(d) / "exp.toml")
    ...     load(p)
    {'seed': 7, 'params': {'window': 20}}
    """
    name = os.fspath(path)
    # stat before opening: opening a FIFO for reading would block until a writer comes.
    _check_stat(os.stat(name), name, max_bytes)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    fd = os.open(name, flags | getattr(os, "O_CLOEXEC", 0))
    with os.fdopen(fd, "rb") as f:
        # The path may have been replaced between the two calls: check what was opened.
        _check_stat(os.fstat(f.fileno()), name, max_bytes)
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise TomlError(
            f"{name}: file is larger than the limit of {max_bytes} bytes (it grew while read)",
            path=name,
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise TomlError(
            f"{name}: not UTF-8 text: byte {data[exc.start]:#04x} at offset {exc.start} "
            f"(line {line}) is invalid ({exc.reason})",
            path=name,
            lineno=line,
        ) from exc
    return _parse(text, name)


# -- writing -------------------------------------------------------------------------------------


def _escape(s: str) -> str:
    def one(m: re.Match[str]) -> str:
        ch = m.group()
        return _ESCAPES.get(ch) or f"\\u{ord(ch):04X}"

    return '"' + _NEEDS_ESCAPE.sub(one, s) + '"'


def _key_text(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else _escape(key)


def _where(path: KeyPath) -> str:
    """``path`` as a message shows it: ``methods."a.b".window``, ``runs[2].seed``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + _key_text(part)
    return out or "<top level>"


def _type_name(value: object) -> str:
    cls = type(value)
    if cls.__module__ == "builtins":
        return cls.__qualname__
    return f"{cls.__module__}.{cls.__qualname__}"


def _string(s: str, path: KeyPath) -> str:
    if _SURROGATE.search(s):
        raise ValueError(
            f"{_where(path)}: string contains a lone surrogate, which TOML (UTF-8) cannot hold"
        )
    return _escape(s)


def _float_text(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)


class _Emitter:
    """One :func:`dumps` call: the output blocks, and the containers being written (cycles)."""

    def __init__(self) -> None:
        self.blocks: list[list[str]] = []
        self.active: set[int] = set()

    def enter(self, container: object, path: KeyPath) -> None:
        if id(container) in self.active:
            raise ValueError(f"{_where(path)}: circular reference; TOML documents are trees")
        self.active.add(id(container))

    def items(self, table: Mapping[Any, Any], path: KeyPath) -> list[tuple[str, Any]]:
        out = []
        for key, value in table.items():
            if not isinstance(key, str):
                raise TypeError(
                    f"{_where(path)}: key {key!r} is of type {_type_name(key)}; "
                    "TOML keys must be str"
                )
            if _SURROGATE.search(key):
                raise ValueError(
                    f"{_where((*path, key))}: key contains a lone surrogate, which TOML (UTF-8) "
                    "cannot hold"
                )
            out.append((key, value))
        return out

    def inline(self, value: Any, path: KeyPath) -> str:
        """``value`` as an inline TOML value (scalar, array or inline table)."""
        if value is None:
            raise ValueError(
                f"{_where(path)}: None cannot be written to TOML (TOML has no null value); "
                "None values must be left out of the document"
            )
        if isinstance(value, (bool, np.bool_)):
            return "true" if value else "false"
        if isinstance(value, (int, np.integer)):
            n = int(value)
            if not _INT_MIN <= n <= _INT_MAX:
                raise ValueError(
                    f"{_where(path)}: integer {n} is outside TOML's 64-bit signed range "
                    "[-2**63, 2**63 - 1]"
                )
            return str(n)
        if isinstance(value, (float, np.floating)):
            return _float_text(float(value))
        if isinstance(value, str):
            return _string(value, path)
        if isinstance(value, Mapping):
            self.enter(value, path)
            parts = [
                f"{_key_text(k)} = {self.inline(v, (*path, k))}" for k, v in self.items(value, path)
            ]
            self.active.discard(id(value))
            return "{ " + ", ".join(parts) + " }" if parts else "{}"
        if isinstance(value, (list, tuple)):
            self.enter(value, path)
            text = "[" + ", ".join(self.inline(v, (*path, i)) for i, v in enumerate(value)) + "]"
            self.active.discard(id(value))
            return text
        raise TypeError(
            f"{_where(path)}: cannot write a value of type {_type_name(value)} to TOML "
            "(expected str, int, float, bool, a list or a mapping)"
        )

    def table(
        self, table: Mapping[Any, Any], path: KeyPath, header: tuple[str, ...], kind: str
    ) -> None:
        """Emit ``table``: its header (``kind`` "table", "array" or "top"), keys, sub-tables."""
        self.enter(table, path)
        lines: list[str] = []
        sections: list[tuple[str, Any]] = []
        for key, value in self.items(table, path):
            if isinstance(value, Mapping) or (
                isinstance(value, (list, tuple))
                and value
                and all(isinstance(v, Mapping) for v in value)
            ):
                sections.append((key, value))
            else:
                lines.append(f"{_key_text(key)} = {self.inline(value, (*path, key))}")
        name = ".".join(_key_text(k) for k in header)
        if kind == "array":
            self.blocks.append([f"[[{name}]]", *lines])
        elif kind == "table" and (lines or not sections):
            # A table holding only sub-tables needs no header of its own: theirs create it.
            self.blocks.append([f"[{name}]", *lines])
        elif lines:
            self.blocks.append(lines)
        for key, value in sections:
            sub = (*path, key)
            if isinstance(value, Mapping):
                self.table(value, sub, (*header, key), "table")
            else:
                self.enter(value, sub)
                for i, item in enumerate(value):
                    self.table(item, (*sub, i), (*header, key), "array")
                self.active.discard(id(value))
        self.active.discard(id(table))


def _comment(header: str) -> list[str]:
    text = header.replace("\r\n", "\n")
    if text.endswith("\n"):
        text = text[:-1]
    lines = []
    for line in text.split("\n"):
        if m := _NOT_IN_COMMENT.search(line):
            raise ValueError(f"header: {m.group()!r} cannot appear in a TOML comment")
        lines.append(f"# {line}" if line else "#")
    return lines


def dumps(doc: Mapping[str, Any], *, header: str = "") -> str:
    """Write ``doc`` as TOML text.

    Top-level keys come first, then each table as a ``[a]`` section (``[a.b]`` for tables inside
    tables; a table holding only tables gets no section of its own, an empty table gets an empty
    one), in the order of the document. A non-empty list of tables is an array of tables: one
    ``[[name]]`` section per item, the item's own tables following it as ``[name.sub]``. Tables
    inside any other list are written inline. Keys are quoted when they are not bare keys
    (letters, digits, ``_`` and ``-``); strings are basic strings with quotes, backslashes and
    control characters escaped and everything else kept as it is; floats are written with
    :func:`repr` (``inf``, ``-inf``, ``nan`` as TOML spells them), so ``loads(dumps(doc)) == doc``
    for every document this function accepts (NaN aside, which equals nothing; tuples read back
    as lists).

    Parameters
    ----------
    doc : Mapping
        The document: tables with ``str`` keys; values as listed in the module's description.
    header : str, optional
        Text written first as ``#`` comment lines, one per line of ``header``.

    Returns
    -------
    str
        The TOML text, ending with a newline (empty for an empty document without header).

    Raises
    ------
    ValueError
        For ``None`` (leave such keys out), an integer outside the 64-bit signed range, a string
        or key holding a lone surrogate, a circular reference, or a header with control
        characters; the message names the key path.
    TypeError
        For a key that is not a ``str`` or a value of another type; the message names the key
        path and the type.

    Examples
    --------
    >>> print(dumps({"name": "asf", "runs": [{"seed": 1}, {"seed": 2, "x": {"y": 1.5}}],
    ...              "a.b": {}, "floats": [float("inf"), -0.0, 1e-300]}), end="")
    name = "asf"
    floats = [inf, -0.0, 1e-300]
    <BLANKLINE>
    [[runs]]
    seed = 1
    <BLANKLINE>
    [[runs]]
    seed = 2
    <BLANKLINE>
    [runs.x]
    y = 1.5
    <BLANKLINE>
    ["a.b"]
    >>> dumps({"runs": [{"seed": 2**63}]})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
        ...
    ValueError: runs[0].seed: integer 9223372036854775808 is outside TOML's 64-bit signed range ...
    >>> dumps({"when": {"start": object()}})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
        ...
    TypeError: when.start: cannot write a value of type object to TOML (expected str, ...)
    """
    obj: object = doc
    if not isinstance(obj, Mapping):
        raise TypeError(f"a TOML document is a mapping, not {_type_name(obj)}")
    emitter = _Emitter()
    emitter.table(obj, (), (), "top")
    blocks = emitter.blocks
    if header:
        blocks.insert(0, _comment(header))
    return "\n\n".join("\n".join(block) for block in blocks) + "\n" if blocks else ""


def dump(doc: Mapping[str, Any], path: str | os.PathLike[str], *, header: str = "") -> Path:
    """Write ``doc`` as TOML to ``path`` atomically; return the path.

    The text is made first (so a document :func:`dumps` refuses leaves no trace), then written to
    a temporary file in the same folder, flushed to disk and renamed over ``path``
    (:func:`os.replace`): a reader sees the old file or the new one, never half of one. The
    temporary file is removed if anything fails.

    Parameters
    ----------
    doc : Mapping
        The document, as :func:`dumps` takes it.
    path : str or os.PathLike
        The file to write (replaced if it exists).
    header : str, optional
        Comment lines written first, as in :func:`dumps`.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError, TypeError
        As :func:`dumps` (nothing is written then).
    OSError
        If the file cannot be written.
    """
    text = dumps(doc, header=header)
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "x", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
