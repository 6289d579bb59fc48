"""Task-space local controller: mink differential IK on a frame, tracked by a PD servo in physics."""

from __future__ import annotations

from typing import Any

import mink
import mujoco
import numpy as np
import qpsolvers

from rrtpi_mj.controllers.base import LocalController
from rrtpi_mj.controllers.pd import PDController, _offsets
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.validation import positive_int

__all__ = ["MinkIKController"]

_FRAME_TYPES = ("body", "geom", "site")
_LINE_SEARCH = (1.0, 0.5, 0.25, 0.125, 0.0625)


class MinkIKController(LocalController):
    """Moves a frame (an arm's fingertip) at most ``step`` in task space toward the sample's.

    One extension from joint state q toward a sample q*: the frame's position p(q*) (forward
    kinematics) is the task-space goal; the target is the point at most ``step`` (metres)
    from p(q) along the straight line to it. mink's differential IK (a position-only
    ``FrameTask``, the model's joint limits as a ``ConfigurationLimit``, a QP solved by a
    solver from the installed qpsolvers, Levenberg-Marquardt damping) iterates from q until
    the frame is within ``tolerance`` of the target, stops improving, or ``ik_iterations``
    is spent. The joint solution, plus optional Gaussian noise, becomes the setpoint of
    ``pd``, which tracks it in MuJoCo physics; the returned motion is the simulated one.

    An unreachable target moves the arm as far toward it as the limits allow (at a
    singularity the damping keeps each IK step bounded); nothing raises or diverges.

    Args:
        model: the compiled model; the planning coordinates are hinge or slide joints (those
            of ``pd``); every other joint is held still by a ``mink.DofFreezingTask``.
        frame_name: the frame to move (e.g. the reacher's "finger" body).
        frame_type: "body", "geom" or "site".
        pd: the joint-space PD servo that tracks the IK solution.
        step: the largest task-space move per extension, metres.
        ik_iterations: the cap on IK iterations per extension.
        tolerance: IK stops when the frame is this close to its target, metres.
        damping: Levenberg-Marquardt damping of the IK.
        solver: a qpsolvers solver name (default "daqp").
        noise_std: Gaussian noise added to the joint setpoints, radians (0 = deterministic).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        frame_name: str,
        frame_type: str,
        pd: PDController,
        step: float,
        *,
        ik_iterations: int = 20,
        tolerance: float = 1e-6,
        damping: float = 1e-3,
        solver: str = "daqp",
        noise_std: float = 0.0,
    ) -> None:
        if not np.isfinite(step) or step <= 0:
            raise ConfigurationError(f"step must be a positive number of metres, got {step!r}")
        if frame_type not in _FRAME_TYPES:
            raise ConfigurationError(f"frame_type must be one of {', '.join(_FRAME_TYPES)}, got {frame_type!r}")
        object_type = {"body": mujoco.mjtObj.mjOBJ_BODY, "geom": mujoco.mjtObj.mjOBJ_GEOM}.get(
            frame_type, mujoco.mjtObj.mjOBJ_SITE
        )
        if mujoco.mj_name2id(model, object_type, frame_name) < 0:
            raise ConfigurationError(f"the model has no {frame_type} named {frame_name!r}")
        planned = [j for j in range(model.njnt) if model.jnt_qposadr[j] in set(pd.qpos_adr.tolist())]
        kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        if len(planned) != len(pd.qpos_adr) or any(int(model.jnt_type[j]) not in kinds for j in planned):
            raise ConfigurationError(
                "the mink controller plans over hinge and slide joints only; every planning coordinate "
                "must be the qpos of one of them"
            )
        planned_dofs = {int(model.jnt_dofadr[j]) for j in planned}
        #: the dofs IK must not move: every joint that is not planned is held
        self._frozen = [d for d in range(model.nv) if d not in planned_dofs]
        if solver not in qpsolvers.available_solvers:
            raise ConfigurationError(f"QP solver {solver!r} is not installed; pip install qpsolvers[{solver}]")
        if not np.isfinite(noise_std) or noise_std < 0:
            raise ConfigurationError(f"noise_std must be >= 0, got {noise_std!r}")
        if not np.isfinite(tolerance) or tolerance <= 0:
            raise ConfigurationError(f"tolerance must be positive, got {tolerance!r}")
        if not np.isfinite(damping) or damping < 0:
            raise ConfigurationError(f"damping must be >= 0, got {damping!r}")
        self.model = model
        self.frame_name = frame_name
        self.frame_type = frame_type
        self.pd = pd
        self.space = pd.space
        self.step = float(step)
        self.ik_iterations = positive_int(ik_iterations, "ik_iterations")
        self.tolerance = float(tolerance)
        self.damping = float(damping)
        self.solver = solver
        self.noise_std = float(noise_std)
        self._mink: tuple[Any, Any, list[Any], list[Any]] | None = None

    # mink's objects hold MjData; they are rebuilt after unpickling (e.g. in a worker process).
    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_mink"] = None
        return state

    def _objects(self) -> tuple[Any, Any, list[Any], list[Any]]:
        if self._mink is None:
            configuration = mink.Configuration(self.model)
            task = mink.FrameTask(self.frame_name, self.frame_type, position_cost=1.0, orientation_cost=0.0)
            frozen = [mink.DofFreezingTask(self.model, dof_indices=self._frozen)] if self._frozen else []
            self._mink = (configuration, task, [mink.ConfigurationLimit(self.model)], frozen)
        return self._mink

    def _q(self, state: np.ndarray) -> np.ndarray:
        q = self.pd.hold_qpos.copy()
        q[self.pd.qpos_adr] = state
        return q

    def frame_positions(self, states: np.ndarray) -> np.ndarray:
        """(B, 3) the frame's world position at each joint state (forward kinematics)."""
        configuration, _, _, _ = self._objects()
        out = np.empty((len(states), 3))
        for i, state in enumerate(np.asarray(states, dtype=float)):
            configuration.update(self._q(state))
            out[i] = configuration.get_transform_frame_to_world(self.frame_name, self.frame_type).translation()
        return out

    def ik_targets(self, states: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """(B, d) the joint solutions that move the frame one task-space step toward each sample's."""
        return self.ik_toward(states, self.frame_positions(np.asarray(targets, dtype=float)))

    def ik_toward(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """(B, d) joint solutions moving the frame at most ``step`` from each state toward a point.

        Args:
            states: (B, d) joint states.
            goals: (B, 3) world points, reachable or not.
        """
        states = np.asarray(states, dtype=float)
        goals = np.asarray(goals, dtype=float)
        configuration, task, limits, frozen = self._objects()
        out = np.empty_like(states)
        for i, state in enumerate(states):
            configuration.update(self._q(state))
            here = self._position(configuration)
            delta = goals[i] - here
            dist = float(np.linalg.norm(delta))
            aim = goals[i] if dist <= self.step else here + delta * (self.step / dist)
            best_q, best_err = configuration.q.copy(), float(np.linalg.norm(aim - here))
            for _ in range(self.ik_iterations):
                if best_err <= self.tolerance:
                    break
                # Position only: the target takes the frame's current orientation, so the
                # task's SE(3) error is the pure position error (mink's FrameTask error is a
                # body twist, whose translation part mixes in any orientation difference).
                rotation = configuration.get_transform_frame_to_world(self.frame_name, self.frame_type).rotation()
                task.set_target(mink.SE3.from_rotation_and_translation(rotation, aim))
                velocity = mink.solve_ik(
                    configuration,
                    [task],
                    1.0,
                    self.solver,
                    damping=self.damping,
                    limits=limits,
                    constraints=frozen or None,
                )
                # Backtracking: near a singularity the full Gauss-Newton step can overshoot.
                for fraction in _LINE_SEARCH:
                    configuration.update(configuration.integrate(velocity, fraction))
                    err = float(np.linalg.norm(aim - self._position(configuration)))
                    if err < best_err - 1e-12:
                        break
                    configuration.update(best_q)
                else:  # no fraction of the step helps (or NaN): keep the best so far
                    break
                best_q, best_err = configuration.q.copy(), err
            out[i] = best_q[self.pd.qpos_adr]
        return out

    def _position(self, configuration: Any) -> np.ndarray:
        return configuration.get_transform_frame_to_world(self.frame_name, self.frame_type).translation()

    @property
    def substep_seconds(self) -> float:
        return self.pd.substep_seconds

    @property
    def noise_dim(self) -> int:  # type: ignore[override]
        """d standard normals per extension with setpoint noise, else 0."""
        return self.space.dim if self.noise_std > 0 else 0

    def move(
        self, states: np.ndarray, targets: np.ndarray, rng: np.random.Generator, noise: np.ndarray | None = None
    ) -> np.ndarray:
        states = np.asarray(states, dtype=float)
        setpoints = self.ik_targets(states, targets)
        if self.noise_std > 0:
            setpoints = setpoints + _offsets(self.noise_std, setpoints.shape, rng, noise)
        return self.pd.simulate(states, self.pd.clip(setpoints))

    def config(self) -> dict[str, object]:
        return {
            "type": type(self).__name__,
            "step": self.step,
            "frame": f"{self.frame_type}:{self.frame_name}",
            "ik_iterations": self.ik_iterations,
            "tolerance": self.tolerance,
            "damping": self.damping,
            "solver": self.solver,
            "noise_std": self.noise_std,
            "pd": {k: v for k, v in self.pd.config().items() if k not in ("type", "step", "noise_std")},
        }
