"""The kinematic controller on every arm: a straight joint-space step checked every ``resolution``."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from rrtpi_mj import RRTPI
from rrtpi_mj.cli import build_parser
from rrtpi_mj.controllers.base import steer
from rrtpi_mj.controllers.kinematic import KinematicController
from rrtpi_mj.domains import Jaco, Reacher
from rrtpi_mj.domains.arm import RESOLUTION, MjcfArm
from rrtpi_mj.domains.base import Terminal
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.invariants import edge_limit, tree_violations
from rrtpi_mj.state_space import StateSpace

# One hinge swinging a long thin rod past a thin wall: a step of 0.3 rad moves the rod's tip 0.3 m,
# across the 1 cm wall; only a fine check sees the rod inside it.
ROD = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="rod" pos="0 0 0">
      <joint name="hinge" type="hinge" axis="0 0 1" range="-3 3"/>
      <geom name="rod" type="capsule" fromto="0.6 0 0 1.0 0 0" size="0.002"/>
      <site name="tip" pos="1.0 0 0"/>
    </body>
    <geom name="wall" type="box" pos="0.8 0.15 0" size="0.3 0.005 0.1"/>
  </worldbody>
</mujoco>
"""


def _rod(resolution: float | None = None, xml: str = ROD, **options) -> MjcfArm:
    """The rod arm: kinematic at ``resolution`` by default, or another controller's ``options``."""
    options = options or {"controller": "kinematic", "resolution": resolution}
    return MjcfArm(
        mujoco.MjSpec.from_string(xml),
        joints=["hinge"],
        site="tip",
        hazards=["wall"],
        target=(0.0, -1.0, 0.0),
        target_radius=0.05,
        start=(0.0,),
        step=0.3,
        **options,
    )


def test_substeps_are_the_straight_segment_at_most_resolution_apart():
    space = StateSpace((-math.pi, -2.0, -1.0), (math.pi, 2.0, 1.0), (True, False, False))
    rng = np.random.default_rng(0)
    states = space.sample_uniform(50, rng)
    targets = space.sample_uniform(50, rng)
    controller = KinematicController(space, 0.25, resolution=0.02)
    path = controller.move(states, targets, rng)
    assert path.shape == (50, 1 + math.ceil(0.25 / 0.02), 3)
    ends = steer(space, states, targets, 0.25)  # the paper's straight step
    assert np.array_equal(path[:, 0], states) and np.allclose(path[:, -1], ends)
    gaps = np.linalg.norm(np.diff(path, axis=1), axis=2)
    assert np.all(gaps <= 0.02 + 1e-12)
    # every substep lies on the segment from the start to the end
    direction = (ends - states)[:, None, :]
    offsets = path - states[:, None, :]
    cross = offsets - np.sum(offsets * direction, axis=2, keepdims=True) / np.maximum(
        np.sum(direction * direction, axis=2, keepdims=True), 1e-300
    ) * direction
    assert np.abs(cross).max() < 1e-12
    assert KinematicController(space, 0.25).move(states, targets, rng).shape == (50, 2, 3)  # the point mass's


def test_the_resolution_decides_whether_a_thin_wall_is_seen():
    """The step jumps over the wall when checked at its ends only; at the default resolution it stops in it.
    The truth: mj_geomDistance between rod and wall along a dense sweep."""
    fine, coarse = _rod(RESOLUTION), _rod(0.3)
    sweep = np.linspace(0, 0.3, 3001)[:, None]
    assert np.min(fine.terminals.distances(sweep)) < 0  # the rod does pass through the wall
    rng = np.random.default_rng(0)
    target = np.array([[1.0]])
    out_fine = fine.extend(np.zeros((1, 1)), target, rng)
    out_coarse = coarse.extend(np.zeros((1, 1)), target, rng)
    assert out_fine.terminal[0] == Terminal.HAZARD
    assert fine.terminals.distances(out_fine.next_states)[0] < fine.terminals.clearance
    assert out_coarse.terminal[0] == 0  # the coarse check misses it
    motion = fine.motion(np.zeros(1), target[0], rng)
    assert np.all(np.diff(motion[:, 0]) <= RESOLUTION + 1e-12)


@pytest.mark.parametrize("make", [lambda: Reacher.preset("easy", controller="kinematic"),
                                  lambda: Jaco.preset("shelf", controller="kinematic")])
def test_kinematic_arms_are_physics_free_geometric_steps(make):
    robot = make()
    assert robot.controller_name == "kinematic" and isinstance(robot.controller, KinematicController)
    assert robot.controller.substep_seconds is None and robot.controller.resolution == RESOLUTION
    assert robot.step == robot.joint_step and robot.step_unit == "rad"
    assert robot.step == (Jaco.DEFAULT_STEPS["pd"] if isinstance(robot, Jaco) else 0.1)
    limit = edge_limit(robot)
    assert limit.metric == "state" and limit.bound == pytest.approx(robot.step)
    assert robot.servo.model is robot.model  # its plans execute on the model's servos


def test_a_kinematic_reacher_tree_keeps_every_invariant():
    robot = Reacher.preset("easy", controller="kinematic")
    result = RRTPI(robot, samples=200, seed=0).run(iterations=1)
    assert tree_violations(result.trees[-1], robot) == []
    again = RRTPI(robot, samples=200, seed=0).run(iterations=1)
    assert np.array_equal(result.trees[-1].states, again.trees[-1].states)


def test_kinematic_jaco_finds_goal_states_for_its_bias():
    robot = Jaco.preset("shelf", controller="kinematic")
    goals = robot.goal_states()
    assert goals is not None and len(goals) > 0
    assert np.all(robot.classify(goals) == Terminal.GOAL)


def test_options_that_need_physics_are_refused():
    with pytest.raises(ConfigurationError, match="noise_std needs a physics controller"):
        Reacher.preset("easy", controller="kinematic", noise_std=0.1)
    with pytest.raises(ConfigurationError, match="horizon needs a physics controller"):
        Reacher.preset("easy", controller="kinematic", horizon=10)
    with pytest.raises(ConfigurationError, match="resolution is the kinematic controller's"):
        Reacher.preset("easy", controller="pd", resolution=0.01)
    with pytest.raises(ConfigurationError, match="no longer than the step"):
        Reacher.preset("easy", controller="kinematic", resolution=0.5)
    with pytest.raises(ConfigurationError, match="resolution"):
        _rod(-1.0)


def test_the_command_line_offers_the_kinematic_controller_to_every_arm():
    parser = build_parser()
    for robot in ("reacher", "jaco", "mjcf"):
        args = parser.parse_args(["run", robot, "--controller", "kinematic", "--resolution", "0.01"])
        assert args.controller == "kinematic" and args.resolution == 0.01
    with pytest.raises(SystemExit):
        parser.parse_args(["run", "puddle", "--resolution", "0.01"])  # the point mass checks its chord exactly


def test_a_plan_checks_the_chords_between_physics_substeps():
    """A coarse servo (4 physics steps per 0.3 rad) jumps a short rod over the thin wall between
    two substeps: growth (``extend``) checks the substeps only and sees no hazard; a plan's
    ``extend_motions`` checks the chords at ``plan_resolution`` too and stops in the wall, where a
    brute-force sampling of the chords (every 1e-4 rad) finds the first contact."""
    arm = _rod(xml=ROD.replace('fromto="0.6 0 0 1.0 0 0"', 'fromto="0.9 0 0 1.0 0 0"'), controller="pd", horizon=4)
    assert arm.plan_resolution == RESOLUTION
    start, aim = np.zeros((1, 1)), np.array([[0.3]])
    substeps = arm.motion(start[0], aim[0], np.random.default_rng(0))[:, 0]
    assert np.diff(substeps).max() > 0.1  # the servo's substeps are far apart...
    codes = arm.classify(substeps[:, None])
    assert not np.any(codes == Terminal.HAZARD)  # ...and none of them is in the wall
    grown = arm.extend(start, aim, np.random.default_rng(0))
    assert grown.terminal[0] == Terminal.NONE
    planned, motions = arm.extend_motions(start, aim, np.random.default_rng(0))
    assert planned.terminal[0] == Terminal.HAZARD and planned.valid[0]
    dense = np.concatenate([np.arange(a, b, 1e-4) for a, b in zip(substeps[:-1], substeps[1:], strict=True)])
    first = dense[np.argmax(arm.classify(dense[:, None]) == Terminal.HAZARD)]
    assert arm.classify(planned.next_states)[0] == Terminal.HAZARD
    assert first - 1e-4 <= planned.next_states[0, 0] <= first + RESOLUTION
    assert motions[0][-1, 0] == pytest.approx(planned.next_states[0, 0])
    # a kinematic step checked at the plan's resolution has no chord to check: extend_motions is extend
    kin = _rod(RESOLUTION)
    rng = np.random.default_rng(1)
    states, targets = rng.uniform(-2, 2, (40, 1)), rng.uniform(-2, 2, (40, 1))
    a, b = kin.extend(states, targets, rng), kin.extend_motions(states, targets, rng)[0]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
