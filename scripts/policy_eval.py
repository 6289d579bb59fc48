"""The closed-loop policy on the control MDP, measured against issue 13's targets.

For every preset and noise level and each seed: one RRTPI run (``--iterations`` x
``--samples``, the control MDP, the tree grown with the noise too), then the greedy policy's
rollout from the preset's start and from ``--starts`` random starts outside every region
(drawn from the seed), each rollout's length compared with the exact optimum from its own start
(``rrtpi_mj.optimal.optimal_path`` of the world with that start). The reacher row measures the
rollout from its start only, against its certified joint-space optimum. Writes a markdown table
(with the command) and, with ``--json``, every run's figures.

    python scripts/policy_eval.py                                   # 15 seeds, the targets' settings
    python scripts/policy_eval.py --seeds 3 --starts 20 --noise 0   # a quick look
    python scripts/policy_eval.py --out docs/results/policy.md --json docs/results/policy.json
    python scripts/policy_eval.py --seeds 5-14 --json part2.json      # more seeds, later
    python scripts/policy_eval.py --from-json policy.json,part2.json  # one table of both

Targets (issue 13): from the start >= 95 % of seeds, from random starts >= 90 % with a mean
length <= 1.2 x the optimum, with and without noise 0.1; reacher >= 90 % from the start.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from rrtpi_mj import RRTPI
from rrtpi_mj.domains import PuddleWorld, Reacher
from rrtpi_mj.errors import RRTPIError
from rrtpi_mj.optimal import optimal_path
from rrtpi_mj.policy import evaluate_policy, random_starts


def puddle_run(preset: str, controller: str, noise: float, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """One RRTPI run on a puddle preset and its policy from the start and from random starts."""
    options: dict[str, Any] = {"controller": controller, "mdp": args.mdp}
    if noise:
        options["noise_std"] = noise
    world = PuddleWorld.preset(preset, **options)
    started = time.perf_counter()
    try:
        result = RRTPI(world, samples=args.samples, seed=seed).run(args.iterations)
    except RRTPIError as exc:
        return {"preset": preset, "noise": noise, "seed": seed, "error": f"{type(exc).__name__}: {exc}"}
    seconds = time.perf_counter() - started
    policy = result.policy()

    def optimum(start: np.ndarray) -> float:
        return optimal_path(
            world.with_options(start=tuple(start.tolist()), controller="kinematic", noise_std=None)
        ).length

    from_start = evaluate_policy(policy, world.start[None], seed=seed, optimum=optimum)
    starts = random_starts(world, args.starts, np.random.default_rng([seed, 13]))
    started = time.perf_counter()
    anywhere = evaluate_policy(policy, starts, seed=seed, optimum=optimum)
    return {
        "preset": preset,
        "noise": noise,
        "seed": seed,
        "start": from_start.to_dict(),
        "random": anywhere.to_dict(),
        "random_ratios": anywhere.ratios.tolist(),
        "rrtpi_seconds": seconds,
        "rollout_seconds": time.perf_counter() - started,
    }


def reacher_run(controller: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    world = Reacher.preset("easy", controller=controller, mdp=args.mdp)
    try:
        result = RRTPI(world, samples=args.samples, seed=seed).run(args.iterations)
    except RRTPIError as exc:
        return {"preset": "reacher-easy", "noise": 0.0, "seed": seed, "error": f"{type(exc).__name__}: {exc}"}
    best = args.reacher_optimum
    evaluation = evaluate_policy(result.policy(), world.start[None], seed=seed, optimum=lambda s: best)
    return {"preset": "reacher-easy", "noise": 0.0, "seed": seed, "start": evaluation.to_dict()}


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in runs if "error" not in r]
    start_reached = [r["start"]["reach_rate"] for r in ok]
    start_ratios = [r["start"]["mean_ratio_to_optimum"] for r in ok if r["start"]["mean_ratio_to_optimum"]]
    row: dict[str, Any] = {
        "runs": len(runs),
        "failed": len(runs) - len(ok),
        "start_reach": float(np.mean(start_reached)) if ok else float("nan"),
        "start_ratio": float(np.mean(start_ratios)) if start_ratios else None,
    }
    if ok and "random" in ok[0]:
        # the mean ratio over every rollout that reached the goal, from the per-run means
        reached = np.array([r["random"]["reach_rate"] * r["random"]["starts"] for r in ok])
        means = np.array([r["random"]["mean_ratio_to_optimum"] or 0.0 for r in ok])
        worst = [r["random"]["max_ratio_to_optimum"] for r in ok if r["random"]["max_ratio_to_optimum"]]
        row["random_reach"] = float(np.mean([r["random"]["reach_rate"] for r in ok]))
        row["random_worst_seed"] = float(np.min([r["random"]["reach_rate"] for r in ok]))
        row["random_hazard"] = float(np.mean([r["random"]["hazard_rate"] for r in ok]))
        row["random_ratio"] = float(np.sum(reached * means) / np.sum(reached)) if reached.sum() else None
        row["random_ratio_worst"] = float(max(worst)) if worst else None
        row["seconds"] = float(np.mean([r["rrtpi_seconds"] for r in ok]))
    return row


def fmt(x: Any, spec: str = ".3f", pct: bool = False) -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "-"
    return f"{100 * x:.0f}%" if pct else format(x, spec)


def table(rows: list[tuple[str, float, dict[str, Any]]], args: argparse.Namespace, command: str) -> str:
    lines = [
        f"# The closed-loop policy on the {args.mdp} MDP",
        "",
        f"`{command}`",
        "",
        f"{args.controller} controller, {args.iterations} x {args.samples} samples, seeds {args.seeds}, "
        f"{args.starts} random starts per seed (outside every region, drawn from the seed). Ratios are "
        "rollout length / the exact optimum from the same start, over the rollouts that reached the goal. "
        "With noise, the tree and the rollouts are noisy.",
        "",
        "| preset | noise_std | runs | from the start: reaches goal | ratio | from random starts: reach "
        "(mean) | worst seed | ended in a puddle | mean ratio | worst ratio | RRTPI s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for preset, noise, row in rows:
        failed = f" (+{row['failed']} failed)" if row["failed"] else ""
        lines.append(
            f"| {preset} | {noise:g} | {row['runs'] - row['failed']}{failed} | {fmt(row['start_reach'], pct=True)} | "
            f"{fmt(row['start_ratio'])} | {fmt(row.get('random_reach'), pct=True)} | "
            f"{fmt(row.get('random_worst_seed'), pct=True)} | {fmt(row.get('random_hazard'), pct=True)} | "
            f"{fmt(row.get('random_ratio'))} | {fmt(row.get('random_ratio_worst'))} | "
            f"{fmt(row.get('seconds'), '.1f')} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="15", help="N: seeds 0..N-1 (default 15), or A-B: seeds A..B")
    parser.add_argument("--presets", default="paper,classic", help="puddle presets (default paper,classic)")
    parser.add_argument("--controller", default="pd", choices=("pd", "kinematic"))
    parser.add_argument("--mdp", default="control", choices=("control", "paper"))
    parser.add_argument("--starts", type=int, default=100, help="random starts per seed (default 100)")
    parser.add_argument("--noise", default="0,0.1", help="noise levels, comma-separated (default 0,0.1)")
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--samples", type=int, default=3000)
    parser.add_argument("--reacher", action=argparse.BooleanOptionalAction, default=True, help="add the reacher row")
    parser.add_argument(
        "--reacher-optimum", type=float, default=2.2774, help="the easy preset's certified optimum, rad"
    )
    parser.add_argument("--out", type=Path, default=Path("docs/results/policy.md"))
    parser.add_argument("--json", type=Path, default=None, help="also write every run's figures here")
    parser.add_argument(
        "--from-json", default=None, help="comma-separated --json files: make the table of their runs, run nothing"
    )
    args = parser.parse_args(argv)
    first, _, last = args.seeds.partition("-")
    seeds = list(range(int(first), int(last) + 1)) if last else list(range(int(first)))
    args.seeds = f"{seeds[0]}-{seeds[-1]}" if seeds else "none"
    command = shlex.join(["python", "scripts/policy_eval.py", *(sys.argv[1:] if argv is None else argv)])
    levels = [float(x) for x in args.noise.split(",") if x.strip()]
    rows: list[tuple[str, float, dict[str, Any]]] = []
    everything: list[dict[str, Any]] = []
    if args.from_json:
        commands = []
        for name in args.from_json.split(","):
            saved = json.loads(Path(name).read_text())
            commands.append(saved["command"])
            everything.extend(saved["runs"])
        groups: dict[tuple[str, float], list[dict[str, Any]]] = {}
        seen = set()
        for run in everything:  # a run found in two files counts once (the first)
            if (run["preset"], run["noise"], run["seed"]) not in seen:
                seen.add((run["preset"], run["noise"], run["seed"]))
                groups.setdefault((run["preset"], run["noise"]), []).append(run)
        rows = [(k[0].replace("reacher-easy", "reacher easy"), k[1], summarise(v)) for k, v in groups.items()]
        args.seeds = "; ".join(f"{k[0]} {k[1]:g}: {', '.join(str(r['seed']) for r in v)}" for k, v in groups.items())
        text = table(rows, args, "`, `".join(commands))
        args.out.write_text(text)
        print(text)
        return 0
    for preset in [p.strip() for p in args.presets.split(",") if p.strip()]:
        for noise in levels:
            runs = []
            for seed in seeds:
                run = puddle_run(preset, args.controller, noise, seed, args)
                runs.append(run)
                print(json.dumps({k: v for k, v in run.items() if k != "random_ratios"}), flush=True)
                if args.json is not None:  # every finished run is kept, should the rest not finish
                    args.json.write_text(json.dumps({"command": command, "runs": [*everything, *runs]}, indent=1))
            rows.append((preset, noise, summarise(runs)))
            everything.extend(runs)
            print(rows[-1], flush=True)
    if args.reacher:
        runs = []
        for seed in seeds:
            runs.append(reacher_run(args.controller, seed, args))
            print(json.dumps(runs[-1]), flush=True)
        rows.append(("reacher easy", 0.0, summarise(runs)))
        everything.extend(runs)
    text = table(rows, args, command)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    if args.json is not None:
        args.json.write_text(json.dumps({"command": command, "rows": rows, "runs": everything}, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
