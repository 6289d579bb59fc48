"""ConstructRRST: tree invariants, D against the edges, terminal handling, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from trees import check_invariants, grow
from worlds import small_world

from rrtpi_mj.domains import Box, PuddleWorld, Terminal
from rrtpi_mj.errors import ConfigurationError, RRSTStalledError
from rrtpi_mj.particles import ParticlePdf
from rrtpi_mj.rrst import construct_rrst


@pytest.mark.parametrize("terminal_nearest", ["skip", "live"])
@pytest.mark.parametrize("batch", [1, 16, "auto"])
def test_tree_invariants(controller, terminal_nearest, batch):
    world = small_world(controller)
    tree, stats = grow(world, 600, terminal_nearest=terminal_nearest, batch=batch)
    check_invariants(world, tree, 600)
    assert (tree.terminal == Terminal.HAZARD).sum() > 0, "the small world's tree should reach the puddle"
    assert stats.samples_drawn >= 600
    if terminal_nearest == "live":
        assert stats.skipped_terminal == 0
    else:
        assert stats.skipped_terminal > 0


@pytest.mark.parametrize("terminal_nearest", ["skip", "live"])
@pytest.mark.parametrize("batch", [1, 64, "auto"])
def test_no_duplicate_nodes(controller, terminal_nearest, batch):
    """A particle drawn again, or twice in one round, never adds a copy of a node."""
    world = small_world(controller)
    # few particles, sampled as the paper does (the regularised default never repeats a sample)
    pdf = ParticlePdf.from_value(world.space, None, 1500, np.random.default_rng(0), kind="paper")
    tree, stats = construct_rrst(
        world, pdf.sample, 800, np.random.default_rng(1), terminal_nearest=terminal_nearest, batch=batch
    )
    assert len(np.unique(tree.states, axis=0)) == len(tree)
    assert stats.already_reached > 0


def test_sample_on_a_terminal_node_is_reached_not_copied():
    world = small_world("kinematic")
    target = np.array([[6.3, 2.0]])  # inside the puddle, one short step from the start

    def sampler(n, rng):
        return np.repeat(target, n, axis=0)

    world_near = small_world("kinematic", start=(5.6, 2.0))
    tree, stats = construct_rrst(world_near, sampler, 1, np.random.default_rng(0))
    assert tree.terminal[1] == 2 and stats.already_reached == 0
    with pytest.raises(RRSTStalledError, match="1 of 2 nodes .* already reached by a node.*more particles"):
        construct_rrst(world_near, sampler, 2, np.random.default_rng(0), max_draws=100)
    del world


def test_experience_matches_edges(controller):
    world = small_world(controller)
    tree, _ = grow(world, 300)
    d = tree.experience()
    assert len(d.states) == len(tree) - 1
    for i in range(1, len(tree)):
        np.testing.assert_array_equal(d.states[i - 1], tree.states[tree.parents[i]])
        np.testing.assert_array_equal(d.next_states[i - 1], tree.states[i])
        assert d.rewards[i - 1] == tree.rewards[i]
        assert d.terminal[i - 1] == (tree.terminal[i] != Terminal.NONE)


def test_path_follows_parents(controller):
    world = small_world(controller)
    tree, _ = grow(world, 200)
    node = len(tree) - 1
    path = tree.path(node)
    assert path[0] == 0 and path[-1] == node
    for a, b in zip(path[:-1], path[1:], strict=True):
        assert tree.parents[b] == a
    assert tree.depths()[node] == len(path) - 1
    with pytest.raises(IndexError):
        tree.path(len(tree))


def test_same_seed_same_tree(controller):
    world = small_world(controller, noise_std=0.05) if controller == "pd" else small_world(controller)
    a, _ = grow(world, 300, seed=3)
    b, _ = grow(world, 300, seed=3)
    c, _ = grow(world, 300, seed=4)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.parents, b.parents)
    assert not np.array_equal(a.states, c.states)


@pytest.mark.parametrize("terminal_nearest", ["skip", "live"])
def test_batch_one_is_sequential(terminal_nearest):
    """With batch=1 each node's parent is, by brute force, the nearest earlier candidate to it.

    The kinematic child c lies on the segment from its parent p to the sample x, and p is the
    nearest candidate node to x, so for any earlier candidate q: |q - c| >= |q - x| - |x - c|
    >= |p - x| - |x - c| = |p - c|. The candidates are all nodes with "skip" and the live
    nodes with "live".
    """
    world = small_world("kinematic")
    tree, _ = grow(world, 400, terminal_nearest=terminal_nearest)
    assert (tree.terminal != 0).any()
    for i in range(1, len(tree)):
        candidate = np.arange(i) if terminal_nearest == "skip" else np.flatnonzero(tree.terminal[:i] == 0)
        d = np.linalg.norm(tree.states[candidate] - tree.states[i], axis=1)
        assert np.linalg.norm(tree.states[tree.parents[i]] - tree.states[i]) <= d.min() + 1e-9


def test_bad_arguments():
    world = small_world("kinematic")
    pdf = ParticlePdf.from_value(world.space, None, 100, np.random.default_rng(0))
    rng = np.random.default_rng(0)
    for bad in (0, -3, 2.5):
        with pytest.raises(ConfigurationError, match="samples"):
            construct_rrst(world, pdf.sample, bad, rng)
    with pytest.raises(ConfigurationError, match="batch"):
        construct_rrst(world, pdf.sample, 10, rng, batch=0)
    with pytest.raises(ConfigurationError, match="terminal_nearest"):
        construct_rrst(world, pdf.sample, 10, rng, terminal_nearest="nearest")


def test_stall_raises_clear_error():
    """A g concentrated where the nearest node is terminal cannot grow the tree with 'skip'."""
    world = small_world("kinematic")
    # Samples deep inside the puddle: the first extension enters it, and from then on the
    # nearest node to every sample is that terminal node.
    inside = np.array([[7.0, 2.0]])

    def sampler(n, rng):
        return np.repeat(inside, n, axis=0)

    with pytest.raises(
        RRSTStalledError, match=r"drew 2000 samples but added only \d of 50 nodes \(\d+ skipped because"
    ):
        construct_rrst(world, sampler, 50, np.random.default_rng(0), terminal_nearest="skip", max_draws=2000)
    tree, _ = construct_rrst(world, sampler, 5, np.random.default_rng(0), terminal_nearest="live")
    assert len(tree) == 6


def test_auto_batch_grows_with_the_tree():
    from rrtpi_mj.rrst import check_batch, round_size

    assert [round_size("auto", n) for n in (1, 31, 32, 6400, 10**6)] == [1, 1, 2, 400, 512]
    assert round_size(7, 10**6) == 7
    for bad in ("big", 0, -1, 1.5):
        with pytest.raises(ConfigurationError, match="batch"):
            check_batch(bad)


def test_batch_is_a_speed_knob_even_on_a_young_tree():
    """Uniform samples far from a young tree, where a round's samples mostly have one of the
    round's own new nodes as nearest: every batch still grows batch 1's tree (deep, as
    Algorithm 2's), with the same counters."""
    world = PuddleWorld(start=(50, 50), puddles=[], goal=Box((99.9, 99.9), (100, 100)), controller="kinematic")
    uniform = lambda n, rng: world.space.sample_uniform(n, rng)  # noqa: E731
    trees = {}
    for batch in (1, 64, "auto"):
        trees[batch] = construct_rrst(world, uniform, 3000, np.random.default_rng(0), batch=batch)
    for batch in (64, "auto"):
        np.testing.assert_array_equal(trees[batch][0].states, trees[1][0].states)
        np.testing.assert_array_equal(trees[batch][0].parents, trees[1][0].parents)
        assert trees[batch][1][:4] == trees[1][1][:4]
    # Not the bushy tree of a frontier that advances one step per round (depth 47 here).
    assert trees[64][0].depths().max() == trees[1][0].depths().max() > 80
