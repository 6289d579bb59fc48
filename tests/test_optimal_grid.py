"""The reacher's reference optimum (rrtpi_mj.optimal_grid), against independent truths.

The truths: the exact visibility-graph optimum of the point mass (rrtpi_mj.optimal), the
closed-form inverse kinematics of the arm (with no obstacle the optimum is the joint-space
distance from the start to the target's preimage), and the robot's own terminal test on a dense
sampling of the returned path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rrtpi_mj.domains import Box, Disc, PuddleWorld, Reacher, StateSpace, Terminal
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.optimal import OptimalPath, optimal_path
from rrtpi_mj.optimal_grid import DEFAULT_CELLS, grid_optimal_path

#: floating-point slack on the bounds' comparisons
SLACK = 1e-9


def dense(robot, path: np.ndarray, spacing: float = 2e-3) -> np.ndarray:
    """States along the path every ``spacing`` (wrapped coordinates the short way)."""
    pieces = []
    for a, b in zip(path[:-1], path[1:], strict=True):
        step = robot.space.difference(a, b)
        count = max(2, math.ceil(float(np.linalg.norm(step)) / spacing) + 1)
        pieces.append(a + np.linspace(0, 1, count)[:, None] * step)
    return robot.space.normalize(np.concatenate(pieces))


def assert_feasible(robot, best: OptimalPath) -> None:
    """The path starts at the start, no sampled state lies in a hazard, it ends in the goal, and
    its length is the state space's path length."""
    np.testing.assert_allclose(best.path[0], robot.space.normalize(robot.start), atol=1e-12)
    codes = robot.classify(dense(robot, best.path))
    assert not np.any(codes == Terminal.HAZARD), "the path enters a hazard"
    assert robot.classify(best.path[-1:])[0] == Terminal.GOAL, "the path ends in the goal"
    assert robot.space.path_length(best.path) == pytest.approx(best.length, rel=1e-12)
    assert best.lower_bound <= best.length and not best.exact


def ik_distance(robot: Reacher, samples: int = 20_000) -> float:
    """The wrapped joint-space distance from the start to the nearest state whose fingertip lies
    on the target disc's boundary, by closed-form inverse kinematics of the two links."""
    links = np.asarray(robot.links)
    assert np.all(links[:, 1] == 0), "the closed form below takes the links along their x axes"
    l1, l2 = links[:, 0]
    angle = np.linspace(0, 2 * np.pi, samples, endpoint=False)
    rim = robot.target + robot.target_radius * np.column_stack([np.cos(angle), np.sin(angle)]) - robot.base
    cos_wrist = (np.sum(rim**2, axis=1) - l1**2 - l2**2) / (2 * l1 * l2)
    rim, cos_wrist = rim[np.abs(cos_wrist) <= 1], cos_wrist[np.abs(cos_wrist) <= 1]
    states = []
    for sign in (-1.0, 1.0):
        wrist = sign * np.arccos(cos_wrist)
        shoulder = np.arctan2(rim[:, 1], rim[:, 0]) - np.arctan2(l2 * np.sin(wrist), l1 + l2 * np.cos(wrist))
        states.append(np.column_stack([shoulder, wrist]))
    q = robot.space.normalize(np.concatenate(states))
    q = q[np.abs(q[:, 1]) <= robot.space.high[1]]
    np.testing.assert_allclose(robot.workspace(q), np.concatenate([rim, rim])[: len(q)] + robot.base, atol=1e-12)
    return float(np.min(robot.space.distance(robot.start, q)))


# -- independent truths -------------------------------------------------------------------------


@pytest.mark.parametrize("preset", ["paper", "classic"])
def test_point_mass_bounds_bracket_the_visibility_graph_optimum(preset):
    world = PuddleWorld.preset(preset, controller="kinematic")
    exact = optimal_path(world)  # 114.03 (exact) and 116.494 (bracketed to ~1e-3)
    best = grid_optimal_path(world, 128)
    assert best.lower_bound <= exact.length + SLACK
    assert exact.lower_bound <= best.length + SLACK
    assert best.error_bound < 0.15
    assert_feasible(world, best)
    # the point mass's box puddle: the feasible path finds the exact corner route
    if preset == "paper":
        assert best.length == pytest.approx(math.hypot(40, 50) + 50, abs=1e-3)


def test_reacher_without_obstacles_is_the_distance_to_the_target_preimage():
    arm = Reacher(start=(0.0, 0.5), target=(-0.15, 0.10), target_radius=0.05)
    truth = ik_distance(arm)
    best = grid_optimal_path(arm, 128)
    assert best.lower_bound <= truth + SLACK  # truth is the sampled minimum, a hair above the true one
    assert truth <= best.length + 1e-7
    assert best.error_bound < 0.01
    assert best.length == pytest.approx(truth, abs=1e-4)  # the feasible path is tight
    assert_feasible(arm, best)


def test_wrap_the_short_way_crosses_the_shoulder_seam():
    # The start is just below +pi, the target's nearest preimage just above -pi: 0.5 rad across
    # the seam, 2 pi - 0.5 the other way round.
    probe = Reacher(target=(-0.15, 0.10), target_radius=0.02)
    target = probe.workspace(np.array([-2.9, 0.6]))
    arm = Reacher(start=(2.95, 0.4), target=tuple(target), target_radius=0.02)
    truth = ik_distance(arm)
    assert truth < 1.0
    best = grid_optimal_path(arm, 128)
    assert best.lower_bound <= truth + SLACK and truth <= best.length + 1e-7
    assert best.length == pytest.approx(truth, abs=1e-4)
    assert_feasible(arm, best)
    assert np.any(np.abs(np.diff(best.path[:, 0])) > np.pi), "the normalised path jumps the seam"

    # An obstacle on the seam, across the straight way: the path bends round it, still the short way.
    blocker = Disc(tuple(probe.workspace(np.array([np.pi, 0.5]))), 0.02)
    walled = Reacher(start=(2.95, 0.4), target=tuple(target), target_radius=0.02, obstacles=[blocker])
    around = grid_optimal_path(walled, 128)
    assert_feasible(walled, around)
    assert truth < around.lower_bound <= around.length < 1.5
    assert around.error_bound < 0.05


#: where the presets' optima lie: the intersection of the brackets measured at 256 to 1024 cells
OPTIMA = {"easy": (2.27597, 2.27732), "hard": (2.75084, 2.75163)}


def test_reacher_presets_are_feasible_and_the_bound_shrinks_with_the_lattice():
    for preset, (low, high) in OPTIMA.items():
        arm = Reacher.preset(preset)
        coarse, fine = grid_optimal_path(arm, 96), grid_optimal_path(arm, 256)
        for best in (coarse, fine):
            assert_feasible(arm, best)
            assert best.lower_bound <= high + SLACK and low <= best.length + SLACK
        assert fine.error_bound < coarse.error_bound
        assert fine.error_bound < 0.015
        # two valid brackets of one number overlap
        assert max(coarse.lower_bound, fine.lower_bound) <= min(coarse.length, fine.length) + SLACK


def test_a_pair_of_cells_and_the_dispatch(monkeypatch):
    arm = Reacher.preset("hard")
    best = optimal_path(arm, cells=(96, 86))
    assert isinstance(best, OptimalPath)
    low, high = OPTIMA["hard"]
    assert best.lower_bound <= high + SLACK and low <= best.length + SLACK
    # optimal_path sends a robot with a workspace map to grid_optimal_path at DEFAULT_CELLS
    import rrtpi_mj.optimal_grid as grid

    calls = []
    monkeypatch.setattr(grid, "grid_optimal_path", lambda robot, cells: calls.append((robot, cells)) or best)
    assert optimal_path(arm) is best
    assert calls == [(arm, DEFAULT_CELLS)]
    # and a point robot still gets the exact visibility graph
    paper = optimal_path(PuddleWorld.preset("paper", controller="kinematic"))
    assert paper.exact and paper.length == pytest.approx(math.hypot(40, 50) + 50)


def test_start_in_the_goal_is_zero():
    arm = Reacher(start=(0.0, 0.5), target=(0.20, 0.12), target_radius=0.05)
    arm.start = np.array([0.5, 0.05])  # the fingertip of this pose lies in the target
    assert arm.classify(arm.start[None])[0] == Terminal.GOAL
    best = grid_optimal_path(arm, 64)
    assert best.length == 0.0 and best.lower_bound == 0.0 and best.exact


# -- errors --------------------------------------------------------------------------------------


class _Cube:
    """A domain whose state space is 3-D."""

    space = StateSpace((0, 0, 0), (1, 1, 1))
    start = np.array([0.5, 0.5, 0.5])
    workspace_names = ()


def test_errors():
    with pytest.raises(ConfigurationError, match="2-D"):
        grid_optimal_path(_Cube())
    arm = Reacher.preset("easy")
    for cells in (8, 10_000, 12.5, "many", (96,), True):
        with pytest.raises(ConfigurationError, match="cells"):
            grid_optimal_path(arm, cells)
    inside = Reacher.preset("easy")
    inside.start = np.array([0.7, 1.0])  # this pose's fingertip lies in the obstacle
    assert inside.classify(inside.start[None])[0] == Terminal.HAZARD
    with pytest.raises(ConfigurationError, match="inside a hazard"):
        grid_optimal_path(inside, 64)
    # an obstacle that covers the whole target, with a margin: no path can touch the target
    # (the robots refuse such a layout when built, so it is set on a built one here)
    over = Disc((-0.15, 0.10), 0.06)
    with pytest.raises(ConfigurationError, match="no free state reaches the target"):
        Reacher(target=(-0.15, 0.10), target_radius=0.03, obstacles=[over])
    covered = Reacher(target=(-0.15, 0.10), target_radius=0.03)
    covered.hazards = (over,)
    with pytest.raises(ConfigurationError, match="cannot be reached"):
        grid_optimal_path(covered, 64)
    # the point mass's goal walled off by a puddle that holds it
    wall = Box((80, 80), (100, 100))
    with pytest.raises(ConfigurationError, match="no free state reaches the goal"):
        PuddleWorld(puddles=[wall], goal=Box((90, 90), (95, 95)), controller="kinematic")
    walled = PuddleWorld(goal=Box((90, 90), (95, 95)), controller="kinematic")
    walled.hazards = (wall,)
    with pytest.raises(ConfigurationError, match="cannot be reached"):
        grid_optimal_path(walled, 64)
