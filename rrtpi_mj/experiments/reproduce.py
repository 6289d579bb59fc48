"""The paper's Section 5 (1 x 15000 against 5 x 3000 on the paper preset) and the baselines."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.experiments.methods import METHODS, TREE_METHODS, Job, domain_of
from rrtpi_mj.experiments.report import (
    markdown_table,
    plot_against_samples,
    plot_configurations,
    summarize,
    write_csv,
)
from rrtpi_mj.experiments.sweep import run_sweep

__all__ = ["PAPER", "compare_jobs", "configs_for", "reproduce_jobs", "run_experiment"]

#: the paper's mean tree-path lengths over 15 runs (Section 5)
PAPER = {"1x15000": 173.27, "5x3000": 147.84}
#: the paper's two configurations: (iterations, samples per iteration)
CONFIGS = ((1, 15000), (5, 3000))


def configs_for(total: int) -> tuple[tuple[int, int], ...]:
    """The paper's comparison for ``total`` transitions: 1 x total against 5 x total / 5."""
    if total < 5 or total % 5:
        raise ConfigurationError(f"the total number of transitions must be a multiple of 5, >= 5; got {total}")
    return ((1, total), (5, total // 5))


def reproduce_jobs(
    runs: int = 15,
    controller: str = "kinematic",
    configs: Sequence[tuple[int, int]] = CONFIGS,
    *,
    methods: Sequence[str] = ("rrtpi",),
    noise_levels: Sequence[float] = (0.0,),
    robot_options: Sequence[tuple[str, Any]] = (),
    **job: Any,
) -> list[Job]:
    """RRTPI (and ``methods``) on a preset (default the paper's): each configuration, noise
    level (the controller's ``noise_std``; 0 is none) and method with seeds 0 .. runs - 1."""
    return [
        Job(method, controller=controller, iterations=it, samples=n, seed=seed, robot_options=options, **job)
        for options in _noise_options(robot_options, noise_levels)
        for method in methods
        for it, n in configs
        for seed in range(runs)
    ]


def compare_jobs(
    runs: int = 5,
    controller: str = "kinematic",
    budgets: Sequence[int] = (3000, 7500, 15000),
    methods: Sequence[str] = METHODS,
    iterations: int = 5,
    *,
    noise_levels: Sequence[float] = (0.0,),
    robot_options: Sequence[tuple[str, Any]] = (),
    **job: Any,
) -> list[Job]:
    """Every method at every budget of total transitions and noise level (the controller's
    ``noise_std``; 0 is none), seeds 0 .. runs - 1. Tree methods split a budget into
    ``iterations`` trees; the FPE baselines take it in one set."""
    return [
        Job(method, controller=controller, iterations=it, samples=budget // it, seed=seed, robot_options=options, **job)
        for options in _noise_options(robot_options, noise_levels)
        for method in methods
        for it in [iterations if method in TREE_METHODS else 1]
        for budget in budgets
        for seed in range(runs)
    ]


def _noise_options(
    robot_options: Sequence[tuple[str, Any]], noise_levels: Sequence[float]
) -> list[tuple[tuple[str, Any], ...]]:
    """The robot options at each noise level, plus ``noise_std`` (none for a level of 0)."""
    return [tuple(robot_options) + ((("noise_std", float(noise)),) if noise else ()) for noise in noise_levels]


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
    from rrtpi_mj.optimal import optimal_path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = run_sweep(jobs, out / "results.jsonl", **sweep)
    reference = optimal_path(domain_of(jobs[0]))
    optimum = reference.length
    rows = summarize(records, optimum, paper)
    note = f"Optimal path length: {optimum:.2f}" + (
        "." if reference.exact else f" (the optimum lies within {reference.error_bound:.2g} below it)."
    )
    table = f"## {title}\n\n" + markdown_table(rows, optimum, note) + "\n"
    (out / "summary.md").write_text(table)
    write_csv(rows, out / "summary.csv")
    if plot == "configurations":
        plot_configurations(records, optimum, out / "plot.png", paper)
    else:
        plot_against_samples(records, optimum, out / "plot.png")
    return rows, table
