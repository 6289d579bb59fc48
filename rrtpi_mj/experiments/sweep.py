"""Sweeps over (method, configuration, seed): a local process pool, or Ray; resumable.

Every finished run is appended to a JSON-lines results file at once (flushed and synced),
so an interrupted sweep loses only the runs in flight; running it again skips the runs
already in the file. A line cut short by a kill is ignored on reading.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.experiments.methods import Job, run_job

__all__ = ["BACKENDS", "read_results", "run_sweep"]

BACKENDS = ("local", "ray")


def read_results(results_file: str | Path) -> dict[str, dict[str, Any]]:
    """The records in a results file by job key (later lines win; broken lines are skipped)."""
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
                records[record["key"]] = record
    return records


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _local(jobs: Sequence[Job], workers: int) -> Iterator[dict[str, Any]]:
    if workers == 1 or len(jobs) == 1:
        for job in jobs:
            yield run_job(job)
        return
    # spawn, not fork: the parent may hold MuJoCo's and OpenMP's thread pools.
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        pending = {pool.submit(run_job, job.key()) for job in jobs}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield future.result()
        except BaseException:
            for future in pending:
                future.cancel()
            raise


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
    remote = ray.remote(num_cpus=1)(run_job)
    pending = [remote.remote(job.key()) for job in jobs]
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
    """Run every job not yet in ``results_file``; return all the jobs' records, in job order.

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
    done = read_results(path)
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
                    fh.write(json.dumps(record) + "\n")
                    fh.flush()
                    os.fsync(fh.fileno())
                    done[record["key"]] = record
                    bar.set_postfix_str(f"{record['method']} {record['config']} seed {record['seed']}", refresh=False)
                    bar.update()
    finally:
        bar.close()
    return [done[job.key()] for job in jobs]


def _ends_with_newline(path: Path) -> bool:
    with open(path, "rb") as fh:
        fh.seek(-1, os.SEEK_END)
        return fh.read(1) == b"\n"
