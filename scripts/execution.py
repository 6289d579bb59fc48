#!/usr/bin/env python
"""Plans timed and executed: RRTPI's plan -> Plan.trajectory -> Robot.execute, over seeds, robots and controllers.

    python scripts/execution.py --seeds 15 --out docs/results/execution

For every seed and robot (the reacher's easy preset and the Jaco's shelf, each with the pd servo
and the kinematic controller), RRTPI runs, its plan is timed under the robot's default limits
(TOPP-RA, every sample checked by the terminal detector) and executed by the robot's servos in
MuJoCo physics (every substep checked). Writes OUT.md (one row per robot and controller, the
per-seed table below it) and OUT.json (every record). ``--quick`` shrinks every size for a smoke
run. A measurement, not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from rrtpi_mj import RRTPI
from rrtpi_mj.domains import Jaco, Reacher
from rrtpi_mj.errors import TrajectoryError

#: (name, robot factory, iterations, samples, plan starts: None for Result.plan's default)
ROBOTS = {
    "reacher pd": (lambda: Reacher.preset("easy", controller="pd"), 2, 1000, None),
    "reacher kinematic": (lambda: Reacher.preset("easy", controller="kinematic"), 2, 1000, None),
    "jaco pd": (lambda: Jaco.preset("shelf", controller="pd"), 2, 1500, None),
    "jaco kinematic": (lambda: Jaco.preset("shelf", controller="kinematic"), 2, 1500, None),
}
TRACKING = 0.05  # the target: the largest tracking error, rad


def one(robot, seed: int, iterations: int, samples: int, starts: int | None) -> dict:
    began = time.perf_counter()
    result = RRTPI(robot, samples=samples, seed=seed).run(iterations=iterations)
    plan = result.plan(seed=seed, **({} if starts is None else {"starts": starts}))
    record = {
        "seed": seed,
        "plan_reached": bool(plan.reached_goal),
        "plan_length": float(plan.length),
        "plan_source": plan.source,
        "plan_s": time.perf_counter() - began,
    }
    began = time.perf_counter()
    try:
        traj = plan.trajectory()
    except TrajectoryError as exc:
        return {**record, "trajectory_error": str(exc)}
    record.update(
        duration=traj.duration,
        rounds=traj.rounds,
        inserted=traj.inserted,
        deviation=traj.deviation,
        trajectory_s=time.perf_counter() - began,
    )
    began = time.perf_counter()
    ex = robot.execute(traj)
    record.update(
        executed_reached=bool(ex.reached_goal),
        terminal=int(ex.terminal),
        tracking_error=float(ex.tracking_error),
        execution_s=time.perf_counter() - began,
    )
    return record


def summary(name: str, records: list[dict], sizes: tuple) -> str:
    planned = [r for r in records if r["plan_reached"]]
    timed = [r for r in planned if "duration" in r]
    done = [r for r in timed if r["executed_reached"]]
    errors = [r["tracking_error"] for r in timed]
    within = sum(e <= TRACKING for e in errors)
    worst = f"{max(errors):.3g}" if errors else "-"
    median = f"{np.median(errors):.3g}" if errors else "-"
    duration = f"{np.median([r['duration'] for r in timed]):.2f}" if timed else "-"
    inserted = sum(r["inserted"] > 0 for r in timed)
    return (
        f"| {name} | {sizes[1]} x {sizes[2]} | {len(planned)}/{len(records)} | {len(timed)}/{len(planned)} "
        f"| {inserted} | {duration} | {len(done)}/{len(timed)} | {within}/{len(timed)} | {median} | {worst} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=15)
    parser.add_argument("--robots", nargs="+", choices=list(ROBOTS), default=list(ROBOTS))
    parser.add_argument("--quick", action="store_true", help="tiny sizes: a smoke run")
    parser.add_argument("--out", type=Path, default=Path("docs/results/execution"))
    args = parser.parse_args()
    started = time.time()
    results: dict[str, list[dict]] = {}
    sizes = {}
    for name in args.robots:
        make, iterations, samples, starts = ROBOTS[name]
        if args.quick:
            iterations, samples, starts = 1, 150, 1
        sizes[name] = (make, iterations, samples, starts)
        robot = make()
        results[name] = []
        for seed in range(args.seeds):
            record = one(robot, seed, iterations, samples, starts)
            results[name].append(record)
            print(name, json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in record.items()}),
                  flush=True)
    lines = [
        "# Plans timed and executed\n",
        f"Measured {time.strftime('%Y-%m-%d')} on {platform.node() or 'this machine'} ({os.cpu_count()} cores, shared "
        f"with other jobs), {time.time() - started:.0f} s in all, by `python scripts/execution.py --seeds {args.seeds}"
        f"{' --quick' if args.quick else ''}`. Seeds 0 to {args.seeds - 1}; RRTPI at the sizes shown (smaller than "
        "the command line's 5 x 3000 to fit the shared machine), `Result.plan` at its defaults (the best node's "
        "tree path and the greedy policy's rollout where it reaches the goal, else four tree paths), then "
        "`plan.trajectory()` at the robot's default limits (reacher 1 rad/s and 2 rad/s^2; Jaco Kinova's "
        "36 and 48 deg/s, twice that per second) and `robot.execute(trajectory)` (the servos with velocity "
        "feed-forward, every physics substep checked).\n",
        "| robot, controller | iterations x samples | plans in the goal | timed (every sample free) | waypoints "
        "inserted | median duration (s) | executions in the goal | tracking error <= 0.05 rad | median tracking "
        "error (rad) | largest |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [summary(name, records, sizes[name]) for name, records in results.items()]
    lines += [
        "",
        "## Per seed",
        "",
        "| robot | seed | plan (rad) | duration (s) | rounds | executed | tracking error (rad) |",
        "|---|---:|---:|---:|---:|---|---:|",
    ]
    for name, records in results.items():
        for r in records:
            plan = f"{r['plan_length']:.3f}" + ("" if r["plan_reached"] else " (not in the goal)")
            if "duration" not in r:
                lines.append(f"| {name} | {r['seed']} | {plan} | - | - | {r.get('trajectory_error', '-')} | - |")
                continue
            executed = "in the goal" if r["executed_reached"] else f"stopped (terminal {r['terminal']})"
            lines.append(
                f"| {name} | {r['seed']} | {plan} | {r['duration']:.2f} | {r['rounds']} | {executed} "
                f"| {r['tracking_error']:.3g} |"
            )
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text(text)
    args.out.with_suffix(".json").write_text(json.dumps(results, indent=1) + "\n")
    print(text)


if __name__ == "__main__":
    main()
