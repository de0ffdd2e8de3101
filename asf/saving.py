"""Saved agents: learned agents in one ``.npz`` file, loaded back to act exactly as they did.

:func:`save_agents` (or :meth:`Agent.save <asf.agent.Agent.save>` for one agent) writes the agents
of a run into one file; :func:`load_agents` gives them back, rebuilt through the same public
path a method builds them by (each component's ``from_context`` with its declared parameters,
:mod:`asf.components`), with everything they learned restored: the Q-tables (dense or lazy, at
whatever the focus expanded to), the focus, the detector's windows and statistics, exploration,
the counters and the expansions so far. A loaded agent picks the same greedy actions as the
saved one, and learning on from both with the same generator gives the same records
(``docs/saved-agents.md``).

The file
--------
A zip archive of ``.npy`` arrays (what :func:`numpy.savez` writes), read back with
``allow_pickle=False``: nothing in it is ever unpickled. The member ``meta`` is the UTF-8 bytes of
a JSON object (a ``uint8`` array; ``bytes(np.load(path)["meta"]).decode()`` shows it) holding the
format name and version, the asf version, the method (if known), and per agent its
configuration (every component's class path, parameters and state), its focus map, the layout
of its table, its counters and its expansions; the other members are the Q-values, one array per
table (``agent<i>.q``, dense) or two per level of a lazy table (``agent<i>.level<j>.keys`` and
``agent<i>.level<j>.rows``). A SHA-256 checksum over the JSON and every array is stored in the
JSON: a file changed after it was written is refused. ``docs/saved-agents.md`` gives the format in
full.

Safety
------
A file is refused -- with :class:`AgentFileError`, one line naming the file and the problem -- if
it is not such an archive, is truncated, has members it should not have or lacks some, holds
arrays of another type or shape than the JSON says (object arrays are never read), fails its
checksum, or describes agents that cannot be rebuilt. A class path in the file is imported only
to check that it names a subclass of the role's interface (:class:`~asf.strategies.StateFocus`,
:class:`~asf.detectors.ConvergenceDetector`, :class:`~asf.learners.TabularLearner`,
:class:`~asf.exploration.EpsilonGreedy`); a path such as ``os:system`` is refused before
anything is called, and a module is imported only if its package is imported already (asf's
own always are; ``import mypkg`` before loading agents with components of ``mypkg``): a file
never makes asf import a package of its own accord. Writes are atomic: a temporary file in the
same folder, then one :func:`os.replace`; on any error nothing is left behind.

Hooks for your own components
-----------------------------
Every interface has ``state_dict()`` / ``load_state_dict(state)`` (the learner's also takes the
table): what a component learned, as plain data (dicts with string keys, lists, strings, numbers,
booleans, ``None``). The defaults save nothing and refuse a non-empty state; override both when a
component changes while it learns (the built-ins do). A component whose ``from_context`` needs
keywords that are not its declared parameters read back from attributes of the same names
defines ``build_params()`` returning them (as :class:`~asf.strategies.ContractingFocus` does).
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import importlib
import io
import itertools
import json
import math
import os
import re
import stat
import tempfile
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np
import numpy.typing as npt

from asf._plain import INT64_MAX, resolve_class
from asf._version import __version__
from asf.agent import Agent, ExpansionEvent
from asf.components import BuildContext, parameters, params_class
from asf.detectors.base import ConvergenceDetector
from asf.envs.base import MultiAgentEnv, StepResult
from asf.exploration import EpsilonGreedy
from asf.learners.base import TabularLearner
from asf.qtable import DENSE_LIMIT, MAX_KEYS, DenseTable, LazyTable, QTable, Refinement, _LazyRows
from asf.strategies.base import StateFocus
from asf.strategies.component import FocusMap, MapRefinement, _map_from_state

if TYPE_CHECKING:  # pragma: no cover
    from asf.experiments.methods import Method

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MAX_FILE_BYTES",
    "AgentFileError",
    "load_agent",
    "load_agents",
    "read_agent_metadata",
    "save_agents",
]

#: Format name stored in every saved-agents file.
FORMAT = "asf-agents"
#: Version of the format this asf writes and reads.
FORMAT_VERSION = 1
#: Largest file :func:`load_agents` reads (4 GiB); assign a larger value to read larger ones.
MAX_FILE_BYTES = 2**32

#: The component roles, in build order, and the interface each class must subclass.
INTERFACES: dict[str, type] = {
    "focus": StateFocus,
    "detector": ConvergenceDetector,
    "learner": TabularLearner,
    "exploration": EpsilonGreedy,
}

_META = "meta"
_F8 = np.dtype("<f8")
_I8 = np.dtype("<i8")
_U1 = np.dtype("|u1")
_MEMBER = re.compile(r"^[a-z][a-z0-9_.]{0,120}\.npy$")
#: Deflate expands at most ~1032-fold: a member declaring more is a forged size.
_MAX_RATIO = 1100
_EVENT_FIELDS = tuple(f.name for f in attrs.fields(ExpansionEvent))


class AgentFileError(ValueError):
    """A saved-agents file is corrupt, truncated, tampered with or cannot be rebuilt.

    The message is one line: the file and what is wrong with it.

    Attributes
    ----------
    path : pathlib.Path
        The file.
    problem : str
        What is wrong.
    """

    def __init__(self, path: str | os.PathLike[str], problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"saved agents {str(self.path)!r}: {problem}")


# --- saving --------------------------------------------------------------------------------------


def save_agents(
    path: str | os.PathLike[str],
    agents: Iterable[Agent],
    *,
    method: str | Method | None = None,
    params: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``agents`` into one file at ``path`` (atomically), to be read by :func:`load_agents`.

    Save between trials (after :func:`~asf.experiments.run_trials`, or from a callback's
    ``on_run_end``): eligibility traces and the current step are not saved.

    Parameters
    ----------
    path : path-like
        The file to write (``.npz`` by convention; the name is used as given). Its folder must
        exist.
    agents : iterable of Agent
        Agents with distinct indices (usually every agent of a run, in order).
    method : str or Method, optional
        The method that built them: recorded with ``params``, and each component is then rebuilt
        with exactly the keywords the method gave it. Without it, each component's parameters
        are read back from its attributes (or its ``build_params()``).
    params : mapping, optional
        The method's parameter values (with ``method``).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    TypeError
        If a component is not of its role's interface, is not importable by its class path, or
        its parameters or state are not plain data.
    ValueError
        If there are no agents, indices repeat, a Q-value is not finite, or a lazy table cannot
        be described (see ``docs/saved-agents.md``).

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> from asf.envs import paper_world
    >>> from asf.experiments import make_agents, run_trials
    >>> env = paper_world("b")
    >>> agents = make_agents(env, "asf")
    >>> _ = run_trials(env, agents, 40, np.random.default_rng(0))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     path = save_agents(pathlib.Path(d) / "b.npz", agents, method="asf")
    ...     again = load_agents(path)
    >>> [a.focus.n_keys for a in again] == [a.focus.n_keys for a in agents]
    True
    """
    agents = list(agents)
    if not agents:
        raise ValueError("no agents to save")
    for a in agents:
        if not isinstance(a, Agent):
            raise TypeError(f"save_agents takes asf.Agent objects, got {type(a).__name__}")
    indices = [a.index for a in agents]
    if len(set(indices)) != len(indices):
        raise ValueError(f"agent indices repeat: {indices}")
    method_entry: dict[str, Any] | None = None
    given: dict[str, dict[str, Any]] = {}
    if method is not None:
        from asf.experiments.methods import get_method  # the experiment layer, only if asked

        m = get_method(method)
        method_entry = {
            "name": m.name,
            "params": _plain(m.resolve(params), "the method's parameters", types=True),
        }
        given = dict(m.describe(params)["components"])
    elif params:
        raise ValueError("params are the method's: give method too")
    arrays: dict[str, npt.NDArray[Any]] = {}
    entries = [_agent_entry(pos, a, given, arrays) for pos, a in enumerate(agents)]
    meta: dict[str, Any] = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "asf_version": __version__,
        "method": method_entry,
        "agents": entries,
    }
    meta["checksum"] = {"algorithm": "sha256", "value": _checksum(meta, arrays)}
    members = {_META: _meta_array(meta), **arrays}
    return _write_atomic(Path(path), members)


def _agent_entry(
    pos: int, agent: Agent, given: Mapping[str, Any], arrays: dict[str, npt.NDArray[Any]]
) -> dict[str, Any]:
    where = f"agent {agent.index}"
    comps: dict[str, Any] = {}
    for role, iface in INTERFACES.items():
        obj: Any = getattr(agent, role)
        if not isinstance(obj, iface):
            raise TypeError(
                f"{where}: its {role} is a {type(obj).__name__}, not a subclass of "
                f"{_name(iface)}: it cannot be saved"
            )
        cls = type(obj)
        path = f"{cls.__module__}:{cls.__qualname__}"
        if _lookup(path) is not cls:
            raise TypeError(
                f"{where}: its {role} class {path} cannot be imported by that path (a class "
                "defined inside a function, or replaced): it cannot be loaded again"
            )
        what = f"{where}: the {role}'s parameters"
        spec = given.get(role)
        params = None
        own_hook = callable(getattr(obj, "build_params", None))
        if spec is not None and spec.get("class") == path and not own_hook:
            # the method's own keywords; a value that is not plain data (an object the method
            # fixes) falls back to the component's parameters, its state saves the rest (a
            # component with build_params() says itself what rebuilds it)
            with contextlib.suppress(TypeError):
                params = _plain(dict(spec["params"]), what, types=True)
        if params is None:
            params = _plain(_build_params(obj), what, types=True)
        comps[role] = {
            "class": path,
            "params": params,
            "state": _plain(_state_of(agent, role), f"{where}: the {role}'s state_dict()"),
        }
    focus = agent.focus
    learner = agent.learner
    sizes = [int(s) for s in focus.sizes]
    table = _table_entry(pos, learner.table, where, arrays)
    return {
        "index": int(agent.index),
        "sizes": sizes,
        "n_actions": int(learner.n_actions),
        "components": comps,
        "focus_map": _focus_map(focus),
        "table": table,
        "agent_steps": int(agent.agent_steps),
        "trial": int(agent.trial),
        "expansions": [
            _plain(e.to_dict(), f"{where}: expansion {i}") for i, e in enumerate(agent.expansions)
        ],
    }


def _state_of(agent: Agent, role: str) -> Any:
    comp: Any = getattr(agent, role)
    return comp.state_dict()


def _build_params(obj: object) -> dict[str, Any]:
    """The keywords that rebuild ``obj`` through ``from_context``: its ``build_params()``, else
    its declared parameters read from attributes of the same names."""
    hook = getattr(obj, "build_params", None)
    if callable(hook):
        out = hook()
        if not isinstance(out, Mapping):
            raise TypeError(f"{type(obj).__name__}.build_params() must return a mapping")
        return dict(out)
    return {p.name: getattr(obj, p.name) for p in parameters(type(obj)) if hasattr(obj, p.name)}


def _focus_map(focus: StateFocus) -> dict[str, Any] | None:
    """``{"agent", "seen"}`` of a focus that has a :class:`FocusMap` (``focus.map``)."""
    m = getattr(focus, "map", None)
    if not isinstance(m, FocusMap):
        return None
    return {"agent": m.agent, "seen": [list(c) for c in m.seen]}


def _finite_rows(values: npt.NDArray[np.float64], where: str) -> npt.NDArray[np.float64]:
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{where}: its Q-table holds values that are not finite numbers")
    return np.ascontiguousarray(values, dtype=_F8)


def _table_entry(
    pos: int, table: QTable, where: str, arrays: dict[str, npt.NDArray[Any]]
) -> dict[str, Any]:
    n_actions = int(table.n_actions)
    if type(table) is DenseTable:
        arrays[f"agent{pos}.q"] = _finite_rows(table.to_numpy(), where)
        return {"storage": "dense", "n_keys": table.n_keys, "n_actions": n_actions}
    if type(table) is not LazyTable:
        raise TypeError(
            f"{where}: its table is a {type(table).__name__}; only DenseTable and LazyTable "
            "are saved"
        )
    levels: list[tuple[dict[str, Any], _LazyRows]] = _lazy_levels(table, where)
    out = []
    for j, (level, rows) in enumerate(levels):
        keys = sorted(rows)
        values = np.array([rows[k] for k in keys], dtype=_F8).reshape(len(keys), n_actions)
        arrays[f"agent{pos}.level{j}.keys"] = np.array(keys, dtype=_I8)
        arrays[f"agent{pos}.level{j}.rows"] = _finite_rows(values, where)
        out.append(level)
    if not math.isfinite(table.initial):
        raise ValueError(f"{where}: its table's initial value is not finite")
    return {
        "storage": "lazy",
        "n_keys": table.n_keys,
        "n_actions": n_actions,
        "initial": table.initial,
        "levels": out,
    }


def _lazy_levels(table: LazyTable, where: str) -> list[tuple[dict[str, Any], _LazyRows]]:
    """The chain of a lazy table, root first: ``({"n_keys", "link"}, rows)`` per level.

    A link between two levels is the refinement whose ``parent`` the finer level reads through.
    Links that are :class:`~asf.strategies.MapRefinement` s are saved as their two maps; any
    other chain is saved as a snapshot of every key (if the table is small enough).
    """
    chain: list[tuple[_LazyRows, object]] = []
    rows = table.rows
    while True:
        parent, below = rows._parent, rows._parent_rows
        if parent is None or below is None:
            chain.append((rows, None))
            break
        chain.append((rows, getattr(parent, "__self__", parent)))
        rows = below
    chain.reverse()
    links = [link for _rows, link in chain[1:]]
    maps = [link for link in links if isinstance(link, MapRefinement)]
    if len(maps) == len(links) and all(
        a.n_keys_after == b.n_keys_before for a, b in itertools.pairwise(maps)
    ):
        root = maps[0].n_keys_before if maps else table.n_keys
        levels: list[tuple[dict[str, Any], _LazyRows]] = [
            ({"n_keys": int(root), "link": None}, chain[0][0])
        ]
        for (level_rows, _link), ref in zip(chain[1:], maps, strict=True):
            link = {
                "agent": ref.old.agent,
                "sizes": list(ref.old.sizes),
                "old": [list(c) for c in ref.old.seen],
                "new": [list(c) for c in ref.new.seen],
            }
            levels.append(({"n_keys": int(ref.n_keys_after), "link": link}, level_rows))
        if levels[-1][0]["n_keys"] == table.n_keys:
            return levels
    n_keys = table.n_keys
    if n_keys * table.n_actions > DENSE_LIMIT:
        raise ValueError(
            f"{where}: its lazy table was refined by something other than a MapRefinement, so "
            f"its untouched rows can only be saved as a snapshot of every key, and its "
            f"{n_keys:,} keys are too many for that (asf.qtable.DENSE_LIMIT)"
        )
    base = _LazyRows(table.n_actions, table.initial, None, None)
    snapshot = table.snapshot().tolist()
    for k, row in enumerate(snapshot):
        dict.__setitem__(base, k, row)
    return [
        ({"n_keys": n_keys, "link": None}, base),
        ({"n_keys": n_keys, "link": "same"}, table.rows),
    ]


class _SameKeys(Refinement):
    """The identity between two key spaces of one size (a lazy table loaded from a snapshot)."""

    def __init__(self, n_keys: int) -> None:
        self.n_keys_before = self.n_keys_after = n_keys

    def parent(self, key: int) -> int:
        return key


def _plain(value: Any, where: str, *, types: bool = False, depth: int = 0) -> Any:
    """``value`` as JSON-ready plain data (numpy scalars converted, tuples as lists); a class
    becomes its ``"module:Name"`` where ``types`` allows it."""
    if depth > 64:
        raise TypeError(f"{where}: nested too deeply")
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v, where, types=types, depth=depth + 1) for v in value]
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(
                    f"{where}: a key {k!r} is not a string (plain data has string keys)"
                )
            out[k] = _plain(v, where, types=types, depth=depth + 1)
        return out
    if types and isinstance(value, type):
        return f"{value.__module__}:{value.__qualname__}"
    raise TypeError(f"{where}: a {type(value).__name__} is not plain data ({value!r:.60})")


def _canonical(meta: Mapping[str, Any]) -> bytes:
    body = {k: v for k, v in meta.items() if k != "checksum"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return text.encode("utf-8")


def _checksum(meta: Mapping[str, Any], arrays: Mapping[str, npt.NDArray[Any]]) -> str:
    """SHA-256 of the JSON (without its checksum) and of every array's name, type, shape, data."""
    h = hashlib.sha256()
    h.update(_canonical(meta))
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"\0{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _meta_array(meta: Mapping[str, Any]) -> npt.NDArray[np.uint8]:
    text = json.dumps(meta, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    out: npt.NDArray[np.uint8] = np.frombuffer(text.encode("utf-8"), dtype=_U1).copy()
    return out


def _write_atomic(path: Path, members: Mapping[str, npt.NDArray[Any]]) -> Path:
    folder = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            with zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
                for name, arr in members.items():
                    with zf.open(f"{name}.npy", "w", force_zip64=True) as out:
                        np.lib.format.write_array(out, arr, allow_pickle=False)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


# --- reading the file ----------------------------------------------------------------------------


def _why(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {text[:160]}" if text else type(exc).__name__


def _read_file(path: Path) -> bytes:
    st = os.stat(path)  # a missing file is FileNotFoundError, as for any open()
    if stat.S_ISDIR(st.st_mode):
        raise AgentFileError(path, "is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise AgentFileError(path, "is not a regular file (a device, a pipe or a socket)")
    if st.st_size > MAX_FILE_BYTES:
        raise AgentFileError(
            path, f"has {st.st_size:,} bytes, more than asf.saving.MAX_FILE_BYTES allows"
        )
    with open(path, "rb") as fh:
        data = fh.read(MAX_FILE_BYTES + 1)
    if not data:
        raise AgentFileError(path, "the file is empty")
    return data


def _member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path) -> npt.NDArray[Any]:
    """One ``.npy`` member, its header checked before any data is read."""
    name = info.filename
    try:
        with zf.open(info) as f:
            raw = f.read(info.file_size + 1)
    except Exception as exc:
        raise AgentFileError(
            path, f"member {name} cannot be read, the file is truncated or corrupt ({_why(exc)})"
        ) from None
    if len(raw) != info.file_size:
        raise AgentFileError(path, f"member {name} has the wrong size: the file is corrupt")
    bio = io.BytesIO(raw)
    try:
        version = np.lib.format.read_magic(bio)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(bio)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(bio)
        else:
            raise ValueError(f"npy version {version} is not read")
    except Exception as exc:
        raise AgentFileError(path, f"member {name} is not a .npy array ({_why(exc)})") from None
    if dtype not in (_F8, _I8, _U1) or dtype.hasobject:
        raise AgentFileError(
            path,
            f"member {name} holds {dtype} values; only float64, int64 and uint8 arrays are "
            "read (object arrays never)",
        )
    if fortran or any(d < 0 for d in shape):
        raise AgentFileError(path, f"member {name} has an invalid layout (shape {shape})")
    count = math.prod(shape)
    if count * dtype.itemsize != len(raw) - bio.tell():
        raise AgentFileError(
            path, f"member {name}: its header says shape {shape}, its data does not fit that"
        )
    bio.seek(0)
    try:
        arr = np.lib.format.read_array(bio, allow_pickle=False)
    except Exception as exc:  # pragma: no cover - the header was checked above
        raise AgentFileError(path, f"member {name} cannot be read ({_why(exc)})") from None
    return np.asarray(arr)


def _read_container(path: Path) -> tuple[dict[str, Any], dict[str, npt.NDArray[Any]]]:
    """The checked JSON and every array of the file (checksum verified)."""
    data = _read_file(path)
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
        infos = zf.infolist()
    except Exception as exc:
        raise AgentFileError(
            path, f"is not an .npz (zip) archive, or it is truncated ({_why(exc)})"
        ) from None
    with zf:
        names = [i.filename for i in infos]
        for name in names:
            if names.count(name) > 1:
                raise AgentFileError(path, f"member {name!r} appears more than once")
            if not _MEMBER.match(name):
                raise AgentFileError(path, f"unexpected member {name[:80]!r}")
        for info in infos:
            if info.flag_bits & 0x1:
                raise AgentFileError(path, f"member {info.filename} is encrypted")
            if info.compress_type == zipfile.ZIP_STORED:
                limit = info.compress_size
            elif info.compress_type == zipfile.ZIP_DEFLATED:
                limit = _MAX_RATIO * info.compress_size + 4096
            else:
                raise AgentFileError(
                    path, f"member {info.filename} uses an unsupported compression"
                )
            if info.file_size > limit:
                raise AgentFileError(
                    path, f"member {info.filename} claims a size its data cannot have"
                )
        by_name = {i.filename[:-4]: i for i in infos}
        if _META not in by_name:
            raise AgentFileError(
                path, "has no 'meta' member: not a saved-agents file (or a truncated one)"
            )
        meta = _decode_meta(_member(zf, by_name.pop(_META), path), path)
        _check_format(meta, path)
        arrays = {name: _member(zf, info, path) for name, info in by_name.items()}
    check = meta.get("checksum")
    if not (
        isinstance(check, dict)
        and set(check) == {"algorithm", "value"}
        and check["algorithm"] == "sha256"
        and isinstance(check["value"], str)
    ):
        raise AgentFileError(path, "its checksum entry is missing or malformed")
    if not hmac.compare_digest(_checksum(meta, arrays), check["value"]):
        raise AgentFileError(
            path, "checksum mismatch: the file was changed or damaged after it was written"
        )
    return meta, arrays


def _decode_meta(arr: npt.NDArray[Any], path: Path) -> dict[str, Any]:
    if arr.dtype != _U1 or arr.ndim != 1:
        raise AgentFileError(path, "its 'meta' member is not a 1-D uint8 array of JSON text")
    try:
        meta = json.loads(arr.tobytes().decode("utf-8"))
    except RecursionError:
        raise AgentFileError(path, "its JSON is nested too deeply") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise AgentFileError(path, f"its JSON cannot be read ({_why(exc)})") from None
    if not isinstance(meta, dict):
        raise AgentFileError(path, f"its JSON is a {type(meta).__name__}, not an object")
    return meta


def _check_format(meta: Mapping[str, Any], path: Path) -> None:
    fmt = meta.get("format")
    if fmt != FORMAT:
        raise AgentFileError(
            path, f"format {str(fmt)[:40]!r} is not {FORMAT!r}: not a saved-agents file"
        )
    version = meta.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise AgentFileError(path, "its format version is missing or not an integer")
    if version != FORMAT_VERSION:
        newer = " (written by a newer asf)" if version > FORMAT_VERSION else ""
        raise AgentFileError(
            path,
            f"format version {version if abs(version) < 10**9 else '…'} is not read by this "
            f"asf{newer}; it reads version {FORMAT_VERSION}",
        )


# --- checking what the file describes ------------------------------------------------------------


class _Bad(Exception):
    """A problem with the file's content; becomes an AgentFileError with the file's name."""


def _obj(
    value: object, what: str, keys: Iterable[str], optional: Iterable[str] = ()
) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _Bad(f"{what} must be an object, got {_kind(value)}")
    req = set(keys)
    missing = sorted(req - set(value))
    extra = sorted(set(value) - req - set(optional))
    if missing:
        raise _Bad(f"{what} lacks {', '.join(missing)}")
    if extra:
        raise _Bad(f"{what} has unknown entries {', '.join(x[:40] for x in extra)}")
    return value


def _kind(value: object) -> str:
    return "null" if value is None else type(value).__name__


def _int(value: object, what: str, lo: int = 0, hi: int = INT64_MAX) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _Bad(f"{what} must be an integer, got {_kind(value)}")
    if not lo <= value <= hi:
        shown = value if abs(value) < 10**20 else ("a huge number" if value > 0 else "-huge")
        raise _Bad(f"{what} must be in [{lo}, {hi}], got {shown}")
    return value


def _str(value: object, what: str) -> str:
    if not isinstance(value, str):
        raise _Bad(f"{what} must be a string, got {_kind(value)}")
    return value


def _list(value: object, what: str) -> list[Any]:
    if not isinstance(value, list):
        raise _Bad(f"{what} must be a list, got {_kind(value)}")
    return value


@attrs.frozen
class _Component:
    role: str
    path: str
    params: dict[str, Any]
    state: Any


@attrs.frozen
class _Level:
    n_keys: int
    link: Any
    keys: npt.NDArray[np.int64]
    rows: npt.NDArray[np.float64]


@attrs.frozen
class _Plan:
    """One agent of the file, checked, before anything is built."""

    index: int
    sizes: tuple[int, ...]
    n_actions: int
    components: dict[str, _Component]
    focus_map: Any
    storage: str
    n_keys: int
    dense: npt.NDArray[np.float64] | None
    initial: float
    levels: list[_Level]
    agent_steps: int
    trial: int
    expansions: list[ExpansionEvent]


_AGENT_KEYS = (
    "index",
    "sizes",
    "n_actions",
    "components",
    "focus_map",
    "table",
    "agent_steps",
    "trial",
    "expansions",
)


def _plans(meta: dict[str, Any], arrays: dict[str, npt.NDArray[Any]]) -> list[_Plan]:
    _obj(meta, "the JSON", ("format", "version", "asf_version", "method", "agents", "checksum"))
    _str(meta["asf_version"], "asf_version")
    method = meta["method"]
    if method is not None:
        m = _obj(method, "method", ("name", "params"))
        _str(m["name"], "method name")
        if not isinstance(m["params"], dict):
            raise _Bad("method params must be an object")
    entries = _list(meta["agents"], "agents")
    if not entries:
        raise _Bad("it holds no agents")
    used: set[str] = set()
    plans = []
    seen_index: set[int] = set()
    for pos, entry in enumerate(entries):
        plan = _plan(pos, entry, arrays, used)
        if plan.index in seen_index:
            raise _Bad(f"agent index {plan.index} appears twice")
        seen_index.add(plan.index)
        plans.append(plan)
    extra = sorted(set(arrays) - used)
    if extra:
        raise _Bad(f"unexpected members {', '.join(e[:40] for e in extra[:5])}")
    return plans


def _array(
    arrays: Mapping[str, npt.NDArray[Any]],
    name: str,
    dtype: np.dtype[Any],
    shape: tuple[int, ...],
    used: set[str],
) -> npt.NDArray[Any]:
    arr = arrays.get(name)
    if arr is None:
        raise _Bad(f"member {name} is missing")
    used.add(name)
    if arr.dtype != dtype:
        raise _Bad(f"member {name} holds {arr.dtype} values, expected {dtype}")
    if arr.shape != shape:
        raise _Bad(f"member {name} has shape {arr.shape}, the JSON says {shape}")
    return arr


def _q_values(arr: npt.NDArray[Any], name: str) -> npt.NDArray[np.float64]:
    if not np.all(np.isfinite(arr)):
        raise _Bad(f"member {name} holds Q-values that are not finite (nan or infinite)")
    return arr


def _plan(pos: int, entry: object, arrays: Mapping[str, npt.NDArray[Any]], used: set[str]) -> _Plan:
    where = f"agents[{pos}]"
    e = _obj(entry, where, _AGENT_KEYS)
    index = _int(e["index"], f"{where}.index", 0, 10**6)
    where = f"agent {index}"
    sizes_list = _list(e["sizes"], f"{where}: sizes")
    if not sizes_list or len(sizes_list) > 10**4:
        raise _Bad(f"{where}: sizes must list 1 to 10,000 components")
    sizes = tuple(_int(s, f"{where}: sizes", 1, MAX_KEYS) for s in sizes_list)
    n_actions = _int(e["n_actions"], f"{where}: n_actions", 1, 10**6)
    comps_raw = _obj(e["components"], f"{where}: components", INTERFACES)
    comps = {}
    for role in INTERFACES:
        c = _obj(comps_raw[role], f"{where}: {role}", ("class", "params", "state"))
        path = _str(c["class"], f"{where}: {role} class")
        if not isinstance(c["params"], dict):
            raise _Bad(f"{where}: {role} params must be an object, got {_kind(c['params'])}")
        comps[role] = _Component(role, path, c["params"], c["state"])
    fm = e["focus_map"]
    if fm is not None:
        _obj(fm, f"{where}: focus_map", ("agent", "seen"))
    t = e["table"]
    if not isinstance(t, dict):
        raise _Bad(f"{where}: table must be an object, got {_kind(t)}")
    storage = t.get("storage")
    dense = None
    initial = 0.0
    levels: list[_Level] = []
    if storage == "dense":
        _obj(t, f"{where}: table", ("storage", "n_keys", "n_actions"))
    elif storage == "lazy":
        _obj(t, f"{where}: table", ("storage", "n_keys", "n_actions", "initial", "levels"))
    else:
        raise _Bad(f"{where}: table storage must be 'dense' or 'lazy', got {str(storage)[:20]!r}")
    n_keys = _int(t["n_keys"], f"{where}: table n_keys", 1, MAX_KEYS)
    if _int(t["n_actions"], f"{where}: table n_actions", 1) != n_actions:
        raise _Bad(f"{where}: the table's n_actions differs from the agent's")
    if storage == "dense":
        if n_keys * n_actions > DENSE_LIMIT:
            raise _Bad(f"{where}: a dense table of {n_keys:,} keys is above DENSE_LIMIT")
        name = f"agent{pos}.q"
        dense = _q_values(_array(arrays, name, _F8, (n_keys, n_actions), used), name)
    else:
        init = t["initial"]
        if isinstance(init, bool) or not isinstance(init, (int, float)) or not math.isfinite(init):
            raise _Bad(f"{where}: table initial must be a finite number")
        initial = float(init)
        raw_levels = _list(t["levels"], f"{where}: table levels")
        if not raw_levels or len(raw_levels) > 10**5:
            raise _Bad(f"{where}: a lazy table has 1 to 100,000 levels")
        for j, lv in enumerate(raw_levels):
            lw = f"{where}: table level {j}"
            lvl = _obj(lv, lw, ("n_keys", "link"))
            size = _int(lvl["n_keys"], f"{lw} n_keys", 1, MAX_KEYS)
            link = lvl["link"]
            if (j == 0) != (link is None):
                raise _Bad(f"{lw}: only the first level has no link")
            if link is not None and link != "same":
                _obj(link, f"{lw} link", ("agent", "sizes", "old", "new"))
            kname, rname = f"agent{pos}.level{j}.keys", f"agent{pos}.level{j}.rows"
            karr = arrays.get(kname)
            if karr is None:
                raise _Bad(f"member {kname} is missing")
            if karr.ndim != 1:
                raise _Bad(f"member {kname} has shape {karr.shape}, expected one dimension")
            m = karr.shape[0]
            keys = _array(arrays, kname, _I8, (m,), used)
            rows = _q_values(_array(arrays, rname, _F8, (m, n_actions), used), rname)
            if m and (keys[0] < 0 or keys[-1] >= size or np.any(np.diff(keys) <= 0)):
                raise _Bad(f"member {kname}: keys must be increasing and in range({size})")
            levels.append(_Level(size, link, keys, rows))
        if levels[-1].n_keys != n_keys:
            raise _Bad(f"{where}: the last level of its table has another n_keys than the table")
    steps = _int(e["agent_steps"], f"{where}: agent_steps")
    trial = _int(e["trial"], f"{where}: trial")
    events = []
    for i, ev in enumerate(_list(e["expansions"], f"{where}: expansions")):
        d = _obj(ev, f"{where}: expansion {i}", _EVENT_FIELDS)
        for k in ("agent", "trial", "step", "agent_step", "n_keys_before", "n_keys_after"):
            _int(d[k], f"{where}: expansion {i} {k}")
        if not isinstance(d["added"], dict):
            raise _Bad(f"{where}: expansion {i} added must be an object")
        _str(d["reason"], f"{where}: expansion {i} reason")
        if d["kind"] not in ("expand", "contract"):
            raise _Bad(f"{where}: expansion {i} kind must be 'expand' or 'contract'")
        events.append(ExpansionEvent(**d))
    return _Plan(
        index,
        sizes,
        n_actions,
        comps,
        fm,
        str(storage),
        n_keys,
        dense,
        initial,
        levels,
        steps,
        trial,
        events,
    )


def _lookup(path: str) -> object:
    """The object named ``"module:Qual.Name"`` (``None`` if there is none)."""
    module_name, _, attr = path.partition(":")
    try:
        obj: object = importlib.import_module(module_name)
    except Exception:
        return None
    for part in attr.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            return None
    return obj


def _resolve(path: str, role: str, where: str) -> type:
    """The class at ``path``, refused unless a subclass of ``role``'s interface (and its package
    already imported: :func:`asf._plain.resolve_class`). Nothing of it is called here."""
    try:
        return resolve_class(path, INTERFACES[role], f"{role} class")
    except (TypeError, ValueError) as exc:
        raise _Bad(f"{where}: {exc}") from None


def _name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


# --- building ------------------------------------------------------------------------------------


class _Shape(MultiAgentEnv):
    """The stand-in environment a loaded agent's components are built in when none is given:
    the saved state sizes and action counts, nothing to run."""

    def __init__(self, sizes: tuple[int, ...], index: int, n_actions: int) -> None:
        self.state_sizes = sizes
        self.n_agents = max(len(sizes), index + 1)
        self.n_actions = (n_actions,) * self.n_agents

    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        raise RuntimeError("the stand-in environment of loaded agents cannot run; pass env=")

    def step(self, actions: Sequence[int]) -> StepResult:
        raise RuntimeError("the stand-in environment of loaded agents cannot run; pass env=")

    @property
    def finished(self) -> Sequence[bool]:
        raise RuntimeError("the stand-in environment of loaded agents cannot run; pass env=")


def _construct(cls: type, ctx: BuildContext, params: dict[str, Any]) -> Any:
    """``cls.from_context(ctx, **params)``, its declared parameters checked first by its nested
    ``Params`` class when it has one (as a method builds components)."""
    owner = params_class(cls)
    if owner is not None and owner is not cls:
        declared = {p.name for p in parameters(cls)}
        given = {k: v for k, v in params.items() if k in declared}
        checked = owner(**given)
        params = {**params, **{k: getattr(checked, k) for k in given}}
    return cls.from_context(ctx, **params)  # type: ignore[attr-defined]


def _table(plan: _Plan) -> QTable:
    if plan.dense is not None:
        return DenseTable.from_array(plan.dense)
    prev: _LazyRows | None = None
    for j, lvl in enumerate(plan.levels):
        if j == 0:
            rows = _LazyRows(plan.n_actions, plan.initial, None, None)
        else:
            assert prev is not None
            before = plan.levels[j - 1].n_keys
            if lvl.link == "same":
                ref: Refinement = _SameKeys(lvl.n_keys)
            else:
                link = lvl.link
                agent = _int(link["agent"], f"level {j} link agent", 0, 10**4)
                sizes = [
                    _int(s, f"level {j} link sizes", 1, MAX_KEYS)
                    for s in _list(link["sizes"], "sizes")
                ]
                if not 0 <= agent < len(sizes):
                    raise _Bad(f"table level {j}: link agent {agent} outside its sizes")
                ref = MapRefinement(
                    _map_from_state(agent, sizes, link["old"]),
                    _map_from_state(agent, sizes, link["new"]),
                )
            if ref.n_keys_before != before or ref.n_keys_after != lvl.n_keys:
                raise _Bad(
                    f"table level {j}: its link does not go from {before} to {lvl.n_keys} keys"
                )
            rows = _LazyRows(plan.n_actions, plan.initial, ref.parent, prev)
        for k, row in zip(lvl.keys.tolist(), lvl.rows.tolist(), strict=True):
            dict.__setitem__(rows, k, row)
        prev = rows
    table = LazyTable.__new__(LazyTable)
    table.n_keys = plan.n_keys
    table.n_actions = plan.n_actions
    table.initial = plan.initial
    assert prev is not None
    table.rows = prev
    return table


def _as_any(obj: object) -> Any:
    return obj


def _build(plan: _Plan, classes: Mapping[str, type], env: MultiAgentEnv | None) -> Agent:
    where = f"agent {plan.index}"
    if env is not None:
        if (
            tuple(env.state_sizes) != plan.sizes
            or plan.index >= env.n_agents
            or int(env.n_actions[plan.index]) != plan.n_actions
        ):
            raise _Bad(
                f"{where} (state sizes {list(plan.sizes)}, {plan.n_actions} actions) does not "
                f"fit the environment given (state sizes {list(env.state_sizes)})"
            )
    ctx = BuildContext(
        env if env is not None else _Shape(plan.sizes, plan.index, plan.n_actions),
        plan.index,
        plan.storage,
    )
    try:
        table = _table(plan)
    except _Bad as exc:
        raise _Bad(f"{where}: {exc}") from None
    except Exception as exc:
        raise _Bad(f"{where}: its table cannot be rebuilt ({_why(exc)})") from exc
    built: dict[str, Any] = {}
    for role in INTERFACES:
        comp = plan.components[role]
        step = "build"
        obj: Any = None
        try:
            obj = _construct(classes[role], ctx, dict(comp.params))
            step = "restore the state of"
            if not isinstance(obj, INTERFACES[role]):
                raise TypeError(f"from_context gave a {type(obj).__name__}")
            obj = built[role] = _as_any(obj)
            if role == "learner":
                obj.load_state_dict(comp.state, table)
            else:
                obj.load_state_dict(comp.state)
        except _Bad:
            raise
        except Exception as exc:
            raise _Bad(f"{where}: cannot {step} its {role} {comp.path} ({_why(exc)})") from exc
        if role == "focus":
            ctx = attrs.evolve(ctx, focus=built[role])
        elif role == "detector":
            ctx = attrs.evolve(ctx, detector=built[role])
    try:
        agent = Agent(
            plan.index, built["learner"], built["focus"], built["detector"], built["exploration"]
        )
    except (TypeError, ValueError) as exc:
        raise _Bad(f"{where}: its parts do not fit together ({_why(exc)})") from exc
    if plan.focus_map is not None and _focus_map(agent.focus) != plan.focus_map:
        raise _Bad(f"{where}: its focus_map differs from the map its focus state restores")
    agent.agent_steps = plan.agent_steps
    agent.trial = plan.trial
    agent.expansions = list(plan.expansions)
    return agent


# --- loading -------------------------------------------------------------------------------------


def read_agent_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The JSON of a saved-agents file (format, versions, method, per-agent configuration and
    state), after checking the file's integrity, without building anything.

    Raises
    ------
    AgentFileError
        If the file is corrupt, truncated or tampered with.
    """
    p = Path(path)
    meta, arrays = _read_container(p)
    try:
        _plans(meta, arrays)
    except _Bad as exc:
        raise AgentFileError(p, str(exc)) from None
    return meta


def load_agents(path: str | os.PathLike[str], env: MultiAgentEnv | None = None) -> list[Agent]:
    """The agents saved in ``path``, in the order they were saved.

    Parameters
    ----------
    path : path-like
        A file written by :func:`save_agents` or :meth:`Agent.save <asf.agent.Agent.save>`.
    env : MultiAgentEnv, optional
        The environment the agents will act in: their components are built in it (as a method
        builds them), and it must have the saved state sizes and action counts. Without it they
        are built in a stand-in that has only those; the built-in components need nothing
        more.

    Returns
    -------
    list of Agent
        Each as it was saved: same Q-values, focus, detector state, exploration, counters and
        expansions. Listeners are not saved.

    Raises
    ------
    AgentFileError
        If the file is not a saved-agents file, is truncated, corrupt or tampered with, names a
        class that is not of its role's interface, or describes agents that cannot be rebuilt
        (or do not fit ``env``). Nothing is returned half-built.
    FileNotFoundError, PermissionError
        If the file cannot be opened.
    """
    p = Path(path)
    meta, arrays = _read_container(p)
    try:
        plans = _plans(meta, arrays)
        classes = [
            {
                role: _resolve(plan.components[role].path, role, f"agent {plan.index}")
                for role in INTERFACES
            }
            for plan in plans
        ]
        return [_build(plan, cls, env) for plan, cls in zip(plans, classes, strict=True)]
    except _Bad as exc:
        raise AgentFileError(p, str(exc)) from exc.__cause__


def load_agent(
    path: str | os.PathLike[str], env: MultiAgentEnv | None = None, *, index: int | None = None
) -> Agent:
    """The one agent saved in ``path`` (or the one with index ``index`` of several).

    Raises
    ------
    AgentFileError
        As :func:`load_agents`; also if the file holds several agents and ``index`` is not
        given.
    ValueError
        If no agent has index ``index``.
    """
    agents = load_agents(path, env)
    if index is None:
        if len(agents) != 1:
            raise AgentFileError(
                path, f"holds {len(agents)} agents; pass index= or use load_agents"
            )
        return agents[0]
    for a in agents:
        if a.index == index:
            return a
    raise ValueError(
        f"no agent with index {index} in {str(path)!r} (it holds {[a.index for a in agents]})"
    )
