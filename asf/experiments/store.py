"""The results store of a sweep folder: one SQLite database (WAL mode), a row per run.

``asf sweep`` keeps everything a sweep has done in ``DIR/store.sqlite`` (standard library
:mod:`sqlite3`, write-ahead logging). Each run is committed in one transaction as it finishes,
so a sweep that is killed (even with SIGKILL) loses only the runs that were in flight; running
the same command again runs those, and only those, again.

Tables (all values plain: integers, reals, text and JSON text):

``meta(key, value)``
    ``format`` (``"asf-sweep-store"``), ``version`` (:data:`STORE_VERSION`).
``configs(hash, config, coords, header, n_runs, added)``
    One row per configuration: its :func:`~asf.experiments.sweep.config_hash`, the full
    configuration (``RunSpec.config()``, JSON), its coordinates (``{axis: value}`` of every
    name a sweep file gave it, JSON), the results-file header of its runs (what
    ``results.json`` records besides the runs, JSON), the most runs asked for, and when it was
    first added (Unix time).
``runs(hash, run, seed, status, record, started, finished, worker)``
    One row per run, ``status`` ``"pending"`` (planned, or in flight when a sweep stopped) or
    ``"done"``; for a done run the :class:`~asf.experiments.RunRecord` without its per-trial
    lists (JSON), its start and end (Unix time, in the worker) and the worker (``host:pid``).
``trials(hash, run, trial, steps, return, success, collisions, returns, reached)``
    One row per learning trial of a done run: steps, the sum of the agents' returns, whether
    every agent reached its goal, collisions (``NULL``: not reported), and each agent's return
    and goal (JSON lists).
``sweeps(id, started, asf_version, text)``
    Every sweep file run on the folder, as it was.

Examples
--------
>>> import tempfile
>>> from asf.experiments.sweep import Sweep
>>> sweep = Sweep.from_dict({"runs": 2, "trials": 3, "env": {"world": "a"},
...                          "methods": {"single": {}, "asf": {}}})
>>> with tempfile.TemporaryDirectory() as folder:
...     with Store.open(folder) as store:
...         store.add_sweep(sweep, "...")  # new configurations, new runs
...         len(store.pending())
(2, 4)
4
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import socket
import sqlite3
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import attrs

from asf._version import __version__
from asf.experiments.parallel import make_results, run_seed
from asf.experiments.results import Results, RunRecord
from asf.experiments.sweep import Sweep, _hash_config

__all__ = [
    "STORE_FILE",
    "STORE_VERSION",
    "Store",
    "StoreError",
    "StoreLockedError",
    "StoredConfig",
    "SweepEntry",
    "is_sweep_folder",
    "read_sweep",
]

#: The database's file name in a sweep folder.
STORE_FILE = "store.sqlite"
#: The lock file a writing sweep holds (``lockf``) in a sweep folder.
LOCK_FILE = "store.lock"
STORE_FORMAT = "asf-sweep-store"
#: Version of the store's tables.
STORE_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS configs (
    hash TEXT PRIMARY KEY,
    config TEXT NOT NULL,
    coords TEXT NOT NULL,
    header TEXT NOT NULL,
    n_runs INTEGER NOT NULL,
    added REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    hash TEXT NOT NULL REFERENCES configs(hash),
    run INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('pending', 'done')),
    record TEXT,
    started REAL,
    finished REAL,
    worker TEXT,
    PRIMARY KEY (hash, run)
);
CREATE TABLE IF NOT EXISTS trials (
    hash TEXT NOT NULL,
    run INTEGER NOT NULL,
    trial INTEGER NOT NULL,
    steps INTEGER NOT NULL,
    return REAL,
    success INTEGER,
    collisions INTEGER,
    returns TEXT,
    reached TEXT,
    PRIMARY KEY (hash, run, trial),
    FOREIGN KEY (hash, run) REFERENCES runs(hash, run)
);
CREATE TABLE IF NOT EXISTS sweeps (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    started REAL NOT NULL,
    asf_version TEXT NOT NULL,
    text TEXT NOT NULL
);
"""

#: RunRecord fields kept per trial in the ``trials`` table, not in ``runs.record``.
_PER_TRIAL = ("steps_per_trial", "returns_per_trial", "reached_per_trial", "collisions_per_trial")


#: Lock files this process holds (a POSIX lock does not refuse its own process).
_HELD: set[str] = set()


class StoreError(ValueError):
    """A sweep store cannot be read or written as one; the message names the file."""


class StoreLockedError(StoreError):
    """Another ``asf sweep`` is writing the same sweep folder."""


def is_sweep_folder(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a folder holding a sweep store (``store.sqlite``)."""
    return (Path(path) / STORE_FILE).is_file()


#: The store's JSON form (sorted keys, no spaces, no NaN). One encoder for every value:
#: ``json.dumps`` with options builds a new encoder per call, which was half the cost of storing
#: a run's trials (two small lists per trial).
_ENCODER = json.JSONEncoder(sort_keys=True, separators=(",", ":"), allow_nan=False)


def _json(value: Any) -> str:
    return _ENCODER.encode(value)


def _loads(text: str, where: str) -> Any:
    try:
        return json.loads(text)
    except (TypeError, ValueError) as exc:
        raise StoreError(f"{where}: not valid JSON ({exc})") from None


@attrs.frozen
class StoredConfig:
    """A configuration as the store holds it.

    Attributes
    ----------
    hash : str
    config : dict
        ``RunSpec.config()`` of the configuration.
    coords : dict
        Its value of every name a sweep file gave it.
    header : dict
        Its results-file document without runs.
    n_runs : int
        The most runs asked for.
    """

    hash: str
    config: dict[str, Any]
    coords: dict[str, Any]
    header: dict[str, Any]
    n_runs: int


class Store:
    """A sweep folder's database; open it with :meth:`open` (writing) or :meth:`read`.

    Use it as a context manager: the connection (and the writer's lock) is released at the end.
    """

    def __init__(self, conn: sqlite3.Connection, path: Path, lock: int | None = None) -> None:
        self._conn = conn
        self.path = path
        self._lock = lock
        self._held: str | None = None

    # -- opening ---------------------------------------------------------------------------

    @classmethod
    def open(cls, folder: str | os.PathLike[str]) -> Store:
        """Open (creating if needed) the store of ``folder`` for writing.

        Takes the folder's lock: a second writer gets :class:`StoreLockedError` at once.

        Raises
        ------
        StoreLockedError
            If another process is writing this folder.
        StoreError
            If ``DIR/store.sqlite`` exists but is not a sweep store of a version this asf reads.
        OSError
            If the folder cannot be created or written.
        """
        import fcntl

        root = Path(folder)
        root.mkdir(parents=True, exist_ok=True)
        lock_path = root / LOCK_FILE
        held = str(lock_path.resolve())
        if held in _HELD:  # a POSIX lock does not stop its own process: this does
            raise StoreLockedError(
                f"{root}: another asf sweep is writing this folder (a Store of this process)"
            )
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            # a POSIX record lock: released when this process ends, and not inherited by the
            # worker processes it forks (which may outlive it for a moment)
            fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
            os.close(fd)
            raise StoreLockedError(
                f"{root}: another asf sweep is writing this folder ({holder or 'pid unknown'}); "
                "wait for it to finish or stop it"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
        path = root / STORE_FILE
        try:
            conn = sqlite3.connect(path, isolation_level=None, timeout=30.0)
            store = cls(conn, path, fd)
            store._held = held
            store._init()
        except sqlite3.DatabaseError as exc:
            os.close(fd)
            raise StoreError(f"{path}: not a readable sweep store ({exc})") from None
        except BaseException:
            os.close(fd)
            raise
        _HELD.add(held)
        return store

    @classmethod
    def read(cls, folder: str | os.PathLike[str]) -> Store:
        """Open the store of ``folder`` read-only (while a sweep may be writing it).

        Raises
        ------
        FileNotFoundError
            If ``folder`` holds no ``store.sqlite``.
        StoreError
            If it is not a sweep store of a version this asf reads.
        """
        path = Path(folder) / STORE_FILE
        if not path.is_file():
            raise FileNotFoundError(f"{folder}: no sweep store ({STORE_FILE}) in this folder")
        uri = path.resolve().as_uri()
        try:
            conn = sqlite3.connect(f"{uri}?mode=ro", uri=True, timeout=30.0, isolation_level=None)
            store = cls(conn, path)
            try:
                store._check_meta()
            except sqlite3.OperationalError as exc:
                if "readonly" not in str(exc):
                    raise
                # a writer was killed mid-transaction: its hot journal must be rolled back,
                # which a read-only connection cannot do; a read-write one does (and only reads)
                conn.close()
                conn = sqlite3.connect(
                    f"{uri}?mode=rw", uri=True, timeout=30.0, isolation_level=None
                )
                store = cls(conn, path)
                store._check_meta()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{path}: not a readable sweep store ({exc})") from None
        return store

    def _init(self) -> None:
        c = self._conn
        c.execute("PRAGMA journal_mode=WAL")
        # WAL + NORMAL: a committed run survives the process being killed (not a power cut)
        c.execute("PRAGMA synchronous=NORMAL")
        c.execute("PRAGMA foreign_keys=ON")
        has_meta = c.execute(
            "SELECT 1 FROM sqlite_master WHERE type='table' AND name='meta'"
        ).fetchone()
        n_tables = c.execute("SELECT count(*) FROM sqlite_master WHERE type='table'").fetchone()
        if not has_meta and n_tables[0] > 0:
            raise StoreError(f"{self.path}: an SQLite database that is not an asf sweep store")
        with self._transaction():
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    c.execute(statement)
            c.execute(
                "INSERT OR IGNORE INTO meta VALUES ('format', ?), ('version', ?)",
                (STORE_FORMAT, str(STORE_VERSION)),
            )
        self._check_meta()

    def _check_meta(self) -> None:
        n_tables = self._conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]
        if not n_tables:
            raise StoreError(
                f"{self.path}: an empty sweep store (a sweep stopped while creating it); run the "
                "sweep again"
            )
        try:
            meta = dict(self._conn.execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{self.path}: not an asf sweep store ({exc})") from None
        if meta.get("format") != STORE_FORMAT:
            raise StoreError(f"{self.path}: not an asf sweep store (format {meta.get('format')!r})")
        if meta.get("version") != str(STORE_VERSION):
            raise StoreError(
                f"{self.path}: sweep store version {meta.get('version')!r}; this asf reads "
                f"version {STORE_VERSION}"
            )

    def close(self) -> None:
        """Close the connection and release the lock."""
        self._conn.close()
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None
        if self._held is not None:
            _HELD.discard(self._held)
            self._held = None

    def __enter__(self) -> Store:
        return self

    def __exit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    @contextlib.contextmanager
    def _transaction(self) -> Iterator[None]:
        self._conn.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self._conn.execute("ROLLBACK")
            raise
        self._conn.execute("COMMIT")

    # -- writing ---------------------------------------------------------------------------

    def add_sweep(self, sweep: Sweep, text: str) -> tuple[int, int]:
        """Record a sweep: its new configurations and a pending row for every run not done.

        Configurations already in the store keep their runs; ``coords`` gain the names this
        sweep gives; a larger ``runs`` adds runs. One transaction.

        Returns
        -------
        (int, int)
            New configurations, new runs.
        """
        now = time.time()
        new_configs = new_runs = 0
        headers = {}
        known = {h for (h,) in self._conn.execute("SELECT hash FROM configs")}
        for h, spec in zip(sweep.keys, sweep.specs, strict=True):
            if h not in known:  # outside the transaction: building agents takes time
                doc = make_results(spec, []).to_dict()
                doc["runs"] = []
                headers[h] = doc
        with self._transaction():
            self._conn.execute(
                "INSERT INTO sweeps (started, asf_version, text) VALUES (?, ?, ?)",
                (now, __version__, text),
            )
            for h, spec, given in zip(
                sweep.keys, sweep.specs, sweep.given_coordinates(), strict=True
            ):
                row = self._conn.execute(
                    "SELECT coords, n_runs FROM configs WHERE hash = ?", (h,)
                ).fetchone()
                if row is None:
                    self._conn.execute(
                        "INSERT INTO configs VALUES (?, ?, ?, ?, ?, ?)",
                        (
                            h,
                            _json(spec.config()),
                            _json(given),
                            _json(headers[h]),
                            spec.n_runs,
                            now,
                        ),
                    )
                    new_configs += 1
                else:
                    merged = {**_loads(row[0], "configs.coords"), **given}
                    self._conn.execute(
                        "UPDATE configs SET coords = ?, n_runs = max(n_runs, ?) WHERE hash = ?",
                        (_json(merged), spec.n_runs, h),
                    )
                before = self._conn.total_changes
                self._conn.executemany(
                    "INSERT OR IGNORE INTO runs (hash, run, seed, status) "
                    "VALUES (?, ?, ?, 'pending')",
                    [(h, r, run_seed(spec.seed, r)) for r in range(spec.n_runs)],
                )
                new_runs += self._conn.total_changes - before
        return new_configs, new_runs

    def commit_run(
        self, key: str, record: RunRecord, started: float, finished: float, worker: str
    ) -> bool:
        """Store a finished run and its trials in one transaction.

        Returns
        -------
        bool
            ``False`` (and nothing written) if the run was already done: no run is stored twice.

        Raises
        ------
        StoreError
            If the run was never planned (no pending row).
        """
        rec = record.to_dict()
        rest = {k: v for k, v in rec.items() if k not in _PER_TRIAL}
        rest["has_returns"] = record.returns_per_trial is not None
        rest["has_reached"] = record.reached_per_trial is not None
        rest["has_collisions"] = record.collisions_per_trial is not None
        rows = []
        for t, steps in enumerate(record.steps_per_trial):
            returns = None if record.returns_per_trial is None else record.returns_per_trial[t]
            reached = None if record.reached_per_trial is None else record.reached_per_trial[t]
            hits = None if record.collisions_per_trial is None else record.collisions_per_trial[t]
            rows.append(
                (
                    key,
                    record.run,
                    t + 1,
                    steps,
                    None if returns is None else math.fsum(returns),
                    None if reached is None else int(all(reached)),
                    hits,
                    None if returns is None else _json(list(returns)),
                    None if reached is None else _json(list(reached)),
                )
            )
        with self._transaction():
            status = self._conn.execute(
                "SELECT status FROM runs WHERE hash = ? AND run = ?", (key, record.run)
            ).fetchone()
            if status is None:
                raise StoreError(f"{self.path}: run {record.run} of {key[:12]} was never planned")
            if status[0] == "done":
                return False
            self._conn.execute(
                "UPDATE runs SET status = 'done', record = ?, started = ?, finished = ?, "
                "worker = ? WHERE hash = ? AND run = ?",
                (_json(rest), started, finished, worker, key, record.run),
            )
            self._conn.executemany("INSERT INTO trials VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", rows)
        return True

    # -- reading ---------------------------------------------------------------------------

    def pending(self, keys: Sequence[str] | None = None) -> list[tuple[str, int]]:
        """``(hash, run)`` of every run not done (of the configurations ``keys``, if given)."""
        rows = self._conn.execute(
            "SELECT runs.hash, runs.run FROM runs JOIN configs USING (hash) "
            "WHERE status = 'pending' ORDER BY configs.rowid, runs.run"
        ).fetchall()
        if keys is None:
            return [(h, r) for h, r in rows]
        wanted = set(keys)
        return [(h, r) for h, r in rows if h in wanted]

    def counts(self) -> dict[str, int]:
        """Runs by status: ``{"done": n, "pending": m}``."""
        out = {"done": 0, "pending": 0}
        for status, n in self._conn.execute("SELECT status, count(*) FROM runs GROUP BY status"):
            out[str(status)] = int(n)
        return out

    def done_counts(self) -> dict[str, int]:
        """Done runs per configuration hash (every configuration, 0 if none is done)."""
        return {
            str(h): int(n)
            for h, n in self._conn.execute(
                "SELECT configs.hash, count(runs.run) FROM configs LEFT JOIN runs "
                "ON runs.hash = configs.hash AND runs.status = 'done' GROUP BY configs.hash"
            )
        }

    def configs(self) -> list[StoredConfig]:
        """Every configuration, in the order they were added."""
        out = []
        for h, config, coords, header, n_runs in self._conn.execute(
            "SELECT hash, config, coords, header, n_runs FROM configs ORDER BY rowid"
        ):
            where = f"{self.path}: configuration {str(h)[:12]}"
            cfg = _loads(config, where)
            if not isinstance(cfg, dict) or _hash_config(cfg) != h:
                raise StoreError(f"{where}: its configuration does not match its hash")
            out.append(
                StoredConfig(h, cfg, _loads(coords, where), _loads(header, where), int(n_runs))
            )
        return out

    def durations(self) -> dict[str, list[float]]:
        """Seconds each done run took, per configuration hash."""
        out: dict[str, list[float]] = {}
        for h, started, finished in self._conn.execute(
            "SELECT hash, started, finished FROM runs WHERE status = 'done'"
        ):
            out.setdefault(h, []).append(float(finished) - float(started))
        return out

    def records(self, key: str) -> list[RunRecord]:
        """The done runs of configuration ``key``, in order of run."""
        with self.snapshot():
            return self._records(key)

    def _records(self, key: str) -> list[RunRecord]:
        trials: dict[int, list[tuple[Any, ...]]] = {}
        for row in self._conn.execute(
            "SELECT run, steps, collisions, returns, reached FROM trials WHERE hash = ? "
            "ORDER BY run, trial",
            (key,),
        ):
            trials.setdefault(int(row[0]), []).append(row[1:])
        out = []
        for run, record in self._conn.execute(
            "SELECT run, record FROM runs WHERE hash = ? AND status = 'done' ORDER BY run", (key,)
        ):
            where = f"{self.path}: run {run} of {key[:12]}"
            rest = _loads(record, where)
            rows = trials.get(int(run), [])
            has_returns = rest.pop("has_returns")
            has_reached = rest.pop("has_reached")
            has_collisions = rest.pop("has_collisions")
            rec = RunRecord(
                **rest,
                steps_per_trial=[int(r[0]) for r in rows],
                returns_per_trial=([_loads(r[2], where) for r in rows] if has_returns else None),
                reached_per_trial=([_loads(r[3], where) for r in rows] if has_reached else None),
                collisions_per_trial=[int(r[1]) for r in rows] if has_collisions else None,
            )
            out.append(rec)
        return out

    @contextlib.contextmanager
    def snapshot(self) -> Iterator[None]:
        """One read transaction: what is read inside sees one state of the store.

        A sweep may commit runs meanwhile; inside, none of them shows half (its run without
        its trials).
        """
        if self._conn.in_transaction:
            yield
            return
        self._conn.execute("BEGIN")
        try:
            yield
        finally:
            self._conn.execute("COMMIT")

    def results(self) -> list[tuple[Results, StoredConfig]]:
        """Every configuration with a done run as :class:`Results` (partial if runs are missing).

        Read in one :meth:`snapshot`.
        """
        with self.snapshot():
            return self._results()

    def _results(self) -> list[tuple[Results, StoredConfig]]:
        out = []
        for cfg in self.configs():
            records = self.records(cfg.hash)
            if not records:
                continue
            doc = dict(cfg.header)
            doc["runs"] = [r.to_dict() for r in records]
            doc["n_runs"] = len(records)
            doc["n_runs_planned"] = max(cfg.n_runs, len(records))
            doc["partial"] = len(records) < cfg.n_runs
            try:
                res = Results.from_dict(doc)
            except ValueError as exc:
                raise StoreError(f"{self.path}: configuration {cfg.hash[:12]}: {exc}") from None
            out.append((res, cfg))
        return out

    def axes(self) -> list[str]:
        """The names whose value differs between the store's configurations."""
        coords = [c.coords for c in self.configs()]
        names: list[str] = []
        for c in coords:
            names.extend(k for k in c if k not in names)
        return [k for k in names if len({json.dumps(c.get(k), sort_keys=True) for c in coords}) > 1]

    def dump(self) -> dict[str, Any]:
        """Every done run's stored rows (no timings): for comparing two stores."""
        runs = self._conn.execute(
            "SELECT hash, run, seed, record FROM runs WHERE status = 'done' ORDER BY hash, run"
        ).fetchall()
        trials = self._conn.execute("SELECT * FROM trials ORDER BY hash, run, trial").fetchall()
        return {"runs": runs, "trials": trials}


@attrs.frozen
class SweepEntry:
    """One configuration of a sweep folder with its finished runs.

    Attributes
    ----------
    config : str
        Its :func:`~asf.experiments.sweep.config_hash`.
    coords : dict
        Its value of every name a sweep file gave it (parameters left at their default
        included when another configuration gave them).
    results : Results
        Its done runs, as a results file holds them (``partial`` if runs are missing), with
        every record's ``expansions`` and, if recorded, ``signals``.
    """

    config: str
    coords: dict[str, Any]
    results: Results


def read_sweep(folder: str | os.PathLike[str]) -> list[SweepEntry]:
    """Every configuration of a sweep folder with a finished run, in the order added.

    Read in one snapshot, so also while a sweep is writing the folder.

    Raises
    ------
    FileNotFoundError
        If ``folder`` holds no sweep store.
    StoreError
        If the store cannot be read as one.

    Examples
    --------
    >>> import tempfile
    >>> from asf.experiments.backends import ProcessBackend
    >>> from asf.experiments.sweep import Sweep
    >>> from asf.experiments.sweep_run import run_sweep
    >>> sweep = Sweep.from_dict({"runs": 2, "trials": 3, "env": {"world": "b"},
    ...                          "methods": {"asf": {"w": [32, 64]}}})
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     _ = run_sweep(sweep, folder, backend=ProcessBackend(1), calibrate=False)
    ...     entries = read_sweep(folder)
    >>> [(e.coords["w"], e.results.n_runs) for e in entries]
    [(32, 2), (64, 2)]
    """
    with Store.read(folder) as store:
        return [SweepEntry(cfg.hash, dict(cfg.coords), res) for res, cfg in store.results()]
