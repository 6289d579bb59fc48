"""Sweeps over (method, configuration, seed): a local process pool, or Ray; resumable.

Every finished run is appended to a JSON-lines results file at once (flushed and synced),
so an interrupted sweep loses only the runs in flight; running it again skips the runs
already in the file that the same code made (the same version and ``source_digest``: any
edit of the package's sources or models runs them again). A line cut short by a kill is
ignored on reading. A run that fails with the package's own error (an RRST that stalls) is
recorded with its ``error`` and counts as done: it is deterministic, so running it again
would fail again.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.experiments.methods import Job, run_job_safely

__all__ = ["BACKENDS", "read_results", "run_sweep", "source_digest"]

BACKENDS = ("local", "ray")


def _version() -> str:
    from rrtpi_mj import __version__

    return __version__


def source_digest(package_dir: str | Path | None = None, models: str | Path | None = None) -> str:
    """A sha256 over the code that produces a record: every ``.py`` file of the package and every
    file of its MJCF models, each as its relative path and its bytes, sorted by path.

    Args:
        package_dir: the package's directory (default: the installed ``rrtpi_mj``).
        models: the models' directory (default: ``rrtpi_mj.assets.models_dir()``); with a
            ``package_dir`` given and no ``models``, none.

    Returns:
        The hex digest; the defaults' is computed once per process.
    """
    if package_dir is None and models is None:
        return _installed_digest()
    digest = hashlib.sha256()
    parts: list[tuple[str, Path]] = []
    if package_dir is not None:
        root = Path(package_dir)
        parts += [(f"package/{f.relative_to(root).as_posix()}", f) for f in root.rglob("*.py") if f.is_file()]
    if models is not None:
        root = Path(models)
        parts += [(f"models/{f.relative_to(root).as_posix()}", f) for f in root.rglob("*") if f.is_file()]
    for name, file in sorted(parts):
        data = file.read_bytes()
        digest.update(f"{name}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()


@functools.lru_cache(maxsize=1)
def _installed_digest() -> str:
    import rrtpi_mj
    from rrtpi_mj.assets import models_dir

    return source_digest(Path(rrtpi_mj.__file__).resolve().parent, models_dir())


def read_results(
    results_file: str | Path, *, version: str | None = None, code: str | None = None
) -> dict[str, dict[str, Any]]:
    """The records in a results file by job key (later lines win; broken lines are skipped).

    Args:
        version: keep only records made by this rrtpi_mj version (default: any).
        code: keep only records made by code with this ``source_digest`` (default: any).
    """
    path = Path(results_file)
    records: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return records
    with open(path) as fh:
        for line in fh:
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut short by a kill
            if isinstance(record, dict) and "key" in record:
                if (version is None or record.get("version") == version) and (
                    code is None or record.get("code") == code
                ):
                    records[record["key"]] = record
    return records


def _portable(job: Job) -> dict[str, Any]:
    """``job`` as plain data for another process: its key's fields plus the batch (not in the key)."""
    return {**json.loads(job.key()), "batch": job.batch}


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _local(jobs: Sequence[Job], workers: int) -> Iterator[dict[str, Any]]:
    if workers == 1 or len(jobs) == 1:
        for job in jobs:
            yield run_job_safely(job)
        return
    # spawn, not fork: the parent may hold MuJoCo's and OpenMP's thread pools.
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))
    failure: BaseException | None = None
    try:
        pending = {pool.submit(run_job_safely, _portable(job)) for job in jobs}
        while pending and failure is None:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:  # every finished run is kept, even if another one failed
                try:
                    record = future.result()
                except Exception as exc:
                    failure = failure or exc
                    continue
                yield record
        if failure is not None:
            raise failure
    finally:
        pool.shutdown(wait=failure is None, cancel_futures=True)


def _ray(jobs: Sequence[Job], workers: int | None, address: str | None) -> Iterator[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        raise ConfigurationError("the ray backend needs Ray: pip install 'rrtpi-mj[ray]'") from None
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers or _cores(), log_to_driver=False, include_dashboard=False)
    remote = ray.remote(num_cpus=1)(run_job_safely)
    pending = [remote.remote(_portable(job)) for job in jobs]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    except BaseException:
        for ref in pending:
            ray.cancel(ref)
        raise


def run_sweep(
    jobs: Sequence[Job],
    results_file: str | Path,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run every job not yet in ``results_file``; return one record per distinct job, in order.

    With the local backend, runs go to fresh ``spawn`` processes, which re-import the calling
    script: a script that calls ``run_sweep`` needs an ``if __name__ == "__main__":`` guard.

    Args:
        jobs: the runs.
        results_file: JSON lines, one record per finished run (created if missing).
        backend: "local" (a process pool over ``workers`` cores, default all) or "ray" (a
            Ray cluster: ``address`` of a running one, or a local one with ``workers`` CPUs).
        workers: processes (local) or CPUs of a new local Ray cluster.
        address: a Ray cluster's address (``ray start --head`` prints it).
        progress: a tqdm bar over runs (shown on a terminal only).

    Raises:
        ConfigurationError: an unknown backend, bad workers, or Ray not installed.
    """
    from tqdm.auto import tqdm

    if backend not in BACKENDS:
        raise ConfigurationError(f"unknown backend {backend!r}; choose {' or '.join(BACKENDS)}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigurationError(f"workers must be a positive integer, got {workers!r}")
    if address and backend != "ray":
        raise ConfigurationError("address is for the ray backend: pass backend='ray'")
    path = Path(results_file)
    path.parent.mkdir(parents=True, exist_ok=True)
    version, code = _version(), source_digest()
    done = read_results(path, version=version, code=code)  # a run by other code is run again
    unique: dict[str, Job] = {}
    for job in jobs:
        unique.setdefault(job.key(), job)
    todo = [job for key, job in unique.items() if key not in done]
    bar = tqdm(total=len(unique), initial=len(unique) - len(todo), unit="run", disable=None if progress else True)
    try:
        if todo:
            with open(path, "a") as fh:
                if path.stat().st_size and not _ends_with_newline(path):
                    fh.write("\n")  # after a line cut short: start a fresh one
                runs = _local(todo, workers or _cores()) if backend == "local" else _ray(todo, workers, address)
                for record in runs:
                    record["version"], record["code"] = version, code
                    fh.write(json.dumps(record) + "\n")
                    fh.flush()
                    os.fsync(fh.fileno())
                    done[record["key"]] = record
                    bar.set_postfix_str(f"{record['method']} {record['config']} seed {record['seed']}", refresh=False)
                    bar.update()
    finally:
        bar.close()
    return [done[key] for key in unique]


def _ends_with_newline(path: Path) -> bool:
    with open(path, "rb") as fh:
        fh.seek(-1, os.SEEK_END)
        return fh.read(1) == b"\n"
