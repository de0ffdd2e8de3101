"""An output folder that holds either the old results or the new ones, never a mix.

A command that writes a results folder (``--out``) does it through :class:`Output`::

    with Output(out, force=force) as o:      # checks, locks, makes the temporary folder
        ...                                  # write everything into o.tmp
        o.commit()                           # o.tmp becomes out in one rename

What it guarantees
------------------

**Up front.** Entering checks that ``out`` can become an output folder before any work is done
(an existing file, a dangling symbolic link, a pseudo-filesystem such as ``/proc``, a name too long,
a parent that cannot be written, a mount point, existing results without ``force``: each one
:class:`OutputError`, one line naming the path and the problem), creates the parent if it is
missing, takes the lock and creates the temporary sibling ``.<name>.tmp-<pid>-<hex>`` in the same
folder as ``out`` (so on the same filesystem, so that the final rename cannot become a copy).

**One rename.** :meth:`Output.commit` makes the temporary folder *be* ``out``. If ``out`` does not
exist it is one :func:`os.rename`. If it exists, Linux ``renameat2(RENAME_EXCHANGE)`` swaps the two
folders in one step, and the old one (now at the temporary name) is then removed: ``out`` is at
every moment either wholly the old folder or wholly the new one, and it never disappears. The new
folder replaces the old one *wholly*: files of the old ``out`` the new run does not write are gone
afterwards (they are not merged), and the folder's permissions are those of a fresh folder.

Where ``RENAME_EXCHANGE`` is not available (not Linux, a kernel before 3.15, a filesystem that does
not implement it, such as NFS) the fallback is two renames: ``out`` to ``.<name>.old-<pid>-<hex>``,
then the temporary folder to ``out``, then the old one is removed. Between the two renames — a few
microseconds — ``out`` *does not exist*: a reader then finds no folder, still never a mix. An
exception in that window (``KeyboardInterrupt``) puts the old folder back; SIGKILL in that window
leaves ``out`` missing and the old folder under its ``.old-`` name, and the next :class:`Output`
on that ``out`` renames it back (and logs it).

**Cleanup.** Leaving the ``with`` block by any path — normally, by an exception,
``KeyboardInterrupt`` or ``SystemExit`` — removes the temporary folder and releases and removes
the lock. Commit is explicit: leaving without :meth:`~Output.commit` leaves ``out`` exactly as it
was. Only SIGKILL (or a power cut) leaves a temporary folder behind; the next :class:`Output` on the
same ``out`` removes the ``.<name>.tmp-<pid>-<hex>`` and ``.<name>.old-<pid>-<hex>`` siblings
whose process is gone (no process with that pid), and only names of exactly that pattern.

**One writer.** The lock is the file ``.<name>.lock`` beside ``out``, created with
``O_CREAT | O_EXCL`` and held with :func:`fcntl.flock` while the ``with`` block runs; it records
the holder's pid, host, start time and command as JSON. The ``flock`` is what tells a live holder
from a dead one: the kernel releases it when the holder's last file descriptor closes, so a lock
file whose ``flock`` can be taken is stale (its writer died without cleaning up) and is taken over
automatically, with a warning on the ``"asf"`` logger. A lock that is held always refuses, with
:class:`OutputLockedError` — ``force`` does *not* take it: a running process is never robbed of its
output folder. (Worker processes started with ``fork`` share the descriptor and so keep the lock
until they end too; the error message says so when the recorded pid is gone but the lock is held.)

**force** is about results, not about the lock: without it, an ``out`` that already holds
anything is refused on entering ("pass --force to replace it, or choose another --out"); with it
the existing folder is replaced wholly at commit. An empty existing folder is used either way.

After an interruption the command decides whether to keep partial work: it writes what it has
into :attr:`Output.tmp` and calls :meth:`~Output.commit` in its ``except`` clause (the partial
folder then replaces the old one, as any commit does), or it simply lets the exception leave the
``with`` block (``out`` stays as it was).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import json
import logging
import os
import platform
import re
import secrets
import shutil
import socket
import sys
import time
from datetime import datetime
from pathlib import Path
from types import TracebackType
from typing import Any

__all__ = [
    "MAX_NAME_BYTES",
    "Output",
    "OutputError",
    "OutputLockedError",
    "check_out",
]

log = logging.getLogger("asf")

#: Longest file name (bytes) most Linux filesystems allow.
NAME_MAX = 255
#: What the temporary and old siblings add to ``out``'s name: ``.`` + ``.tmp-`` + a pid of up
#: to 7 digits + ``-`` + 8 hex digits.
_SUFFIX_BYTES = 1 + len(".tmp-") + 7 + 1 + 8
#: Longest ``out`` name accepted, so that its siblings' names still fit.
MAX_NAME_BYTES = NAME_MAX - _SUFFIX_BYTES
_PATH_MAX = 4096
_PSEUDO_FS = ("/proc", "/sys")

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
#: ``renameat2`` system call numbers, where libc has no wrapper (glibc < 2.28).
_SYS_RENAMEAT2 = {"x86_64": 316, "aarch64": 276, "riscv64": 276}
#: errno values that mean "this kernel or filesystem cannot exchange": use the fallback.
_NO_EXCHANGE = {errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP}

_LOCK_ATTEMPTS = 50


class OutputError(ValueError):
    """``--out`` cannot become an output folder; the message is one line naming path and problem."""


class OutputLockedError(Exception):
    """Another process is writing the same output folder (it holds the lock file).

    Attributes
    ----------
    lock : pathlib.Path
        The lock file.
    holder : dict
        What the lock file records about its holder (``pid``, ``host``, ``started``,
        ``command``); empty if it could not be read.
    """

    def __init__(self, lock: Path, holder: dict[str, Any]) -> None:
        self.lock = lock
        self.holder = holder
        pid = holder.get("pid")
        host = holder.get("host")
        who = f"pid {pid} on {host}" if pid is not None else "an unknown process"
        started = f", started {holder['started']}" if holder.get("started") else ""
        command = f", running {holder['command']!r}" if holder.get("command") else ""
        hint = (
            "wait for it to finish, use another --out, or remove the lock file if that process "
            "is gone"
        )
        if isinstance(pid, int) and host == socket.gethostname() and not _pid_alive(pid):
            hint = (
                f"pid {pid} is no longer running but the lock is still held, probably by a "
                f"leftover worker of it: end that process, or use another --out"
            )
        super().__init__(
            f"output folder {lock.parent / lock.name[1:-5]} is being written by {who}"
            f"{started}{command} (lock file {lock}); {hint}"
        )


def _pid_alive(pid: int) -> bool:
    """Whether a process with this pid exists (on this host); pids <= 0 are never alive."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # it exists, it is someone else's
    return True


def _fail(path: str | os.PathLike[str], problem: str) -> OutputError:
    return OutputError(f"--out {os.fspath(path)}: {problem}")


def check_out(out: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Check that ``out`` can become an output folder; return its absolute path.

    The checks :class:`Output` makes on entering, without creating or locking anything (so a
    command can run them while it parses its arguments). A symbolic link to a folder is followed:
    the folder it points to is the one replaced, the link stays.

    Raises
    ------
    OutputError
        One line naming the path and the problem: an empty name or the root, a name component
        over 255 bytes (``out``'s own name over :data:`MAX_NAME_BYTES`), a path too long, a path
        under ``/proc`` or ``/sys``, a dangling symbolic link or a loop, an existing file that is
        not a folder, a mount point, a parent that is not a folder or cannot be written, or (without
        ``force``) an existing folder that is not empty.
    """
    raw = os.fspath(out)
    if not raw or "\0" in raw:
        raise _fail(repr(raw), "not a usable path")
    absolute = os.path.abspath(raw)
    for part in Path(absolute).parts[1:]:
        size = len(os.fsencode(part))
        if size > NAME_MAX:
            raise _fail(
                _short(raw), f"the name {_short(part)} is {size} bytes; at most {NAME_MAX} allowed"
            )
    if len(os.fsencode(absolute)) + _SUFFIX_BYTES >= _PATH_MAX:
        raise _fail(_short(raw), f"the path is too long (the limit is {_PATH_MAX} bytes)")
    path = Path(absolute)
    if os.path.islink(path):
        try:
            target = path.resolve(strict=True)
        except FileNotFoundError:
            raise _fail(
                raw, f"is a symbolic link to {os.readlink(path)}, which does not exist"
            ) from None
        except (OSError, RuntimeError) as e:  # a loop (RuntimeError before Python 3.13)
            raise _fail(raw, f"is a symbolic link that cannot be followed ({_reason(e)})") from None
        path = target
    else:
        try:
            path = path.parent.resolve() / path.name
        except (OSError, RuntimeError) as e:
            raise _fail(raw, f"its folder cannot be resolved ({_reason(e)})") from None
    if not path.name or path == path.parent:
        raise _fail(raw, "the root folder cannot be an output folder")
    if any(path == Path(p) or Path(p) in path.parents for p in _PSEUDO_FS):
        raise _fail(raw, f"{path} is on a pseudo-filesystem, where results cannot be written")
    size = len(os.fsencode(path.name))
    if size > MAX_NAME_BYTES:
        raise _fail(
            _short(raw),
            f"the folder name is {size} bytes; at most {MAX_NAME_BYTES} (asf adds a suffix "
            f"for its temporary folder, and names are limited to {NAME_MAX} bytes)",
        )
    if os.path.lexists(path):
        if not path.is_dir():
            raise _fail(raw, "exists and is not a folder")
        if os.path.ismount(path):
            raise _fail(raw, "is a mount point, which cannot be replaced; use a folder inside it")
        if not force and _nonempty(path):
            raise _fail(
                raw, "already holds results; pass --force to replace it, or choose another --out"
            )
    parent = _existing_ancestor(path.parent)
    if not parent.is_dir():
        raise _fail(raw, f"{parent} is not a folder")
    if not _writable(parent):
        raise _fail(raw, f"the folder {parent} is not writable")
    return path


def _short(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else f"{text[:limit]}..."


def _reason(e: BaseException) -> str:
    return e.strerror if isinstance(e, OSError) and e.strerror else str(e)


def _nonempty(path: Path) -> bool:
    try:
        with os.scandir(path) as it:
            return any(True for _ in it)
    except OSError as e:
        raise _fail(path, f"cannot be read ({_reason(e)})") from None


def _existing_ancestor(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (as anything)."""
    while not os.path.lexists(path) and path != path.parent:
        path = path.parent
    return path


def _writable(folder: Path) -> bool:
    """Whether files can be created in ``folder`` (``access(2)`` knows read-only mounts too)."""
    return os.access(folder, os.W_OK | os.X_OK)


def _exchange(a: Path, b: Path) -> None:
    """Swap the two paths in one step (``renameat2(RENAME_EXCHANGE)``).

    Raises :class:`OSError`; an errno in :data:`_NO_EXCHANGE` means "not supported here".
    """
    func = _renameat2()
    if func is None:
        raise OSError(errno.ENOSYS, "renameat2 is not available")
    ctypes.set_errno(0)
    if func(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) != 0:
        code = ctypes.get_errno()
        raise OSError(code, os.strerror(code), str(a), None, str(b))


def _renameat2() -> Any:
    """A callable ``(olddirfd, oldpath, newdirfd, newpath, flags) -> int``, or None."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:  # pragma: no cover - no C library to load
        return None
    func = getattr(libc, "renameat2", None)
    if func is not None:
        func.argtypes = [
            ctypes.c_int,
            ctypes.c_char_p,
            ctypes.c_int,
            ctypes.c_char_p,
            ctypes.c_uint,
        ]
        func.restype = ctypes.c_int
        return func
    number = _SYS_RENAMEAT2.get(platform.machine())  # pragma: no cover - glibc < 2.28
    if number is None:  # pragma: no cover
        return None
    syscall = libc.syscall  # pragma: no cover
    syscall.restype = ctypes.c_long  # pragma: no cover
    return lambda *args: syscall(  # pragma: no cover
        ctypes.c_long(number),
        ctypes.c_int(args[0]),
        ctypes.c_char_p(args[1]),
        ctypes.c_int(args[2]),
        ctypes.c_char_p(args[3]),
        ctypes.c_uint(args[4]),
    )


#: Renames in the fallback path (a module attribute so tests can interrupt it).
_rename = os.rename


def _fsync_tree(root: Path) -> None:
    """Flush every file and folder under ``root`` to disk (so a crash after the rename does not
    leave the new folder with empty files)."""
    for folder, _dirs, files in os.walk(root):
        for name in files:
            with contextlib.suppress(OSError):
                fd = os.open(os.path.join(folder, name), os.O_RDONLY | os.O_NOFOLLOW)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
        _fsync_dir(Path(folder))


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class Output:
    """A results folder written as a whole: old or new, never mixed. See the module docstring.

    Parameters
    ----------
    out : str or os.PathLike
        The output folder (``--out``). A symbolic link to a folder is followed.
    force : bool, optional
        Replace an ``out`` that already holds something. Without it, such an ``out`` is refused on
        entering. ``force`` never takes a lock that a running process holds.
    command : str, optional
        What the lock file records as the holder's command (default: ``sys.argv`` joined).

    Attributes
    ----------
    path : pathlib.Path
        The absolute output folder (set on entering).
    tmp : pathlib.Path
        The temporary folder to write everything into (exists only inside the ``with`` block).
    lock : pathlib.Path
        The lock file, ``.<name>.lock`` beside ``path``.
    committed : bool
        Whether ``path`` is now the new folder (also right after an interrupted commit).
    """

    def __init__(
        self, out: str | os.PathLike[str], *, force: bool = False, command: str | None = None
    ) -> None:
        self.out = out
        self.force = force
        self.command = " ".join(sys.argv) if command is None else command
        self.committed = False
        self._entered = False
        self._fd: int | None = None
        self._tmp: Path | None = None
        self._tmp_ino: tuple[int, int] | None = None
        self._old: Path | None = None
        # Provisional until entering (which checks ``out`` and follows a symbolic link).
        self.path = Path(os.path.abspath(os.fspath(out)))
        self.lock = self.path.parent / f".{self.path.name}.lock"

    @property
    def tmp(self) -> Path:
        if self._tmp is None:
            raise RuntimeError("Output.tmp exists only inside the with block")
        return self._tmp

    # -- entering ----------------------------------------------------------------------------

    def __enter__(self) -> Output:
        if self._entered:
            raise RuntimeError("an Output is entered once")
        self._entered = True
        self.path = check_out(self.out, force=True)  # results are checked under the lock
        self.lock = self.path.with_name(f".{self.path.name}.lock")
        try:
            self._make_parent()
            self._acquire()
            self._clean_stale()
            if not self.force and self.path.is_dir() and _nonempty(self.path):
                raise _fail(
                    self.out,
                    "already holds results; pass --force to replace it, or choose another --out",
                )
            self._make_tmp()
        except BaseException:
            self._close()
            raise
        return self

    def _make_parent(self) -> None:
        parent = self.path.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise _fail(self.out, f"cannot create the folder {parent} ({_reason(e)})") from None
        if not _writable(parent):
            raise _fail(self.out, f"the folder {parent} is not writable")

    def _acquire(self) -> None:
        """Take the lock file, taking over a stale one; raise OutputLockedError if it is held."""
        holder: dict[str, Any] = {}
        for _ in range(_LOCK_ATTEMPTS):
            created = True
            try:
                fd = os.open(
                    self.lock,
                    os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC,
                    0o644,
                )
            except FileExistsError:
                created = False
                try:
                    fd = os.open(self.lock, os.O_RDWR | os.O_NOFOLLOW | os.O_CLOEXEC)
                except FileNotFoundError:
                    continue  # released meanwhile: try to create it again
                except OSError as e:
                    raise _fail(
                        self.out, f"the lock file {self.lock} cannot be opened ({_reason(e)})"
                    ) from None
            except OSError as e:
                raise _fail(
                    self.out, f"cannot create the lock file {self.lock} ({_reason(e)})"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_holder(fd)
                os.close(fd)
                if created or not holder:
                    time.sleep(0.01)  # someone is between creating and writing it: look again
                    continue
                raise OutputLockedError(self.lock, holder) from None
            except BaseException:
                os.close(fd)
                raise
            # We hold the flock on this file; is it still the one at the lock's path?
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.lock, follow_symlinks=False))
            except FileNotFoundError:
                same = False
            except BaseException:
                os.close(fd)
                raise
            if not same:  # its holder removed it after we opened it: start again
                os.close(fd)
                continue
            self._fd = fd
            if not created:
                stale = _read_holder(fd)
                what = (
                    f"pid {stale.get('pid')} on {stale.get('host')}, started {stale.get('started')}"
                    if stale
                    else "unreadable"
                )
                log.warning("took over the stale lock file %s (%s; not running)", self.lock, what)
            self._write_holder()
            return
        if holder:
            raise OutputLockedError(self.lock, holder)
        raise _fail(self.out, f"could not take the lock file {self.lock}; try again")

    def _write_holder(self) -> None:
        assert self._fd is not None
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": datetime.now().astimezone().isoformat(timespec="seconds"),
            "command": self.command,
        }
        data = (json.dumps(info) + "\n").encode()
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, data, 0)

    def _clean_stale(self) -> None:
        """Remove temporary/old siblings of dead processes; put back an ``out`` lost in the
        fallback's window."""
        pattern = re.compile(re.escape(f".{self.path.name}.") + r"(tmp|old)-(\d+)-[0-9a-f]{8}")
        stale: list[tuple[str, Path]] = []
        with os.scandir(self.path.parent) as it:
            for entry in it:
                m = pattern.fullmatch(entry.name)
                if m and entry.is_dir(follow_symlinks=False) and not _pid_alive(int(m[2])):
                    stale.append((m[1], Path(entry.path)))
        olds = sorted((p for kind, p in stale if kind == "old"), key=lambda p: p.stat().st_mtime)
        if olds and not os.path.lexists(self.path):
            restored = olds.pop()
            try:
                os.rename(restored, self.path)
            except OSError as e:
                log.warning("could not restore %s from %s: %s", self.path, restored, _reason(e))
            else:
                log.warning(
                    "restored %s from %s (left by an interrupted commit)", self.path, restored
                )
        for kind, p in stale:
            if kind == "tmp" or p in olds:
                shutil.rmtree(p, ignore_errors=True)
                log.info("removed %s, left behind by a process that is gone", p)

    def _make_tmp(self) -> None:
        for _ in range(100):
            tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")
            try:
                os.mkdir(tmp, 0o777)
            except FileExistsError:
                continue
            except OSError as e:
                raise _fail(
                    self.out, f"cannot create the temporary folder {tmp} ({_reason(e)})"
                ) from None
            self._tmp = tmp
            st = os.stat(tmp)
            self._tmp_ino = (st.st_dev, st.st_ino)
            return
        raise _fail(self.out, "no free name for the temporary folder")  # pragma: no cover

    # -- committing --------------------------------------------------------------------------

    def commit(self) -> Path:
        """Make the temporary folder become ``out`` in one step; return ``out``.

        ``out`` is then wholly the new folder (files of the old one that were not written again are
        gone). Call it once, inside the ``with`` block; after an interruption, call it from the
        ``except`` clause to keep what was written so far. If it is itself interrupted, ``out`` is
        the old folder or the new one (see :attr:`committed`), and the exception propagates.
        """
        if self._tmp is None or self._fd is None:
            raise RuntimeError("Output.commit() is called inside the with block")
        if self.committed:
            raise RuntimeError("Output.commit() is called once")
        tmp = self._tmp
        _fsync_tree(tmp)
        try:
            if os.path.lexists(self.path):
                try:
                    _exchange(tmp, self.path)
                except OSError as e:
                    if e.errno not in _NO_EXCHANGE:
                        raise
                    self._two_renames()
            else:
                try:
                    os.rename(tmp, self.path)
                except OSError as e:
                    if e.errno in (errno.ENOTEMPTY, errno.EEXIST):
                        raise _fail(
                            self.out, "appeared while the command ran; the results were not written"
                        ) from None
                    raise
        except BaseException:
            self.committed = self._is_new()
            self._restore_old()
            raise
        self.committed = True
        _fsync_dir(self.path.parent)
        # What is at the temporary name now is the old folder (or nothing): remove it.
        self._remove(tmp)
        if self._old is not None:
            self._remove(self._old)
            self._old = None
        return self.path

    def _two_renames(self) -> None:
        """The fallback: ``out`` aside, the temporary folder in, (the caller removes the old)."""
        old = self.path.with_name(f".{self.path.name}.old-{os.getpid()}-{secrets.token_hex(4)}")
        self._old = old
        _rename(self.path, old)
        # -- the window: out does not exist here --
        _rename(self.tmp, self.path)

    def _is_new(self) -> bool:
        try:
            st = os.stat(self.path)
        except OSError:
            return False
        return (st.st_dev, st.st_ino) == self._tmp_ino

    def _restore_old(self) -> None:
        """After an interrupted fallback: put the old folder back if ``out`` is missing."""
        old = self._old
        if old is None or not os.path.lexists(old):
            return
        if not os.path.lexists(self.path):
            os.rename(old, self.path)
            self._old = None

    # -- leaving -----------------------------------------------------------------------------

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._close()

    def _close(self) -> None:
        """Remove the temporary folder (and an old one), release and remove the lock."""
        try:
            try:
                self._restore_old()
            finally:
                for p in (self._tmp, self._old):
                    if p is not None:
                        self._remove(p)
                self._tmp = None
                self._old = None
        finally:
            self._release()

    def _release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            # Remove the file while still holding its flock, so nobody can take it in between
            # and then lose it; a process that opened it meanwhile sees it is gone and retries.
            with contextlib.suppress(FileNotFoundError):
                if os.path.samestat(os.fstat(fd), os.stat(self.lock, follow_symlinks=False)):
                    os.unlink(self.lock)
        finally:
            os.close(fd)

    @staticmethod
    def _remove(path: Path) -> None:
        if not os.path.lexists(path):
            return
        shutil.rmtree(path, ignore_errors=True)
        if os.path.lexists(path):
            log.warning("could not remove %s entirely; remove it by hand", path)


def _read_holder(fd: int) -> dict[str, Any]:
    """The JSON a lock file records, or {} if it is empty or not what asf writes."""
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode("utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}
