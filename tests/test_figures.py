"""The paper's figures: computed from tiny runs, with the expected artists, as PNGs of the asked size."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.image import AxesImage
from PIL import Image

from rrtpi_mj import cli
from rrtpi_mj.viz.figures import (
    FIGURES,
    FigureSpec,
    figure_best_paths,
    figure_rrst_and_value,
    figure_rrt,
    reacher_figures,
    write_figures,
)

TINY = FigureSpec(
    rrt_nodes=200,
    rrst_samples=150,
    long_samples=300,
    short_iterations=2,
    short_samples=150,
    reacher_samples=120,
    reacher_iterations=2,
    particles=500,
    size=(600, 300),
)


def lines_of(ax) -> list[LineCollection]:
    return [c for c in ax.collections if isinstance(c, LineCollection)]


def test_figure1_is_an_rrt_of_unit_steps():
    fig = figure_rrt(TINY)
    (ax,) = fig.axes
    (edges,) = lines_of(ax)
    segments = np.asarray(edges.get_segments())
    assert len(segments) == TINY.rrt_nodes  # one edge per node but the root
    lengths = np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1)
    assert lengths.max() <= 1.0 + 1e-9 and lengths.min() > 0
    starts = segments[:, 0]
    assert np.all((starts >= 0) & (starts <= 100))
    assert np.any(np.all(np.isclose(starts, [50, 50]), axis=1)), "the tree grows from (50, 50)"


def test_figure2_has_the_tree_and_the_heatmap():
    fig = figure_rrst_and_value(TINY)
    tree_ax, value_ax = fig.axes[:2]
    (edges,) = lines_of(tree_ax)
    assert len(edges.get_segments()) == TINY.rrst_samples
    images = [im for im in value_ax.get_images() if isinstance(im, AxesImage)]
    assert len(images) == 1 and images[0].get_array().shape == (200, 200)
    assert np.ptp(images[0].get_array()) > 0, "V is not constant"
    assert len(tree_ax.patches) == 2, "the puddle and the goal"


def test_figure3_draws_both_paths_on_their_trees():
    optimal = np.array([[10.0, 10.0], [50.0, 60.0], [90.0, 90.0]])
    fig = figure_best_paths(TINY, optimal=optimal)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[0].startswith(f"1 x {TINY.long_samples}") and titles[1].startswith(f"2 x {TINY.short_samples}")
    for ax, nodes in zip(fig.axes, (TINY.long_samples, TINY.short_samples), strict=True):
        assert len(lines_of(ax)[0].get_segments()) == nodes
        drawn = [
            line
            for line in ax.get_lines()
            if line.get_xydata().shape == optimal.shape and np.allclose(line.get_xydata(), optimal)
        ]
        assert drawn, "the optimal path is drawn"
        assert np.allclose(ax.get_lines()[0].get_xydata()[0], [10, 10]), "the best path starts at the start"


def test_reacher_figure_has_value_and_workspace():
    fig = reacher_figures(TINY)
    value_ax, workspace_ax = fig.axes[:2]
    assert value_ax.get_images() and value_ax.get_xlabel() == "shoulder"
    assert workspace_ax.get_xlabel() == "finger_x (m)"
    assert len(workspace_ax.patches) == 2, "target and obstacle"


def test_written_pngs_have_the_asked_size(tmp_path, capsys):
    written = write_figures(tmp_path, TINY)
    assert [p.name for p in written] == list(FIGURES)
    for path in written:
        with Image.open(path) as image:
            image.verify()
        with Image.open(path) as image:
            expected = (TINY.size[1], TINY.size[1]) if path.name == "figure1_rrt.png" else TINY.size
            assert image.size == expected, path.name
    assert not list(tmp_path.glob(".*")), "no partial files are left"


def test_figures_command(tmp_path, capsys, monkeypatch):
    import rrtpi_mj.viz.figures as figures

    monkeypatch.setattr(figures, "FIGURES", {"figure1_rrt.png": figures.figure_rrt})
    assert cli.main(["figures", "--quick", "--out", str(tmp_path), "--seed", "2"]) == 0
    assert f"wrote {tmp_path / 'figure1_rrt.png'}" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        cli.main(["figures", "--controller", "mink"])
