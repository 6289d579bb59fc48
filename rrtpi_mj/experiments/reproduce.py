"""The paper's Section 5 (1 x 15000 against 5 x 3000 on the paper preset) and the baselines."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rrtpi_mj.experiments.methods import METHODS, Job
from rrtpi_mj.experiments.report import (
    markdown_table,
    plot_against_samples,
    plot_configurations,
    summarize,
    write_csv,
)
from rrtpi_mj.experiments.sweep import run_sweep

__all__ = ["PAPER", "compare_jobs", "reproduce_jobs", "run_experiment"]

#: the paper's mean tree-path lengths over 15 runs (Section 5)
PAPER = {"1x15000": 173.27, "5x3000": 147.84}
#: the paper's two configurations: (iterations, samples per iteration)
CONFIGS = ((1, 15000), (5, 3000))


def reproduce_jobs(
    runs: int = 15, controller: str = "kinematic", configs: Sequence[tuple[int, int]] = CONFIGS, **job: Any
) -> list[Job]:
    """RRTPI on the paper preset: each configuration with seeds 0 .. runs - 1."""
    return [
        Job("rrtpi", controller=controller, iterations=it, samples=n, seed=seed, **job)
        for it, n in configs
        for seed in range(runs)
    ]


def compare_jobs(
    runs: int = 5,
    controller: str = "kinematic",
    budgets: Sequence[int] = (3000, 7500, 15000),
    methods: Sequence[str] = METHODS,
    iterations: int = 5,
    **job: Any,
) -> list[Job]:
    """Every method at every budget of total transitions, seeds 0 .. runs - 1. Tree methods
    split a budget into ``iterations`` trees; the FPE baselines take it in one set."""
    jobs = []
    for method in methods:
        for budget in budgets:
            it = iterations if method in ("rrtpi", "uniform", "extra-trees") else 1
            for seed in range(runs):
                jobs.append(Job(method, controller=controller, iterations=it, samples=budget // it, seed=seed, **job))
    return jobs


def run_experiment(
    jobs: Sequence[Job],
    out_dir: str | Path,
    *,
    title: str,
    plot: str = "configurations",
    paper: dict[str, float] | None = None,
    **sweep: Any,
) -> tuple[list[dict[str, Any]], str]:
    """Run (or resume) the sweep into ``out_dir/results.jsonl`` and write summary.md,
    summary.csv and a plot (``plot.png``). Returns the summary rows and the markdown."""
    from rrtpi_mj.domains import robot_class
    from rrtpi_mj.optimal import optimal_path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = run_sweep(jobs, out / "results.jsonl", **sweep)
    first = jobs[0]
    optimum = optimal_path(robot_class(first.robot).preset(first.preset, controller="kinematic")).length
    rows = summarize(records, optimum, paper)
    table = f"## {title}\n\n" + markdown_table(rows, optimum) + "\n"
    (out / "summary.md").write_text(table)
    write_csv(rows, out / "summary.csv")
    if plot == "configurations":
        plot_configurations(records, optimum, out / "plot.png", paper)
    else:
        plot_against_samples(records, optimum, out / "plot.png")
    return rows, table
