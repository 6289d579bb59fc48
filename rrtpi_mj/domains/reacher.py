"""Reacher: dm_control's two-link planar arm, planning over its joint angles; presets "easy", "hard"."""

from __future__ import annotations

import importlib.resources
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from rrtpi_mj.controllers.base import LocalController
from rrtpi_mj.controllers.pd import PDController
from rrtpi_mj.domains.base import StateSpace
from rrtpi_mj.domains.mjcf import add_region_geom, compile_spec, load_spec, use_position_servos
from rrtpi_mj.domains.robot import Robot, as_regions, check_regions
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.regions import Disc, Region
from rrtpi_mj.validation import finite_float

__all__ = ["CONTROLLERS", "PRESETS", "Reacher", "reacher_xml_path"]

CONTROLLERS = ("pd", "mink")

# The start pose's fingertip is at (0.225, 0.058); the target sits up and to the left. The
# straight joint-space path to the nearer IK solution (elbow up, 2.06 rad long) sweeps the
# fingertip through (0.06, 0.19): the obstacle sits there, so the arm must fold its wrist to
# pass beneath it (or swing the long way round).
PRESETS: dict[str, dict[str, Any]] = {
    "easy": dict(start=(0.0, 0.5), target=(-0.15, 0.10), target_radius=0.05, obstacles=(Disc((0.06, 0.19), 0.04),)),
    "hard": dict(start=(0.0, 0.5), target=(-0.15, 0.10), target_radius=0.015, obstacles=(Disc((0.06, 0.19), 0.05),)),
}

JOINTS = ("shoulder", "wrist")
FINGER = "finger"
#: PD servo gains (shoulder, wrist), at dm_control's timestep 0.02 s with the implicitfast
#: integrator (kv is then integrated implicitly). Chosen for the stretched arm's inertia
#: (1.5e-3 and 1.9e-4 kg m^2): a 0.1 rad step settles to within 1e-4 rad in 25 steps with
#: at most 0.6 % overshoot, over random poses (tests/test_reacher.py measures it).
KP = (3.0, 0.375)
KV = (0.18, 0.022)
HORIZON = 25
PD_STEP = 0.1  # radians in joint space
MINK_STEP = 0.02  # metres of fingertip motion
#: An extension must move the joints at least this far (radians) to count.
MIN_MOVE = 1e-4
#: The largest setpoint noise, radians: beyond a few turns every noisy extension spins the
#: arm around or diverges (and is refused), and at 1e300 MuJoCo rejects the controls outright.
MAX_NOISE = 100.0
TARGET_RGBA = (0.20, 0.72, 0.30, 0.6)
OBSTACLE_RGBA = (0.75, 0.22, 0.20, 0.8)
#: The dm_control arena's walls are at +-0.3 m.
ARENA = 0.3


def reacher_xml_path() -> str:
    """The path of dm_control's suite reacher MJCF in the installed dm_control package."""
    path = importlib.resources.files("dm_control") / "suite" / "reacher.xml"
    if not path.is_file():
        raise ConfigurationError(f"dm_control's reacher model is missing at {path}; reinstall dm-control")
    return str(path)


class Reacher(Robot):
    """dm_control's two-link reacher, planning over (shoulder, wrist) joint angles.

    The arm is the suite's ``reacher.xml`` loaded from the installed dm_control package
    with ``mujoco.MjSpec``. Its two torque motors are replaced by ``<position>`` servos
    (``KP``, ``KV``) and the integrator by implicitfast (dm_control's Euler integrates the
    servo damping explicitly, which these gains would make unstable at its 0.02 s
    timestep); the suite's target sphere is moved to ``target`` and given
    ``target_radius``, and the obstacles are added as visual-only cylinders.

    The shoulder wraps around (angles are kept in [-pi, pi)); the wrist is limited to the joint's range
    (+-160 degrees). The fingertip is the ``finger`` body. Rewards: ``step_reward`` per
    transition, ``goal_reward`` when the fingertip enters the target disc, and
    ``obstacle_reward`` when it enters an obstacle (both terminal), tested along every
    physics substep of the motion.

    Args:
        start: (shoulder, wrist) start angles, radians.
        target: (x, y) centre of the target, metres; must be within the arm's reach.
        target_radius: radius of the target disc (dm_control's easy 0.05, hard 0.015).
        obstacles: terminal regions of the fingertip (Disc, Box or Capsule), metres. One may
            stick out of the fingertip's reach (only its reachable part counts); one wholly
            out of reach is refused, and so is a target every reachable point of which lies
            in an obstacle.
        controller: "pd" (joint-space PD servo toward the point ``step`` radians along the
            direction of the sample), "mink" (differential IK moves the fingertip at most
            ``step`` metres toward the sample's fingertip position; a PD servo tracks the
            IK joint targets), or a LocalController instance.
        step: the controller's step: radians for pd (default 0.1), metres for mink
            (default 0.02).
        gamma: the discount factor, in [0, 1) (default the MDP's).
        step_reward, goal_reward, obstacle_reward: the rewards (default the MDP's).
        noise_std: Gaussian noise on the servo setpoints per extension, radians (default 0,
            at most MAX_NOISE).
        horizon: physics steps per extension (default 25, i.e. 0.5 s; at most MAX_HORIZON).
        mdp: the reward model, "paper" or "control" (see ``rrtpi_mj.mdp``).

    Raises:
        ConfigurationError: on any invalid argument, with what to change.
    """

    name = "reacher"
    summary = "dm_control's two-link reacher arm, planning over its joint angles"
    PRESETS = PRESETS
    PRESET_HELP = {
        "easy": "target radius 0.05 (as dm_control's easy task), one obstacle disc across the direct path",
        "hard": "target radius 0.015, a larger obstacle",
    }
    DEFAULT_PRESET = "easy"
    CONTROLLERS = CONTROLLERS
    CONTROLLER_HELP = {
        "pd": "joint-space PD servo in MuJoCo physics (step in radians, default 0.1)",
        "mink": "mink differential IK on the fingertip, tracked by the PD servo (step in metres, default 0.02)",
    }
    hazard_name = "obstacle"
    state_names = ("shoulder", "wrist")
    state_unit = "rad"
    workspace_names = ("finger_x", "finger_y")
    camera = "fixed"  # dm_control's top-down view of the arena
    scene_z = 0.001  # the tree just above the floor
    scene_lift = 0.02  # the fingertip's path above the obstacles

    def __init__(
        self,
        start: Sequence[float] = (0.0, 0.5),
        target: Sequence[float] = (-0.15, 0.10),
        target_radius: float = 0.05,
        obstacles: Sequence[Region] = (),
        *,
        controller: str | LocalController = "pd",
        step: float | None = None,
        gamma: float | None = None,
        step_reward: float | None = None,
        goal_reward: float | None = None,
        obstacle_reward: float | None = None,
        noise_std: float | None = None,
        horizon: int | None = None,
        mdp: str = "paper",
    ) -> None:
        self._record_args(locals())
        self._set_mdp(mdp, gamma, step_reward, goal_reward, obstacle_reward)
        xml = reacher_xml_path()
        spec = load_spec(xml)
        self._kinematics(compile_spec(spec, xml))

        try:
            center = tuple(float(c) for c in target)
        except (TypeError, ValueError):
            raise ConfigurationError(f"target must be a pair (x, y) of metres, got {target!r}") from None
        if len(center) != 2 or not all(np.isfinite(center)):
            raise ConfigurationError(f"target must be a pair (x, y) of finite metres, got {target!r}")
        radius = finite_float(target_radius, "target_radius")
        if radius <= 0:
            raise ConfigurationError(f"target_radius must be a positive number of metres, got {target_radius!r}")
        goal = Disc(center, radius)
        obstacles = as_regions(obstacles, "obstacles")
        self._args["obstacles"] = obstacles
        distance = float(np.hypot(*(np.asarray(center) - self.base)))
        if distance - goal.radius >= self.reach[1] or distance + goal.radius <= self.reach[0]:
            raise ConfigurationError(
                f"target {center} with radius {goal.radius} is out of reach: the fingertip reaches "
                f"{self.reach[0]:.4f} to {self.reach[1]:.4f} m from the shoulder; move the target"
            )
        # The fingertip's workspace is the reach annulus, not a box: a region may stick out of
        # it (or past the arena's walls); only a region wholly out of reach is refused, and a
        # target whose every reachable point lies in an obstacle.
        inner, outer = self.reach
        base = self.base

        def reachable(points: np.ndarray) -> np.ndarray:
            r = np.linalg.norm(np.asarray(points, dtype=float) - base, axis=-1)
            return np.maximum(r - outer, inner - r)

        check_regions(
            [(goal, "target"), *((o, f"obstacle {i}") for i, o in enumerate(obstacles))],
            reachable,
            base - outer,
            base + outer,
            f"the fingertip's reach ({inner:.4f} to {outer:.4f} m from the shoulder)",
        )
        self.goal = goal
        self.hazards = obstacles
        self.target = np.asarray(center)
        self.target_radius = goal.radius
        self.start = self._check_start(start)

        self.model = self._build_model(spec)
        self.qpos_adr = np.array([self.model.joint(n).qposadr[0] for n in JOINTS])
        self.controller, self.controller_name = self._make_controller(controller, step, noise_std, horizon)
        self.step = self.controller.step
        self.min_move = MIN_MOVE

    def _kinematics(self, model: mujoco.MjModel) -> None:
        """Link geometry and joint range from the model, for the planar forward kinematics."""
        arm, hand, finger = (model.body(n) for n in ("arm", "hand", FINGER))
        for body in (hand, finger):
            if abs(float(body.pos[2])) > 1e-12:
                raise ConfigurationError("the reacher's links must lie in the plane")
        self.base = np.asarray(arm.pos[:2], dtype=float)
        self.links = np.stack([np.asarray(hand.pos[:2]), np.asarray(finger.pos[:2])])  # (2, 2) offsets
        lengths = np.linalg.norm(self.links, axis=1)
        wrist = model.joint("wrist")
        low, high = (float(x) for x in wrist.range)
        self.space = StateSpace((-np.pi, low), (np.pi, high), wrap=(True, False))
        # The reachable annulus: the wrist bent as far as it goes to fully stretched.
        fold = max(abs(low), abs(high))
        bent = float(np.hypot(*(self.links[0] + _rotate(self.links[1], np.array([fold]))[0])))
        self.reach = (bent if fold < np.pi else abs(lengths[0] - lengths[1]), float(lengths.sum()))
        if model.joint("shoulder").limited:
            raise ConfigurationError("the reacher's shoulder must be unlimited to wrap around")

    def _build_model(self, spec: mujoco.MjSpec) -> mujoco.MjModel:
        use_position_servos(spec, JOINTS, KP, KV)
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        target = spec.geom("target")
        target.pos = [*self.target, float(target.pos[2])]
        target.size = [self.target_radius, 0, 0]
        target.rgba = list(TARGET_RGBA)
        for i, obstacle in enumerate(self.hazards):
            add_region_geom(spec, obstacle, f"obstacle_{i}", OBSTACLE_RGBA, 0.01, thickness=0.01)
        return compile_spec(spec, reacher_xml_path())

    def _make_controller(
        self, controller: Any, step: float | None, noise_std: float | None, horizon: int | None
    ) -> tuple[LocalController, str]:
        given = self._passed_controller(controller, step, noise_std, horizon)
        if given is not None:
            return given, type(given).__name__
        if controller == "pd":
            # A step must be able to move the joints min_move; none is longer than the space's
            # wrap-aware diameter (half a turn of the shoulder, the wrist's whole range).
            wrist = self.space.high[1] - self.space.low[1]
            step = self._checked_step(
                step, PD_STEP, smallest=2 * MIN_MOVE, largest=float(np.hypot(np.pi, wrist)), unit=" rad"
            )
        else:
            # The fingertip moves at most |J| dq <= 2 * reach * dq, so a fingertip step below
            # 2 * reach * min_move cannot move the joints min_move (twice that is required); no two
            # fingertip points are farther apart than 2 * reach (a longer step aims at the sample itself).
            arm = self.reach[1]
            step = self._checked_step(step, MINK_STEP, smallest=4 * arm * MIN_MOVE, largest=2 * arm, unit=" m")
        noise = self._checked_noise(
            noise_std, MAX_NOISE, "beyond a few turns every noisy extension spins the arm around or diverges", " rad"
        )
        horizon = self._checked_horizon(horizon, HORIZON)
        qpos_adr = self.qpos_adr
        if controller == "pd":
            return PDController(self.model, self.space, step, qpos_adr, horizon=horizon, noise_std=noise), "pd"
        from rrtpi_mj.controllers.mink_ik import MinkIKController  # imports mink: only when used

        servo = PDController(self.model, self.space, PD_STEP, qpos_adr, horizon=horizon)
        return MinkIKController(self.model, FINGER, "body", servo, step, noise_std=noise), "mink"

    @property
    def policy_radius(self) -> float:
        """Joint-space radius of the policy's candidates: the pd step (mink's step is in metres)."""
        return self.step if self.controller_name == "pd" else PD_STEP

    # -- kinematics ---------------------------------------------------------------------------

    def arm_points(self, states: np.ndarray) -> np.ndarray:
        """(..., 3, 2) shoulder, wrist and fingertip positions in the plane, metres."""
        q = np.asarray(states, dtype=float)
        elbow = self.base + _rotate(self.links[0], q[..., 0])
        tip = elbow + _rotate(self.links[1], q[..., 0] + q[..., 1])
        base = np.broadcast_to(self.base, elbow.shape)
        return np.stack([base, elbow, tip], axis=-2)

    def workspace(self, states: np.ndarray) -> np.ndarray:
        """(..., 2) the fingertip position of joint states (..., 2)."""
        q = np.asarray(states, dtype=float)
        return self.base + _rotate(self.links[0], q[..., 0]) + _rotate(self.links[1], q[..., 0] + q[..., 1])

    def config(self) -> dict[str, Any]:
        import dm_control

        return {
            **self.base_config(),
            "target": self.target.tolist(),
            "target_radius": self.target_radius,
            "obstacles": [o.to_dict() for o in self.hazards],
            "model": f"dm_control {getattr(dm_control, '__version__', '?')} suite/reacher.xml",
            "servo": {"kp": list(KP), "kv": list(KV), "integrator": "implicitfast"},
        }


def _rotate(offset: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(..., 2) the planar vector ``offset`` rotated by each angle."""
    angle = np.asarray(angle, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]], axis=-1)
