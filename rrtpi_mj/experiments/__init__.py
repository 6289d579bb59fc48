"""Experiments over the library: the paper's reproduction, baselines, sweeps (local or Ray)."""

from rrtpi_mj.experiments.methods import METHODS, Job, run_job
from rrtpi_mj.experiments.reproduce import PAPER, compare_jobs, reproduce_jobs, run_experiment
from rrtpi_mj.experiments.sweep import read_results, run_sweep

__all__ = [
    "METHODS",
    "PAPER",
    "Job",
    "compare_jobs",
    "read_results",
    "reproduce_jobs",
    "run_experiment",
    "run_job",
    "run_sweep",
]
