"""RRTPI's plans on the Kinova Jaco against OMPL's RRT-Connect and RRT* (same collision checker and joint space).

    python scripts/ompl_compare.py --preset shelf --seeds 15 --out docs/results/jaco_ompl

writes OUT.md (the table) and OUT.json (the records). Needs the bench extra (pip install ".[bench]").
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from rrtpi_mj.domains import Jaco
from rrtpi_mj.experiments.ompl_compare import compare_with_ompl, comparison_table, records_to_json


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=list(Jaco.PRESETS), default="shelf")
    parser.add_argument("--controller", choices=list(Jaco.CONTROLLERS), default="pd")
    parser.add_argument("--seeds", type=int, default=15, help="seeds 0 .. N-1 (default 15)")
    parser.add_argument("--samples", type=int, default=3000)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--star-factor", type=float, default=10.0, help="RRT*'s time as a multiple of RRTPI's")
    parser.add_argument("--plan-starts", type=int, default=4)
    parser.add_argument("--out", type=Path, default=Path("docs/results/jaco_ompl"))
    args = parser.parse_args()

    robot = Jaco.preset(args.preset, controller=args.controller)
    started = time.time()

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
        f"RRTPI: {args.iterations} x {args.samples} samples, then `Result.plan(starts={args.plan_starts})`; its "
        "seconds include the plan. RRT-Connect + PathSimplifier gets RRTPI's seconds as its limit; RRT* gets "
        f"{args.star_factor:g} x them. Lengths are joint-space (rad), wrapped joints the short way; '-' = no path "
        "to the goal.\n\n"
    )
    args.out.with_suffix(".md").write_text(header + comparison_table(records))
    args.out.with_suffix(".json").write_text(json.dumps(records_to_json(records), indent=1))
    print(comparison_table(records))


if __name__ == "__main__":
    main()
