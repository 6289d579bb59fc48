"""Execution: a robot's position servos track a timed trajectory in MuJoCo physics, every substep checked.

A trajectory (``rrtpi_mj.trajectory.Trajectory``) says where the planned joints should be and
how fast they should move at every instant. ``execute`` hands it to the robot's own joint
servos (MuJoCo ``<position>`` actuators, force ``kp (ctrl - q) - kv qd``) with the velocity and
the torque as feed-forward: the setpoint of each physics step is
``ctrl = q_ref + (kv / kp) qd_ref + tau_ref / kp``, so the servo's force is
``kp (q_ref - q) + kv (qd_ref - qd) + tau_ref``: a PD law on the tracking error plus the joint
torque the reference motion needs (``tau_ref``, MuJoCo's inverse dynamics ``mj_inverse`` at the
reference's position, velocity and acceleration: inertia, Coriolis, gravity and passive
forces), as an arm's computed-torque controller does. MuJoCo integrates it (implicitly in kv)
inside ``mujoco.rollout``, at C speed. Without the torque term (``feedforward=False``) a servo
lags an accelerating reference by about ``M qdd / kp``: 0.02-0.03 rad on the reacher, enough
to eat the clearance of a plan that runs along it. The joints that are not planned stay
servoed at their held positions. After the trajectory ends, the last setpoint is held for
``settle`` seconds (the servo catching up with the end).

Every physics substep is handed to the robot's terminal detector (``Robot.stop``): the
execution stops at the first terminal one (a hazard: scene, self-collision, clearance, whatever
the detector forbids; or the goal) and reports it. For a plan made by the physics-free
kinematic controller this is where a real controller's motion comes in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import mujoco
import numpy as np
from mujoco import rollout

from rrtpi_mj.controllers.pd import PDController, is_position_servo
from rrtpi_mj.domains.base import Terminal
from rrtpi_mj.errors import ConfigurationError, ModelError
from rrtpi_mj.validation import finite_float

if TYPE_CHECKING:
    from rrtpi_mj.domains.terminals import Stop
    from rrtpi_mj.state_space import StateSpace
    from rrtpi_mj.trajectory import Trajectory

__all__ = ["DEFAULT_SETTLE", "Execution", "execute", "servo_of"]

_GOAL = int(Terminal.GOAL)


class ServoedRobot(Protocol):
    """What execution needs of a robot (``rrtpi_mj.domains.robot.Robot`` has it): its physics
    model, planned joints, controller and terminal detector. A protocol, so that this module
    need not import the Robot that calls it."""

    model: mujoco.MjModel
    space: StateSpace
    qpos_adr: np.ndarray
    state_names: tuple[str, ...]
    joint_step: float
    controller: Any

    def stop(self, path: np.ndarray) -> Stop: ...
#: seconds the last setpoint is held after the trajectory ends, by default
DEFAULT_SETTLE = 0.5
#: the most physics steps one execution may simulate
MAX_STEPS = 5_000_000


@dataclass(frozen=True)
class Execution:
    """A trajectory executed by the robot's servos in MuJoCo physics.

    Attributes:
        times: (T,) simulated seconds of every physics step from the start (0) to where the
            execution stopped (its first terminal substep, or the end of the settling).
        states: (T, d) the planned joints' positions (planning-state units) at those times, as
            the physics has them (a hinge's angle is continuous, never normalised).
        velocities: (T, d) their velocities, state units per second.
        references: (T, d) the trajectory's positions at those times (its end after it ends).
        tracking_error: the largest absolute difference between state and reference over joints and times (wrapped
            coordinates the short way round), state units.
        terminal: the Terminal code where the execution stopped (0: it ended in none).
        trajectory_duration: the trajectory's duration, seconds.
        settle: seconds the last setpoint was held after the trajectory (at most).
        diverged: whether the simulation diverged (MuJoCo reset its state); the execution then
            ends at the last good step.
    """

    times: np.ndarray
    states: np.ndarray
    velocities: np.ndarray
    references: np.ndarray
    tracking_error: float
    terminal: int
    trajectory_duration: float
    settle: float
    diverged: bool = False

    @property
    def reached_goal(self) -> bool:
        """Whether the execution entered the goal (and stopped there)."""
        return self.terminal == _GOAL

    @property
    def duration(self) -> float:
        """Simulated seconds from the start to where the execution stopped."""
        return float(self.times[-1]) if len(self.times) else 0.0

    def summary(self) -> dict[str, Any]:
        """The execution's numbers, JSON-able (for metrics files)."""
        return {
            "duration": self.duration,
            "trajectory_duration": self.trajectory_duration,
            "reached_goal": self.reached_goal,
            "terminal": self.terminal,
            "tracking_error": self.tracking_error,
            "steps": len(self.times) - 1,
            "diverged": self.diverged,
        }


def servo_of(robot: ServoedRobot) -> PDController:
    """The robot's joint servos: its pd controller (or the one mink's IK drives), else a
    PDController on the model's own ``<position>`` servos of the planned joints (a
    physics-free controller plans; these servos execute).

    Raises:
        ModelError: a planned joint has no position servo in the robot's model.
    """
    controller = robot.controller
    if isinstance(controller, PDController):
        return controller
    inner = getattr(controller, "pd", None)
    if isinstance(inner, PDController):
        return inner
    model = robot.model
    adr = np.asarray(robot.qpos_adr, dtype=int)
    actuators = []
    for k, a in enumerate(adr):
        found = [
            i
            for i in range(model.nu)
            if is_position_servo(model, i)
            and model.jnt_qposadr[model.actuator_trnid[i, 0]] == a
            and model.actuator_gear[i, 0] == 1.0
        ]
        if not found:
            name = robot.state_names[k] if k < len(robot.state_names) else f"coordinate {k}"
            raise ModelError(
                f"{type(robot).__name__}'s model has no <position> servo on {name!r}, so it cannot execute a "
                "trajectory; give the joint a position actuator (kp > 0, unit gear)"
            )
        actuators.append(found[0])
    hold = getattr(robot, "hold_qpos", None)
    return PDController(
        model, robot.space, float(robot.joint_step), adr, horizon=1, actuators=actuators, hold_qpos=hold
    )


def execute(
    robot: ServoedRobot, trajectory: Trajectory, *, settle: float | None = None, feedforward: bool = True
) -> Execution:
    """Track ``trajectory`` with the robot's servos in MuJoCo physics (see the module docstring).

    The robot starts at rest at the trajectory's first position, its other joints at their held
    positions. The reference of physics step k (from t_k to t_k+1) is the trajectory at t_k,
    linearly interpolated between its samples (the servo compares it with the state at t_k, where
    the step starts).

    Args:
        robot: the Robot the trajectory was planned for.
        trajectory: the trajectory (``Plan.trajectory``).
        settle: seconds to hold the last setpoint after the trajectory ends (default
            DEFAULT_SETTLE), >= 0.
        feedforward: add the reference's inverse-dynamics torque to the servos' setpoints
            (the default); False: position and velocity only.

    Returns:
        The Execution.

    Raises:
        ConfigurationError: a trajectory of another dimension, or a bad ``settle``.
        ModelError: the robot has no position servos to execute with.
    """
    from rrtpi_mj.trajectory import Trajectory

    if not isinstance(trajectory, Trajectory):
        raise ConfigurationError(
            f"execute takes a rrtpi_mj Trajectory (Plan.trajectory()), got {type(trajectory).__name__}"
        )
    space = robot.space
    if trajectory.dim != space.dim:
        raise ConfigurationError(
            f"the trajectory has {trajectory.dim} coordinates, {type(robot).__name__} plans {space.dim}"
        )
    hold_time = DEFAULT_SETTLE if settle is None else finite_float(settle, "settle")
    if hold_time < 0:
        raise ConfigurationError(f"settle must be >= 0 seconds, got {settle!r}")
    servo = servo_of(robot)
    model = servo.model
    h = float(model.opt.timestep)
    duration = trajectory.duration
    steps = int(np.ceil(duration / h - 1e-9)) + int(np.ceil(hold_time / h - 1e-9))
    steps = max(steps, 1)
    if steps > MAX_STEPS:
        raise ConfigurationError(f"the execution would simulate {steps} physics steps (more than {MAX_STEPS})")
    times = h * np.arange(steps + 1)
    ref_q, ref_v = trajectory.sample(times)
    ref_q[times >= duration] = trajectory.positions[-1]

    act = np.asarray(servo.actuators, dtype=int)
    kp = model.actuator_gainprm[act, 0]
    kv = -model.actuator_biasprm[act, 2]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    data.qpos[:] = servo.hold_qpos
    data.qpos[servo.qpos_adr] = trajectory.positions[0]
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    control = np.zeros((1, steps, model.nu))
    for i in range(model.nu):  # the actuators of the joints that are not planned hold them
        if i not in act and model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT and (
            model.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_AFFINE
        ):
            control[0, :, i] = servo.hold_qpos[model.jnt_qposadr[model.actuator_trnid[i, 0]]]
    dof = np.array([model.jnt_dofadr[np.flatnonzero(model.jnt_qposadr == a)[0]] for a in servo.qpos_adr])
    setpoints = ref_q[:-1] + (kv / kp) * ref_v[:-1]
    if feedforward:
        ref_a = trajectory.sample_accelerations(times[:-1])
        setpoints = setpoints + _reference_torques(model, servo, dof, ref_q[:-1], ref_v[:-1], ref_a) / kp
    control[0, :, act] = setpoints.T
    out, _ = rollout.rollout(model, data, state[None], control, nstep=steps)
    offset = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
    rows = out[0]  # (steps, nstate): the state after each physics step
    qpos = rows[:, offset + servo.qpos_adr]
    qvel = rows[:, offset + model.nq + dof]
    clock = rows[:, 0]
    bad = ~np.all(np.isfinite(rows), axis=1) | (np.abs(clock - (state[0] + times[1:])) > 0.25 * h)
    diverged = bool(bad.any())
    last = int(np.argmax(bad)) if diverged else steps  # physics steps that are good
    path = np.concatenate([trajectory.positions[:1], qpos[:last]])
    velocities = np.concatenate([np.zeros((1, space.dim)), qvel[:last]])
    stop = robot.stop(path[None])
    end = len(path) - 1 if int(stop.segment[0]) < 0 else int(stop.segment[0]) + 1
    terminal = int(stop.codes[0])
    path, velocities, times, ref_q = path[: end + 1], velocities[: end + 1], times[: end + 1], ref_q[: end + 1]
    error = np.abs(space.difference(ref_q, path))
    return Execution(
        times=times,
        states=path,
        velocities=velocities,
        references=ref_q,
        tracking_error=float(error.max()) if len(error) else 0.0,
        terminal=terminal,
        trajectory_duration=duration,
        settle=hold_time,
        diverged=diverged,
    )


def _reference_torques(
    model: mujoco.MjModel,
    servo: PDController,
    dof: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray,
    accelerations: np.ndarray,
) -> np.ndarray:
    """(T, d) the generalised force on each planned joint (its ``dof``) that moves it along the
    reference (T, d) positions, velocities and accelerations: MuJoCo's inverse dynamics
    (``qfrc_inverse``) with the other joints held at rest."""
    data = mujoco.MjData(model)
    out = np.empty((len(positions), len(dof)))
    for k in range(len(positions)):
        data.qpos[:] = servo.hold_qpos
        data.qpos[servo.qpos_adr] = positions[k]
        data.qvel[:] = 0.0
        data.qvel[dof] = velocities[k]
        data.qacc[:] = 0.0
        data.qacc[dof] = accelerations[k]
        mujoco.mj_inverse(model, data)
        out[k] = data.qfrc_inverse[dof]
    return out
