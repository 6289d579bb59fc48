"""Tests of ParticlePdf: resampled particle frequencies follow V - min V, the regularised sampler's
frequencies follow its kernel mixture, the paper's sampling, seeding, and errors."""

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
    pdf = ParticlePdf.from_value(SPACE, three_levels, 300, np.random.default_rng(10), kind="paper")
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


# -- the regularised sampler (kind="regularized", the default) and the paper's (kind="paper") --

WRAPPED = StateSpace((-np.pi, 0.0), (np.pi, 2.0), wrap=(True, False))


def folded_normal_mass(mu: np.ndarray, h: float, a: float, b: float, low: float, high: float, wrap: bool) -> np.ndarray:
    """P(fold(x) in [a, b]) for x ~ N(mu, h^2): the images of [a, b] under the reflections
    at the bounds (or the translations by the period), summed; computed from the normal CDF."""
    from scipy.stats import norm

    span = high - low
    mu = np.asarray(mu, dtype=float)
    total = np.zeros_like(mu)
    for k in range(-4, 5):
        if wrap:
            pieces = [(a + k * span, b + k * span)]
        else:
            base = low + 2 * k * span
            pieces = [(base + a - low, base + b - low), (base + 2 * span - (b - low), base + 2 * span - (a - low))]
        for lo, hi in pieces:
            total += norm.cdf((hi - mu) / h) - norm.cdf((lo - mu) / h)
    return total


def bucket_masses(space: StateSpace, centres: np.ndarray, weights: np.ndarray, h: np.ndarray, edges) -> np.ndarray:
    """(bx, by) the exact probability of each bucket under the folded Gaussian mixture."""
    px = [
        folded_normal_mass(centres[:, 0], h[0], a, b, space.low[0], space.high[0], space.wrap[0])
        for a, b in zip(edges[0][:-1], edges[0][1:], strict=True)
    ]
    py = [
        folded_normal_mass(centres[:, 1], h[1], a, b, space.low[1], space.high[1], space.wrap[1])
        for a, b in zip(edges[1][:-1], edges[1][1:], strict=True)
    ]
    return np.array([[float(weights @ (x * y)) for y in py] for x in px])


@pytest.mark.parametrize("space", [SPACE, WRAPPED], ids=["box", "wrapped"])
def test_kernel_samples_follow_their_mixture(space):
    """Given the particles, a sample is a folded Gaussian mixture over them: bucket counts
    against the exact bucket masses from the normal CDF, by a chi-square test."""
    from scipy.stats import chisquare

    low, high = np.asarray(space.low), np.asarray(space.high)
    # Particles next to every border, so that reflection (or wrap) carries much of the mass.
    particles = low + (high - low) * np.array([[0.02, 0.5], [0.97, 0.95], [0.5, 0.03], [0.3, 0.6], [0.97, 0.95]])
    h = 0.15 * (high - low)
    pdf = ParticlePdf(particles, bandwidth=h, space=space)
    n = 200_000
    draws = pdf.sample(n, np.random.default_rng(20))
    assert np.all(space.contains(draws))
    assert np.all((draws >= low) & (draws <= high))  # wrapped ones too: normalised into [low, high)
    edges = [np.linspace(low[j], high[j], 9) for j in range(2)]
    counts, _, _ = np.histogram2d(draws[:, 0], draws[:, 1], bins=edges)
    masses = bucket_masses(space, particles, np.full(len(particles), 1 / len(particles)), h, edges)
    assert masses.sum() == pytest.approx(1.0, abs=1e-9)
    result = chisquare(counts.ravel(), masses.ravel() * n)
    assert result.pvalue > 1e-3, result


def test_regularized_frequencies_follow_g():
    """Marginally (over the uniform draw and the resampling) a sample lands in a bucket with
    probability sum_i w_i K_h(bucket - u_i): computed from V's weights on the uniform particles."""
    seen = []

    def spy(states):
        seen.append(np.array(states))
        return three_levels(states)

    m = 20_000
    pdf = ParticlePdf.from_value(SPACE, spy, m, np.random.default_rng(21))
    uniform, w = seen[0], np.asarray(pdf.weights)
    draws = pdf.sample(100_000, np.random.default_rng(22))
    edges = [np.array([0.0, 1.0, 2.0, 3.0, 4.0]), np.array([0.0, 1.0, 2.0])]
    counts, _, _ = np.histogram2d(draws[:, 0], draws[:, 1], bins=edges)
    expected = bucket_masses(SPACE, uniform, w, pdf.bandwidth, edges)
    got = counts / len(draws)
    # Two stages of sampling (resampling M, then drawing n): each adds at most p (1 - p) / size.
    for p_exp, p_got in zip(expected.ravel(), got.ravel(), strict=True):
        sd = np.sqrt(p_exp * (1 - p_exp) * (1 / m + 1 / len(draws)))
        assert abs(p_got - p_exp) < 5 * sd + 1e-4, (expected, got)
    # and the level structure of g is kept: the V = 5 middle holds most of the mass
    assert got[1:3].sum() > 0.7


def test_silverman_bandwidth_against_the_formula():
    """h_j = (4 / (d + 2))^(1 / (d + 4)) n_eff^(-1 / (d + 4)) sigma_j with weighted sigma_j,
    computed here with numpy's weighted average (and the circular deviation for a wrap)."""
    seen = []

    def spy(states):
        seen.append(np.array(states))
        return states[:, 0] ** 2 + states[:, 1]

    for space in (SPACE, WRAPPED):
        seen.clear()
        pdf = ParticlePdf.from_value(space, spy, 5000, np.random.default_rng(23))
        u, w = seen[0], np.asarray(pdf.weights)
        n_eff = 1 / np.sum(w**2)
        factor = (4 / 4) ** (1 / 6) * n_eff ** (-1 / 6)
        for j in range(2):
            if space.wrap[j]:
                z = np.average(np.exp(1j * u[:, j]), weights=w)
                sigma = np.sqrt(-2 * np.log(abs(z)))
            else:
                mean = np.average(u[:, j], weights=w)
                sigma = np.sqrt(np.average((u[:, j] - mean) ** 2, weights=w))
            assert pdf.bandwidth[j] == pytest.approx(factor * sigma, rel=1e-9)


def test_bandwidth_of_a_point_mass_g_is_one_particle_share():
    # Every weight on one particle: sigma 0, n_eff 1; the floor is span / sqrt(12) * M^(-1/d).
    pdf = ParticlePdf.from_value(
        SPACE, lambda s: (np.arange(len(s)) == 0).astype(float), 100, np.random.default_rng(24)
    )
    floor = np.array([4.0, 2.0]) / np.sqrt(12) * 100 ** (-1 / 2)
    np.testing.assert_allclose(pdf.bandwidth, (4 / 4) ** (1 / 6) * floor)
    assert len(np.unique(pdf.sample(1000, np.random.default_rng(25)), axis=0)) == 1000


def test_paper_kind_gives_exactly_the_old_samples():
    """kind="paper" is the paper's sampling bit for bit: the old code, written out here."""

    def old(space, value, m, rng):
        uniform = space.sample_uniform(m, rng)
        values = value(uniform)
        weights = values - values.min()
        weights = weights / weights.sum()
        return uniform[rng.choice(m, size=m, replace=True, p=weights)]

    for space in (SPACE, WRAPPED):
        particles = old(space, three_levels, 3000, np.random.default_rng(26))
        pdf = ParticlePdf.from_value(space, three_levels, 3000, np.random.default_rng(26), kind="paper")
        np.testing.assert_array_equal(pdf.particles, particles)
        assert pdf.bandwidth is None
        expected = particles[np.random.default_rng(27).integers(3000, size=500)]
        np.testing.assert_array_equal(pdf.sample(500, np.random.default_rng(27)), expected)
        # The regularised pdf draws the very same particles; only its samples move.
        smooth = ParticlePdf.from_value(space, three_levels, 3000, np.random.default_rng(26))
        np.testing.assert_array_equal(smooth.particles, particles)
        a, b = smooth.sample(500, np.random.default_rng(27)), smooth.sample(500, np.random.default_rng(27))
        np.testing.assert_array_equal(a, b)  # seeded
        assert not np.any(np.all(a == expected, axis=1))


def test_unknown_kind_and_bad_bandwidth():
    with pytest.raises(ConfigurationError, match="pdf must be one of"):
        ParticlePdf.from_value(SPACE, None, 10, np.random.default_rng(0), kind="jitter")
    with pytest.raises(ConfigurationError, match="needs the state space"):
        ParticlePdf(np.zeros((3, 2)), bandwidth=np.ones(2))
    with pytest.raises(ConfigurationError, match="bandwidth must be 2 finite"):
        ParticlePdf(np.zeros((3, 2)), bandwidth=np.array([1.0, -1.0]), space=SPACE)


def stall_worlds():
    from rrtpi_mj.domains.puddle import PuddleWorld
    from rrtpi_mj.domains.reacher import Reacher
    from rrtpi_mj.regions import Box

    small = PuddleWorld(
        start=(1, 1),
        puddles=[Box((4, 2), (6, 6))],
        goal=Box((8, 8), (10, 10)),
        bounds=((0, 0), (10, 10)),
        controller="kinematic",
    )
    return [("puddle", small, 300, 50), ("reacher", Reacher.preset("easy"), 250, 40)]


@pytest.mark.parametrize("case", range(2), ids=["puddle", "reacher"])
def test_dense_tree_stalled_with_the_paper_sampling_and_does_not_now(case):
    """Few particles and a dense tree: the paper's particles are all reached and ConstructRRST
    stalls; the regularised pdf of the same particles grows the whole tree, every sample new."""
    from rrtpi_mj.errors import RRSTStalledError
    from rrtpi_mj.rrst import construct_rrst
    from rrtpi_mj.rrtpi import RRTPI

    _, world, nodes, m = stall_worlds()[case]
    paper = ParticlePdf.from_value(world.space, None, m, np.random.default_rng(30), kind="paper")
    with pytest.raises(RRSTStalledError, match="already"):
        construct_rrst(world, paper.sample, nodes, np.random.default_rng(31), max_draws=20 * nodes)
    smooth = ParticlePdf.from_value(world.space, None, m, np.random.default_rng(30))
    tree, stats = construct_rrst(world, smooth.sample, nodes, np.random.default_rng(31), max_draws=20 * nodes)
    assert len(tree) == nodes + 1 and stats.already_reached == 0
    # And through RRTPI, whose default is the regularised pdf (V-biased in iteration 2).
    result = RRTPI(world, samples=nodes, particles=m, seed=3).run(2)
    assert [h.tree_size for h in result.history] == [nodes + 1, nodes + 1]
    assert result.config["pdf"] == "regularized"


def test_no_stall_script_runs(tmp_path):
    """scripts/no_stall.py end to end on a tiny budget (it measures; this checks it works)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "no_stall.py"
    spec = importlib.util.spec_from_file_location("no_stall", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / "no_stall.md"
    argv = ["--seeds", "1", "--controllers", "pd", "--configs", "1x60,2x30", "--paper-seeds", "1", "--out", str(out)]
    assert module.main(argv) == 0
    text = out.read_text()
    assert "--configs 1x60,2x30" in text and "4 of 4 planned runs" in text
    assert "| pd | 1 x 60 | regularized | 1 | 0 | 1 of 1 |" in text
    assert len((tmp_path / "no_stall.jsonl").read_text().splitlines()) == 4
    assert module.main(argv) == 0  # a rerun skips the finished runs
    assert len((tmp_path / "no_stall.jsonl").read_text().splitlines()) == 4
