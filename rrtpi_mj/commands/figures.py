"""The ``figures`` command: the paper's Figures 1-3 and the reacher's, computed from a seed."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["QUICK", "figure_spec", "make_figures"]

#: the run sizes of ``quick=True``: about a tenth of the paper's samples, a fast preview
QUICK: dict[str, Any] = {
    "rrt_nodes": 300,
    "rrst_samples": 300,
    "long_samples": 1500,
    "short_samples": 300,
    "reacher_samples": 300,
    "particles": 2000,
}


def figure_spec(*, seed: int = 0, controller: str = "kinematic", quick: bool = False) -> Any:
    """The ``rrtpi_mj.viz.figures.FigureSpec``: the paper's sizes, or ``QUICK``'s with ``quick``.

    Args:
        seed: the seed of every run.
        controller: the puddle world's local controller (``"kinematic"``, the paper's, or ``"pd"``).
        quick: a tenth of the samples.
    """
    import dataclasses

    from rrtpi_mj.viz.figures import FigureSpec

    spec = FigureSpec(seed=seed, controller=controller)
    return dataclasses.replace(spec, **QUICK) if quick else spec


def make_figures(
    out: str | Path,
    *,
    seed: int = 0,
    controller: str = "kinematic",
    quick: bool = False,
    report: Callable[[Path], None] | None = None,
) -> list[Path]:
    """Compute and write every figure into ``out`` (created if missing).

    Args:
        out: the directory.
        seed, controller, quick: see ``figure_spec``.
        report: called with each figure's path once it is written.

    Returns:
        The paths written, in order.

    Raises:
        ConfigurationError: a bad controller or seed (the robot's own message).
    """
    from rrtpi_mj.viz.figures import write_figures

    spec = figure_spec(seed=seed, controller=controller, quick=quick)
    return write_figures(out, spec, report=None if report is None else lambda path: report(Path(path)))
