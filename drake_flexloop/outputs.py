"""Output folders written as one set, and where a set of results came from.

A command's results go to a folder (``--out``) that holds either its
previous complete set or the new one, never a mix: :func:`check_out_folder`
and :func:`check_out_file` refuse, before anything runs, a path that could
not become the output; :class:`OutputSet` writes a folder of its own into a
temporary folder beside it and swaps it into place at the end;
:class:`FileBatch` writes files into a shared folder (``docs/``), each beside
its target and renamed over it at the end. Leaving either without its
``commit`` (an error, Ctrl-C) removes what it wrote; :func:`writing` turns a
write that fails after the computation into one :class:`OutWriteError`.

:func:`provenance` is the record of where a set came from (the command
line, the scenario and its seed, the package version and, from a git
checkout, the commit); :func:`json_ready` makes results (numpy scalars and
arrays, non-finite floats) writable as JSON.

Ownership. A command holds an exclusive lock on the folder it writes
(:func:`lock_out_folder`, taken by :func:`check_out_folder` and
:func:`check_out_file`; ``fcntl.flock`` on :data:`LOCK_FILE` inside it,
holding the pid, the command and the start time): a second writer is
refused with :class:`OutLockedError` naming the holder. The lock file is
removed when the lock is released (:func:`release_out_locks`), folders made
only to hold it too. Temporary files and folders carry the writer's pid in
their names (``.<name>.tmp-<pid>-...``); those of a process that is gone
(killed with SIGKILL) are removed by the next writer of the same target
(:func:`remove_stale_temporaries`). A symlinked ``--out`` is written through:
its target receives the set, the link stays.

A bottom layer beside :mod:`drake_flexloop.resources` and
:mod:`drake_flexloop.parallel`: it imports nothing of the package, so the
studies and the command line share it.
"""

from __future__ import annotations

import contextlib
import ctypes
import datetime
import errno
import fcntl
import functools
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_flexloop import __version__

__all__ = [
    "OutputError",
    "OutPathError",
    "OutWriteError",
    "OutLockedError",
    "PROVENANCE_FILE",
    "LOCK_FILE",
    "MAX_NAME_BYTES",
    "lock_out_folder",
    "release_out_lock",
    "release_out_locks",
    "out_locked",
    "holds_lock",
    "remove_stale_temporaries",
    "display_path",
    "check_out_folder",
    "check_out_file",
    "OutputSet",
    "FileBatch",
    "writing",
    "signals_deferred",
    "git_state",
    "provenance",
    "write_provenance",
    "json_ready",
]

#: The provenance file of a set that has no other file to carry its record (``modes``, ``passivity``).
PROVENANCE_FILE = "provenance.json"


class OutputError(Exception):
    """An output that cannot be written; the message is one line naming the path."""


class OutPathError(OutputError):
    """An output path refused before anything runs (bad input: a file where a folder is wanted, a folder
    holding other files, a place where nothing can be written)."""


class OutWriteError(OutputError):
    """A write that failed after the computation (disk full, a folder removed meanwhile); the output keeps its
    previous files."""


class OutLockedError(OutPathError):
    """An output folder another running command writes (its lock is held); bad input, exit 2."""


#: The lock file a command holds (``fcntl.flock``) inside the folder it writes, removed when it ends.
LOCK_FILE = ".drake-flexloop.lock"
#: Longest last name of an output path (bytes): the file system's 255 less the room of the temporary
#: folder's or file's decoration (``.<name>.tmp-<pid>-<random><suffix>``).
MAX_NAME_BYTES = 200
#: Longest name of any other component of an output path (bytes), as the file systems allow.
NAME_MAX_BYTES = 255


def display_path(path: Path) -> str:
    """``path`` relative to the working directory when inside it, else as is."""
    try:
        return os.path.relpath(path) if Path(path).resolve().is_relative_to(Path.cwd()) else str(path)
    except (ValueError, OSError, RuntimeError):  # another drive on Windows; a vanished working directory; a link loop
        return str(path)


# ---------------------------------------------------------------------------
# Checked before anything runs
# ---------------------------------------------------------------------------


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _as_created(path: Path, *, folder: bool) -> None:
    """Give a path made by ``tempfile`` (mode 0700 or 0600) the mode a plain mkdir or open would have."""
    os.chmod(path, (0o777 if folder else 0o666) & ~_umask())


def _nearest_existing(path: Path) -> Path:
    """``path`` if it exists (as anything), else its nearest existing ancestor (absolute)."""
    p = Path(os.path.abspath(path))
    while not (p.exists() or p.is_symlink()) and p != p.parent:
        p = p.parent
    return p


def _probe_writable(folder: Path, flag: str, shown: str) -> None:
    """OutPathError unless a folder can be made (and removed) in ``folder``: the real test, also for root."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".drake-flexloop-probe-", dir=folder))
    except OSError as err:
        raise OutPathError(f"{flag} {shown}: cannot write in {display_path(folder)} ({err.strerror or err}); "
                           "valid: a place you can write in") from None


def _replaceable_entries(folder: Path, owns: Callable[[str], bool]) -> list[str]:
    """Entries of ``folder`` that are not plain files named as ``owns`` accepts."""
    foreign = []
    for entry in sorted(os.listdir(folder)):
        if entry == LOCK_FILE:
            continue
        p = folder / entry
        if p.is_symlink() or not p.is_file() or not owns(entry):
            foreign.append(entry + ("/" if p.is_dir() and not p.is_symlink() else ""))
    return foreign


def _cut(text: str, n: int = 60) -> str:
    """``text`` cut to ``n`` characters for a message (its start, an ellipsis and its length)."""
    return text if len(text) <= n else f"{text[:n]}... ({len(text)} characters)"


def _check_names(p: Path, flag: str) -> None:
    """OutPathError for a component of ``p`` longer than the file system allows (the last one with the room of
    the temporary names beside it)."""
    parts = Path(os.path.abspath(p)).parts
    for i, part in enumerate(parts):
        n, limit = len(os.fsencode(part)), (MAX_NAME_BYTES if i == len(parts) - 1 else NAME_MAX_BYTES)
        if n > limit:
            raise OutPathError(f"{flag} {_cut(str(p))}: the name {_cut(part, 30)!r} has {n} bytes; valid: names of "
                               f"at most {limit} bytes")


def check_out_folder(path: Path, command: str, *, owns: Callable[[str], bool] | None = None,
                     flag: str = "--out", lock: bool = True) -> None:
    """Check, before anything runs, that ``path`` can become an output folder; :class:`OutPathError` if not.

    Refused: an existing file at ``path``, a path under a file, a place
    where nothing can be written. With ``owns`` (a folder that
    :class:`OutputSet` replaces as a whole) also a folder holding entries
    that ``owns`` does not accept (files ``command`` does not write), and
    the working folder or one holding it. ``flag`` names the path in the
    messages. A path with a name longer than the file system allows is
    refused too. With ``lock`` (the default) the folder's lock is then taken
    for the rest of the process (:func:`lock_out_folder`; released by
    :func:`release_out_locks`): a folder another command writes is refused
    with :class:`OutLockedError`.
    """
    p = Path(path)
    _check_names(p, flag)
    shown = display_path(p)
    if p.exists() and not p.is_dir():
        raise OutPathError(f"{flag} {shown} is a file; valid: a folder (an existing one or one to be created)")
    anchor = _nearest_existing(p)
    if not anchor.is_dir():
        raise OutPathError(f"{flag} {shown} is under {display_path(anchor)}, which is a file, not a folder; "
                           "valid: a folder path")
    if owns is None:
        _probe_writable(anchor, flag, shown)
        if lock:
            lock_out_folder(p, command, flag=flag)
        return
    if p.is_dir():
        real, cwd = p.resolve(), Path.cwd().resolve()
        if real == cwd or real in cwd.parents:
            raise OutPathError(f"{flag} {shown} is the working folder or holds it, and {command} replaces its "
                               "--out folder as a whole; valid: a folder of its own, e.g. build/<name>")
        try:
            foreign = _replaceable_entries(p, owns)
        except OSError as err:
            raise OutPathError(f"{flag} {shown}: cannot list the folder ({err.strerror or err})") from None
        if foreign:
            listed = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
            raise OutPathError(f"{flag} {shown} holds files that {command} does not write ({listed}), and the new "
                               f"set replaces the folder as a whole; valid: a new or empty folder, or one holding an "
                               f"earlier {command} set")
        _probe_writable(p, flag, shown)  # an immutable folder is found now, not when the set is swapped in
    _probe_writable(_nearest_existing(Path(os.path.realpath(p)).parent), flag, shown)
    if lock:
        lock_out_folder(p, command, flag=flag)


def check_out_file(path: Path, *, suffixes: Sequence[str] = (".html",), flag: str = "--out",
                   command: str = "", lock: bool = True) -> None:
    """Check, before anything runs, that the file ``path`` (ending in one of ``suffixes``) can be written;
    :class:`OutPathError` if not. With ``lock`` the lock of its folder is then taken, as by
    :func:`check_out_folder`."""
    p = Path(path)
    _check_names(p, flag)
    shown = display_path(p)
    if p.is_dir():
        raise OutPathError(f"{flag} {shown} is a folder; valid: a file path ending in {' or '.join(suffixes)}")
    if p.suffix.lower() not in suffixes:
        raise OutPathError(f"{flag} {shown} does not end in {' or '.join(suffixes)}; valid: a file path such as "
                           f"build/run/animation{suffixes[0]}")
    anchor = _nearest_existing(p.parent)
    if not anchor.is_dir():
        raise OutPathError(f"{flag} {shown} is under {display_path(anchor)}, which is a file, not a folder; "
                           "valid: a file path in a folder")
    _probe_writable(anchor, flag, shown)
    if lock:
        lock_out_folder(p.parent, command or "a command", flag=flag)


# ---------------------------------------------------------------------------
# One writer per folder
# ---------------------------------------------------------------------------


class _Held:
    """A lock this process holds: the lock file's descriptor, the folders made to hold it, the count of takers."""

    def __init__(self, folder: Path, fd: int, made: list[Path]):
        self.folder, self.fd, self.made, self.count = folder, fd, made, 1


#: The locks this process holds, by the real path of their folder.
_HELD: dict[str, _Held] = {}


def _holder_text(fd: int) -> str:
    """What the lock file of another process says of it (its pid, command and start time), on one line."""
    try:
        text = os.pread(fd, 512, 0).decode("utf-8", "replace")
    except OSError:
        text = ""
    return _cut(" ".join(text.split()), 200) or "a process that has not yet said who it is"


def _make_folders(real: Path) -> list[Path]:
    """Make ``real`` and its missing parents; the folders made, deepest last."""
    missing = []
    p = real
    while not (p.exists() or p.is_symlink()) and p != p.parent:
        missing.append(p)
        p = p.parent
    made = []
    for folder in reversed(missing):
        os.mkdir(folder)
        made.append(folder)
    return made


def _remove_made(made: list[Path]) -> None:
    for folder in reversed(made):
        try:
            os.rmdir(folder)
        except OSError:  # not empty (something else was written there): it stays, and so do its parents
            return


def lock_out_folder(folder: Path, command: str, *, flag: str = "--out") -> None:
    """Take the exclusive lock of the output folder ``folder`` for this process (again, if it holds it already).

    The lock is ``fcntl.flock`` on :data:`LOCK_FILE` inside the folder (a
    symlink is followed; the folder and its missing parents are made, and
    removed again at the release if they hold nothing else); the file says
    who holds it (the pid, ``command``, the start time). Non-blocking: a
    folder another process holds is refused at once with
    :class:`OutLockedError` naming that process; a folder where the lock
    file cannot be made with :class:`OutPathError`. Released by
    :func:`release_out_lock` or :func:`release_out_locks`.
    """
    real = Path(os.path.realpath(folder))
    key = str(real)
    if key in _HELD:
        _HELD[key].count += 1
        return
    shown = display_path(Path(folder))
    try:
        made = _make_folders(real)
    except OSError as err:
        raise OutPathError(f"{flag} {shown}: cannot make the folder ({err.strerror or err}); "
                           "valid: a place you can write in") from None
    lock_path = real / LOCK_FILE
    try:
        for _ in range(10):  # the holder may remove the file between our open and our lock: open it again
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _holder_text(fd)
                os.close(fd)
                raise OutLockedError(f"{flag} {shown} is being written by another run ({holder}); valid: wait for "
                                     "it to end, or another folder") from None
            try:
                same = os.stat(lock_path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        else:
            raise OutLockedError(f"{flag} {shown}: its lock file {LOCK_FILE} keeps being replaced; valid: a folder "
                                 "no other program writes")
        started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}, {command}, started {started}\n".encode(), 0)
    except OutPathError:
        _remove_made(made)
        raise
    except OSError as err:
        _remove_made(made)
        raise OutPathError(f"{flag} {shown}: cannot write its lock file {LOCK_FILE} ({err.strerror or err}); "
                           "valid: a place you can write in") from None
    _HELD[key] = _Held(real, fd, made)


def holds_lock(folder: Path) -> bool:
    """Whether this process holds the lock of ``folder``."""
    return str(Path(os.path.realpath(folder))) in _HELD


def _release(key: str) -> None:
    held = _HELD.pop(key)
    lock_path = held.folder / LOCK_FILE
    with contextlib.suppress(OSError):
        if os.stat(lock_path).st_ino == os.fstat(held.fd).st_ino:
            os.unlink(lock_path)  # while still locked: a waiting opener sees the file gone and opens it again
    os.close(held.fd)
    _remove_made(held.made)


def release_out_lock(folder: Path) -> None:
    """Give back one take of the lock of ``folder`` (:func:`lock_out_folder`); the last removes the lock file."""
    key = str(Path(os.path.realpath(folder)))
    if key in _HELD:
        _HELD[key].count -= 1
        if _HELD[key].count <= 0:
            _release(key)


def release_out_locks() -> None:
    """Release every lock this process holds (a command's end)."""
    for key in list(_HELD):
        _release(key)


@contextlib.contextmanager
def out_locked(folder: Path, command: str, *, flag: str = "--out") -> Iterator[None]:
    """The lock of ``folder`` for the block (:func:`lock_out_folder`, :func:`release_out_lock`)."""
    lock_out_folder(folder, command, flag=flag)
    try:
        yield
    finally:
        release_out_lock(folder)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale_temporaries(folder: Path, name: str | None, *, lock_of: Path | None = None) -> list[Path]:
    """Remove the temporary files and folders of the target ``name`` (None: of any target) that a process now
    gone left in ``folder`` (named ``.<name>.tmp-<pid>...`` or ``.<name>.old-<pid>...``, as this module and
    the sweeps name them): those whose pid is not alive, and, while this process holds the lock of
    ``lock_of`` (no other writer can be at work), those of any other pid. The paths removed."""
    target = r"[^/]+?" if name is None else re.escape(name)
    pattern = re.compile(rf"^\.{target}\.(?:tmp|old)-(\d+)(?:-|$)")
    ours = lock_of is not None and holds_lock(lock_of)
    removed = []
    try:
        entries = os.listdir(folder)
    except OSError:
        return removed
    for entry in entries:
        m = pattern.match(entry)
        if not m:
            continue
        pid = int(m.group(1))
        if pid == os.getpid() or (_pid_alive(pid) and not ours):
            continue
        p = Path(folder) / entry
        try:
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
        except OSError:
            continue
        removed.append(p)
    return removed


# ---------------------------------------------------------------------------
# Written as a whole or not at all
# ---------------------------------------------------------------------------


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back while files are renamed into place (delivered after, as the handlers
    installed say: KeyboardInterrupt for SIGINT)."""
    can = hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()
    deferred = {signal.SIGINT, signal.SIGTERM}
    if can:
        signal.pthread_sigmask(signal.SIG_BLOCK, deferred)
    try:
        yield
    finally:
        if can:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, deferred)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(b))


class OutputSet:
    """A folder written as one set: files go to :meth:`path` (a temporary folder beside ``target``),
    and :meth:`commit` swaps it into place, replacing the previous set.

    Use as a context manager: leaving it without :meth:`commit` (an error, Ctrl-C) removes the
    temporary folder, and ``target`` keeps its previous contents. The temporary folder is made
    in the nearest existing ancestor of ``target`` (the same file system), named
    ``.<name>.tmp-<pid>-...``; missing parents of ``target`` are made at the commit only. A
    ``target`` that is a symlink keeps it: the set replaces the folder it points to. Temporary
    folders of earlier runs that were killed are removed on entering (:func:`remove_stale_temporaries`);
    the lock file of ``target``, when this process holds its lock, goes over into the new set.
    """

    def __init__(self, target: Path):
        self.target = Path(target)
        self._abs = Path(os.path.realpath(target) if Path(target).is_symlink() else os.path.abspath(target))
        self.tmp: Path | None = None

    def __enter__(self) -> OutputSet:
        where = _nearest_existing(self._abs.parent)
        remove_stale_temporaries(where, self._abs.name, lock_of=self._abs)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self._abs.name}.tmp-{os.getpid()}-", dir=where))
        _as_created(self.tmp, folder=True)
        return self

    def path(self, name: str) -> Path:
        """Where to write the set's file ``name`` now."""
        return self.tmp / name

    def final(self, name: str) -> Path:
        """Where the file ``name`` will be after :meth:`commit` (as the user gave ``target``)."""
        return self.target / name

    def commit(self) -> None:
        """Move the set into place: the previous set (if any) is replaced in one step and removed."""
        with signals_deferred():
            parent = self._abs.parent
            parent.mkdir(parents=True, exist_ok=True)
            if self.tmp.parent != parent:
                moved = parent / self.tmp.name
                os.rename(self.tmp, moved)
                self.tmp = moved
            old = None
            if holds_lock(self._abs):  # the same lock file in the new set: the lock holds across the swap
                with contextlib.suppress(OSError):
                    os.link(self._abs / LOCK_FILE, self.tmp / LOCK_FILE)
            if self._abs.exists() or self._abs.is_symlink():
                if _exchange(self.tmp, self._abs):
                    old = self.tmp
                else:
                    old = Path(tempfile.mkdtemp(prefix=f".{self._abs.name}.old-{os.getpid()}-", dir=parent))
                    os.rmdir(old)
                    os.rename(self._abs, old)
                    os.rename(self.tmp, self._abs)
            else:
                os.rename(self.tmp, self._abs)
            self.tmp = None
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)

    def __exit__(self, *exc) -> bool:
        if self.tmp is not None:
            with signals_deferred():  # a second Ctrl-C must not leave half a temporary folder
                shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
        return False


class FileBatch:
    """Files for a shared folder, each written beside its target and renamed over it at :meth:`commit`.

    The same interface as :class:`OutputSet` (:meth:`path`, :meth:`final`,
    :meth:`commit`, a context manager that removes what was not committed),
    for folders that hold other files too (``docs/``): only the batch's own
    files are replaced. ``folder`` is made at the commit if missing.
    """

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self._staged: dict[str, Path] = {}

    def __enter__(self) -> FileBatch:
        self._where = _nearest_existing(self.folder)
        return self

    def path(self, name: str) -> Path:
        """Where to write the file ``name`` now (a hidden file with the same suffix)."""
        suffix = Path(name).suffix
        remove_stale_temporaries(self._where, name, lock_of=self.folder)
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.tmp-{os.getpid()}-", suffix=suffix, dir=self._where)
        os.close(fd)
        self._staged[name] = Path(tmp)
        _as_created(Path(tmp), folder=False)
        return Path(tmp)

    def final(self, name: str) -> Path:
        """Where the file ``name`` will be after :meth:`commit`."""
        return self.folder / name

    def commit(self) -> None:
        """Rename every written file over its target."""
        with signals_deferred():
            self.folder.mkdir(parents=True, exist_ok=True)
            for name, tmp in list(self._staged.items()):
                os.replace(tmp, self.folder / name)
                del self._staged[name]

    def __exit__(self, *exc) -> bool:
        with signals_deferred():
            for tmp in self._staged.values():
                with contextlib.suppress(OSError):
                    tmp.unlink()
        self._staged.clear()
        return False


@contextlib.contextmanager
def writing(out: Path) -> Iterator[None]:
    """A write that fails after the computation (disk full, a folder removed meanwhile): one
    :class:`OutWriteError` naming ``out`` and the file.

    The :class:`OutputSet` or :class:`FileBatch` inside has removed what it
    wrote, so ``out`` keeps its previous files.
    """
    try:
        yield
    except OSError as err:
        where = f" ({display_path(Path(err.filename))})" if getattr(err, "filename", None) else ""
        raise OutWriteError(f"cannot write the results to {display_path(out)}: {err.strerror or err}{where}; "
                            "its previous files are kept") from None


# ---------------------------------------------------------------------------
# Provenance
# ---------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def git_state() -> tuple[str, bool] | None:
    """(commit, modified) of the git checkout the package runs from, or None (not a checkout, no git)."""
    pkg = Path(__file__).resolve().parent

    def git(*argv: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", "-C", str(pkg), *argv], capture_output=True, text=True, timeout=10,
                              stdin=subprocess.DEVNULL)

    try:
        # the package's own files must be tracked: a wheel installed into a venv inside some other
        # checkout is not "running from a checkout"
        if git("ls-files", "--error-unmatch", Path(__file__).name).returncode != 0:
            return None
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return None
        status = git("status", "--porcelain", "--untracked-files=no", "--", ".")
        return head.stdout.strip(), bool(status.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        return None


def provenance(command: str, argv: Sequence[str], overrides: dict[str, Any], *, scenario=None,
               scenario_file: str | None = None) -> dict[str, Any]:
    """Where a set of results came from: the command, its command line, the scenario, the seed, the version,
    the commit, the time.

    ``argv`` is the whole command line (the program first), ``overrides``
    every option given on it with its parsed value; ``scenario`` (a
    :class:`~drake_flexloop.experiments.scenario.Scenario`) adds its name,
    ``scenario_file`` and seed. ``git_commit`` and ``git_modified``
    (uncommitted changes to the package) are present only when the package
    runs from a git checkout; ``created_utc`` is the time of the call.
    """
    record: dict[str, Any] = {
        "command": command,
        "argv": list(argv),
        "overrides": overrides,
    }
    if scenario is not None:
        record.update(scenario=scenario.name, scenario_file=None if scenario_file is None else str(scenario_file),
                      seed=int(scenario.seed))
    record["package_version"] = __version__
    git = git_state()
    if git is not None:
        record["git_commit"], record["git_modified"] = git
    record["created_utc"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    return record


def write_provenance(outset: OutputSet | FileBatch, record: dict[str, Any], files: Sequence[str]) -> str:
    """Write ``record`` with the set's ``files`` (sorted) as :data:`PROVENANCE_FILE` into ``outset``; its name."""
    record = dict(record, files=sorted(files))
    outset.path(PROVENANCE_FILE).write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return PROVENANCE_FILE


def json_ready(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as Python numbers and lists, dict keys as strings and non-finite
    floats as None, ready for ``json.dumps(..., allow_nan=False)``."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
