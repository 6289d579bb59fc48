"""Matplotlib figures of a run: the tree over the world, V as a heatmap, the best path."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from rrtpi_mj.domains.base import Domain, Terminal
from rrtpi_mj.rrst import Tree

__all__ = [
    "draw_regions",
    "plot_path",
    "plot_tree",
    "plot_value",
    "save_run_figures",
    "value_grid",
]

REGION_STYLE = {
    Terminal.GOAL: dict(facecolor="#3cb44b", edgecolor="#1e7a2e", alpha=0.55, label="goal"),
    Terminal.HAZARD: dict(facecolor="#6b7080", edgecolor="#3d404a", alpha=0.55, label="puddle"),
}


def _limits(ax: Axes, domain: Domain) -> None:
    low, high = domain.space.low, domain.space.high
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_aspect("equal")
    names = domain.state_names or ("s0", "s1")
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])


def draw_regions(ax: Axes, domain: Domain) -> None:
    """Draw the domain's terminal regions (if it has ``regions``) as filled polygons."""
    seen: set[Terminal] = set()
    for region, code in getattr(domain, "regions", []):
        style = dict(REGION_STYLE[Terminal(code)])
        if code in seen:
            style.pop("label")
        seen.add(Terminal(code))
        ax.add_patch(Polygon(region.outline(128), closed=True, zorder=1, **style))


def plot_tree(
    ax: Axes, domain: Domain, tree: Tree, node_values: np.ndarray | None = None, *, color: str = "#1f4e9c"
) -> None:
    """Draw the tree's edges, in ``color`` or coloured by V at the child if ``node_values`` is given."""
    child = np.arange(1, len(tree))
    a = tree.states[tree.parents[child]][:, :2]
    b = tree.states[child][:, :2]
    # Edges that wrap around a periodic coordinate would cross the whole plot: drop them.
    short = np.all(np.abs(b - a) < 0.5 * (np.asarray(domain.space.high) - domain.space.low)[:2], axis=1)
    segments = np.stack([a[short], b[short]], axis=1)
    lines = LineCollection(list(segments), linewidths=0.5, zorder=2)
    if node_values is None:
        lines.set_color(color)
    else:
        lines.set_array(np.asarray(node_values)[child][short])
        lines.set_cmap("viridis")
    ax.add_collection(lines)
    for code, marker, color in ((Terminal.GOAL, "o", "#1e7a2e"), (Terminal.HAZARD, "x", "#b0302a")):
        pts = tree.states[tree.terminal == code]
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], s=6, marker=marker, color=color, zorder=3, linewidths=0.6)
    ax.scatter(tree.states[0, 0], tree.states[0, 1], s=40, color="black", marker="*", zorder=4, label="start")
    _limits(ax, domain)
    if node_values is not None:
        ax.figure.colorbar(lines, ax=ax, label="V at node", shrink=0.8)


def value_grid(domain: Domain, value: Any, resolution: int = 200) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """V on a resolution x resolution grid over the first two coordinates.

    Returns:
        xs (R,), ys (R,), values (R, R) indexed [y, x].
    """
    low, high = domain.space.low, domain.space.high
    xs = np.linspace(low[0], high[0], resolution)
    ys = np.linspace(low[1], high[1], resolution)
    gx, gy = np.meshgrid(xs, ys)
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    return xs, ys, np.asarray(value(grid)).reshape(resolution, resolution)


def plot_value(ax: Axes, domain: Domain, value: Any, resolution: int = 200) -> None:
    """V as a heatmap over the state space, with the regions outlined."""
    xs, ys, grid = value_grid(domain, value, resolution)
    image = ax.imshow(
        grid, origin="lower", extent=(xs[0], xs[-1], ys[0], ys[-1]), cmap="viridis", aspect="equal", zorder=0
    )
    for region, _code in getattr(domain, "regions", []):
        ax.add_patch(Polygon(region.outline(128), closed=True, fill=False, edgecolor="white", linewidth=1.0))
    _limits(ax, domain)
    ax.figure.colorbar(image, ax=ax, label="V", shrink=0.8)


def plot_path(ax: Axes, domain: Domain, path: np.ndarray, *, color: str = "#d62728", label: str | None = None) -> None:
    """Draw a path of states (K, d) over the first two coordinates."""
    path = np.asarray(path)
    ax.plot(path[:, 0], path[:, 1], color=color, linewidth=2.0, zorder=5, label=label)
    ax.scatter(path[-1, 0], path[-1, 1], color=color, s=30, zorder=6)
    _limits(ax, domain)


def save_run_figures(result: Any, out_dir: str | Path, *, dpi: int = 110) -> list[Path]:
    """Write tree.png, value.png and best_path.png for a Result into ``out_dir``.

    Returns:
        The paths written.
    """
    out_dir = Path(out_dir)
    domain = result.domain
    tree = result.trees[-1]
    node_values = result.values[-1](tree.states)
    path = result.best_path()
    length = result.path_length()
    n_it = len(result.trees)
    written = []

    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot()
    draw_regions(ax, domain)
    plot_tree(ax, domain, tree, node_values)
    ax.set_title(f"RRST of iteration {n_it}: {len(tree)} nodes")
    written.append(out_dir / "tree.png")
    fig.savefig(written[-1], dpi=dpi, bbox_inches="tight")

    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot()
    plot_value(ax, domain, result.values[-1])
    ax.set_title(f"V after iteration {n_it}")
    written.append(out_dir / "value.png")
    fig.savefig(written[-1], dpi=dpi, bbox_inches="tight")

    fig = Figure(figsize=(6.0, 5.6))
    ax = fig.add_subplot()
    draw_regions(ax, domain)
    plot_tree(ax, domain, tree, color="#b8c4d6")
    plot_path(ax, domain, path, label=f"best path ({result.rule}): {length:.2f}")
    ax.legend(loc="lower right", fontsize=8)
    reached = "reaches" if result.reached_goal else "does not reach"
    ax.set_title(f"Best tree path, length {length:.2f}, {reached} the goal")
    written.append(out_dir / "best_path.png")
    fig.savefig(written[-1], dpi=dpi, bbox_inches="tight")
    return written
