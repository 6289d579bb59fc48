"""RRTPI end to end on small worlds: history, determinism, best-leaf rules, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.ensemble import ExtraTreesRegressor
from sklearn.neighbors import KNeighborsRegressor
from worlds import small_world

from rrtpi_mj import RRTPI, ConfigurationError
from rrtpi_mj.domains import Terminal
from rrtpi_mj.rrst import Tree
from rrtpi_mj.rrtpi import BEST_LEAF_RULES, Progress, best_leaf


@pytest.fixture
def run(controller):
    world = small_world(controller)
    return RRTPI(world, samples=400, seed=1, particles=2000).run(iterations=3)


def test_history_and_trees(run):
    assert len(run.trees) == len(run.history) == len(run.values) == 3
    for i, h in enumerate(run.history, start=1):
        assert h.iteration == i
        assert h.tree_size == 401
        assert 1 <= h.fpe_iterations <= 500
        assert h.fpe_stopped in ("tolerance", "plateau", "cap")
        assert h.seconds >= h.rrst_seconds > 0
        assert h.goal_nodes == int((run.trees[i - 1].terminal == Terminal.GOAL).sum())
        assert h.best_path_length == pytest.approx(run.path_length(iteration=i - 1))


def test_best_path_is_a_tree_path(run):
    path = run.best_path("value")
    tree = run.trees[-1]
    np.testing.assert_array_equal(path[0], run.domain.start)
    assert run.path_length("value") == pytest.approx(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    # Consecutive states are parent and child in the tree.
    ids = [int(np.flatnonzero(np.all(tree.states == p, axis=1))[0]) for p in path]
    for a, b in zip(ids[:-1], ids[1:], strict=True):
        assert tree.parents[b] == a
    v = run.value(tree.states)
    assert v[ids[-1]] == v.max(), "the paper's rule: the node with the highest V"
    assert run.path_reaches_goal("value") == (run.domain.classify(path[-1:])[0] == Terminal.GOAL)


def test_default_rule_is_goal_value_everywhere(run):
    """One default best-node rule for every robot: the API's, the Result's and the command line's."""
    import inspect

    from rrtpi_mj.cli import build_parser
    from rrtpi_mj.domains import ROBOTS, robot_class
    from rrtpi_mj.rrtpi import DEFAULT_BEST

    assert DEFAULT_BEST == "goal-value"
    assert inspect.signature(RRTPI).parameters["best"].default == DEFAULT_BEST
    assert run.rule == DEFAULT_BEST and run.config["best"] == DEFAULT_BEST
    np.testing.assert_array_equal(run.best_path(), run.best_path("goal-value"))
    assert run.reached_goal == run.path_reaches_goal("goal-value")
    for name in ROBOTS:
        assert robot_class(name).DEFAULT_BEST == DEFAULT_BEST, name
        args = build_parser().parse_args(["run", name])
        assert args.best == DEFAULT_BEST and not args.paper_sampling, name


def test_goal_rules_end_in_the_goal(run):
    if not (run.trees[-1].terminal == Terminal.GOAL).any():
        pytest.skip("no goal node in this tiny tree")
    for rule in ("goal-value", "goal-shortest"):
        assert run.path_reaches_goal(rule)


def test_best_leaf_rules_by_hand():
    # root 0 -> 1 -> 2 (goal, long way) ; root 0 -> 3 (goal, short) ; 0 -> 4 (high V, not goal)
    states = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.5], [0.5, -0.5]])
    tree = Tree(
        states=states,
        parents=np.array([-1, 0, 1, 0, 0]),
        rewards=np.zeros(5),
        terminal=np.array([0, 0, 1, 1, 0], dtype=np.int8),
    )
    values = np.array([0.0, 5.0, 1.0, 2.0, 9.0])
    space = small_world("kinematic").space
    assert best_leaf(tree, values, "value", space) == 4
    assert best_leaf(tree, values, "goal-value", space) == 2  # its parent 1 has V 5 > V(0) = 0
    assert best_leaf(tree, values, "goal-shortest", space) == 3  # length 0.5 < 2
    no_goal = Tree(states, tree.parents, tree.rewards, np.zeros(5, dtype=np.int8))
    assert best_leaf(no_goal, values, "goal-shortest", space) == 4  # falls back to "value"
    with pytest.raises(ConfigurationError, match="unknown best-leaf rule"):
        best_leaf(tree, values, "best", space)


def test_determinism_and_no_global_rng(controller):
    world = small_world(controller, noise_std=0.05) if controller == "pd" else small_world(controller)
    state = np.random.get_state()  # noqa: NPY002 - checking the legacy global RNG is untouched
    a = RRTPI(world, samples=200, seed=7, particles=1000).run(iterations=2)
    after = np.random.get_state()  # noqa: NPY002
    assert after[1].tobytes() == state[1].tobytes(), "the global numpy RNG is never used"
    b = RRTPI(world, samples=200, seed=7, particles=1000).run(iterations=2)
    c = RRTPI(world, samples=200, seed=8, particles=1000).run(iterations=2)
    for ta, tb in zip(a.trees, b.trees, strict=True):
        np.testing.assert_array_equal(ta.states, tb.states)
    grid = np.random.default_rng(0).uniform(0, 20, size=(100, 2))
    np.testing.assert_array_equal(a.value(grid), b.value(grid))
    np.testing.assert_array_equal(a.best_path(), b.best_path())
    assert not np.array_equal(a.trees[-1].states, c.trees[-1].states)


def test_first_iteration_is_uniform_then_biased():
    """Iteration 1 uses V = 0 (uniform g); later trees follow V toward the goal."""
    world = small_world("kinematic", puddles=[])
    result = RRTPI(world, samples=600, seed=0, particles=4000).run(iterations=3)
    first, last = result.trees[0], result.trees[-1]
    goal_centre = np.array([17.0, 17.0])
    d_first = np.linalg.norm(first.states - goal_centre, axis=1).mean()
    d_last = np.linalg.norm(last.states - goal_centre, axis=1).mean()
    assert d_last < d_first, "g proportional to V pulls the tree toward the goal"


@pytest.mark.parametrize(
    "regressor", [ExtraTreesRegressor(n_estimators=5, min_samples_split=30), KNeighborsRegressor(n_neighbors=5)]
)
def test_any_regressor(regressor):
    result = RRTPI(small_world("kinematic"), samples=200, seed=0, particles=1000, regressor=regressor).run(iterations=2)
    assert result.value(np.array([[15.0, 15.0]])).shape == (1,)
    assert regressor.__dict__.get("estimators_") is None, "the user's regressor is cloned, not fitted"


def test_callback_reports_progress():
    events: list[Progress] = []
    RRTPI(small_world("kinematic"), samples=300, particles=500).run(iterations=2, callback=events.append)
    phases = [(e.iteration, e.phase) for e in events]
    assert (1, "rrst") in phases and (1, "fpe") in phases and (2, "fpe") in phases
    last_rrst = [e for e in events if e.phase == "rrst" and e.iteration == 2][-1]
    assert last_rrst.done == last_rrst.total == 300


def test_unmasked_targets_option():
    world = small_world("kinematic")
    masked = RRTPI(world, samples=300, seed=0, particles=1000).run(iterations=1)
    unmasked = RRTPI(world, samples=300, seed=0, particles=1000, mask_terminal=False).run(iterations=1)
    np.testing.assert_array_equal(masked.trees[0].states, unmasked.trees[0].states)
    goal = np.array([[17.0, 17.0]])
    # Bootstrapping V inside the terminal goal inflates V near it.
    assert unmasked.value(goal)[0] > masked.value(goal)[0]


BAD = [
    (dict(samples=0), r"samples must be an integer in \[1, 100000000\]"),
    (dict(samples=2.5), "samples"),
    (dict(particles=0), "particles"),
    (dict(seed=-1), "seed"),
    (dict(gamma=1.5), "gamma"),
    (dict(tolerance=float("nan")), "tolerance"),
    (dict(best="shortest"), "best must be one of"),
    (dict(terminal_nearest="x"), "terminal_nearest"),
    (dict(regressor=object()), "fit and predict"),
    (dict(fpe_patience=0), "fpe_patience"),
    (dict(batch=0), "batch"),
]


@pytest.mark.parametrize("kwargs,message", BAD)
def test_bad_arguments(kwargs, message):
    with pytest.raises(ConfigurationError, match=message):
        RRTPI(small_world("kinematic"), **kwargs)


def test_bad_iterations_and_domain():
    rrtpi = RRTPI(small_world("kinematic"), samples=10)
    for bad in (0, -1, 1.5):
        with pytest.raises(ConfigurationError, match="iterations must be an integer >= 1"):
            rrtpi.run(iterations=bad)
    with pytest.raises(ConfigurationError, match="Domain"):
        RRTPI("puddle")


def test_rules_listed():
    assert BEST_LEAF_RULES == ("value", "goal-value", "goal-shortest")


def test_pipeline_regressor_is_seeded_deep():
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.tree import ExtraTreeRegressor

    def run():
        reg = make_pipeline(StandardScaler(), ExtraTreeRegressor(min_samples_split=10))
        return RRTPI(small_world("kinematic"), samples=200, seed=2, particles=500, regressor=reg).run(1)

    grid = np.random.default_rng(0).uniform(0, 20, size=(50, 2))
    np.testing.assert_array_equal(run().value(grid), run().value(grid))


def test_non_estimator_regressor_is_refused_up_front():
    class Duck:
        def fit(self, X, y):
            return self

        def predict(self, X):
            return np.zeros(len(X))

    with pytest.raises(ConfigurationError, match="cannot be cloned"):
        RRTPI(small_world("kinematic"), regressor=Duck())


def test_result_queries_are_checked():
    result = RRTPI(small_world("kinematic"), samples=50, particles=200).run(iterations=2)
    with pytest.raises(ConfigurationError, match=r"shape \(n, 2\)"):
        result.value(np.zeros((2, 3)))
    with pytest.raises(ConfigurationError, match="finite"):
        result.value([[np.nan, 1.0]])
    assert result.value([5.0, 5.0]).shape == (1,)
    with pytest.raises(ConfigurationError, match=r"iteration must be an integer in \[-2, 1\]"):
        result.best_path(iteration=5)
    np.testing.assert_array_equal(result.best_path(iteration=-2), result.best_path(iteration=0))


@pytest.mark.parametrize("name", ["mask_terminal", "warm_start"])
def test_flags_must_be_bools(name):
    with pytest.raises(ConfigurationError, match=f"{name} must be True or False"):
        RRTPI(small_world("kinematic"), **{name: "no"})


def _fingertip(robot, state):
    """The reacher's fingertip by MuJoCo's own forward kinematics (not the robot's workspace map)."""
    import mujoco

    data = mujoco.MjData(robot.model)
    data.qpos[robot.qpos_adr] = state
    mujoco.mj_kinematics(robot.model, data)
    return data.body("finger").xpos[:2].copy()


@pytest.mark.parametrize("robot", ["puddle", "reacher"])
def test_default_best_path_ends_in_the_goal_whenever_the_tree_reaches_it(robot):
    """On several seeds: a tree holding a goal node gives a default best path that ends in the
    goal, checked by the goal's geometry (the paper preset's box by its corners, the reacher's
    target disc by MuJoCo's fingertip position), not by the tree's terminal codes."""
    from rrtpi_mj.domains import PuddleWorld, Reacher

    if robot == "puddle":
        world = PuddleWorld.preset("paper", controller="kinematic")
        runs = [RRTPI(world, samples=1500, seed=s, particles=5000).run(2) for s in (101, 102, 103, 104)]

        def in_goal(state):
            return bool(90 < state[0] < 100 and 90 < state[1] < 100)
    else:
        world = Reacher.preset("easy")
        runs = [RRTPI(world, samples=600, seed=s, particles=5000).run(2) for s in (2, 3, 4)]

        def in_goal(state):
            return bool(np.linalg.norm(_fingertip(world, state) - [-0.15, 0.10]) < 0.05)

    reaching = 0
    for result in runs:
        for i, tree in enumerate(result.trees):
            if not (tree.terminal == Terminal.GOAL).any():
                continue
            reaching += 1
            end = result.best_path(iteration=i)[-1]
            assert in_goal(end), (result.config["seed"], i, end)
    assert reaching >= 2, "too few trees reached the goal for the test to say anything"
