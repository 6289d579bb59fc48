"""Tests of Fitted Policy Evaluation on a deterministic chain with a closed-form value."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn.linear_model import LinearRegression
from sklearn.tree import DecisionTreeRegressor

from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.fpe import (
    Experience,
    FPEResult,
    ValueFunction,
    default_regressor,
    fitted_policy_evaluation,
)

GAMMA = 0.9
N = 10
STEP, GOAL = -1.0, 100.0


def exact_tree() -> DecisionTreeRegressor:
    """A fully grown tree: it fits every distinct training point exactly."""
    return DecisionTreeRegressor(min_samples_split=2)


def chain(n: int = N) -> Experience:
    """States (i, 0), i = 0..n-1; i -> i+1 with reward -1; n-1 -> the goal (n, 0) with +100.

    The goal is terminal and is not one of the training states.
    """
    states = np.column_stack([np.arange(n, dtype=float), np.zeros(n)])
    next_states = np.column_stack([np.arange(1, n + 1, dtype=float), np.zeros(n)])
    rewards = np.full(n, STEP)
    rewards[-1] = GOAL
    terminal = np.zeros(n, dtype=bool)
    terminal[-1] = True
    return Experience(states, next_states, rewards, terminal)


def chain_value_masked(n: int = N, gamma: float = GAMMA) -> np.ndarray:
    """V(s_i) = sum_k gamma^k r_{i+k}, the rewards up to and including the goal's."""
    rewards = np.full(n, STEP)
    rewards[-1] = GOAL
    return np.array([sum(gamma**k * rewards[i + k] for k in range(n - i)) for i in range(n)])


def chain_value_unmasked(n: int = N, gamma: float = GAMMA) -> np.ndarray:
    """The fixed point when V(goal) is bootstrapped instead of set to 0.

    The goal (n, 0) lies beyond the last split of the tree (its thresholds are the midpoints
    between training x values), so the tree predicts V(goal) = V(s_{n-1}). Then
    V_{n-1} = 100 + gamma V_{n-1}, i.e. V_{n-1} = 100 / (1 - gamma), and
    V_i = -1 + gamma V_{i+1} below it:
    V_i = -(1 - gamma^m) / (1 - gamma) + gamma^m * 100 / (1 - gamma), m = n - 1 - i.
    """
    m = n - 1 - np.arange(n)
    return (-(1 - gamma**m) + gamma**m * GOAL) / (1 - gamma)


def test_closed_forms_agree_with_recursion():
    # The two closed forms satisfy their Bellman equations (guards the hand derivation).
    v = chain_value_masked()
    assert v[-1] == pytest.approx(GOAL)
    np.testing.assert_allclose(v[:-1], STEP + GAMMA * v[1:])
    u = chain_value_unmasked()
    assert u[-1] == pytest.approx(GOAL + GAMMA * u[-1])
    np.testing.assert_allclose(u[:-1], STEP + GAMMA * u[1:])
    assert u[-1] == pytest.approx(1000.0)


def test_masked_chain_matches_closed_form():
    exp = chain()
    tol = 1e-3
    result = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=exact_tree(), tolerance=tol)
    assert isinstance(result, FPEResult)
    np.testing.assert_allclose(result.value(exp.states), chain_value_masked(), atol=tol / (1 - GAMMA))
    assert result.stopped == "tolerance"
    assert result.converged
    # Value iteration on a chain of length n is exact after n backups; the (n+1)-th changes
    # nothing. The k-th backup changes V by 100 gamma^(k-1) (the goal reward reaching state n-k).
    assert result.iterations == N + 1
    assert len(result.deltas) == result.iterations
    np.testing.assert_allclose(result.deltas[:N], GOAL * GAMMA ** np.arange(N), rtol=1e-9)
    assert result.deltas[-1] < tol


def test_unmasked_chain_bootstraps_goal():
    exp = chain()
    tol = 1e-3
    result = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=exact_tree(), tolerance=tol, mask_terminal=False)
    assert result.stopped == "tolerance"
    v = result.value(exp.states)
    # Contraction: the error after the last change is at most gamma / (1 - gamma) times it.
    np.testing.assert_allclose(v, chain_value_unmasked(), atol=tol / (1 - GAMMA))
    # The goal itself is predicted as the last state's value.
    assert result.value(exp.next_states[-1:])[0] == pytest.approx(v[-1])
    # Every backup changes V by 100 gamma^(k-1): the first k with 100 gamma^(k-1) < 1e-3.
    expected_k = 1 + math.ceil(math.log(tol / GOAL) / math.log(GAMMA))
    assert expected_k == 111
    assert result.iterations == expected_k
    np.testing.assert_allclose(result.deltas, GOAL * GAMMA ** np.arange(expected_k), rtol=1e-6)
    # Masking matters: the unmasked values are far above the true ones.
    assert np.all(v > chain_value_masked() + 100)


def test_unmasked_without_convergence_caps():
    exp = chain()
    result = fitted_policy_evaluation(
        exp,
        gamma=GAMMA,
        regressor=exact_tree(),
        mask_terminal=False,
        max_iterations=20,
        patience=None,
    )
    assert result.stopped == "cap"
    assert not result.converged
    assert result.iterations == 20
    # After k backups V_{n-1} = 100 (1 - gamma^k) / (1 - gamma): still short of 1000.
    v_last = result.value(exp.states[-1:])[0]
    assert v_last == pytest.approx(GOAL * (1 - GAMMA**20) / (1 - GAMMA), rel=1e-9)


def test_fixed_count_runs_exactly_max_iterations():
    exp = chain()
    result = fitted_policy_evaluation(
        exp, gamma=GAMMA, regressor=exact_tree(), tolerance=0.0, patience=None, max_iterations=37
    )
    assert result.iterations == 37
    assert len(result.deltas) == 37
    assert result.stopped == "cap"
    assert not result.converged
    # It still got the right answer, and after backup n+1 nothing changes.
    np.testing.assert_allclose(result.value(exp.states), chain_value_masked(), rtol=1e-12)
    np.testing.assert_allclose(result.deltas[N + 1 :], 0.0, atol=1e-12)


def test_tolerance_wins_over_cap_on_the_last_iteration():
    exp = chain()
    result = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=exact_tree(), tolerance=1e-3, max_iterations=N + 1)
    assert result.iterations == N + 1
    assert result.stopped == "tolerance"
    short = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=exact_tree(), tolerance=1e-3, max_iterations=N)
    assert short.iterations == N
    assert short.stopped == "cap"


def bandit(n: int = 20) -> Experience:
    """One-step episodes: every transition ends in a terminal state, reward 2 x + 1."""
    x = np.linspace(-3.0, 3.0, n)
    states = np.column_stack([x, np.zeros(n)])
    next_states = states + [10.0, 0.0]
    return Experience(states, next_states, 2 * x + 1, np.ones(n, dtype=bool))


@pytest.mark.parametrize("patience", [1, 3, 7])
def test_plateau_after_patience_iterations(patience):
    # gamma = 0: the first fit is exact, then every change is exactly 0. With tolerance 0 the
    # change never falls below it; the minimum 0 is reached at iteration 2 and not improved on.
    exp = bandit()
    result = fitted_policy_evaluation(exp, gamma=0.0, regressor=exact_tree(), tolerance=0.0, patience=patience)
    assert result.stopped == "plateau"
    assert not result.converged
    assert result.iterations == 2 + patience
    assert result.deltas[0] == pytest.approx(7.0)  # max |2 x + 1| on [-3, 3]
    np.testing.assert_array_equal(result.deltas[1:], 0.0)


def test_plateau_on_chain():
    # The chain's changes fall strictly for n backups, then are 0 (a new minimum at n + 1).
    exp = chain()
    result = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=exact_tree(), tolerance=0.0, patience=4)
    assert result.stopped == "plateau"
    # The last new minimum of the changes is exactly `patience` iterations before the end.
    deltas = result.deltas
    new_min = [k for k in range(len(deltas)) if deltas[k] < min(deltas[:k], default=np.inf)]
    assert len(deltas) - 1 - new_min[-1] == 4
    assert result.iterations >= N + 1 + 4


def test_patience_none_never_plateaus():
    result = fitted_policy_evaluation(
        bandit(), gamma=0.0, regressor=exact_tree(), tolerance=0.0, patience=None, max_iterations=12
    )
    assert result.stopped == "cap"
    assert result.iterations == 12


def test_warm_start_with_the_answer_stops_at_once():
    exp = chain()
    truth = exact_tree().fit(exp.states, chain_value_masked())
    result = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=exact_tree(), initial=ValueFunction(truth))
    assert result.iterations == 1
    assert result.stopped == "tolerance"
    assert result.deltas[0] < 1e-9


def test_linear_regression_without_random_state():
    exp = bandit()
    result = fitted_policy_evaluation(exp, gamma=0.9, regressor=LinearRegression(), random_state=3)
    # Terminal masking: V = r exactly, which is linear in x.
    x = np.array([-2.5, 0.0, 1.7, 5.0])
    states = np.column_stack([x, np.ones(4)])
    np.testing.assert_allclose(result.value(states), 2 * x + 1, atol=1e-9)
    assert result.converged
    assert result.iterations == 2


def test_linear_regression_discounted_chain():
    # A chain where V is linear in x: s_i -> s_{i+1} with reward r_i chosen so that
    # V(s_i) = i exactly, i.e. r_i = i - gamma (i + 1); the last one ends terminally, r = n-1.
    n, gamma = 8, 0.5
    i = np.arange(n, dtype=float)
    states = np.column_stack([i, np.zeros(n)])
    next_states = np.column_stack([i + 1, np.zeros(n)])
    rewards = i - gamma * (i + 1)
    rewards[-1] = n - 1
    terminal = i == n - 1
    exp = Experience(states, next_states, rewards, terminal)
    result = fitted_policy_evaluation(
        exp, gamma=gamma, regressor=LinearRegression(), tolerance=1e-10, max_iterations=200
    )
    assert result.converged
    np.testing.assert_allclose(result.value(states), i, atol=1e-8)


def test_random_state_is_set_only_when_unset():
    exp = chain()
    given = DecisionTreeRegressor(min_samples_split=2)
    result = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=given, random_state=7)
    assert result.value.estimator.get_params()["random_state"] == 7
    # The caller's regressor is cloned, not modified or fitted.
    assert given.random_state is None
    assert not hasattr(given, "tree_")
    preset = DecisionTreeRegressor(min_samples_split=2, random_state=3)
    result = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=preset, random_state=7)
    assert result.value.estimator.get_params()["random_state"] == 3


def test_default_regressor_is_paper_tree():
    reg = default_regressor()
    assert isinstance(reg, DecisionTreeRegressor)
    assert reg.min_samples_split == 30
    # With the default regressor and few samples the tree is a single leaf: V = mean target.
    exp = chain()
    result = fitted_policy_evaluation(exp, gamma=0.0)
    np.testing.assert_allclose(result.value(exp.states), np.mean(exp.rewards))


def test_seeded_runs_are_reproducible():
    rng = np.random.default_rng(0)
    states = rng.uniform(size=(200, 2))
    next_states = np.clip(states + rng.normal(scale=0.1, size=(200, 2)), 0, 1)
    exp = Experience(states, next_states, -np.ones(200), rng.uniform(size=200) < 0.1)
    a = fitted_policy_evaluation(exp, gamma=0.9, random_state=5, max_iterations=30)
    b = fitted_policy_evaluation(exp, gamma=0.9, random_state=5, max_iterations=30)
    np.testing.assert_array_equal(a.deltas, b.deltas)
    np.testing.assert_array_equal(a.value(states), b.value(states))


class TestValueFunction:
    def test_none_is_zero(self):
        v = ValueFunction(None)
        out = v(np.ones((5, 3)))
        assert out.shape == (5,)
        np.testing.assert_array_equal(out, 0.0)

    def test_none_single_state(self):
        out = ValueFunction()(np.array([1.0, 2.0, 3.0]))
        assert out.shape == (1,)
        np.testing.assert_array_equal(out, 0.0)

    def test_estimator_predictions(self):
        x = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
        v = ValueFunction(LinearRegression().fit(x, [1.0, 3.0, 5.0]))
        np.testing.assert_allclose(v(np.array([[3.0, 0.0], [0.5, 0.0]])), [7.0, 2.0])
        np.testing.assert_allclose(v(np.array([4.0, 0.0])), [9.0])
        assert v(x).shape == (3,)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"gamma": 1.0}, "gamma"),
        ({"gamma": -0.1}, "gamma"),
        ({"gamma": math.nan}, "gamma"),
        ({"gamma": 0.9, "tolerance": -1e-3}, "tolerance"),
        ({"gamma": 0.9, "tolerance": math.nan}, "tolerance"),
        ({"gamma": 0.9, "tolerance": math.inf}, "tolerance"),
        ({"gamma": 0.9, "patience": 0}, "patience"),
        ({"gamma": 0.9, "patience": 2.5}, "patience"),
        ({"gamma": 0.9, "max_iterations": 0}, "max FPE iterations"),
        ({"gamma": 0.9, "max_iterations": 3.5}, "max FPE iterations"),
        ({"gamma": 0.9, "regressor": object()}, "fit and predict"),
    ],
)
def test_invalid_arguments(kwargs, match):
    with pytest.raises(ConfigurationError, match=match):
        fitted_policy_evaluation(chain(), **kwargs)


def test_empty_experience():
    empty = Experience(np.empty((0, 2)), np.empty((0, 2)), np.empty(0), np.empty(0, bool))
    with pytest.raises(ConfigurationError, match="at least one"):
        fitted_policy_evaluation(empty, gamma=0.9)


def test_mismatched_experience_lengths():
    exp = chain()
    bad = exp._replace(rewards=exp.rewards[:-1])
    with pytest.raises(ConfigurationError, match="same length"):
        fitted_policy_evaluation(bad, gamma=0.9)
