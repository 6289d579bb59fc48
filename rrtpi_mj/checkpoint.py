"""Checkpoints: a run's finished iterations saved atomically in its output directory, and read back.

``DIR/checkpoint/run.json`` says how the run was started (the command line, the settings);
``DIR/checkpoint/iteration-001.npz``, ``-002``, ... hold each finished iteration: its tree
(states, parents, rewards, terminal codes and, for RRST*, the edges' simulated ends), V at
its nodes, and its IterationRecord and RRSTStats as JSON text. Every file is written to a
temporary name, flushed to disk and renamed into place, so a file is either complete or
absent, whenever the process dies. ``start_checkpoint`` lists the folder in the run
directory's manifest (``rrtpi_mj.manifest``), so that ``--force`` may remove it.

Reading never unpickles or executes anything (``np.load(allow_pickle=False)``, JSON): V is
refitted from each iteration's D by ``RRTPI.restore`` and checked against the saved V at the
nodes, which also catches a changed environment (another scikit-learn) that would make the
resumed run differ from an uninterrupted one.
"""

from __future__ import annotations

import contextlib
import json
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rrtpi_mj.errors import RunDirectoryError
from rrtpi_mj.manifest import MANIFEST, atomic_write, current_umask, record
from rrtpi_mj.rewire import RewireStats
from rrtpi_mj.rrst import RRSTStats, Tree
from rrtpi_mj.rrtpi import RRTPI, IterationRecord, Result
from rrtpi_mj.tree_arrays import tree_array_problems

__all__ = [
    "CHECKPOINT",
    "CheckpointError",
    "SavedIterations",
    "atomic_write",
    "current_umask",
    "read_checkpoint",
    "restore_result",
    "run_lock",
    "save_iteration",
    "start_checkpoint",
]

#: the checkpoint's folder inside a run directory
CHECKPOINT = "checkpoint"
FORMAT = 1
_TREE = ("states", "parents", "rewards", "terminal", "values")


class CheckpointError(RunDirectoryError):
    """A checkpoint that is missing, corrupt, or does not reproduce its run."""


@contextlib.contextmanager
def run_lock(run_dir: str | Path) -> Iterator[None]:
    """Hold ``run_dir``'s lock (an exclusive ``flock`` on ``checkpoint/.lock``) while a process
    writes the run, so a second process cannot resume, replace or write it at the same time.

    Raises:
        CheckpointError: another process holds the lock.
    """
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    folder = Path(run_dir) / CHECKPOINT
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise CheckpointError(
                f"another rrtpi-mj process is running in {run_dir}; wait for it or stop it first"
            ) from None
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _json(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot serialise {type(value).__name__}")


def start_checkpoint(run_dir: str | Path, info: dict[str, Any]) -> Path:
    """Write ``run_dir/checkpoint/run.json`` (``info``: JSON-able, how the run was started) and
    list the checkpoint in the run directory's manifest (``rrtpi_mj.manifest``)."""
    folder = Path(run_dir) / CHECKPOINT
    text = json.dumps({"format": FORMAT, **info}, indent=1, default=_json) + "\n"
    atomic_write(folder / "run.json", lambda fh: fh.write(text), "w")
    record(run_dir, [CHECKPOINT], "run", replace=not (Path(run_dir) / MANIFEST).exists())
    return folder


def _iteration_file(folder: Path, iteration: int) -> Path:
    return folder / f"iteration-{iteration:03d}.npz"


def save_iteration(run_dir: str | Path, result: Result) -> Path:
    """Save the last finished iteration of ``result`` into ``run_dir/checkpoint``."""
    folder = Path(run_dir) / CHECKPOINT
    k = len(result.trees)
    tree, stats = result.trees[-1], result.stats[-1]
    record = {
        "history": result.history[-1].to_dict(),
        "stats": {**stats._asdict(), "rewire": None if stats.rewire is None else stats.rewire._asdict()},
    }
    arrays: dict[str, Any] = {
        "states": tree.states,
        "parents": tree.parents,
        "rewards": tree.rewards,
        "terminal": tree.terminal,
        "values": result.values[-1](tree.states),
        "record": np.array(json.dumps(record, default=_json)),
    }
    if tree.arrivals is not None:
        arrays["arrivals"] = tree.arrivals
    path = _iteration_file(folder, k)
    atomic_write(path, lambda fh: np.savez(fh, **arrays))
    return path


@dataclass(frozen=True)
class SavedIterations:
    """A checkpoint read back.

    Attributes:
        info: run.json (how the run was started).
        trees, history, stats: the finished iterations, in order.
        values: V at each saved tree's nodes, as the run computed it.
    """

    info: dict[str, Any]
    trees: list[Tree]
    history: list[IterationRecord]
    stats: list[RRSTStats]
    values: list[np.ndarray]


def read_checkpoint(run_dir: str | Path) -> SavedIterations:
    """Read ``run_dir/checkpoint``: run.json and the consecutive iteration files from 1.

    Raises:
        CheckpointError: no checkpoint, or a file that is corrupt (the message names it).
    """
    folder = Path(run_dir).expanduser() / CHECKPOINT
    info_file = folder / "run.json"
    try:
        info = json.loads(info_file.read_text())
    except FileNotFoundError:
        raise CheckpointError(
            f"{info_file} is missing: {Path(run_dir)} holds no checkpoint (was it written by `rrtpi-mj run`?)"
        ) from None
    except (json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
        raise CheckpointError(f"{info_file} is not valid JSON ({exc}); the file is corrupt") from None
    if not isinstance(info, dict) or info.get("format") != FORMAT:
        raise CheckpointError(f"{info_file} is not a format-{FORMAT} checkpoint")
    trees, history, stats, values = [], [], [], []
    k = 1
    while (path := _iteration_file(folder, k)).exists():
        try:
            with np.load(path, allow_pickle=False) as npz:
                arrays = {name: np.asarray(npz[name]) for name in (*_TREE, "record")}
                arrivals = np.asarray(npz["arrivals"]) if "arrivals" in npz.files else None
            record = json.loads(str(arrays["record"]))
            tree = Tree(arrays["states"], arrays["parents"], arrays["rewards"], arrays["terminal"], arrivals)
            rewire = record["stats"].pop("rewire")
            stat = RRSTStats(**record["stats"], rewire=None if rewire is None else RewireStats(**rewire))
            hist = IterationRecord(**record["history"])
        except KeyError as exc:
            raise CheckpointError(f"{path} lacks {exc}; the file is corrupt") from None
        except (ValueError, TypeError, OSError, zipfile.BadZipFile, EOFError, json.JSONDecodeError) as exc:
            raise CheckpointError(f"{path} cannot be read ({exc}); the file is corrupt or truncated") from None
        per_node = {"values": arrays["values"]}
        found = tree_array_problems(
            tree.states, tree.parents, tree.rewards, tree.terminal, arrivals=arrivals, extra=per_node
        )
        if not found.ok or hist.iteration != k:
            raise CheckpointError(f"{path} holds arrays of inconsistent shapes or indices; the file is corrupt")
        trees.append(tree)
        history.append(hist)
        stats.append(stat)
        values.append(arrays["values"])
        k += 1
    return SavedIterations(info, trees, history, stats, values)


def restore_result(rrtpi: RRTPI, saved: SavedIterations, iterations: int) -> Result:
    """The Result of the saved iterations, V refitted (``RRTPI.restore``) and checked.

    Raises:
        CheckpointError: the refitted V differs from the saved one at some node.
    """
    result = rrtpi.restore(saved.trees, saved.history, saved.stats, iterations)
    for k, (tree, value, saved_values) in enumerate(zip(result.trees, result.values, saved.values, strict=True), 1):
        if not np.array_equal(value(tree.states), saved_values):
            raise CheckpointError(
                f"V refitted from iteration {k}'s experience differs from the saved V: the run cannot be "
                "resumed exactly here (another scikit-learn or numpy version?); start it again"
            )
    return result
