"""Tests of Fitted Policy Evaluation: a deterministic chain with a closed-form value, and the
same bits as a plain fit/predict loop of Eq. 2 on RRST experience for several regressors."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from sklearn.base import BaseEstimator, RegressorMixin, clone
from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor
from sklearn.linear_model import LinearRegression
from sklearn.neighbors import KNeighborsRegressor
from sklearn.tree import DecisionTreeRegressor, ExtraTreeRegressor
from threadpoolctl import threadpool_limits

from rrtpi_mj.bit_rows import distinct_rows
from rrtpi_mj.domains import PuddleWorld
from rrtpi_mj.envelope import EnvelopeRegressor
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.fpe import (
    Experience,
    FPEResult,
    ValueFunction,
    _EnvelopeRegression,
    _ForestRegression,
    _PresortedTreeRegression,
    _Regression,
    _regression,
    _TreeRegression,
    default_regressor,
    fitted_policy_evaluation,
    prepare_regressor,
)
from rrtpi_mj.regression_tree import RegressionTree
from rrtpi_mj.rrst import construct_rrst

GAMMA = 0.9
N = 10
STEP, GOAL = -1.0, 100.0


def exact_tree() -> DecisionTreeRegressor:
    """A fully grown tree: it fits every distinct training point exactly."""
    return DecisionTreeRegressor(min_samples_split=2)


#: fully grown trees, scikit-learn's and ours: the chain tests run with each
EXACT_TREES = pytest.mark.parametrize(
    "make_tree",
    [exact_tree, lambda: RegressionTree(min_samples_split=2)],
    ids=["sklearn-tree", "regression-tree"],
)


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


@EXACT_TREES
def test_masked_chain_matches_closed_form(make_tree):
    exp = chain()
    tol = 1e-3
    result = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=make_tree(), tolerance=tol)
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


@EXACT_TREES
def test_unmasked_chain_bootstraps_goal(make_tree):
    exp = chain()
    tol = 1e-3
    result = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=make_tree(), tolerance=tol, mask_terminal=False)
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


@EXACT_TREES
def test_unmasked_without_convergence_caps(make_tree):
    exp = chain()
    result = fitted_policy_evaluation(
        exp,
        gamma=GAMMA,
        regressor=make_tree(),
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


@EXACT_TREES
def test_fixed_count_runs_exactly_max_iterations(make_tree):
    exp = chain()
    result = fitted_policy_evaluation(
        exp, gamma=GAMMA, regressor=make_tree(), tolerance=0.0, patience=None, max_iterations=37
    )
    assert result.iterations == 37
    assert len(result.deltas) == 37
    assert result.stopped == "cap"
    assert not result.converged
    # It still got the right answer, and after backup n+1 nothing changes.
    np.testing.assert_allclose(result.value(exp.states), chain_value_masked(), rtol=1e-12)
    np.testing.assert_allclose(result.deltas[N + 1 :], 0.0, atol=1e-12)


@EXACT_TREES
def test_tolerance_wins_over_cap_on_the_last_iteration(make_tree):
    exp = chain()
    result = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=make_tree(), tolerance=1e-3, max_iterations=N + 1)
    assert result.iterations == N + 1
    assert result.stopped == "tolerance"
    short = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=make_tree(), tolerance=1e-3, max_iterations=N)
    assert short.iterations == N
    assert short.stopped == "cap"


def bandit(n: int = 20) -> Experience:
    """One-step episodes: every transition ends in a terminal state, reward 2 x + 1."""
    x = np.linspace(-3.0, 3.0, n)
    states = np.column_stack([x, np.zeros(n)])
    next_states = states + [10.0, 0.0]
    return Experience(states, next_states, 2 * x + 1, np.ones(n, dtype=bool))


@EXACT_TREES
@pytest.mark.parametrize("patience", [1, 3, 7])
def test_plateau_after_patience_iterations(patience, make_tree):
    # gamma = 0: the first fit is exact, then every change is exactly 0. With tolerance 0 the
    # change never falls below it; the minimum 0 is reached at iteration 2 and not improved on.
    exp = bandit()
    result = fitted_policy_evaluation(exp, gamma=0.0, regressor=make_tree(), tolerance=0.0, patience=patience)
    assert result.stopped == "plateau"
    assert not result.converged
    assert result.iterations == 2 + patience
    assert result.deltas[0] == pytest.approx(7.0)  # max |2 x + 1| on [-3, 3]
    np.testing.assert_array_equal(result.deltas[1:], 0.0)


@EXACT_TREES
def test_plateau_on_chain(make_tree):
    # The chain's changes fall strictly for n backups, then are 0 (a new minimum at n + 1).
    exp = chain()
    result = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=make_tree(), tolerance=0.0, patience=4)
    assert result.stopped == "plateau"
    # The last new minimum of the changes is exactly `patience` iterations before the end.
    deltas = result.deltas
    new_min = [k for k in range(len(deltas)) if deltas[k] < min(deltas[:k], default=np.inf)]
    assert len(deltas) - 1 - new_min[-1] == 4
    assert result.iterations >= N + 1 + 4


@EXACT_TREES
def test_patience_none_never_plateaus(make_tree):
    result = fitted_policy_evaluation(
        bandit(), gamma=0.0, regressor=make_tree(), tolerance=0.0, patience=None, max_iterations=12
    )
    assert result.stopped == "cap"
    assert result.iterations == 12


@EXACT_TREES
def test_warm_start_with_the_answer_stops_at_once(make_tree):
    exp = chain()
    truth = make_tree().fit(exp.states, chain_value_masked())
    result = fitted_policy_evaluation(exp, gamma=GAMMA, regressor=make_tree(), initial=ValueFunction(truth))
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
    assert type(reg) is RegressionTree
    assert reg.get_params() == RegressionTree(min_samples_split=30).get_params()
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


# --- The fast FPE gives the plain loop's bits -------------------------------------------------
#
# The truth: Eq. 2 written as the plainest loop, with a fresh scikit-learn regressor each
# iteration, predicted at s and at s' by two separate calls, and the stopping rule spelled out.


def reference_fpe(
    experience: Experience,
    *,
    gamma: float,
    regressor,
    random_state: int,
    tolerance: float = 1e-3,
    max_iterations: int = 500,
    patience: int | None = 20,
    mask_terminal: bool = True,
    initial=None,
    together: bool = False,
):
    """(V, iterations, stopped, deltas) of Eq. 2 iterated until the stopping rule.

    ``together`` predicts V at s and s' in one call on [s; s'] instead of two.
    """
    states, next_states = np.asarray(experience.states, float), np.asarray(experience.next_states, float)
    rewards, terminal = np.asarray(experience.rewards, float), np.asarray(experience.terminal, bool)
    base = clone(regressor)
    if "random_state" in base.get_params() and base.get_params()["random_state"] is None:
        base.set_params(random_state=random_state)
    v_s = np.zeros(len(states)) if initial is None else initial(states)
    v_next = np.zeros(len(states)) if initial is None else initial(next_states)
    deltas, stopped, model = [], "cap", None
    for _ in range(max_iterations):
        bootstrap = np.where(terminal, 0.0, v_next) if mask_terminal else v_next
        model = clone(base).fit(states, rewards + gamma * bootstrap)
        if together:
            both = model.predict(np.concatenate([states, next_states]))
            new_s, v_next = both[: len(states)], both[len(states) :]
        else:
            new_s, v_next = model.predict(states), model.predict(next_states)
        deltas.append(float(np.max(np.abs(new_s - v_s))))
        v_s = new_s
        if deltas[-1] < tolerance:
            stopped = "tolerance"
            break
        best = int(np.argmin(deltas))  # the first minimum: a tie is no new minimum
        if patience is not None and len(deltas) - 1 - best >= patience:
            stopped = "plateau"
            break
    return ValueFunction(model), len(deltas), stopped, np.array(deltas)


@pytest.fixture(scope="module")
def paper_trees():
    """Experience of small trees on the paper preset: two plain RRSTs (kinematic, a first
    iteration's uniform g) and an RRST* one (pd), whose s' are simulated ends, not node states."""
    world = PuddleWorld.preset("paper", controller="kinematic")
    pd = PuddleWorld.preset("paper", controller="pd")
    trees = [
        construct_rrst(world, uniform(world), nodes, np.random.default_rng(seed))[0]
        for nodes, seed in ((500, 0), (1000, 1))
    ]
    trees.append(construct_rrst(pd, uniform(pd), 300, np.random.default_rng(2), rewire=True)[0])
    assert trees[-1].arrivals is not None and not np.array_equal(trees[-1].arrivals, trees[-1].states)
    axes = [np.linspace(lo - 1, hi + 1, 61) for lo, hi in zip(world.space.low, world.space.high, strict=True)]
    grid = np.stack(np.meshgrid(*axes), -1).reshape(-1, world.space.dim)
    return world, [tree.experience() for tree in trees], grid


def uniform(world):
    return lambda n, rng: world.space.sample_uniform(n, rng)


REGRESSORS = {
    "paper-tree": lambda: None,
    "sklearn-tree": lambda: DecisionTreeRegressor(min_samples_split=30),
    "extra-trees": lambda: ExtraTreesRegressor(n_estimators=4, min_samples_split=30, n_jobs=1),
    "random-forest": lambda: RandomForestRegressor(n_estimators=2, min_samples_leaf=5, n_jobs=1),
    "knn": lambda: KNeighborsRegressor(n_neighbors=7),
    "envelope": lambda: EnvelopeRegressor(n_neighbors=8, penalty=1.0),
    "envelope-wrapped": lambda: EnvelopeRegressor(n_neighbors=5, penalty=0.5, period=[np.inf, 50.0]),
}


def assert_same_fpe(result: FPEResult, truth, points: list[np.ndarray]) -> None:
    value, iterations, stopped, deltas = truth
    assert (result.iterations, result.stopped) == (iterations, stopped)
    assert result.deltas.tobytes() == deltas.tobytes()  # bit for bit, not approximately
    for x in points:
        assert result.value(x).tobytes() == value(x).tobytes()


@pytest.mark.parametrize("name", list(REGRESSORS))
def test_same_bits_as_the_plain_loop_first_and_warm_started(paper_trees, name):
    world, experiences, grid = paper_trees
    make = REGRESSORS[name]
    regressor = default_regressor() if make() is None else make()
    options = dict(gamma=world.gamma, max_iterations=40)
    previous = previous_truth = None
    for seed, experience in enumerate(experiences):
        points = [experience.states, experience.next_states, grid]
        # A first iteration (V_0 = 0), then one warm-started from the previous tree's V.
        result = fitted_policy_evaluation(experience, regressor=make(), random_state=seed, **options)
        truth = reference_fpe(experience, regressor=regressor, random_state=seed, **options)
        assert_same_fpe(result, truth, points)
        if previous is not None:
            ours = dict(regressor=make(), random_state=seed, initial=previous, **options)
            theirs = dict(regressor=regressor, random_state=seed, initial=previous_truth, **options)
            assert_same_fpe(fitted_policy_evaluation(experience, **ours), reference_fpe(experience, **theirs), points)
        previous, previous_truth = result.value, truth[0]


@pytest.mark.parametrize(
    "options",
    [
        dict(tolerance=0.0, patience=None, max_iterations=25),  # the paper code's fixed count
        dict(mask_terminal=False, max_iterations=40),
        dict(tolerance=1e-3, patience=3),
    ],
)
def test_same_bits_under_every_stopping_rule(paper_trees, options):
    world, experiences, grid = paper_trees
    experience = experiences[1]
    result = fitted_policy_evaluation(experience, gamma=world.gamma, random_state=4, **options)
    truth = reference_fpe(experience, gamma=world.gamma, regressor=default_regressor(), random_state=4, **options)
    assert_same_fpe(result, truth, [experience.states, grid])
    # The final regression tree itself is the plain loop's.
    ours, theirs = result.value.estimator.tree_, truth[0].estimator.tree_
    for field in ("feature", "threshold", "children_left", "children_right", "value", "n_node_samples"):
        np.testing.assert_array_equal(getattr(ours, field), getattr(theirs, field))


def test_the_identity_tests_cover_the_fast_paths(paper_trees):
    # Otherwise the tests above could pass through the plain path alone.
    world, experiences, _ = paper_trees
    states = np.asarray(experiences[0].states)
    rows = np.concatenate([states, experiences[0].next_states])
    kinds = {name: type(_regression(prepare_regressor(make(), 0), states, rows)) for name, make in REGRESSORS.items()}
    assert kinds["paper-tree"] is _PresortedTreeRegression
    assert kinds["sklearn-tree"] is _TreeRegression
    assert kinds["extra-trees"] is _ForestRegression and kinds["random-forest"] is _ForestRegression
    assert kinds["knn"] is _Regression
    assert kinds["envelope"] is _EnvelopeRegression and kinds["envelope-wrapped"] is _EnvelopeRegression

    # A subclass may override fit or predict: it takes the plain path.
    class MyTree(DecisionTreeRegressor):
        pass

    class MyRegressionTree(RegressionTree):
        pass

    assert type(_regression(prepare_regressor(MyTree(), 0), states, rows)) is _Regression
    assert type(_regression(prepare_regressor(MyRegressionTree(), 0), states, rows)) is _Regression


def test_a_batch_dependent_regressor_predicts_s_and_next_together():
    # A brute-force neighbour search computes distances by matrix products, whose last bits
    # (and so near-tied neighbours) depend on the batch: the plain way predicts [s; s'] in one
    # call, as FPE always did.
    rng = np.random.default_rng(8)
    states = np.round(rng.uniform(0, 10, size=(200, 2)), 1)
    next_states = np.round(np.clip(states + rng.normal(size=(200, 2)), 0, 10), 1)
    exp = Experience(states, next_states, rng.normal(size=200), rng.random(200) < 0.05)
    regressor = KNeighborsRegressor(n_neighbors=4, algorithm="brute", weights="distance")
    with threadpool_limits(1):  # its OpenMP threads only wait for each other on tiny batches
        result = fitted_policy_evaluation(exp, gamma=0.9, regressor=regressor, max_iterations=15)
        truth = reference_fpe(exp, gamma=0.9, regressor=regressor, random_state=0, max_iterations=15, together=True)
    assert_same_fpe(result, truth, [states, next_states])


class SignOfZero(RegressorMixin, BaseEstimator):
    """Mean target, plus 1 where the first coordinate has its sign bit set (so -0.0 is not 0.0)."""

    def fit(self, X, y):
        self.mean_ = float(np.mean(y))
        return self

    def predict(self, X):
        return self.mean_ + np.signbit(np.asarray(X)[:, 0])


def test_states_are_told_apart_by_their_bits():
    # Four tuples between (0, 0), (-0, 0), (1, 0): a value-based dedup would merge -0.0 and 0.0.
    states = np.array([[0.0, 0.0], [-0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    next_states = np.array([[-0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [-0.0, 0.0]])
    exp = Experience(states, next_states, np.array([1.0, 2.0, 3.0, 5.0]), np.zeros(4, bool))
    result = fitted_policy_evaluation(exp, gamma=0.5, regressor=SignOfZero(), max_iterations=30)
    truth = reference_fpe(exp, gamma=0.5, regressor=SignOfZero(), random_state=0, max_iterations=30)
    assert_same_fpe(result, truth, [states, next_states])
    assert result.value(states[:1])[0] != result.value(states[1:2])[0]


def test_distinct_rows_against_brute_force():
    rng = np.random.default_rng(0)
    rows = rng.integers(0, 4, size=(500, 3)).astype(float)
    rows[rng.random(rows.shape) < 0.2] = -0.0
    rows[rng.random(rows.shape) < 0.05] = np.nan
    rows[7, 1] = np.frombuffer(np.uint64(0x7FF8000000000123).tobytes(), np.float64)[0]  # another NaN
    distinct, index = distinct_rows(rows)
    assert distinct[index].tobytes() == rows.tobytes()
    truth = {row.tobytes() for row in rows}
    assert len(distinct) == len(truth) == len({row.tobytes() for row in distinct})
    # one column, and float32 rows with their own keys (RegressionTree's use): every row once, in the
    # lexicographic order of the keys, by brute force
    for some, view in ((rows[:, :1].copy(), np.uint64), (rows.astype(np.float32), np.uint32)):
        keys = some.view(view)
        distinct, index = distinct_rows(some, keys if view == np.uint32 else None)
        assert distinct[index].tobytes() == some.tobytes() and index.dtype == np.int64
        assert [tuple(k) for k in distinct.view(view)] == sorted({tuple(k) for k in keys})


@pytest.mark.filterwarnings("ignore:overflow encountered")
def test_targets_that_overflow_later_are_refused_as_sklearn_refuses_them():
    # Iteration 1 fits finite targets; iteration 2's r + gamma V overflows to infinity, which
    # sklearn refuses only when it checks its input (the fast path skips those checks).
    exp = chain()._replace(rewards=np.full(N, 1e308), terminal=np.zeros(N, bool))
    for regressor in (None, ExtraTreesRegressor(n_estimators=2), KNeighborsRegressor(n_neighbors=2)):
        with pytest.raises(ConfigurationError, match="cannot fit 10 experience tuples.*infinity"):
            fitted_policy_evaluation(exp, gamma=0.99, regressor=regressor)


def test_nan_rewards_are_refused():
    exp = chain()._replace(rewards=np.where(np.arange(N) == 3, np.nan, -1.0))
    with pytest.raises(ConfigurationError, match="cannot fit 10 experience tuples.*NaN"):
        fitted_policy_evaluation(exp, gamma=0.9)


@pytest.mark.filterwarnings("ignore:overflow encountered")
def test_states_beyond_float32_are_refused_as_sklearn_refuses_them():
    exp = chain()._replace(next_states=chain().next_states * 1e39)
    with pytest.raises(ConfigurationError, match="cannot fit 10 experience tuples.*too large"):
        fitted_policy_evaluation(exp, gamma=0.9)


def test_missing_values_in_states_go_sklearns_way():
    # sklearn's trees accept NaN (its missing-value support); the result is the plain loop's.
    rng = np.random.default_rng(3)
    states = rng.uniform(0, 10, size=(300, 2))
    states[rng.random(300) < 0.1, 0] = np.nan
    next_states = np.roll(states, -1, axis=0)
    exp = Experience(states, next_states, rng.normal(size=300), rng.random(300) < 0.05)
    result = fitted_policy_evaluation(exp, gamma=0.9, regressor=exact_tree(), random_state=1, max_iterations=30)
    truth = reference_fpe(exp, gamma=0.9, regressor=exact_tree(), random_state=1, max_iterations=30)
    assert_same_fpe(result, truth, [states, next_states])


@pytest.mark.parametrize(
    "regressor",
    [
        DecisionTreeRegressor(criterion="poisson", min_samples_split=5),  # sklearn checks y > 0 itself
        DecisionTreeRegressor(min_samples_split=5, random_state=np.random.RandomState(2)),  # cloned each fit
        DecisionTreeRegressor(min_samples_split=5, monotonic_cst=[1, 0]),  # a list parameter
        ExtraTreeRegressor(min_samples_split=5),
    ],
    ids=["poisson", "random-state-object", "monotonic", "extra-tree"],
)
def test_other_tree_settings_give_the_plain_loops_bits(regressor):
    rng = np.random.default_rng(5)
    states = rng.uniform(0, 10, size=(200, 2))
    next_states = np.clip(states + rng.normal(size=(200, 2)), 0, 10)
    exp = Experience(states, next_states, rng.uniform(1, 2, size=200), rng.random(200) < 0.1)
    result = fitted_policy_evaluation(exp, gamma=0.9, regressor=regressor, random_state=6, max_iterations=20)
    truth = reference_fpe(exp, gamma=0.9, regressor=regressor, random_state=6, max_iterations=20)
    assert_same_fpe(result, truth, [states, next_states])


def test_poisson_with_negative_rewards_is_refused():
    with pytest.raises(ConfigurationError, match="cannot fit.*negative"):
        fitted_policy_evaluation(chain(), gamma=0.9, regressor=DecisionTreeRegressor(criterion="poisson"))


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(states=np.arange(N, dtype=float)), r"\(n, d\) arrays"),
        (dict(next_states=np.zeros((N, 3))), r"\(n, d\) arrays"),
        (dict(rewards=np.zeros((N, 1))), r"\(n,\) arrays"),
    ],
)
def test_experience_shapes_are_checked(change, match):
    with pytest.raises(ConfigurationError, match=match):
        fitted_policy_evaluation(chain()._replace(**change), gamma=0.9)


def test_bench_fpe_script_runs_and_checks_its_bits(capsys, tmp_path):
    # scripts/bench_fpe.py measures (not tested here); it also asserts that FPE gives the
    # plain loop's bits with its own tree.
    path = Path(__file__).resolve().parents[1] / "scripts" / "bench_fpe.py"
    spec = importlib.util.spec_from_file_location("bench_fpe", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    table = tmp_path / "fpe.md"
    assert module.main(["--nodes", "150", "--repeat", "1", "--markdown", str(table)]) == 0
    out = capsys.readouterr().out
    assert "150 nodes, first (V0 = 0)" in out and "150 nodes, warm-started" in out
    assert table.read_text().count("| 150 nodes") == 2
    share = module.reproduction_share(2, configs=((1, 120), (2, 60)))
    assert share["runs"] == 4 and share["fits_after"] > 4 and 0 < share["after"] < share["rrtpi_seconds"]


# --- The paper's tree, built faster: RegressionTree against scikit-learn's --------------------


def step_chain(n: int) -> Experience:
    """States (i, 0), i = 0..n-1, each a step of reward -1 to (i + 1, 0); (n, 0) is a terminal goal."""
    states = np.column_stack([np.arange(n, dtype=float), np.zeros(n)])
    terminal = np.arange(n) == n - 1
    return Experience(states, states + [1.0, 0.0], np.full(n, -1.0), terminal)


def step_chain_value(n: int, gamma: float) -> np.ndarray:
    """V(s_i) = -(1 - gamma^k) / (1 - gamma), k = n - i the steps left to the goal."""
    k = n - np.arange(n)
    return -(1 - gamma**k) / (1 - gamma)


@EXACT_TREES
@pytest.mark.parametrize("offset", [None, 0.1, -0.5])
def test_warm_start_on_a_chain_follows_the_contraction(make_tree, offset):
    # From V_0 = 0 the j-th backup changes V by gamma^j (the state j + 1 steps from the goal
    # learns of it); from V_0 = V + c every state's error c shrinks by gamma per backup until
    # the goal's value reaches it, so the change is |c| gamma^j. The tolerance stops the first
    # at 1 + ceil(log(tol) / log(gamma)) fits and the warm start at 1 + ceil(log(tol / |c|) / log(gamma)).
    # (n = 60: the values of neighbouring states differ by gamma^k >= 2e-3, so the tree keeps
    # every state in a leaf of its own.)
    n, gamma, tol = 60, 0.9, 1e-2
    exp = step_chain(n)
    truth = step_chain_value(n, gamma)
    initial = None if offset is None else ValueFunction(make_tree().fit(exp.states, truth + offset))
    result = fitted_policy_evaluation(exp, gamma=gamma, regressor=make_tree(), tolerance=tol, initial=initial)
    scale = 1.0 if offset is None else abs(offset)
    fits = 1 + math.ceil(math.log(tol / scale) / math.log(gamma))
    assert fits == {None: 45, 0.1: 23, -0.5: 39}[offset] < n
    assert (result.iterations, result.stopped) == (fits, "tolerance")
    np.testing.assert_allclose(result.deltas, scale * gamma ** np.arange(fits), rtol=1e-9)
    # What is left of the error: |c| gamma^fits (from 0: gamma^fits / (1 - gamma) at most).
    bound = scale * gamma**fits / (1 - gamma if offset is None else 1)
    assert np.max(np.abs(result.value(exp.states) - truth)) <= bound * (1 + 1e-9)


def random_experience(seed: int, nodes: int = 700, tuples: int = 1500) -> Experience:
    """Tuples between random states, like a tree's: a state is the start of several tuples
    (repeated rows), a next state is another tuple's start or a terminal point of its own;
    rewards are continuous, so that no two splits of a node tie on a different partition."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(0, 100, size=(nodes, 2))
    start = rng.integers(0, nodes, size=tuples)
    terminal = rng.random(tuples) < 0.1
    inner = points[start[rng.integers(0, tuples, size=tuples)]]  # the start of some tuple
    next_states = np.where(terminal[:, None], rng.uniform(0, 100, size=(tuples, 2)), inner)
    rewards = rng.normal(-1.0, 0.5, size=tuples) + 20 * terminal
    return Experience(points[start], next_states, rewards, terminal)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_regression_tree_fpe_is_sklearns_plain_loop_on_continuous_rewards(seed):
    # The truth: Eq. 2 as the plainest loop with scikit-learn's DecisionTreeRegressor(
    # min_samples_split=30). With continuous targets, splits tie only where two features make
    # the same partition, which leaves V at every state of a tuple unchanged: V agrees to
    # rounding (the sums of the targets are added in another order) at every iteration.
    exp = random_experience(seed)
    sklearn_tree = DecisionTreeRegressor(min_samples_split=30)
    for options in (dict(tolerance=0.0, patience=None, max_iterations=60), dict()):
        ours = fitted_policy_evaluation(exp, gamma=0.9, random_state=seed, **options)
        value, iterations, stopped, deltas = reference_fpe(
            exp, gamma=0.9, regressor=sklearn_tree, random_state=seed, **options
        )
        assert (ours.iterations, ours.stopped) == (iterations, stopped)
        np.testing.assert_allclose(ours.deltas, deltas, rtol=1e-9, atol=1e-9)
        inner = exp.next_states[~exp.terminal]
        for x in (exp.states, inner):
            np.testing.assert_allclose(ours.value(x), value(x), rtol=1e-9, atol=1e-9)


def test_regression_tree_fpe_on_rrst_data_is_as_close_to_sklearns_as_sklearns_seeds(paper_trees):
    # On a tree's own tuples the targets take few values (rewards -1, +100, -30 and the
    # leaves of the previous V), so splits tie often and the trees part ways at the ties;
    # FPE then stops on its plateau where the changes chatter. The claim is statistical: V
    # from RegressionTree is as close to scikit-learn's as scikit-learn's is to itself under
    # another random_state (which breaks its ties another way).
    world, experiences, _ = paper_trees
    experience = experiences[1]
    states = experience.states

    def v(regressor, seed):
        return fitted_policy_evaluation(experience, gamma=world.gamma, regressor=regressor, random_state=seed).value(
            states
        )

    sklearn_tree = DecisionTreeRegressor(min_samples_split=30)
    ours = [np.median(np.abs(v(None, s) - v(sklearn_tree, s))) for s in range(3)]
    theirs = [np.median(np.abs(v(sklearn_tree, s) - v(sklearn_tree, s + 10))) for s in range(3)]
    assert np.mean(ours) <= 2 * np.mean(theirs) + 1e-3
