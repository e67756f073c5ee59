"""Atomic output: a failed or interrupted run never leaves a half-written file."""

from __future__ import annotations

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


def check_output_folder(path: str | Path) -> Path:
    """Validate an output folder before any work: ``path`` is a folder or can become one.

    Raises:
        OutputError: ``path`` names a file (or a device such as /dev/null), a path under a
            file, or a folder whose nearest existing ancestor is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(str(path), "exists and is not a folder (give a folder path)")
    ancestor = path if path.exists() else path.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(str(path), f"{ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(str(path), f"{ancestor} is not writable")
    return path


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


class OutputLock:
    """An exclusive lock on an output folder: a ``<folder>.lock`` file beside it.

    The lock file holds the owner's process id; a lock left by a process that no longer runs
    is taken over, and a lock this process already holds is re-entered (only the outer holder
    releases it). Use as a context manager; :meth:`acquire` raises :class:`OutputError` when
    another live process holds the folder.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.lock_path = self.path.with_name(self.path.name + LOCK_SUFFIX)
        self._held = False

    def acquire(self) -> OutputLock:
        """Take the lock or raise :class:`OutputError`."""
        check_output_folder(self.path)
        self.lock_path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                fd = os.open(self.lock_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    owner = int(self.lock_path.read_text().strip() or "0")
                except (OSError, ValueError):
                    owner = 0
                if owner > 0 and owner != os.getpid() and _pid_alive(owner):
                    raise OutputError(
                        str(self.path),
                        f"another run (process {owner}) is writing it; wait for it to finish "
                        f"or choose another folder (lock file {self.lock_path})",
                    ) from None
                if owner == os.getpid():
                    return self  # held by this process already (e.g. the CLI): re-entrant
                self.lock_path.unlink(missing_ok=True)  # stale: its owner is gone
                continue
            with os.fdopen(fd, "w") as stream:
                stream.write(f"{os.getpid()}\n")
            self._held = True
            return self
        raise OutputError(str(self.path), f"could not take the lock {self.lock_path}")

    def release(self) -> None:
        """Remove the lock file (if this object holds it)."""
        if self._held:
            self.lock_path.unlink(missing_ok=True)
            self._held = False

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


@contextmanager
def output_folder(path: str | Path) -> Iterator[Path]:
    """Yield a fresh temporary folder beside ``path``; on success it replaces ``path``.

    The outputs of one run are written into the temporary folder, which is renamed onto
    ``path`` at the end (the previous folder, if any, is moved aside first and removed after):
    ``path`` always holds one complete run, the old one or the new one, never a mix. On any
    exception, Ctrl-C included, the temporary folder is removed and ``path`` is untouched.
    The caller holds the :class:`OutputLock` of ``path`` (concurrent writers are refused).
    """
    path = check_output_folder(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent))
    os.chmod(tmp, 0o755)
    old: Path | None = None
    try:
        yield tmp
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
            os.rmdir(old)
            os.replace(path, old)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            if path.exists():
                shutil.rmtree(old, ignore_errors=True)
            else:  # interrupted between the two renames: put the previous run back
                os.replace(old, path)
