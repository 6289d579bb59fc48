"""Robot.execute: the servos track a timed trajectory in MuJoCo physics, every substep checked; checked
against the trajectory itself, mj_geomDistance and the fingertip's distance to the target."""

from __future__ import annotations

import numpy as np
import pytest

from rrtpi_mj.assets import model_path
from rrtpi_mj.domains import Box, Jaco, PuddleWorld, Reacher
from rrtpi_mj.domains.base import Terminal
from rrtpi_mj.errors import ConfigurationError, ModelError
from rrtpi_mj.plan import plan_path
from rrtpi_mj.trajectory import Trajectory

#: a reacher goal state whose straight joint-space path from the start is free (the fingertip swings
#: clockwise, away from the obstacle, into the target)
REACHER_GOAL = (-2.7, -1.5)


def _independent_error(robot, traj: Trajectory, ex) -> float:
    reference, _ = traj.sample(ex.times)
    return float(np.abs(robot.space.difference(reference, ex.states)).max())


@pytest.mark.parametrize("controller", ["pd", "kinematic"])
def test_reacher_execution_reaches_the_goal(controller):
    robot = Reacher.preset("easy", controller=controller)
    plan = plan_path(robot, [robot.start, REACHER_GOAL], 0, max_rounds=0)
    assert plan.reached_goal
    traj = plan.trajectory()
    ex = robot.execute(traj)
    assert ex.reached_goal and ex.terminal == Terminal.GOAL and not ex.diverged
    assert ex.tracking_error <= 0.05
    assert ex.tracking_error == pytest.approx(_independent_error(robot, traj, ex), abs=1e-9)
    assert np.allclose(np.diff(ex.times), robot.model.opt.timestep)
    assert np.array_equal(ex.states[0], traj.positions[0])
    # every state before the last is free and outside the target, the last inside it (independent tests)
    assert np.all(robot.terminals.distances(ex.states) >= robot.terminals.clearance)  # the clearance kept
    gap = np.linalg.norm(robot.workspace(ex.states) - robot.target, axis=1)
    assert np.all(gap[:-1] >= robot.target_radius) and gap[-1] < robot.target_radius
    assert ex.duration <= traj.duration + ex.settle + 1e-9


def test_execution_stops_at_the_first_hazard_substep():
    """A hand-made trajectory that swings the arm through the obstacle: the execution ends at the first
    physics step closer than the clearance (by mj_geomDistance, and none before)."""
    robot = Reacher.preset("easy", controller="pd")
    times = np.linspace(0.0, 2.0, 101)
    positions = np.column_stack([0.75 * times, np.full_like(times, 0.5)])
    velocities = np.column_stack([np.full_like(times, 0.75), np.zeros_like(times)])
    traj = Trajectory(
        times, positions, velocities, np.zeros_like(positions), np.ones(2), np.ones(2), 0.02, positions[[0, -1]]
    )
    ex = robot.execute(traj)
    assert ex.terminal == Terminal.HAZARD and not ex.reached_goal
    clearance = robot.terminals.distances(ex.states)
    keep = robot.terminals.clearance
    assert clearance[-1] < keep and np.all(clearance[:-1] >= keep)
    assert ex.times[-1] < traj.duration


def test_point_mass_kinematic_plan_executes_on_its_servos():
    world = PuddleWorld(start=(10, 10), puddles=[Box((40, 30), (60, 70))], controller="kinematic")
    plan = plan_path(world, [world.start, (70.0, 20.0), (75.0, 80.0), (95.0, 95.0)], 0, max_rounds=0)
    traj = plan.trajectory()
    ex = world.execute(traj)
    assert ex.reached_goal and ex.tracking_error < 0.05
    assert np.all(Box((40, 30), (60, 70)).signed_distance(ex.states) >= 0)
    assert ex.tracking_error == pytest.approx(_independent_error(world, traj, ex), abs=1e-9)


def test_same_trajectory_same_execution():
    robot = Reacher.preset("easy", controller="kinematic")
    traj = plan_path(robot, [robot.start, REACHER_GOAL], 0, max_rounds=0).trajectory()
    a, b = robot.execute(traj), robot.execute(traj)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.times, b.times)


def test_execution_needs_position_servos(tmp_path):
    xml = model_path("point_mass_puddle.xml").read_text()
    start, end = xml.index("<actuator>"), xml.index("</actuator>") + len("</actuator>")
    bare = tmp_path / "bare.xml"
    bare.write_text(xml[:start] + xml[end:])
    world = PuddleWorld(start=(10, 10), controller="kinematic", model=bare)
    traj = plan_path(world, [world.start, (20.0, 10.0)], 0, max_rounds=0).trajectory()
    with pytest.raises(ModelError, match="no <position> servo on 'x'"):
        world.execute(traj)


def test_bad_arguments():
    robot = Reacher.preset("easy", controller="kinematic")
    traj = plan_path(robot, [robot.start, (-0.3, 0.5)], 0, max_rounds=0).trajectory()
    with pytest.raises(ConfigurationError, match="settle"):
        robot.execute(traj, settle=-1)
    with pytest.raises(ConfigurationError, match="Trajectory"):
        robot.execute(traj.positions)  # type: ignore[arg-type]
    world = PuddleWorld.preset("paper", controller="kinematic")
    with pytest.raises(ConfigurationError, match="coordinates"):
        world.execute(
            Trajectory(traj.times, traj.positions[:, :1], traj.velocities[:, :1], traj.accelerations[:, :1],
                       np.ones(1), np.ones(1), traj.dt, traj.positions[[0, -1], :1])
        )


@pytest.mark.parametrize("controller", ["pd", "kinematic"])
def test_jaco_tracks_a_short_trajectory(controller):
    robot = Jaco.preset("shelf", controller=controller)
    via = robot.start + np.array([0.4, 0.0, 0.0, 0.3, 0.0, 0.0])
    plan = plan_path(robot, [robot.start, via], 0, max_rounds=0)
    traj = plan.trajectory()
    assert np.all(np.abs(traj.velocities) <= 1.001 * robot.max_velocity)
    ex = robot.execute(traj, settle=0.1)
    assert ex.terminal == 0 and ex.tracking_error < 1e-3
    assert ex.tracking_error == pytest.approx(_independent_error(robot, traj, ex), abs=1e-9)


#: one hinged rod in a plane without gravity: its inertia about the hinge is known in closed form
ROD = """
<mujoco>
  <option gravity="0 0 0" timestep="0.002"/>
  <worldbody>
    <body name="rod">
      <joint name="hinge" type="hinge" axis="0 0 1" armature="0.01" damping="0.05"/>
      <geom name="link" type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="0.5"/>
      <site name="tip" pos="0.3 0 0"/>
    </body>
    <geom name="wall" type="box" pos="-1 -1 0" size="0.05 0.05 0.05"/>
  </worldbody>
  <actuator><position joint="hinge" kp="20" kv="1"/></actuator>
</mujoco>
"""


def test_the_feedforward_torque_is_the_rods_inertia_times_its_acceleration_and_removes_the_lag():
    """The inverse-dynamics feed-forward against the closed form of one rod (I qdd + damping qd,
    I the body's inertia about the hinge plus the armature): with it the servo tracks an
    accelerating reference far closer than with positions and velocities alone."""
    import mujoco

    from rrtpi_mj.domains import MjcfArm
    from rrtpi_mj.domains.execution import _reference_torques, servo_of

    robot = MjcfArm(
        mujoco.MjSpec.from_string(ROD),
        joints=["hinge"],
        site="tip",
        target=(0.0, 0.3, 0.0),
        target_radius=0.01,
        hazards=["wall"],
        start=(0.0,),
    )
    times = np.linspace(0.0, 2.0, 201)
    positions = (0.5 * (1 - np.cos(np.pi * times / 2.0)))[:, None]  # 0 to 1 rad, at rest at both ends
    velocities = (0.5 * np.pi / 2.0 * np.sin(np.pi * times / 2.0))[:, None]
    accelerations = (0.5 * (np.pi / 2.0) ** 2 * np.cos(np.pi * times / 2.0))[:, None]
    limits = np.full(1, 2.0)
    traj = Trajectory(times, positions, velocities, accelerations, limits, limits, 0.01, positions[[0, -1]])
    model = robot.model
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "rod")
    dof = model.jnt_dofadr[0]
    com = np.linalg.norm(model.body_ipos[body][:2])
    frame = np.empty(9)
    mujoco.mju_quat2Mat(frame, model.body_iquat[body])
    frame = frame.reshape(3, 3)  # the principal axes, in the body's frame
    about_z = (frame @ np.diag(model.body_inertia[body]) @ frame.T)[2, 2]
    inertia = about_z + model.body_mass[body] * com**2 + model.dof_armature[dof]  # about the hinge
    at = np.array([0.3, 0.9, 1.5])
    q, v = traj.sample(at)
    a = np.interp(at, times, accelerations[:, 0])
    np.testing.assert_allclose(traj.sample_accelerations(at)[:, 0], a)
    tau = _reference_torques(model, servo_of(robot), np.array([dof]), q, v, traj.sample_accelerations(at))
    np.testing.assert_allclose(tau[:, 0], inertia * a + model.dof_damping[dof] * v[:, 0], rtol=1e-6, atol=1e-9)
    lagging = robot.execute(traj, feedforward=False)
    tracking = robot.execute(traj)
    assert tracking.tracking_error < 0.2 * lagging.tracking_error and tracking.tracking_error < 2e-3
