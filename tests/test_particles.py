"""Tests of ParticlePdf: resampled particle frequencies follow V - min V, seeding, and errors."""

from __future__ import annotations

import numpy as np
import pytest

from rrtpi_mj.domains.base import StateSpace
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.particles import ParticlePdf

SPACE = StateSpace((0.0, 0.0), (4.0, 2.0))
M = 40000


def three_levels(states: np.ndarray) -> np.ndarray:
    """V = 2 for x < 1, 5 for 1 <= x < 3, 3 for x >= 3 (areas 2, 4, 2 of the 4 x 2 box)."""
    x = states[:, 0]
    return np.where(x < 1.0, 2.0, np.where(x < 3.0, 5.0, 3.0))


def tolerance(p: float, n: int, k: float = 4.0) -> float:
    """k standard errors of a fraction from a uniform draw followed by multinomial resampling.

    Each stage contributes at most p (1 - p) / n to the variance.
    """
    return k * np.sqrt(2.0 * max(p * (1.0 - p), 1.0 / n) / n)


def test_frequencies_follow_weights():
    pdf = ParticlePdf.from_value(SPACE, three_levels, M, np.random.default_rng(0))
    x = pdf.particles[:, 0]
    assert pdf.particles.shape == (M, 2)
    # Weights V - min V are 0, 3 and 1; the normaliser is 0 * 2 + 3 * 4 + 1 * 2 = 14.
    expected = {"left": 0.0, "middle": 3.0 * 4.0 / 14.0, "right": 1.0 * 2.0 / 14.0}
    got = {
        "left": np.mean(x < 1.0),
        "middle": np.mean((x >= 1.0) & (x < 3.0)),
        "right": np.mean(x >= 3.0),
    }
    # The minimum level has weight exactly 0: no particle is ever resampled there.
    assert got["left"] == 0.0
    for name in ("middle", "right"):
        assert abs(got[name] - expected[name]) < tolerance(expected[name], M), (name, got, expected)
    # Within a level the resampled particles are uniform: y has mean 1, x in (1, 3) has mean 2.
    mid = x[(x >= 1.0) & (x < 3.0)]
    assert abs(mid.mean() - 2.0) < 4 * np.sqrt(2 * (4.0 / 12.0) / len(mid))
    assert abs(pdf.particles[:, 1].mean() - 1.0) < 4 * np.sqrt(2 * (4.0 / 12.0) / M)


def test_stored_weights_are_normalised_value_minus_min():
    pdf = ParticlePdf.from_value(SPACE, three_levels, 5000, np.random.default_rng(1))
    w = np.asarray(pdf.weights)
    assert w.shape == (5000,)
    assert np.all(w >= 0)
    assert w.sum() == pytest.approx(1.0, abs=1e-12)
    levels = np.unique(np.round(w / w.max(), 12))
    np.testing.assert_allclose(levels, [0.0, 1.0 / 3.0, 1.0])


def test_frequencies_with_negative_values():
    # Only differences matter: shifting V by a constant changes nothing.
    shifted = ParticlePdf.from_value(SPACE, lambda s: three_levels(s) - 100.0, M, np.random.default_rng(2))
    plain = ParticlePdf.from_value(SPACE, three_levels, M, np.random.default_rng(2))
    np.testing.assert_array_equal(shifted.particles, plain.particles)


def test_continuous_value():
    # V = x on [0, 4]: g(x) = x / 8, P(x > 2) = 1 - 4 / 16 = 3 / 4, E[x] = 8 / 3.
    pdf = ParticlePdf.from_value(SPACE, lambda s: s[:, 0], M, np.random.default_rng(3))
    x = pdf.particles[:, 0]
    assert abs(np.mean(x > 2.0) - 0.75) < tolerance(0.75, M)
    var = 8.0 - (8.0 / 3.0) ** 2  # E[x^2] = 8
    assert abs(x.mean() - 8.0 / 3.0) < 4 * np.sqrt(2 * 16.0 / 12.0 / M + var / M)


def check_uniform(particles: np.ndarray) -> None:
    n = len(particles)
    assert np.all(SPACE.contains(particles))
    sd = np.sqrt(2 * np.array([16.0, 4.0]) / 12.0 / n)
    assert np.all(np.abs(particles.mean(axis=0) - [2.0, 1.0]) < 4 * sd)
    right = particles[:, 0] >= 2.0
    top = particles[:, 1] >= 1.0
    for quadrant in (right & top, right & ~top, ~right & top, ~right & ~top):
        assert abs(quadrant.mean() - 0.25) < tolerance(0.25, n)


def test_constant_value_is_uniform():
    pdf = ParticlePdf.from_value(SPACE, lambda s: np.full(len(s), 7.5), M, np.random.default_rng(4))
    check_uniform(pdf.particles)
    np.testing.assert_allclose(pdf.weights, 1.0 / M)


def test_none_value_is_uniform():
    pdf = ParticlePdf.from_value(SPACE, None, M, np.random.default_rng(5))
    check_uniform(pdf.particles)
    np.testing.assert_allclose(pdf.weights, 1.0 / M)


def test_value_called_on_uniform_states():
    seen = []

    def spy(states):
        seen.append(np.array(states))
        return three_levels(states)

    ParticlePdf.from_value(SPACE, spy, 2000, np.random.default_rng(6))
    assert len(seen) == 1
    states = seen[0]
    assert states.shape == (2000, 2)
    assert np.all(SPACE.contains(states))
    check_uniform_loose = np.abs(states.mean(axis=0) - [2.0, 1.0]) < [0.2, 0.1]
    assert check_uniform_loose.all()


def test_particles_are_drawn_from_the_uniform_set():
    seen = []

    def spy(states):
        seen.append(np.array(states))
        return states[:, 0] ** 2

    pdf = ParticlePdf.from_value(SPACE, spy, 500, np.random.default_rng(7))
    uniform = {tuple(row) for row in seen[0]}
    assert all(tuple(row) in uniform for row in pdf.particles)


def test_same_seed_same_particles_different_seed_different():
    a = ParticlePdf.from_value(SPACE, three_levels, 1000, np.random.default_rng(42))
    b = ParticlePdf.from_value(SPACE, three_levels, 1000, np.random.default_rng(42))
    c = ParticlePdf.from_value(SPACE, three_levels, 1000, np.random.default_rng(43))
    np.testing.assert_array_equal(a.particles, b.particles)
    assert not np.array_equal(a.particles, c.particles)
    rng1, rng2 = np.random.default_rng(9), np.random.default_rng(9)
    np.testing.assert_array_equal(a.sample(100, rng1), a.sample(100, rng2))


def test_does_not_touch_global_random_state():
    # The legacy global generator is what must stay untouched.
    np.random.seed(1234)  # noqa: NPY002
    before = np.random.get_state()  # noqa: NPY002
    pdf = ParticlePdf.from_value(SPACE, three_levels, 3000, np.random.default_rng(0))
    pdf.sample(100, np.random.default_rng(1))
    after = np.random.get_state()  # noqa: NPY002
    assert before[0] == after[0]
    np.testing.assert_array_equal(before[1], after[1])
    assert before[2:] == after[2:]


def test_sample_draws_particles():
    pdf = ParticlePdf.from_value(SPACE, three_levels, 300, np.random.default_rng(10))
    draws = pdf.sample(5000, np.random.default_rng(11))
    assert draws.shape == (5000, 2)
    particles = {tuple(row) for row in pdf.particles}
    assert all(tuple(row) in particles for row in draws)
    # Uniform over the particle list: each row index appears about 5000 / 300 times.
    _, counts = np.unique(draws, axis=0, return_counts=True)
    assert len(counts) > 0.9 * len({tuple(r) for r in pdf.particles})


def test_single_particle():
    pdf = ParticlePdf.from_value(SPACE, three_levels, 1, np.random.default_rng(0))
    assert pdf.particles.shape == (1, 2)
    np.testing.assert_allclose(pdf.weights, [1.0])


def test_three_dimensional_space():
    space = StateSpace((0.0, -1.0, 10.0), (1.0, 1.0, 12.0))
    pdf = ParticlePdf.from_value(space, lambda s: (s[:, 2] > 11.0).astype(float), M, np.random.default_rng(12))
    assert pdf.particles.shape == (M, 3)
    assert np.all(pdf.particles[:, 2] > 11.0)
    assert np.all(space.contains(pdf.particles))


@pytest.mark.parametrize("n", [0, -1, -100, 2.5, 0.5])
def test_invalid_particle_count(n):
    with pytest.raises(ConfigurationError, match="integer >= 1"):
        ParticlePdf.from_value(SPACE, None, n, np.random.default_rng(0))


def test_integral_float_count_is_accepted():
    pdf = ParticlePdf.from_value(SPACE, None, 10.0, np.random.default_rng(0))
    assert pdf.particles.shape == (10, 2)


@pytest.mark.parametrize("particles", [np.empty((0, 2)), np.zeros(3), np.zeros((2, 2, 2))])
def test_constructor_rejects_bad_particles(particles):
    with pytest.raises(ConfigurationError, match="non-empty"):
        ParticlePdf(particles)
