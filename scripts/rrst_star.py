"""RRST against RRST*: the shortest tree path into the goal as the tree grows, over seeds.

Grows trees from the uniform g (a single RRTPI iteration's tree: V = 0) on the paper preset
with and without RRST* connections (``rewire=True``), and reports, for each tree size, the
mean and spread over seeds of the shortest tree path that ends in the goal, its ratio to the
exact optimum, the goal rate and the seconds per tree.

    python scripts/rrst_star.py                       # step 1 (the paper's), up to 1e5 nodes
    python scripts/rrst_star.py --step 4 --sizes 1000,4000,16000
    python scripts/rrst_star.py --json docs/results/rrst_star.json
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
from tqdm import tqdm

from rrtpi_mj.domains import PuddleWorld
from rrtpi_mj.domains.base import Terminal
from rrtpi_mj.optimal import optimal_path
from rrtpi_mj.rrst import construct_rrst
from rrtpi_mj.rrtpi import best_leaf


def goal_path_length(world: PuddleWorld, tree: Any) -> float:
    """The shortest tree path that ends in the goal (NaN when no node is in the goal)."""
    if not np.any(tree.terminal == Terminal.GOAL):
        return float("nan")
    node = best_leaf(tree, np.zeros(len(tree)), "goal-shortest", world.space)
    return world.space.path_length(tree.states[tree.path(node)])


def measure(
    preset: str, controller: str, step: float, sizes: list[int], seeds: int, progress: bool = True
) -> list[dict[str, Any]]:
    """One row per (size, rewire): the goal-path statistics over ``seeds`` trees."""
    world = PuddleWorld.preset(preset, controller=controller, step=step)
    optimum = optimal_path(world).length
    rows = []
    bar = tqdm(total=2 * len(sizes) * seeds, disable=not progress, desc="trees")
    for n in sizes:
        for rewire in (False, True):
            lengths, seconds, rewired = [], [], []
            for seed in range(seeds):
                started = time.perf_counter()
                tree, stats = construct_rrst(
                    world, world.space.sample_uniform, n, np.random.default_rng(seed), rewire=rewire
                )
                seconds.append(time.perf_counter() - started)
                lengths.append(goal_path_length(world, tree))
                rewired.append(0 if stats.rewire is None else stats.rewire.rewired)
                bar.update()
            arr = np.asarray(lengths)
            ok = arr[np.isfinite(arr)]
            rows.append(
                {
                    "preset": preset,
                    "controller": controller,
                    "step": step,
                    "nodes": n,
                    "rewire": rewire,
                    "seeds": seeds,
                    "goal_rate": float(len(ok) / seeds),
                    "mean": float(ok.mean()) if len(ok) else None,
                    "std": float(ok.std(ddof=1)) if len(ok) > 1 else None,
                    "min": float(ok.min()) if len(ok) else None,
                    "ratio": float(ok.mean() / optimum) if len(ok) else None,
                    "optimum": optimum,
                    "rewired_per_tree": float(np.mean(rewired)),
                    "seconds_per_tree": float(np.mean(seconds)),
                    "lengths": [None if not np.isfinite(x) else float(x) for x in arr],
                }
            )
    bar.close()
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    """The rows as a markdown table."""
    def num(x: float | None, fmt: str) -> str:
        return "-" if x is None else format(x, fmt)

    lines = [
        "| nodes | RRST* | goal path (mean ± std) | / optimum | best | goal rate | rewired | s / tree |",
        "|---:|:---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['nodes']} | {'yes' if r['rewire'] else 'no'} | {num(r['mean'], '.2f')} ± {num(r['std'], '.2f')} "
            f"| {num(r['ratio'], '.3f')} | {num(r['min'], '.2f')} | {r['goal_rate']:.0%} "
            f"| {r['rewired_per_tree']:.0f} | {r['seconds_per_tree']:.1f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="paper", choices=sorted(PuddleWorld.PRESETS))
    parser.add_argument("--controller", default="kinematic", choices=PuddleWorld.CONTROLLERS)
    parser.add_argument("--step", type=float, default=1.0, help="the controller's step (default 1, the paper's)")
    parser.add_argument("--sizes", default="3000,10000,30000,100000", help="comma-separated tree sizes")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--json", help="also write the rows to this JSON file")
    args = parser.parse_args(argv)
    try:
        sizes = [int(s) for s in args.sizes.split(",")]
    except ValueError:
        parser.error(f"--sizes must be comma-separated integers, got {args.sizes!r}")
    if args.seeds < 2 or any(n < 1 for n in sizes):
        parser.error("--seeds must be >= 2 and every size >= 1")
    started = time.perf_counter()
    rows = measure(args.preset, args.controller, args.step, sizes, args.seeds)
    print(
        f"{args.preset} preset, {args.controller} controller, step {args.step:g}, {args.seeds} seeds, uniform g; "
        f"optimum {rows[0]['optimum']:.2f}; {time.perf_counter() - started:.0f} s"
    )
    print(markdown(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
