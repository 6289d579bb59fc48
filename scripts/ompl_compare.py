"""RRTPI's plans on the Kinova Jaco against OMPL's RRT-Connect and RRT* (same collision checker and joint space).

    python scripts/ompl_compare.py --preset shelf --seeds 15 --out docs/results/jaco_ompl
    python scripts/ompl_compare.py --controller kinematic --seeds 15 --out docs/results/jaco_ompl_kinematic

writes OUT.md (the table) and OUT.json (the records). With ``--controller kinematic`` RRTPI grows
the kinematic arm's straight joint-space steps and is compared with OMPL's RRT and RRT-Connect
growing the same steps (range = the step) checked by the same detector at the same resolution:
tree nodes per second and plan length, as ratios. Needs the bench extra (pip install ".[bench]").
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from rrtpi_mj.domains import Jaco
from rrtpi_mj.experiments.ompl_compare import (
    compare_kinematic_with_ompl,
    compare_with_ompl,
    comparison_table,
    kinematic_table,
    records_to_json,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=list(Jaco.PRESETS), default="shelf")
    parser.add_argument("--controller", choices=list(Jaco.CONTROLLERS), default="pd")
    parser.add_argument("--seeds", type=int, default=15, help="seeds 0 .. N-1 (default 15)")
    parser.add_argument("--samples", type=int, default=3000)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--star-factor", type=float, default=10.0, help="RRT*'s time as a multiple of RRTPI's")
    parser.add_argument("--plan-starts", type=int, default=4)
    parser.add_argument("--out", type=Path, default=None, help="default docs/results/jaco_ompl[_kinematic]")
    args = parser.parse_args()

    robot = Jaco.preset(args.preset, controller=args.controller)
    started = time.time()
    if args.controller == "kinematic":
        kinematic(robot, args, started)
        return
    args.out = args.out or Path("docs/results/jaco_ompl")

    def show(r):  # noqa: ANN001
        print(
            f"seed {r.seed}: RRTPI plan {r.rrtpi_plan_length:.3f} ({r.rrtpi_s:.1f} s), RRT-Connect "
            f"{r.connect_length:.3f}, RRT* {r.star_length:.3f} ({r.star_s:.1f} s)",
            flush=True,
        )

    records = compare_with_ompl(
        robot,
        range(args.seeds),
        samples=args.samples,
        iterations=args.iterations,
        star_factor=args.star_factor,
        plan_starts=args.plan_starts,
        progress=show,
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    header = (
        f"# RRTPI on the Jaco ({args.preset}, {args.controller}) against OMPL\n\n"
        f"Measured {time.strftime('%Y-%m-%d')} on {platform.node() or 'this machine'} ({os.cpu_count()} cores), "
        f"{time.time() - started:.0f} s in all, by `python scripts/ompl_compare.py --preset {args.preset} "
        f"--controller {args.controller} --seeds {args.seeds} --samples {args.samples} --iterations {args.iterations} "
        f"--star-factor {args.star_factor:g}`.\n\n"
        f"RRTPI: {args.iterations} x {args.samples} samples, then `Result.plan(starts={args.plan_starts})` "
        "(those tree paths and the greedy policy's rollout where it reaches the goal); its "
        "seconds include the plan. RRT-Connect + PathSimplifier gets RRTPI's seconds as its limit; RRT* gets "
        f"{args.star_factor:g} x them. Lengths are joint-space (rad), wrapped joints the short way; '-' = no path "
        "to the goal.\n\n"
    )
    args.out.with_suffix(".md").write_text(header + comparison_table(records))
    args.out.with_suffix(".json").write_text(json.dumps(records_to_json(records), indent=1))
    print(comparison_table(records))


def kinematic(robot: Jaco, args: argparse.Namespace, started: float) -> None:
    """The kinematic Jaco against OMPL's RRT and RRT-Connect: nodes per second and plan length."""
    out = args.out or Path("docs/results/jaco_ompl_kinematic")

    def show(r):  # noqa: ANN001
        print(
            f"seed {r.seed}: RRTPI plan {r.rrtpi_plan_length:.3f}, {r.rrtpi_nodes_per_s:.0f} nodes/s; RRT "
            f"{r.rrt_length:.3f}, {r.rrt_nodes_per_s:.0f} nodes/s; RRT-Connect {r.connect_length:.3f}, "
            f"{r.connect_nodes_per_s:.0f} nodes/s",
            flush=True,
        )

    records = compare_kinematic_with_ompl(
        robot,
        range(args.seeds),
        samples=args.samples,
        iterations=args.iterations,
        plan_starts=args.plan_starts,
        progress=show,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    header = (
        f"# The kinematic Jaco ({args.preset}) against OMPL's RRT and RRT-Connect\n\n"
        f"Measured {time.strftime('%Y-%m-%d')} on {platform.node() or 'this machine'} ({os.cpu_count()} cores, shared "
        f"with other jobs), {time.time() - started:.0f} s in all, by `python scripts/ompl_compare.py --controller "
        f"kinematic --preset {args.preset} --seeds {args.seeds} --samples {args.samples} --iterations "
        f"{args.iterations} --plan-starts {args.plan_starts}`.\n\n"
        f"All three grow straight joint-space steps of {robot.step:g} rad (OMPL's range) checked every "
        f"{robot.controller.resolution:g} rad by the Jaco's own terminal detector (OMPL calls it one state at a "
        "time through Python; RRTPI hands it a batch of steps). RRTPI: "
        f"{args.iterations} x {args.samples} samples, then `Result.plan(starts={args.plan_starts})` "
        "(those tree paths and the greedy policy's rollout where it reaches the goal); nodes/s are "
        "its trees' nodes over their ConstructRRST seconds. OMPL's planners stop at their first solution (RRT with "
        f"goal bias {robot.goal_bias:g} over the same goal states), within RRTPI's wall time, and PathSimplifier "
        "shortens it; nodes/s are the planner's vertices over its solve seconds. Lengths are joint-space (rad); "
        "'-' = no path to the goal. Ratios are RRTPI's over OMPL's.\n\n"
    )
    out.with_suffix(".md").write_text(header + kinematic_table(records))
    out.with_suffix(".json").write_text(json.dumps(records_to_json(records), indent=1))
    print(kinematic_table(records))


if __name__ == "__main__":
    main()
