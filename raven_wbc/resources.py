"""Locate the shipped robot descriptions, controller definitions and scenarios.

The files live at the repository's top level (``urdf/``, ``controllers/``, ``sim/``,
``sweeps/``); a wheel
installs them as the package data ``raven_wbc.data.<kind>`` (pyproject's package-dir
mapping), so they are found from a clone, an editable install and a wheel alike.
"""

from __future__ import annotations

from pathlib import Path

from raven_wbc.exceptions import UnknownNameError

KINDS = {"urdf": ".urdf", "controllers": ".toml", "sim": ".toml", "sweeps": ".toml"}


def _folder(kind: str) -> Path:
    """The folder of ``kind``.

    In a checkout (or an editable install) the repository's top-level folder, else the
    installed package data.
    """
    if kind not in KINDS:
        raise UnknownNameError("resource kind", kind, KINDS)
    package = Path(__file__).resolve().parent
    checkout = package.parent / kind
    if checkout.is_dir() and (checkout.parent / "pyproject.toml").is_file():
        return checkout
    return package / "data" / kind  # where a wheel installs them


def shipped_names(kind: str) -> list[str]:
    """Names (without extension) of the shipped files of ``kind``."""
    ext = KINDS[kind] if kind in KINDS else ""
    return sorted(p.stem for p in _folder(kind).glob(f"*{ext}"))


def shipped_file(kind: str, name: str) -> Path:
    """Path of a shipped file, by name with or without its extension.

    Raises:
        UnknownNameError: no such file; the message lists the shipped ones.
    """
    folder = _folder(kind)
    ext = KINDS[kind]
    path = folder / (name if name.endswith(ext) else name + ext)
    if not path.is_file():
        raise UnknownNameError(
            kind.rstrip("s") if kind != "sim" else "scenario", name, shipped_names(kind)
        )
    return path


def resolve(kind: str, name_or_path: str | Path) -> Path:
    """A user's argument: an existing file path, or the name of a shipped file."""
    path = Path(name_or_path)
    if path.suffix and path.is_file():
        return path
    if path.suffix and (path.parent != Path(".") or path.exists()):
        what = kind.rstrip("s") if kind != "sim" else "scenario"
        names = sorted(shipped_names(kind))
        reason = "is not a file" if path.exists() else "does not exist"
        raise UnknownNameError(
            what,
            str(path),
            names,
            message=f"{what} file {str(path)!r} {reason}; give an existing file or the name "
            f"of a shipped {what}: {', '.join(names)}",
        )
    return shipped_file(kind, str(name_or_path))
