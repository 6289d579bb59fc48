"""Tables (markdown, CSV) and plots of sweep records, with the optimum and the paper beside."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["COLUMNS", "markdown_table", "plot_against_samples", "plot_configurations", "summarize", "write_csv"]

#: the columns of a summary row, in order
COLUMNS = (
    "method",
    "config",
    "runs",
    "tree_mean",
    "tree_std",
    "tree_goal_rate",
    "tree_ratio",
    "rollout_mean",
    "rollout_std",
    "rollout_goal_rate",
    "rollout_ratio",
    "seconds_mean",
    "paper",
)


def _stats(values: Sequence[float | None]) -> tuple[float, float]:
    x = np.asarray([v for v in values if v is not None], dtype=float)
    if not len(x):
        return math.nan, math.nan
    return float(x.mean()), float(x.std(ddof=1)) if len(x) > 1 else 0.0


def summarize(
    records: Sequence[dict[str, Any]], optimum: float, paper: dict[str, float] | None = None
) -> list[dict[str, Any]]:
    """One row per (method, config), in the order first seen: means, standard deviations
    (ddof 1), goal rates and mean-to-optimum ratios of the tree path and the rollout."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["method"], r["config"]), []).append(r)
    rows = []
    for (method, config), group in groups.items():
        tree_mean, tree_std = _stats([r["tree_path_length"] for r in group])
        roll_mean, roll_std = _stats([r["rollout_length"] for r in group])
        tree_goal = [r["tree_reached_goal"] for r in group if r["tree_reached_goal"] is not None]
        rows.append(
            {
                "method": method,
                "config": config,
                "transitions": group[0]["transitions"],
                "runs": len(group),
                "tree_mean": tree_mean,
                "tree_std": tree_std,
                "tree_goal_rate": float(np.mean(tree_goal)) if tree_goal else math.nan,
                "tree_ratio": tree_mean / optimum,
                "rollout_mean": roll_mean,
                "rollout_std": roll_std,
                "rollout_goal_rate": float(np.mean([r["rollout_reached_goal"] for r in group])),
                "rollout_ratio": roll_mean / optimum,
                "seconds_mean": float(np.mean([r["seconds"] for r in group])),
                "paper": (paper or {}).get(config, math.nan) if method == "rrtpi" else math.nan,
            }
        )
    return rows


def _fmt(x: Any, digits: int = 2) -> str:
    if isinstance(x, float):
        return "-" if math.isnan(x) else f"{x:.{digits}f}"
    return str(x)


def markdown_table(rows: Sequence[dict[str, Any]], optimum: float) -> str:
    """The summary as a markdown table."""
    head = (
        "| method | iterations x samples | runs | tree path: mean ± std (ratio to optimum) | tree path reaches goal "
        "| rollout: mean ± std (ratio) | rollout reaches goal | paper's mean | seconds per run |"
    )
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        tree = (
            "-"
            if math.isnan(r["tree_mean"])
            else f"{_fmt(r['tree_mean'])} ± {_fmt(r['tree_std'])} ({_fmt(r['tree_ratio'], 3)})"
        )
        rollout = f"{_fmt(r['rollout_mean'])} ± {_fmt(r['rollout_std'])} ({_fmt(r['rollout_ratio'], 3)})"
        goal = "-" if math.isnan(r["tree_goal_rate"]) else f"{r['tree_goal_rate']:.0%}"
        lines.append(
            f"| {r['method']} | {r['config'].replace('x', ' x ')} | {r['runs']} | {tree} | {goal} | {rollout} "
            f"| {r['rollout_goal_rate']:.0%} | {_fmt(r['paper'])} | {_fmt(r['seconds_mean'], 1)} |"
        )
    lines.append(f"\nOptimal puddle-free path: {optimum:.2f}.")
    return "\n".join(lines)


def write_csv(rows: Sequence[dict[str, Any]], path: str | Path) -> None:
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["method", "config", "transitions", *COLUMNS[2:]])
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def plot_configurations(
    records: Sequence[dict[str, Any]], optimum: float, path: str | Path, paper: dict[str, float] | None = None
) -> None:
    """Box plots of the tree-path and rollout lengths per configuration, optimum and paper marked."""
    from matplotlib.figure import Figure

    configs = list(dict.fromkeys(r["config"] for r in records))
    fig = Figure(figsize=(9, 4.2), dpi=100, layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, field, title in ((axes[0], "tree_path_length", "tree path"), (axes[1], "rollout_length", "rollout")):
        data = [[r[field] for r in records if r["config"] == c and r[field] is not None] for c in configs]
        ax.boxplot(data, tick_labels=[c.replace("x", " x ") for c in configs])
        ax.axhline(optimum, color="#1e7a2e", linestyle="--", label=f"optimum {optimum:.2f}")
        if paper and field == "tree_path_length":
            for i, c in enumerate(configs, start=1):
                if c in paper:
                    ax.scatter(
                        [i], [paper[c]], marker="D", color="#d62728", zorder=3, label="paper's mean" if i == 1 else None
                    )
        ax.set_title(f"{title} length over seeds")
        ax.set_ylabel("length")
        ax.legend(fontsize=8)
    fig.savefig(path)


def plot_against_samples(records: Sequence[dict[str, Any]], optimum: float, path: str | Path) -> None:
    """Mean length against total transitions for each method (tree path where there is one)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 4.2), dpi=100, layout="constrained")
    axes = fig.subplots(1, 2)
    methods = list(dict.fromkeys(r["method"] for r in records))
    for ax, field, title in ((axes[0], "tree_path_length", "tree path"), (axes[1], "rollout_length", "rollout")):
        for method in methods:
            mine = [r for r in records if r["method"] == method and r[field] is not None]
            budgets = sorted({r["transitions"] for r in mine})
            if not budgets:
                continue
            means = [np.mean([r[field] for r in mine if r["transitions"] == b]) for b in budgets]
            stds = [np.std([r[field] for r in mine if r["transitions"] == b]) for b in budgets]
            ax.errorbar(budgets, means, yerr=stds, marker="o", capsize=3, label=method)
        ax.axhline(optimum, color="#1e7a2e", linestyle="--", label="optimum")
        ax.set_xlabel("total transitions")
        ax.set_ylabel(f"mean {title} length")
        ax.set_title(f"{title} length against samples")
        ax.legend(fontsize=8)
    fig.savefig(path)
