"""The closed-loop greedy policy on V, through the domain's own controller."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import small_world

from rrtpi_mj import RRTPI
from rrtpi_mj.domains import Box, PuddleWorld, Terminal
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.policy import GreedyPolicy


class Cone:
    """V(s) = -|s - centre|: a value with a known gradient (and its greedy path, a straight line)."""

    def __init__(self, centre):
        self.centre = np.asarray(centre, dtype=float)

    def __call__(self, states):
        return -np.linalg.norm(np.asarray(states).reshape(-1, 2) - self.centre, axis=1)


def world(controller="kinematic", puddles=()):
    return PuddleWorld(start=(10, 10), puddles=list(puddles), goal=Box((90, 90), (100, 100)), controller=controller)


@pytest.mark.parametrize("controller", ["kinematic", "pd"])
def test_greedy_on_a_cone_walks_straight_to_the_goal(controller):
    w = world(controller)
    rollout = GreedyPolicy(w, Cone((95, 95)), candidates=64).rollout(rng=np.random.default_rng(0))
    assert rollout.reached_goal and rollout.stopped == "terminal"
    straight = math.hypot(80, 80)  # to the goal's corner (90, 90)
    # 64 directions: each step deviates at most 2.8 degrees from the gradient.
    assert straight <= rollout.length <= straight / math.cos(math.pi / 64) + 1.0
    steps = np.linalg.norm(np.diff(rollout.path, axis=0), axis=1)
    assert steps.max() <= 1.0 + 1e-6
    assert rollout.rewards[-1] == 100.0 and np.all(rollout.rewards[:-1] == -1.0)
    assert rollout.discounted_return == pytest.approx(sum(r * 0.9**t for t, r in enumerate(rollout.rewards)), rel=1e-12)


def test_masked_terminal_values_steer_round_a_puddle():
    # V peaks inside the puddle that lies on the way: masked, entering it scores -30 + 0.
    puddle = Box((40, 0), (60, 55))
    w = world("kinematic", [puddle])
    rollout = GreedyPolicy(w, Cone((50, 50)), candidates=32, max_steps=300).rollout(rng=np.random.default_rng(0))
    assert rollout.terminal != Terminal.HAZARD
    assert not w.classify(rollout.path).any()


def test_flat_value_wanders_to_the_cap_and_seeds_repeat():
    w = world()
    policy = GreedyPolicy(w, lambda s: np.zeros(len(np.asarray(s).reshape(-1, 2))), max_steps=50)
    a = policy.rollout(rng=np.random.default_rng(3))
    b = policy.rollout(rng=np.random.default_rng(3))
    c = policy.rollout(rng=np.random.default_rng(4))
    assert a.stopped == "cap" and a.steps == 50 and not a.reached_goal
    np.testing.assert_array_equal(a.path, b.path)
    assert not np.array_equal(a.path, c.path), "ties are broken at random"


def test_result_policy_and_rollout():
    w = small_world("kinematic")
    result = RRTPI(w, samples=400, particles=2000, seed=0).run(iterations=2)
    rollout = result.rollout(seed=1)
    assert np.allclose(rollout.path[0], w.start)
    assert rollout.length == pytest.approx(w.space.path_length(rollout.path))
    assert np.linalg.norm(np.diff(rollout.path, axis=0), axis=1).max() <= w.step + 1e-9
    codes = w.classify(rollout.path)
    assert not codes[:-1].any() and codes[-1] == rollout.terminal
    again = result.rollout(seed=1)
    np.testing.assert_array_equal(rollout.path, again.path)
    # Next to the goal V rises toward it (the goal's +100 is a few steps away): it is reached.
    near = result.rollout(start=np.array([12.0, 15.0]), seed=1)
    np.testing.assert_allclose(near.path[0], [12, 15])
    assert near.reached_goal and near.steps <= 8
    assert result.policy(candidates=8).candidates == 8
    with pytest.raises(ConfigurationError, match="noise_std needs controller='pd'"):
        result.rollout(noise_std=0.5)
    with pytest.raises(ConfigurationError, match="start must be"):
        result.rollout(start=np.array([1.0, 2.0, 3.0]))


def test_noisy_pd_rollout_differs_from_the_noiseless_one():
    w = small_world("pd")
    result = RRTPI(w, samples=300, particles=2000, seed=0).run(iterations=1)
    clean = result.rollout(seed=0)
    noisy = result.rollout(noise_std=0.3, seed=0)
    assert not np.array_equal(clean.path, noisy.path)
    assert noisy.steps >= 1


def test_bad_policy_options():
    w = world()
    for kwargs, message in [
        (dict(candidates=1), "candidates"),
        (dict(radius=0), "radius"),
        (dict(max_steps=0), "max_steps"),
        (dict(gamma=1.0), "gamma"),
    ]:
        with pytest.raises(ConfigurationError, match=message):
            GreedyPolicy(w, Cone((0, 0)), **kwargs)
