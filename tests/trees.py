"""Tree helpers shared by the tests: grow a ConstructRRST tree from a uniform start and check its invariants."""

from __future__ import annotations

import numpy as np

from rrtpi_mj.domains import Terminal
from rrtpi_mj.particles import ParticlePdf
from rrtpi_mj.rrst import RRSTStats, Tree, construct_rrst


def grow(world, samples=400, seed=0, **kwargs) -> tuple[Tree, RRSTStats]:
    """ConstructRRST on ``world`` from a uniform particle cloud seeded by ``seed``; returns (tree, stats)."""
    pdf = ParticlePdf.from_value(world.space, None, 5000, np.random.default_rng(seed))
    return construct_rrst(world, pdf.sample, samples, np.random.default_rng(seed + 1), **kwargs)


def check_invariants(world, tree: Tree, samples: int) -> None:
    """Assert what every ConstructRRST tree satisfies: node count, parent order, edge bounds, terminals, rewards."""
    n = len(tree)
    assert n == samples + 1, "samples counts nodes added; the root is extra"
    assert tree.parents[0] == -1
    idx = np.arange(1, n)
    assert np.all(tree.parents[1:] >= 0) and np.all(tree.parents[1:] < idx), "parents precede children"
    # No node hangs below a terminal node.
    assert np.all(tree.terminal[tree.parents[1:]] == Terminal.NONE)
    # Edge lengths never exceed the step (the PD servo does not overshoot its setpoint).
    lengths = np.linalg.norm(tree.states[1:] - tree.states[tree.parents[1:]], axis=1)
    assert lengths.max() <= world.step + 1e-9
    assert lengths.min() >= world.min_move
    assert np.all(world.space.contains(tree.states))
    # Terminal codes agree with geometry: terminal nodes lie in their region, the others in none.
    np.testing.assert_array_equal(world.classify(tree.states), tree.terminal)
    # Rewards are those of the state reached.
    expected = np.select(
        [tree.terminal[1:] == Terminal.GOAL, tree.terminal[1:] == Terminal.HAZARD],
        [world.goal_reward, world.puddle_reward],
        world.step_reward,
    )
    np.testing.assert_array_equal(tree.rewards[1:], expected)
