"""Atomic output: a failed or interrupted run never leaves a half-written file."""

from __future__ import annotations

import fcntl
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from raven_wbc.exceptions import OutputError


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The rename is atomic on POSIX, so readers see either the old file or the complete new
    one. On any exception the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    os.chmod(tmp, 0o644)  # mkstemp creates 0600; results are meant to be shared
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _write_with(path: str | Path, mode: str, writer: Callable[[IO[Any]], object]) -> Path:
    with atomic_path(path) as tmp, open(tmp, mode) as stream:
        writer(stream)
        stream.flush()
        os.fsync(stream.fileno())
    return Path(path)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    return _write_with(path, "w", lambda s: s.write(text))


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically."""
    return write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def json_ready(value: Any) -> Any:
    """``value`` with every non-finite float (NaN, inf) replaced by None, recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    return value


LOCK_SUFFIX = ".lock"
RUN_MARKER = ".raven-wbc-run"
"""File every output set holds: a folder without it is never replaced (it may hold anything)."""
RUN_FILES = frozenset(
    {
        "summary.json",
        "log.npz",
        "takeoff.png",
        "poses.html",
        "animation.html",
        "compare.json",
        "compare.png",
    }
)
"""The files a run writes: a folder holding only these is a run of an earlier version."""


def is_run_folder(path: Path) -> bool:
    """True for a folder a run wrote (its marker, or nothing but run files)."""
    return (path / RUN_MARKER).exists() or all(p.name in RUN_FILES for p in path.iterdir())


def check_output_folder(path: str | Path) -> Path:
    """Validate an output folder before any work: ``path`` is a folder or can become one.

    Returns:
        The absolute path.

    Raises:
        OutputError: ``path`` names a file (or a device such as /dev/null), a path under a
            file, the file system's root, a folder whose nearest existing ancestor is not
            writable, or an existing non-empty folder that is not a raven-wbc run (replacing
            it would delete what it holds).
    """
    path = Path(path).absolute()
    if not path.name:
        raise OutputError(str(path), "is the root of the file system; give a folder under it")
    if path.exists() and not path.is_dir():
        raise OutputError(str(path), "exists and is not a folder (give a folder path)")
    if path.is_dir() and not is_run_folder(path):
        raise OutputError(
            str(path),
            "exists and holds files that are not a raven-wbc run; a run replaces its whole "
            "output folder, so give a new or empty folder (or one a previous run wrote)",
        )
    ancestor = path if path.exists() else path.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(str(path), f"{ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(str(path), f"{ancestor} is not writable")
    return path


class OutputLock:
    """An exclusive lock on an output folder: ``flock`` on a ``<folder>.lock`` file beside it.

    The kernel releases the lock when its process ends, so a crashed run leaves no stale lock;
    the file holds the owner's process id for the message. Not re-entrant: a function that
    writes outputs takes ``lock=False`` when its caller already holds the lock (the CLI
    takes it before the simulation). Use as a context manager; :meth:`acquire` raises
    :class:`OutputError` when another process holds the folder.
    """

    def __init__(self, path: str | Path, *, check: bool = True) -> None:
        self.path = Path(path).absolute()
        self.check = check  # False: the caller checks the folder itself (a sweep's)
        self.lock_path = self.path.with_name(self.path.name + LOCK_SUFFIX)
        self._fd: int | None = None

    def acquire(self) -> OutputLock:
        """Take the lock or raise :class:`OutputError`."""
        if self.check:
            check_output_folder(self.path)
        self.lock_path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.lock_path, os.O_CREAT | os.O_RDWR, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                owner = os.read(fd, 32).decode(errors="replace").strip() or "?"
                os.close(fd)
                raise OutputError(
                    str(self.path),
                    f"another run (process {owner}) is writing it; wait for it to finish "
                    f"or choose another folder (lock file {self.lock_path})",
                ) from None
            try:  # the file we locked must still be the one at the path (a releaser unlinks)
                same = os.stat(self.lock_path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        """Remove the lock file and release the lock (if this object holds it)."""
        if self._fd is not None:
            self.lock_path.unlink(missing_ok=True)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


@contextmanager
def output_folder(path: str | Path) -> Iterator[Path]:
    """Yield a fresh temporary folder beside ``path``; on success it replaces ``path``.

    The outputs of one run are written into the temporary folder, which is marked as a run
    (:data:`RUN_MARKER`) and renamed onto ``path`` at the end (the previous run, if any, is
    moved aside first and removed after): ``path`` always holds one complete run, the old one
    or the new one, never a mix. A folder that is not a previous run is refused
    (:func:`check_output_folder`), never replaced. On any exception, Ctrl-C included, the
    temporary folder is removed and ``path`` is untouched. The caller holds the
    :class:`OutputLock` of ``path`` (concurrent writers are refused).
    """
    path = check_output_folder(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent))
    os.chmod(tmp, 0o755)
    old: Path | None = None
    try:
        yield tmp
        (tmp / RUN_MARKER).write_text("written by raven-wbc; this folder is one run's outputs\n")
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
            os.rmdir(old)
            os.replace(path, old)
        os.replace(tmp, path)
    finally:
        if old is not None:  # first of all, never leave the previous run hidden
            if path.exists():
                shutil.rmtree(old, ignore_errors=True)
            else:  # interrupted between the two renames: put the previous run back
                os.replace(old, path)
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
