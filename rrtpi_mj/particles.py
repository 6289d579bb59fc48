"""The pdf g proportional to V, as a resampled particle set (the paper's step 2 of RRTPI)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.state_space import StateSpace
from rrtpi_mj.validation import positive_int

__all__ = ["PDF_KINDS", "GoalBiased", "ParticlePdf", "silverman_bandwidth"]

#: How a sample of g is drawn from the resampled particles:
#: "regularized": a particle plus a Gaussian kernel offset (the regularised particle filter;
#: never runs out of distinct targets); "paper": the particle itself, as in the paper's code.
PDF_KINDS = ("regularized", "paper")


def _check_kind(kind: str) -> str:
    if kind not in PDF_KINDS:
        raise ConfigurationError(f"pdf must be one of {PDF_KINDS}, got {kind!r}")
    return kind


def silverman_bandwidth(space: StateSpace, states: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(d,) the Gaussian kernel's standard deviation per coordinate, by Silverman's rule.

    ``h_j = (4 / (d + 2)) ** (1 / (d + 4)) * n ** (-1 / (d + 4)) * sigma_j`` (Silverman 1986,
    eq. 4.14, the normal-reference rule, per coordinate as in the regularised particle filter
    of Musso, Oudjane and Le Gland 2001), where ``sigma_j`` is the weighted standard deviation
    of coordinate j over the particles and n is their effective number, Kish's
    ``1 / sum(w ** 2)`` (M for equal weights). A wrapped coordinate uses the circular standard
    deviation ``period / (2 pi) * sqrt(-2 ln R)`` (R the weighted mean resultant length). Each
    ``sigma_j`` is kept between the spread of one particle's share of the space,
    ``span_j / sqrt(12) * M ** (-1 / d)`` (the uniform particles cannot resolve g more finely,
    and a g on a single particle still gets a kernel), and that of the uniform distribution on
    the coordinate, ``span_j / sqrt(12)`` (a circular deviation has no other bound).

    Args:
        space: the state space.
        states: (M, d) the uniform particles.
        weights: (M,) their normalised weights.
    """
    states = np.asarray(states, dtype=float)
    w = np.asarray(weights, dtype=float)
    m, d = states.shape
    low, high = np.asarray(space.low), np.asarray(space.high)
    span = high - low
    sigma = np.empty(d)
    for j in range(d):
        x = states[:, j]
        if space.wrap[j]:
            angle = 2.0 * np.pi * (x - low[j]) / span[j]
            resultant = float(np.hypot(w @ np.cos(angle), w @ np.sin(angle)))
            sigma[j] = span[j] / (2.0 * np.pi) * math.sqrt(-2.0 * math.log(min(max(resultant, 1e-300), 1.0)))
        else:
            mean = float(w @ x)
            sigma[j] = math.sqrt(max(float(w @ (x - mean) ** 2), 0.0))
    uniform = span / math.sqrt(12.0)
    sigma = np.clip(sigma, uniform * m ** (-1.0 / d), uniform)
    n_eff = 1.0 / float(w @ w)
    return (4.0 / (d + 2)) ** (1.0 / (d + 4)) * n_eff ** (-1.0 / (d + 4)) * sigma


class ParticlePdf:
    """Samples from g(x) proportional to V(x) - min V, through M resampled particles.

    Build it with ``ParticlePdf.from_value``: M particles are drawn uniformly from the state
    space, weighted by ``V(x_m) - min_m V(x_m)``, normalised (uniform when V is constant on
    them), and M of them are drawn with replacement in proportion to their weights
    (multinomial resampling). A sample of g is then one resampled particle drawn uniformly,
    and, unless ``bandwidth`` is None, moved by a Gaussian offset.

    Why the offset (``kind="regularized"``, the default). The paper's code samples the
    particles themselves (``kind="paper"``): g then has at most M distinct points, about
    0.63 M after resampling a uniform set. ConstructRRST drops a sample that a node already
    sits on, and in a dense tree every particle is soon reached, so the tree stalls
    (``RRSTStalledError``).
    A fresh resample when the particles are used up would still give targets only on the M
    uniform points, so this module smooths instead, as the regularised particle filter does
    (Musso, Oudjane and Le Gland 2001): each sample is a resampled particle plus a Gaussian
    kernel offset of standard deviation ``bandwidth`` (Silverman's rule,
    ``silverman_bandwidth``). g becomes a continuous density (a kernel density estimate of
    the weighted particles), its samples are almost surely distinct, and its mass stays
    where the particles put it, blurred by about 0.2 of g's spread for M = 20000. The offset
    is reflected back into the bounds of a coordinate that does not wrap (the reflection
    method of boundary-corrected kernel density estimation: no mass is lost or piled up on
    the border) and taken modulo the period on a wrapped one. It comes from the sampling
    generator, so the same seed gives the same samples.

    Args:
        particles: (M, d) the resampled particle set.
        weights: (M,) the normalised weights of the uniform particles they were drawn from
            (kept for inspection).
        bandwidth: (d,) the kernel's standard deviation per coordinate, or None for the
            paper's unjittered samples.
        space: the state space (needed with a bandwidth, to fold samples back into it).

    Raises:
        ConfigurationError: on an empty or misshapen particle set, or a bandwidth without a
            space or of the wrong shape.
    """

    def __init__(
        self,
        particles: np.ndarray,
        weights: np.ndarray | None = None,
        *,
        bandwidth: np.ndarray | None = None,
        space: StateSpace | None = None,
    ) -> None:
        self.particles = np.asarray(particles, dtype=float)
        if self.particles.ndim != 2 or len(self.particles) == 0:
            raise ConfigurationError("ParticlePdf needs a non-empty (M, d) particle array")
        self.weights = weights
        self.bandwidth = None if bandwidth is None else np.asarray(bandwidth, dtype=float)
        if self.bandwidth is not None:
            if space is None:
                raise ConfigurationError("a ParticlePdf with a bandwidth needs the state space (space=...)")
            if self.bandwidth.shape != (self.particles.shape[1],) or not np.all(
                np.isfinite(self.bandwidth) & (self.bandwidth >= 0)
            ):
                raise ConfigurationError(
                    f"bandwidth must be {self.particles.shape[1]} finite numbers >= 0, got {bandwidth!r}"
                )
        self.space = space

    @classmethod
    def from_value(
        cls,
        space: StateSpace,
        value: Callable[[np.ndarray], np.ndarray] | None,
        n_particles: int,
        rng: np.random.Generator,
        *,
        kind: str = "regularized",
    ) -> ParticlePdf:
        """The particle approximation of g proportional to ``value``.

        Args:
            space: the state space the particles are drawn from.
            value: V, mapping (M, d) states to (M,) values; None means V = 0 (uniform g).
            n_particles: M, >= 1.
            rng: the randomness (uniform draw and resampling).
            kind: "regularized" (samples get a Silverman-rule kernel offset) or "paper"
                (samples are the particles themselves). Both draw the same particles.

        Raises:
            ConfigurationError: if n_particles < 1, or on an unknown kind.
        """
        _check_kind(kind)
        uniform = space.sample_uniform(positive_int(n_particles, "particles"), rng)
        values = np.zeros(len(uniform)) if value is None else np.asarray(value(uniform), dtype=float)
        weights = values - values.min()
        total = weights.sum()
        if not np.isfinite(total) or total <= 0:
            weights = np.full(len(uniform), 1.0 / len(uniform))
        else:
            weights = weights / total
        picks = rng.choice(len(uniform), size=len(uniform), replace=True, p=weights)
        if kind == "paper":
            return cls(uniform[picks], weights)
        return cls(uniform[picks], weights, bandwidth=silverman_bandwidth(space, uniform, weights), space=space)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, d) samples of g: resampled particles drawn uniformly with replacement, each
        moved by its kernel offset when the pdf has a bandwidth (folded into the space)."""
        picked = self.particles[rng.integers(len(self.particles), size=n)]
        if self.bandwidth is None:
            return picked
        assert self.space is not None
        return fold(self.space, picked + rng.standard_normal(picked.shape) * self.bandwidth)


class GoalBiased:
    """The mixture g' = (1 - bias) g + bias * (uniform over given goal states), as a sampler.

    What planners call goal biasing (OMPL's goal bias on a sampleable goal): a small fraction
    of the tree's samples are goal states, so that a tree in a space where the goal is a thin
    set (an arm's site in a small ball, in 6-D) reaches it at all. Each draw takes ``n``
    samples of g, one uniform number per sample and one goal index per sample, from ``rng``:
    the i-th sample depends on the draws before it only, as ConstructRRST needs.

    Args:
        sample: the base sampler of g, ``sample(n, rng) -> (n, d)``.
        goals: (G, d) goal states, G >= 1.
        bias: the fraction of goal samples, in [0, 1).
    """

    def __init__(self, sample: Any, goals: np.ndarray, bias: float) -> None:
        goals = np.asarray(goals, dtype=float)
        if goals.ndim != 2 or len(goals) == 0:
            raise ConfigurationError(f"goal states must be a non-empty (G, d) array, got shape {goals.shape}")
        if not 0 <= bias < 1:
            raise ConfigurationError(f"goal_bias must lie in [0, 1), got {bias!r}")
        self._sample = sample
        self.goals = goals
        self.bias = float(bias)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        out = np.array(self._sample(n, rng), dtype=float)
        pick = rng.uniform(size=n) < self.bias
        index = rng.integers(len(self.goals), size=n)
        out[pick] = self.goals[index[pick]]
        return out


def fold(space: StateSpace, states: np.ndarray) -> np.ndarray:
    """States moved back into the space: reflected at the bounds of a coordinate that does not
    wrap (as often as needed), taken modulo the period on a wrapped one."""
    low, high = np.asarray(space.low), np.asarray(space.high)
    span = high - low
    offset = np.mod(states - low, 2.0 * span)
    reflected = low + np.where(offset > span, 2.0 * span - offset, offset)
    reflected = np.clip(reflected, low, high)  # rounding at the fold
    return np.where(space.wrap, space.normalize(states), reflected)
