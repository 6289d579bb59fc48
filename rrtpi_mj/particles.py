"""The pdf g proportional to V, as a resampled particle set (the paper's step 2 of RRTPI)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rrtpi_mj.domains.base import StateSpace
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.validation import positive_int

__all__ = ["ParticlePdf"]


class ParticlePdf:
    """Samples from g(x) proportional to V(x) - min V, through M resampled particles.

    Build it with ``ParticlePdf.from_value``: M particles are drawn uniformly from the state
    space, weighted by ``V(x_m) - min_m V(x_m)``, normalised (uniform when V is constant on
    them), and M of them are drawn with replacement in proportion to their weights
    (multinomial resampling). A sample of g is then one resampled particle drawn uniformly,
    without jitter, as in the paper's code.

    Args:
        particles: (M, d) the resampled particle set.
        weights: (M,) the normalised weights of the uniform particles they were drawn from
            (kept for inspection).
    """

    def __init__(self, particles: np.ndarray, weights: np.ndarray | None = None) -> None:
        self.particles = np.asarray(particles, dtype=float)
        if self.particles.ndim != 2 or len(self.particles) == 0:
            raise ConfigurationError("ParticlePdf needs a non-empty (M, d) particle array")
        self.weights = weights

    @classmethod
    def from_value(
        cls,
        space: StateSpace,
        value: Callable[[np.ndarray], np.ndarray] | None,
        n_particles: int,
        rng: np.random.Generator,
    ) -> ParticlePdf:
        """The particle approximation of g proportional to ``value``.

        Args:
            space: the state space the particles are drawn from.
            value: V, mapping (M, d) states to (M,) values; None means V = 0 (uniform g).
            n_particles: M, >= 1.
            rng: the randomness (uniform draw and resampling).

        Raises:
            ConfigurationError: if n_particles < 1.
        """
        uniform = space.sample_uniform(positive_int(n_particles, "particles"), rng)
        values = np.zeros(len(uniform)) if value is None else np.asarray(value(uniform), dtype=float)
        weights = values - values.min()
        total = weights.sum()
        if not np.isfinite(total) or total <= 0:
            weights = np.full(len(uniform), 1.0 / len(uniform))
        else:
            weights = weights / total
        picks = rng.choice(len(uniform), size=len(uniform), replace=True, p=weights)
        return cls(uniform[picks], weights)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, d) samples of g: resampled particles drawn uniformly with replacement."""
        return self.particles[rng.integers(len(self.particles), size=n)]
