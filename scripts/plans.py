#!/usr/bin/env python
"""Plans against the optimum: RRTPI, then ``result.plan()``, on many seeds (a script, not a test).

    python scripts/plans.py [--seeds 0-14] [--configs puddle:paper:kinematic,...] [--iterations 5]
                            [--samples 3000] [--best goal-value] [--starts K] [--no-policy] [--workers 2]
                            [--out docs/results/plans.md] [--jsonl runs/plans.jsonl]

For each configuration (robot:preset:controller) and seed it runs
``RRTPI(Robot.preset(preset, controller=c), samples, seed=s, best=best).run(iterations)`` and
``result.plan(seed=s)`` (``starts=K`` and ``policy=False`` where given), and compares the tree
path (``result.best_path()``) and the plan with the optimum (``rrtpi_mj.optimal.optimal_path``:
exact for the puddle world's boxes, bracketed for capsules, the certified joint-space optimum
for the reacher). It writes
one JSON line per run (``--jsonl``, as runs finish) and a markdown table with the command
(``--out``). Targets (issue 13): plan <= 1.05 x the optimum on the puddle presets with the goal
reached on every seed; <= 1.15 x on the reacher.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_CONFIGS = ",".join(
    [
        "puddle:paper:kinematic",
        "puddle:paper:pd",
        "puddle:classic:kinematic",
        "puddle:classic:pd",
        "reacher:easy:pd",
        "reacher:easy:mink",
    ]
)
#: the issue's targets: the largest plan / optimum ratio on every seed
TARGETS = {"puddle": 1.05, "reacher": 1.15}


def parse_seeds(text: str) -> list[int]:
    seeds: list[int] = []
    for part in text.split(","):
        if "-" in part:
            lo, hi = part.split("-")
            seeds.extend(range(int(lo), int(hi) + 1))
        else:
            seeds.append(int(part))
    return seeds


def build(robot: str, preset: str, controller: str) -> Any:
    from rrtpi_mj.domains import PuddleWorld, Reacher

    cls = {"puddle": PuddleWorld, "reacher": Reacher}[robot]
    return cls.preset(preset, controller=controller)


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    """One RRTPI run and its plan; a crash is recorded, not raised."""
    from rrtpi_mj import RRTPI

    record = dict(job)
    try:
        world = build(job["robot"], job["preset"], job["controller"])
        started = time.perf_counter()
        result = RRTPI(world, job["samples"], seed=job["seed"], best=job["best"]).run(job["iterations"])
        record["rrtpi_seconds"] = time.perf_counter() - started
        record["tree_length"] = result.path_length()
        record["tree_reached_goal"] = bool(result.reached_goal)
        options = {} if job["starts"] is None else {"starts": job["starts"]}
        plan = result.plan(seed=job["seed"], policy=job["policy"], **options)
        record.update({f"plan_{k}": v for k, v in plan.summary().items()})
        if job.get("compare_tree_only"):  # the same tree, planned from tree paths alone
            alone = result.plan(seed=job["seed"], policy=False, **options)
            record.update({f"tree_only_{k}": v for k, v in alone.summary().items()})
    except Exception as exc:  # recorded: a table row shows it
        record["error"] = f"{type(exc).__name__}: {exc}"
    return record


def _key(record: dict[str, Any]) -> tuple[Any, ...]:
    return record["robot"], record["preset"], record["controller"], record["iterations"], record["samples"]


def table(records: list[dict[str, Any]], optima: dict[str, float], command: str) -> str:
    lines = [
        "# Plans against the optimum",
        "",
        "Command: " + ", ".join(f"`{c.strip()}`" for c in command.split(" ; ")),
        "",
        "Tree path: `result.best_path()`; plan: `result.plan()` (rrtpi_mj/plan.py). Ratios are to the optimum "
        "(`rrtpi_mj.optimal.optimal_path`): puddle lengths in paper units, reacher lengths in radians of joint space.",
        "",
        "| robot | preset | controller | iterations x samples | runs | optimum | tree path / optimum (mean) | "
        "tree path reaches goal | plan: mean ± std | plan / optimum: mean | max | plan reaches goal | target | met | "
        "plans kept from the policy's rollout | plan seconds (mean) | RRTPI seconds (mean) |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|---:|---:|---:|",
    ]
    keys = sorted({(r["robot"], r["preset"], r["controller"], r["iterations"], r["samples"]) for r in records})
    for key in keys:
        rows = [r for r in records if (r["robot"], r["preset"], r["controller"], r["iterations"], r["samples"]) == key]
        ok = [r for r in rows if "error" not in r]
        failed = len(rows) - len(ok)
        opt = optima[f"{key[0]}:{key[1]}"]
        runs = f"{len(ok)}" + (f" (+{failed} failed)" if failed else "")
        if not ok:
            lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} x {key[4]} | {runs} | {opt:.4f} |" + " - |" * 11)
            continue
        tree = np.array([r["tree_length"] for r in ok]) / opt
        plan = np.array([r["plan_length"] for r in ok])
        spread = plan.std(ddof=1) if len(plan) > 1 else 0.0
        ratio = plan / opt
        reached = np.array([r["plan_reached_goal"] for r in ok])
        target = TARGETS[key[0]]
        met = bool(np.all(ratio <= target) and reached.all() and not failed)
        lines.append(
            f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} x {key[4]} | {runs} | {opt:.4f} | {tree.mean():.3f} | "
            f"{np.mean([r['tree_reached_goal'] for r in ok]):.0%} | {plan.mean():.3f} ± {spread:.3f} | "
            f"{ratio.mean():.3f} | {ratio.max():.3f} | {reached.mean():.0%} | <= {target} | {'yes' if met else 'no'} | "
            f"{sum(r.get('plan_source') == 'policy' for r in ok)} of {len(ok)} | "
            f"{np.mean([r['plan_seconds'] for r in ok]):.1f} | {np.mean([r['rrtpi_seconds'] for r in ok]):.1f} |"
        )
    compared = [r for r in records if "tree_only_length" in r]
    if compared:
        lines += [
            "",
            "The same trees planned from tree paths alone (`result.plan(seed=s, policy=False)`):",
            "",
            "| robot | preset | controller | runs | plan / optimum: mean | max | within the target | extensions (mean) "
            "| with the policy start: extensions (mean) |",
            "|---|---|---|---:|---:|---:|---:|---:|---:|",
        ]
        for key in keys:
            rows = [r for r in compared if _key(r) == key]
            if not rows:
                continue
            opt = optima[f"{key[0]}:{key[1]}"]
            ratio = np.array([r["tree_only_length"] for r in rows]) / opt
            within = int(np.sum((ratio <= TARGETS[key[0]]) & np.array([r["tree_only_reached_goal"] for r in rows])))
            lines.append(
                f"| {key[0]} | {key[1]} | {key[2]} | {len(rows)} | {ratio.mean():.3f} | {ratio.max():.3f} | "
                f"{within} of {len(rows)} | {np.mean([r['tree_only_extensions'] for r in rows]):.0f} | "
                f"{np.mean([r['plan_extensions'] for r in rows]):.0f} |"
            )
    errors = [r for r in records if "error" in r]
    if errors:
        lines += ["", "Failed runs:", ""] + [
            f"- {r['robot']} {r['preset']} {r['controller']} seed {r['seed']}: {r['error']}" for r in errors
        ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="0-14")
    parser.add_argument("--configs", default=DEFAULT_CONFIGS, help="robot:preset:controller, comma-separated")
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--samples", type=int, default=3000)
    parser.add_argument("--best", default="goal-value", help="the best-node rule of the tree path")
    parser.add_argument(
        "--starts", type=int, default=None, help="tree paths planned from (Result.plan's starts; default its own)"
    )
    parser.add_argument(
        "--no-policy", action="store_true", help="plan from tree paths only (Result.plan's policy=False)"
    )
    parser.add_argument(
        "--compare-tree-only",
        action="store_true",
        help="also plan each tree from tree paths alone (policy=False) and report it beside",
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="docs/results/plans.md")
    parser.add_argument("--jsonl", default="runs/plans.jsonl")
    parser.add_argument(
        "--tables-from",
        default=None,
        metavar="FILES",
        help="run nothing: make the table from these comma-separated JSON-lines files of earlier runs",
    )
    parser.add_argument(
        "--commands", nargs="*", default=None, help="with --tables-from: the commands that wrote them, for the table"
    )
    args = parser.parse_args(argv)
    given = argv if argv is not None else sys.argv[1:]
    command = "python scripts/plans.py " + " ".join(shlex.quote(a) for a in given)

    from rrtpi_mj.optimal import optimal_path

    if args.tables_from:
        records = [json.loads(line) for f in args.tables_from.split(",") for line in Path(f).read_text().splitlines()]
        configs = sorted({(r["robot"], r["preset"], r["controller"]) for r in records})
        optima = {f"{r}:{p}": optimal_path(build(r, p, c)).length for r, p, c in configs}
        text = table(records, optima, " ; ".join(args.commands or [command]))
        Path(args.out).write_text(text)
        print(text)
        return 0
    configs = [c.split(":") for c in args.configs.split(",")]
    optima = {}
    for robot, preset, controller in configs:
        if f"{robot}:{preset}" not in optima:
            optima[f"{robot}:{preset}"] = optimal_path(build(robot, preset, controller)).length
    jobs = [
        dict(
            robot=r,
            preset=p,
            controller=c,
            seed=s,
            iterations=args.iterations,
            samples=args.samples,
            best=args.best,
            starts=args.starts,
            policy=not args.no_policy,
            compare_tree_only=args.compare_tree_only,
        )
        for r, p, c in configs
        for s in parse_seeds(args.seeds)
    ]
    jsonl = Path(args.jsonl)
    jsonl.parent.mkdir(parents=True, exist_ok=True)
    records: list[dict[str, Any]] = []
    started = time.perf_counter()
    with jsonl.open("w") as log, ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(run_one, job) for job in jobs]
        for future in as_completed(futures):
            record = future.result()
            records.append(record)
            log.write(json.dumps(record) + "\n")
            log.flush()
            what = record.get("error") or (
                f"tree {record['tree_length']:.3f} plan {record['plan_length']:.3f} "
                f"({record['plan_length'] / optima[record['robot'] + ':' + record['preset']]:.3f}) "
                f"goal {record['plan_reached_goal']} {record['plan_seconds']:.1f}s"
            )
            print(
                f"[{len(records)}/{len(jobs)} {time.perf_counter() - started:.0f}s] {record['robot']} "
                f"{record['preset']} {record['controller']} seed {record['seed']}: {what}",
                flush=True,
            )
    text = table(records, optima, command)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)
    return 1 if any("error" in r for r in records) else 0


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
