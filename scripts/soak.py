#!/usr/bin/env python
"""The soak test (a script, not a test): many seeds of small RRTPI runs on every robot and controller.

    python scripts/soak.py [--seeds 100] [--samples 500] [--iterations 2] [--workers 2]
                           [--robots puddle,reacher] [--rewire] [--json soak.json] [--quick]

For each robot in ``rrtpi_mj.domains.ROBOTS`` and each of its controllers, it runs
``RRTPI(robot.preset(DEFAULT_PRESET, controller=c), samples, seed=s, best=DEFAULT_BEST).run(iterations)``
for seeds 0 .. seeds - 1 over a process pool, and records per run: any exception (a crash:
its type, message and the tail of its traceback), the invariant violations of the result
(``rrtpi_mj.invariants.result_violations``), the best path's length, whether it reached the
goal, and the seconds. It prints a markdown table per robot and controller (runs, crashes,
violations, path length mean / std / min / max, goal rate, seconds) and, with ``--json``,
writes every figure and every failure. The exit status is 1 if any run crashed or broke an
invariant, else 0.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

# A spawned worker unpickles run_one by its module name ("soak" when a test loaded this file):
# it finds this directory on the sys.path the parent passes to it.
_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

#: the most traceback lines a crash record keeps
TRACEBACK_LINES = 8
#: the most violation lines a run record keeps
VIOLATION_LINES = 10


@dataclass(frozen=True)
class SoakJob:
    """One small run: a robot, one of its controllers, a seed and the run's size."""

    robot: str
    controller: str
    seed: int
    samples: int
    iterations: int
    rewire: bool = False


def jobs_for(
    seeds: int, samples: int, iterations: int, robots: Sequence[str] | None = None, rewire: bool = False
) -> list[SoakJob]:
    """Every (robot, controller, seed) job, robots in ``ROBOTS`` order, controllers in the robot's.

    Raises:
        ConfigurationError: on an unknown robot name.
    """
    from rrtpi_mj.domains import ROBOTS, robot_class

    names = list(ROBOTS) if robots is None else list(robots)
    out = []
    for name in names:
        cls = robot_class(name)
        for controller in cls.CONTROLLERS:
            out.extend(SoakJob(name, controller, seed, samples, iterations, rewire) for seed in range(seeds))
    return out


_ROBOTS: dict[tuple[str, str], Any] = {}


def _robot(name: str, controller: str) -> Any:
    """The robot's default preset with this controller, built once per process."""
    key = (name, controller)
    if key not in _ROBOTS:
        from rrtpi_mj.domains import robot_class

        cls = robot_class(name)
        _ROBOTS[key] = cls.preset(cls.DEFAULT_PRESET, controller=controller)
    return _ROBOTS[key]


def run_one(job: SoakJob) -> dict[str, Any]:
    """Run one job; never raises (but on KeyboardInterrupt): a crash is recorded in the returned dict.

    Returns:
        A record: the job's fields, ``crash`` (None or {type, message, traceback}),
        ``violations`` (a list of lines), ``path_length``, ``reached_goal``, ``seconds``.
    """
    from rrtpi_mj.invariants import result_violations
    from rrtpi_mj.rrtpi import RRTPI

    record: dict[str, Any] = {**asdict(job), "crash": None, "violations": [], "path_length": None}
    record["reached_goal"] = None
    started = time.perf_counter()
    try:
        robot = _robot(job.robot, job.controller)
        result = RRTPI(
            robot, job.samples, seed=job.seed, best=type(robot).DEFAULT_BEST, rewire=job.rewire
        ).run(job.iterations)
        violations = result_violations(result)
        record["violations"] = violations[:VIOLATION_LINES] + (
            [f"... and {len(violations) - VIOLATION_LINES} more"] if len(violations) > VIOLATION_LINES else []
        )
        record["violation_count"] = len(violations)
        record["path_length"] = float(result.path_length())
        record["reached_goal"] = bool(result.reached_goal)
    except Exception as exc:  # a crash of any kind is what the soak counts
        lines = traceback.format_exc().rstrip().splitlines()
        record["crash"] = {
            "type": type(exc).__name__,
            "message": str(exc)[:500],
            "traceback": lines[-TRACEBACK_LINES:],
        }
    record.setdefault("violation_count", len(record["violations"]))
    record["seconds"] = time.perf_counter() - started
    return record


def _worker_init() -> None:
    # One thread per worker: the pool already uses every core it was given.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        pass


def run_jobs(jobs: Sequence[SoakJob], workers: int) -> Iterator[dict[str, Any]]:
    """Every job's record, in completion order; a worker that dies makes its job a crash."""
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield run_one(job)
        return
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=_worker_init)
    try:
        pending = {pool.submit(run_one, job): job for job in jobs}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                job = pending.pop(future)
                try:
                    yield future.result()
                except BrokenProcessPool as exc:
                    # The pool is lost with its worker: every job still pending is a crash too.
                    for lost in [job, *pending.values()]:
                        yield {
                            **asdict(lost),
                            "crash": {"type": "BrokenProcessPool", "message": str(exc), "traceback": []},
                            "violations": [],
                            "violation_count": 0,
                            "path_length": None,
                            "reached_goal": None,
                            "seconds": 0.0,
                        }
                    pending.clear()
                    break
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _stats(values: Sequence[float]) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "std": None, "min": None, "max": None}
    arr = np.asarray(values, dtype=float)
    return {"mean": float(arr.mean()), "std": float(arr.std()), "min": float(arr.min()), "max": float(arr.max())}


def summarize(records: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """One summary row per (robot, controller), in the order they first appear."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for record in records:
        groups.setdefault((record["robot"], record["controller"]), []).append(record)
    rows = []
    for (robot, controller), group in groups.items():
        finished = [r for r in group if r["crash"] is None]
        lengths = [r["path_length"] for r in finished if r["path_length"] is not None]
        goals = [bool(r["reached_goal"]) for r in finished]
        seconds = [r["seconds"] for r in group]
        rows.append(
            {
                "robot": robot,
                "controller": controller,
                "runs": len(group),
                "crashes": len(group) - len(finished),
                "runs_with_violations": sum(1 for r in group if r["violation_count"]),
                "violations": sum(r["violation_count"] for r in group),
                "path_length": _stats(lengths),
                "goal_rate": float(np.mean(goals)) if goals else None,
                "seconds": {**_stats(seconds), "total": float(np.sum(seconds))},
            }
        )
    return rows


def _fmt(value: float | None, digits: int = 2) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The summary rows as a markdown table."""
    lines = [
        "| robot | controller | runs | crashes | violations | path length mean | std | min | max "
        "| goal rate | s/run mean | s/run max |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        length = r["path_length"]
        lines.append(
            f"| {r['robot']} | {r['controller']} | {r['runs']} | {r['crashes']} | {r['violations']} "
            f"| {_fmt(length['mean'])} | {_fmt(length['std'])} | {_fmt(length['min'])} | {_fmt(length['max'])} "
            f"| {_fmt(r['goal_rate'])} | {_fmt(r['seconds']['mean'])} | {_fmt(r['seconds']['max'])} |"
        )
    return "\n".join(lines)


def soak(
    seeds: int,
    samples: int,
    iterations: int,
    *,
    workers: int = 2,
    robots: Sequence[str] | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    rewire: bool = False,
) -> dict[str, Any]:
    """The soak's core: run every job and summarize.

    Args:
        seeds: seeds per robot and controller (0 .. seeds - 1).
        samples: nodes per tree.
        iterations: RRTPI iterations per run.
        workers: processes (1 runs in this process).
        robots: robot names (default every robot in ROBOTS).
        progress: called with each run's record as it finishes.
        rewire: grow RRST* trees (``RRTPI(rewire=True)``).

    Returns:
        {"settings", "rows" (summarize), "crashes" and "violations" (the failing records),
        "runs" (every record, in job order), "wall_seconds", "ok" (no crash and no violation)}.
    """
    jobs = jobs_for(seeds, samples, iterations, robots, rewire)
    started = time.perf_counter()
    records = []
    for record in run_jobs(jobs, workers):
        records.append(record)
        if progress is not None:
            progress(record)
    wall = time.perf_counter() - started
    order = {(j.robot, j.controller, j.seed): i for i, j in enumerate(jobs)}
    records.sort(key=lambda r: order[(r["robot"], r["controller"], r["seed"])])
    rows = summarize(records)
    crashes = [r for r in records if r["crash"] is not None]
    violations = [r for r in records if r["violation_count"]]
    return {
        "settings": {
            "seeds": seeds,
            "samples": samples,
            "iterations": iterations,
            "workers": workers,
            "rewire": rewire,
            "robots": sorted({j.robot for j in jobs}, key=[j.robot for j in jobs].index),
        },
        "rows": rows,
        "crashes": crashes,
        "violations": violations,
        "runs": records,
        "wall_seconds": wall,
        "ok": not crashes and not violations,
    }


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="soak.py",
        description="Many seeds of small RRTPI runs on every robot and controller: crashes (must be 0), "
        "invariant violations (must be 0) and the spread of the results.",
    )
    parser.add_argument("--seeds", type=_positive, default=100, help="seeds per robot and controller (default 100)")
    parser.add_argument("--samples", type=_positive, default=500, help="nodes per tree (default 500)")
    parser.add_argument("--iterations", type=_positive, default=2, help="RRTPI iterations per run (default 2)")
    parser.add_argument("--workers", type=_positive, default=2, help="worker processes (default 2)")
    parser.add_argument("--robots", default=None, help="comma-separated robot names (default every registered robot)")
    parser.add_argument("--json", type=Path, default=None, metavar="PATH", help="write the full report here")
    parser.add_argument("--rewire", action="store_true", help="grow RRST* trees (RRTPI(rewire=True))")
    parser.add_argument("--quick", action="store_true", help="a smoke version: 3 seeds x 60 samples x 1 iteration")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The command line; returns the exit status (1 if any run crashed or broke an invariant)."""
    args = build_parser().parse_args(argv)
    from rrtpi_mj.errors import RRTPIError

    if args.quick:
        args.seeds, args.samples, args.iterations = 3, 60, 1
    robots = None if args.robots is None else [r.strip() for r in args.robots.split(",") if r.strip()]
    try:
        total = len(jobs_for(args.seeds, args.samples, args.iterations, robots))
    except RRTPIError as exc:
        print(f"soak.py: error: {exc}", file=sys.stderr)
        return 2
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="run", desc="soak", file=sys.stderr)

    def progress(record: dict[str, Any]) -> None:
        if bar is not None:
            bar.update(1)
            if record["crash"] is not None or record["violation_count"]:
                bar.set_postfix_str(f"FAIL {record['robot']}/{record['controller']} seed {record['seed']}")

    try:
        report = soak(
            args.seeds,
            args.samples,
            args.iterations,
            workers=args.workers,
            robots=robots,
            progress=progress,
            rewire=args.rewire,
        )
    finally:
        if bar is not None:
            bar.close()
    settings = report["settings"]
    print(
        f"soak: {settings['seeds']} seeds x {settings['samples']} samples x {settings['iterations']} iterations"
        f"{', RRST*' if settings['rewire'] else ''}, "
        f"{settings['workers']} workers, {report['wall_seconds']:.1f} s wall\n"
    )
    print(markdown(report["rows"]))
    for record in report["crashes"]:
        crash = record["crash"]
        print(
            f"\nCRASH {record['robot']}/{record['controller']} seed {record['seed']}: {crash['type']}: "
            f"{crash['message']}"
        )
        print("\n".join("    " + line for line in crash["traceback"]))
    for record in report["violations"]:
        print(f"\nVIOLATIONS {record['robot']}/{record['controller']} seed {record['seed']}:")
        print("\n".join("    " + line for line in record["violations"]))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
        print(f"\nreport written to {args.json}")
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
