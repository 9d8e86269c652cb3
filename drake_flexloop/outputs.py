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

A bottom layer beside :mod:`drake_flexloop.resources` and
:mod:`drake_flexloop.parallel`: it imports nothing of the package, so the
studies and the command line share it.
"""

from __future__ import annotations

import contextlib
import ctypes
import datetime
import errno
import functools
import json
import os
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
    "PROVENANCE_FILE",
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
        p = folder / entry
        if p.is_symlink() or not p.is_file() or not owns(entry):
            foreign.append(entry + ("/" if p.is_dir() and not p.is_symlink() else ""))
    return foreign


def check_out_folder(path: Path, command: str, *, owns: Callable[[str], bool] | None = None,
                     flag: str = "--out") -> None:
    """Check, before anything runs, that ``path`` can become an output folder; :class:`OutPathError` if not.

    Refused: an existing file at ``path``, a path under a file, a place
    where nothing can be written. With ``owns`` (a folder that
    :class:`OutputSet` replaces as a whole) also a folder holding entries
    that ``owns`` does not accept (files ``command`` does not write), and
    the working folder or one holding it. ``flag`` names the path in the
    messages.
    """
    p = Path(path)
    shown = display_path(p)
    if p.exists() and not p.is_dir():
        raise OutPathError(f"{flag} {shown} is a file; valid: a folder (an existing one or one to be created)")
    anchor = _nearest_existing(p)
    if not anchor.is_dir():
        raise OutPathError(f"{flag} {shown} is under {display_path(anchor)}, which is a file, not a folder; "
                           "valid: a folder path")
    if owns is None:
        _probe_writable(anchor, flag, shown)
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
    _probe_writable(_nearest_existing(p.parent), flag, shown)


def check_out_file(path: Path, *, suffixes: Sequence[str] = (".html",), flag: str = "--out") -> None:
    """Check, before anything runs, that the file ``path`` (ending in one of ``suffixes``) can be written;
    :class:`OutPathError` if not."""
    p = Path(path)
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


# ---------------------------------------------------------------------------
# Written as a whole or not at all
# ---------------------------------------------------------------------------


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT back while files are renamed into place (delivered, as KeyboardInterrupt, after)."""
    can = hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()
    if can:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        if can:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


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
    ``.<name>.tmp-<pid>-...``; missing parents of ``target`` are made at the commit only.
    """

    def __init__(self, target: Path):
        self.target = Path(target)
        self._abs = Path(os.path.abspath(target))
        self.tmp: Path | None = None

    def __enter__(self) -> OutputSet:
        where = _nearest_existing(self._abs.parent)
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
