#!/usr/bin/env python
"""Tree growth on the Jaco: the kinematic controller against the pd servo, nodes per second, measured in one run.

    python scripts/kinematic_growth.py --samples 1500 --tries 3 --out docs/results/kinematic_growth

Each try grows one RRTPI iteration's tree (ConstructRRST, ``--samples`` nodes) of every
controller in turn, interleaved, so that a load on the shared machine hits them alike; a
controller's figure is its best try. Nodes per second are the tree's nodes over ConstructRRST's
seconds (``history[0].rrst_seconds``); the seconds inside ``Robot.extend`` (the local controller
and the terminal detector) are timed apart, so the table also shows what the rest of the loop
(nearest-node index, rounds, bookkeeping) costs. ``--free-detector`` adds, for each controller,
a row grown with the terminal detector's ``stop`` replaced by one that finds nothing (no
substep checked; the tree is then not the robot's): what growth would be with a detector that
cost nothing, the bound on what a faster detector can give. Writes OUT.md and OUT.json. A
measurement, not a test.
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
from rrtpi_mj.domains import Jaco
from rrtpi_mj.domains.terminals import Stop


def free_detector(robot: Jaco) -> Jaco:
    """``robot`` with a terminal detector whose ``stop`` checks nothing (every motion runs to its end)."""

    def stop(path: np.ndarray) -> Stop:
        path = np.asarray(path, dtype=float)
        return Stop(path[:, -1].copy(), np.zeros(len(path), dtype=np.int8), np.full(len(path), -1))

    robot.terminals.stop = stop  # type: ignore[method-assign]
    return robot


def grow(robot: Jaco, samples: int, seed: int) -> dict[str, float]:
    """One tree: its nodes, ConstructRRST seconds and the seconds spent in ``extend``."""
    spent = [0.0, 0]
    extend = robot.extend

    def timed(*args, **kwargs):  # noqa: ANN002, ANN003
        began = time.perf_counter()
        out = extend(*args, **kwargs)
        spent[0] += time.perf_counter() - began
        spent[1] += len(args[0])
        return out

    robot.extend = timed  # type: ignore[method-assign]
    try:
        result = RRTPI(robot, samples=samples, seed=seed).run(iterations=1)
    finally:
        del robot.extend
    h = result.history[0]
    return {
        "nodes": float(h.tree_size),
        "rrst_s": float(h.rrst_seconds),
        "extend_s": spent[0],
        "extensions": float(spent[1]),
        "nodes_per_s": h.tree_size / h.rrst_seconds,
        "extend_us": 1e6 * spent[0] / max(1, spent[1]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=list(Jaco.PRESETS), default="shelf")
    parser.add_argument("--samples", type=int, default=1500)
    parser.add_argument("--tries", type=int, default=3)
    parser.add_argument(
        "--resolutions", type=float, nargs="+", default=[0.02, 0.05], help="kinematic resolutions (the default first)"
    )
    parser.add_argument("--free-detector", action="store_true",
                        help="also grow each controller with a detector that checks nothing (a bound)")
    parser.add_argument("--out", type=Path, default=Path("docs/results/kinematic_growth"))
    args = parser.parse_args()
    robots = {"pd": Jaco.preset(args.preset, controller="pd")}
    for res in args.resolutions:
        robots[f"kinematic, resolution {res:g} rad"] = Jaco.preset(args.preset, controller="kinematic", resolution=res)
    if args.free_detector:
        robots["pd, detector checking nothing"] = free_detector(Jaco.preset(args.preset, controller="pd"))
        robots[f"kinematic, resolution {args.resolutions[0]:g} rad, detector checking nothing"] = free_detector(
            Jaco.preset(args.preset, controller="kinematic", resolution=args.resolutions[0])
        )
    for robot in robots.values():
        robot.goal_states()  # found once by IK, outside the timing
    started = time.time()
    tries: dict[str, list[dict[str, float]]] = {name: [] for name in robots}
    for attempt in range(args.tries):
        for name, robot in robots.items():
            tries[name].append(grow(robot, args.samples, seed=attempt))
            row = tries[name][-1]
            print(f"try {attempt}: {name}: {row['nodes_per_s']:.0f} nodes/s, {row['extend_us']:.0f} us per extension",
                  flush=True)
    best = {name: max(rows, key=lambda r: r["nodes_per_s"]) for name, rows in tries.items()}
    pd = best["pd"]
    flag = " --free-detector" if args.free_detector else ""
    lines = [
        f"# Tree growth on the Jaco ({args.preset}): kinematic against pd\n",
        f"Measured {time.strftime('%Y-%m-%d')} on {platform.node() or 'this machine'} ({os.cpu_count()} cores, shared "
        f"with other jobs: read the seconds as rough, the ratios as measured side by side), "
        f"{time.time() - started:.0f} s in all, by `python scripts/kinematic_growth.py --preset {args.preset} "
        f"--samples {args.samples} --tries {args.tries}{flag}`. One ConstructRRST tree of {args.samples} nodes per "
        "try and "
        f"controller (seeds 0 to {args.tries - 1}), interleaved; each row is the controller's best try.\n",
        "| controller | nodes/s | speed-up over pd | us per extension (controller + detector) | speed-up over pd "
        "| extend s | rest of the "
        "loop s |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, row in best.items():
        lines.append(
            f"| {name} | {row['nodes_per_s']:.0f} | {row['nodes_per_s'] / pd['nodes_per_s']:.2f} "
            f"| {row['extend_us']:.0f} | {pd['extend_us'] / row['extend_us']:.2f} | {row['extend_s']:.2f} "
            f"| {row['rrst_s'] - row['extend_s']:.2f} |"
        )
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text(text)
    args.out.with_suffix(".json").write_text(json.dumps(tries, indent=1) + "\n")
    print(text)


if __name__ == "__main__":
    main()
