"""A run directory's manifest: which of its entries rrtpi_mj wrote, so that only those are ever replaced.

``DIR/manifest.json`` maps each entry (a file, or the ``checkpoint`` folder) that the package
wrote into the directory to the command that wrote it::

    {"format": 1, "entries": {"checkpoint": "run", "metrics.json": "run", ..., "video.mp4": "render"}}

``rrtpi-mj run --force`` and ``--resume``, and ``write_run``, remove or replace only the
entries listed there (and the manifest itself): a ``notes.txt`` or a video the user put into
a run directory is never touched. Every writer records what it actually wrote (``record``),
so a new kind of output file needs no change here.

A run directory written before the manifest existed (rrtpi_mj 0.1.0 without it) is read as
listing the entries that version wrote (``LEGACY_ENTRIES``, those present).

Also here: ``atomic_write`` (temporary file, fsync, rename), used for every file of a run.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from rrtpi_mj.errors import RunDirectoryError

__all__ = [
    "LEGACY_ENTRIES",
    "MANIFEST",
    "atomic_write",
    "current_umask",
    "is_run_directory",
    "read_manifest",
    "record",
    "remove_entries",
    "remove_entry",
    "unrecorded",
]

MANIFEST = "manifest.json"
FORMAT = 1
#: what ``rrtpi-mj run`` wrote into a run directory before it kept a manifest
LEGACY_ENTRIES = (
    "metrics.json",
    "best_path.csv",
    "tree.npz",
    "tree.png",
    "value.png",
    "best_path.png",
    "workspace.png",
    "checkpoint",
)


def current_umask() -> int:
    """The process's umask (os.umask can only be read by setting it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: Path, write: Callable[[Any], None], mode: str = "wb") -> None:
    """Write ``path`` through ``write(file)`` into a temporary file beside it, fsync, rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp makes the file private; give it the usual mode
        with os.fdopen(fd, mode) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    try:  # make the rename itself durable
        dir_fd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dir_fd)
    except OSError:
        pass
    finally:
        os.close(dir_fd)


def _plain_name(name: Any) -> bool:
    """Whether ``name`` names an entry directly inside a directory (no path, no '..')."""
    return isinstance(name, str) and name not in ("", ".", "..") and "/" not in name and "\\" not in name


def read_manifest(run_dir: str | Path) -> dict[str, str]:
    """The entries the package wrote into ``run_dir`` (name -> the command that wrote it).

    Empty for a directory without a manifest that is no legacy run directory.

    Raises:
        RunDirectoryError: the manifest is corrupt (not JSON, or names outside the directory).
    """
    directory = Path(run_dir)
    path = directory / MANIFEST
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        legacy = (directory / "metrics.json").is_file() or (directory / "checkpoint" / "run.json").is_file()
        return {name: "run" for name in LEGACY_ENTRIES if legacy and (directory / name).exists()}
    except (json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
        raise RunDirectoryError(f"{path} is not valid JSON ({exc}); the file is corrupt") from None
    entries = data.get("entries") if isinstance(data, dict) else None
    if not isinstance(entries, dict) or not all(_plain_name(k) and isinstance(v, str) for k, v in entries.items()):
        raise RunDirectoryError(
            f"{path} is corrupt: it must map names of entries directly inside {directory} to the command that "
            "wrote them; delete the files by hand"
        )
    return {k: v for k, v in entries.items() if k != MANIFEST}


def _write_manifest(directory: Path, entries: dict[str, str]) -> None:
    text = json.dumps({"format": FORMAT, "entries": dict(sorted(entries.items()))}, indent=1) + "\n"
    atomic_write(directory / MANIFEST, lambda fh: fh.write(text), "w")


def record(run_dir: str | Path, names: Iterable[str], by: str, *, replace: bool = False) -> dict[str, str]:
    """Add ``names`` (entries directly inside ``run_dir``, written by the command ``by``) to the
    manifest; with ``replace``, they become the whole manifest. Returns the new manifest."""
    directory = Path(run_dir)
    names = list(names)
    bad = [n for n in names if not _plain_name(n)]
    if bad:
        raise ValueError(f"manifest entries must be plain names inside the directory, got {bad}")
    entries = {} if replace else read_manifest(directory)
    entries.update(dict.fromkeys(names, by))
    _write_manifest(directory, entries)
    return entries


def is_run_directory(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` holds a run (a manifest, or a legacy run's metrics.json or checkpoint)."""
    directory = Path(run_dir)
    return (directory / MANIFEST).is_file() or bool(read_manifest(directory))


def unrecorded(run_dir: str | Path) -> list[str]:
    """The entries of ``run_dir`` that the package did not write (the user's), sorted."""
    directory = Path(run_dir)
    listed = set(read_manifest(directory)) | {MANIFEST}
    return sorted(p.name for p in directory.iterdir() if p.name not in listed) if directory.is_dir() else []


def remove_entry(path: Path) -> None:
    """Delete a file or a folder (a link: the link only)."""
    if path.is_symlink() or not path.is_dir():
        path.unlink(missing_ok=True)
    else:
        shutil.rmtree(path)


def remove_entries(run_dir: str | Path, *, into: Path | None = None) -> dict[str, str]:
    """Remove every entry the manifest lists, and the manifest: what a run wrote, nothing else.

    Args:
        run_dir: the run directory.
        into: move the entries into this directory (created) instead of deleting them, so
            that they can be put back (``record`` the names there to keep their writers).

    Returns:
        The manifest that was removed.
    """
    directory = Path(run_dir)
    entries = read_manifest(directory)
    if into is not None:
        into.mkdir(parents=True, exist_ok=True)
    for name in [*entries, MANIFEST]:
        path = directory / name
        if not (path.exists() or path.is_symlink()):
            continue
        if into is not None:
            os.replace(path, into / name)
        else:
            remove_entry(path)
    return entries
