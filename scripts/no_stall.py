#!/usr/bin/env python
"""The reacher at the paper's budgets with the regularised particle pdf: no RRST stalls.

    python scripts/no_stall.py [--seeds 15] [--controllers pd,mink] [--configs 1x15000,5x3000]
                               [--preset easy] [--paper-seeds 0] [--out docs/results/no_stall.md]

For each controller, configuration (iterations x samples) and seed 0 .. seeds - 1 it runs
``RRTPI(Reacher.preset(preset, controller=c), samples, seed=s).run(iterations)`` with the
default ``pdf="regularized"`` and records whether ConstructRRST stalled (``RRSTStalledError``),
the tree sizes, the samples drawn per node, the samples dropped because a node already sat on
them, the goal nodes and the best path (the default rule, goal-value). With ``--paper-seeds K``
the first K seeds are also run with ``pdf="paper"`` (the paper's unjittered particles), for
comparison. One run at a time, in this process; every finished run is appended to
``OUT.jsonl`` (a rerun skips the runs already there), and the markdown table, with the
command that made it, is written to ``OUT`` after each run.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def run_one(controller: str, preset: str, iterations: int, samples: int, seed: int, pdf: str) -> dict[str, Any]:
    """One RRTPI run on the reacher, measured (a stall is a result, not a crash)."""
    from rrtpi_mj.domains.reacher import Reacher
    from rrtpi_mj.errors import RRSTStalledError
    from rrtpi_mj.rrtpi import RRTPI

    record: dict[str, Any] = dict(
        controller=controller, preset=preset, config=f"{iterations}x{samples}", seed=seed, pdf=pdf
    )
    started = time.perf_counter()
    try:
        result = RRTPI(Reacher.preset(preset, controller=controller), samples=samples, seed=seed, pdf=pdf).run(
            iterations
        )
    except RRSTStalledError as exc:
        record.update(stalled=True, error=str(exc), seconds=time.perf_counter() - started)
        return record
    history = result.history
    record.update(
        stalled=False,
        tree_sizes=[h.tree_size for h in history],
        draws_per_node=float(np.mean([h.samples_drawn / (h.tree_size - 1) for h in history])),
        already_reached=int(sum(h.already_reached for h in history)),
        goal_nodes=history[-1].goal_nodes,
        path_length=result.path_length(),
        reached_goal=bool(result.reached_goal),
        seconds=time.perf_counter() - started,
    )
    return record


def _mean(values: Sequence[float]) -> str:
    return "-" if not values else f"{np.mean(values):.2f}"


def table(records: Sequence[dict[str, Any]], command: str, planned: int) -> str:
    """The markdown report: one row per (controller, config, pdf)."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["controller"], r["config"], r["pdf"]), []).append(r)
    lines = [
        "# The reacher at the paper's budgets: no RRST stall with the regularised pdf",
        "",
        "```bash",
        command,
        "```",
        "",
        f"{len(records)} of {planned} planned runs finished (reacher, preset "
        f"{records[0]['preset'] if records else '-'}; one run at a time on the shared 2-core machine, "
        "so seconds are noisy).",
        "",
        "| controller | iterations x samples | pdf | runs | stalled | every tree complete | samples drawn per node "
        "| samples already reached (per run) | goal nodes in the last tree | best path (goal-value) reaches goal "
        "| its length, rad (mean) | seconds per run |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (controller, config, pdf), group in groups.items():
        ok = [r for r in group if not r["stalled"]]
        size = int(config.split("x")[1]) + 1
        complete = sum(all(s == size for s in r["tree_sizes"]) for r in ok)
        goal = [r["reached_goal"] for r in ok]
        lines.append(
            f"| {controller} | {config.replace('x', ' x ')} | {pdf} | {len(group)} | "
            f"{sum(r['stalled'] for r in group)} | {complete} of {len(group)} | "
            f"{_mean([r['draws_per_node'] for r in ok])} | {_mean([r['already_reached'] for r in ok])} | "
            f"{_mean([r['goal_nodes'] for r in ok])} | "
            f"{'-' if not goal else f'{np.mean(goal):.0%}'} | "
            f"{_mean([r['path_length'] for r in ok if r['reached_goal']])} | "
            f"{_mean([r['seconds'] for r in group])} |"
        )
    stalls = [r for r in records if r["stalled"]]
    if stalls:
        lines += ["", "Stalls:", ""]
        lines += [f"- {r['controller']} {r['config']} {r['pdf']} seed {r['seed']}: {r['error']}" for r in stalls]
    lines += [
        "",
        "pdf regularized (the default): each sample of g is a resampled particle plus a Gaussian offset of "
        "Silverman's bandwidth, reflected at the wrist's limits and wrapped on the shoulder "
        "(`rrtpi_mj.particles`). pdf paper: the particles themselves, as in the paper's code.",
    ]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=15, help="seeds 0 .. seeds - 1 (default 15)")
    parser.add_argument("--controllers", default="pd,mink", help="comma-separated (default pd,mink)")
    parser.add_argument("--configs", default="1x15000,5x3000", help="iterations x samples, comma-separated")
    parser.add_argument("--preset", default="easy")
    parser.add_argument("--paper-seeds", type=int, default=0, help="also run the first K seeds with pdf='paper'")
    parser.add_argument("--out", type=Path, default=Path("docs/results/no_stall.md"))
    args = parser.parse_args(argv)
    command = "python scripts/no_stall.py " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    configs = [tuple(int(x) for x in c.split("x")) for c in args.configs.split(",") if c]
    # Seed by seed, every configuration of a seed together: a run cut short keeps them balanced.
    plan = [
        (controller, it, n, seed, pdf)
        for controller in args.controllers.split(",")
        for pdf in ("regularized", "paper")
        for seed in range(args.seeds if pdf == "regularized" else min(args.paper_seeds, args.seeds))
        for it, n in configs
    ]
    jsonl = args.out.with_suffix(".jsonl")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    done: dict[str, dict[str, Any]] = {}
    if jsonl.exists():
        for line in jsonl.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done[json.dumps([r["controller"], r["preset"], r["config"], r["seed"], r["pdf"]])] = r
    for controller, it, n, seed, pdf in plan:
        key = json.dumps([controller, args.preset, f"{it}x{n}", seed, pdf])
        if key not in done:
            record = run_one(controller, args.preset, it, n, seed, pdf)
            done[key] = record
            with open(jsonl, "a") as fh:
                fh.write(json.dumps(record) + "\n")
            status = "STALLED" if record["stalled"] else f"reached goal {record['reached_goal']}"
            print(f"{controller} {it}x{n} {pdf} seed {seed}: {status}, {record['seconds']:.1f} s", flush=True)
        wanted = [
            done[json.dumps([c, args.preset, f"{i}x{s}", sd, p])]
            for c, i, s, sd, p in plan
            if json.dumps([c, args.preset, f"{i}x{s}", sd, p]) in done
        ]
        args.out.write_text(table(wanted, command, len(plan)))
    planned = [done[json.dumps([c, args.preset, f"{i}x{s}", sd, p])] for c, i, s, sd, p in plan]
    return 1 if any(r["stalled"] and r["pdf"] == "regularized" for r in planned) else 0


if __name__ == "__main__":
    sys.exit(main())
