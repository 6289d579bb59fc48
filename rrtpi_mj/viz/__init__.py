"""Figures and (later) videos of runs; the algorithm never imports this package."""

from rrtpi_mj.viz.plots import draw_regions, plot_path, plot_tree, plot_value, save_run_figures

__all__ = ["draw_regions", "plot_path", "plot_tree", "plot_value", "save_run_figures"]
