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
    """One tree: its nodes, ConstructRRST seconds, the seconds spent in ``extend`` and, within
    them, in the terminal detector's ``stop`` (with the substeps it was given and those it
    left to MuJoCo's collision detection)."""
    spent = {"extend": 0.0, "extensions": 0, "detect": 0.0, "substeps": 0, "mujoco": 0}
    extend, stop, exact = robot.extend, robot.terminals.stop, getattr(robot.terminals, "_exact", None)

    def timed(*args, **kwargs):  # noqa: ANN002, ANN003
        began = time.perf_counter()
        out = extend(*args, **kwargs)
        spent["extend"] += time.perf_counter() - began
        spent["extensions"] += len(args[0])
        return out

    def timed_stop(path: np.ndarray) -> Stop:
        began = time.perf_counter()
        out = stop(path)
        spent["detect"] += time.perf_counter() - began
        spent["substeps"] += path.shape[0] * (path.shape[1] - 1)
        return out

    def counted(states: np.ndarray) -> np.ndarray:
        spent["mujoco"] += len(states)
        return exact(states)  # type: ignore[misc]

    robot.extend = timed  # type: ignore[method-assign]
    robot.terminals.stop = timed_stop  # type: ignore[method-assign]
    if exact is not None:
        robot.terminals._exact = counted  # type: ignore[method-assign]
    try:
        result = RRTPI(robot, samples=samples, seed=seed).run(iterations=1)
    finally:
        del robot.extend
        robot.terminals.stop = stop  # type: ignore[method-assign]
        if exact is not None:
            del robot.terminals._exact
    h = result.history[0]
    n = max(1, spent["extensions"])
    return {
        "nodes": float(h.tree_size),
        "rrst_s": float(h.rrst_seconds),
        "extend_s": spent["extend"],
        "extensions": float(spent["extensions"]),
        "nodes_per_s": h.tree_size / h.rrst_seconds,
        "extend_us": 1e6 * spent["extend"] / n,
        "detect_us": 1e6 * spent["detect"] / n,
        "substeps": spent["substeps"] / n,
        "mujoco_states": spent["mujoco"] / n,
        "us_per_substep": 1e6 * spent["detect"] / max(1, spent["substeps"]),
    }


def bound(best: dict[str, dict[str, float]], kinematic: str, free: str, target: float = 4.0) -> list[str]:
    """What a kinematic growth ``target`` times pd's needs of the detector, from the measured rows:
    a node may cost pd's per-node seconds / target; the kinematic tree's node without detection
    (the ``free`` row) leaves the rest to the detection of one extension's substeps."""
    pd, kin, kin_free = best["pd"], best[kinematic], best[free]
    allowed = 1e6 / (target * pd["nodes_per_s"])  # us per node
    no_detection = 1e6 / kin_free["nodes_per_s"]
    per_extension = (allowed - no_detection) * kin["nodes"] / max(1.0, kin["extensions"])
    lines = [
        "",
        f"What {target:g} x pd needs: a kinematic node may cost {allowed:.0f} us "
        f"(pd's {1e6 / pd['nodes_per_s']:.0f} us / {target:g}); without detection one costs {no_detection:.0f} us "
        "(the row with a detector checking nothing), "
        f"so even a detector that cost nothing would give {pd_ratio(best, free):.2f} x.",
    ]
    if per_extension <= 0:
        lines.append(f"No detector can reach {target:g} x: the kinematic loop without it already costs more.")
    else:
        per_substep = per_extension / max(1e-9, kin["substeps"])
        lines.append(
            f"That leaves {per_extension:.0f} us per extension for the detection of its "
            f"{kin['substeps']:.1f} substeps, "
            f"{per_substep:.2f} us a substep; the detector measured here takes {kin['us_per_substep']:.2f} us a "
            f"substep ({kin['detect_us']:.0f} us per extension: the compiled first pass over the substeps up to the "
            f"first hazard, and MuJoCo's collision detection for the {kin['mujoco_states']:.1f} per extension it "
            f"cannot prove free), {kin['us_per_substep'] / per_substep:.0f} x the allowance."
        )
    return lines


def pd_ratio(best: dict[str, dict[str, float]], name: str) -> float:
    return best[name]["nodes_per_s"] / best["pd"]["nodes_per_s"]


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
        "| of which the detector, us | substeps checked per extension | of them by MuJoCo | extend s "
        "| rest of the loop s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, row in best.items():
        detector = "| - | - | - "  # (a detector checking nothing)
        if "nothing" not in name:
            detector = f"| {row['detect_us']:.0f} | {row['substeps']:.1f} | {row['mujoco_states']:.1f} "
        lines.append(
            f"| {name} | {row['nodes_per_s']:.0f} | {row['nodes_per_s'] / pd['nodes_per_s']:.2f} "
            f"| {row['extend_us']:.0f} | {pd['extend_us'] / row['extend_us']:.2f} {detector}"
            f"| {row['extend_s']:.2f} | {row['rrst_s'] - row['extend_s']:.2f} |"
        )
    if args.free_detector:
        kinematic = f"kinematic, resolution {args.resolutions[0]:g} rad"
        lines += bound(best, kinematic, f"{kinematic}, detector checking nothing")
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text(text)
    args.out.with_suffix(".json").write_text(json.dumps(tries, indent=1) + "\n")
    print(text)


if __name__ == "__main__":
    main()
