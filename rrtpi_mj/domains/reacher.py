"""Reacher: dm_control's two-link planar arm, planning over its joint angles; presets "easy", "hard"."""

from __future__ import annotations

import functools
import importlib.resources
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from rrtpi_mj.controllers.base import LocalController
from rrtpi_mj.controllers.kinematic import KinematicController
from rrtpi_mj.controllers.pd import PDController
from rrtpi_mj.domains.joints import JointGroup
from rrtpi_mj.domains.mjcf import add_region_geom, compile_spec, load_spec, use_position_servos
from rrtpi_mj.domains.robot import Robot, as_regions, check_regions
from rrtpi_mj.domains.terminals import CLEARANCE, GeomTerminals, add_safety_options, safety_overrides
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.regions import Disc, Region
from rrtpi_mj.validation import finite_float

__all__ = ["CONTROLLERS", "PRESETS", "Reacher", "reacher_spec", "reacher_xml_path"]

CONTROLLERS = ("pd", "mink", "kinematic")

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
#: the site added at the finger body's origin: the point that must reach the target
SITE = "fingertip"
#: the arm's collision geoms: every link counts against the obstacles
ROBOT_GEOMS = ("arm", "hand", "finger")
#: the height of the links' axes (the arm body sits at z = 0.01) and the obstacle slabs, which
#: span z in [0, 0.03], wider than the links' radius 0.01 about their axes
ARM_Z = 0.01
OBSTACLE_Z = 0.015
OBSTACLE_HALF_HEIGHT = 0.015
#: PD servo gains (shoulder, wrist), at dm_control's timestep 0.02 s with the implicitfast
#: integrator (kv is then integrated implicitly). Chosen for the stretched arm's inertia
#: (1.5e-3 and 1.9e-4 kg m^2): a 0.1 rad step settles to within 1e-4 rad in 25 steps with
#: at most 0.6 % overshoot, over random poses (tests/test_reacher.py measures it).
KP = (3.0, 0.375)
KV = (0.18, 0.022)
HORIZON = 25
PD_STEP = 0.1  # radians in joint space (pd and kinematic)
MINK_STEP = 0.02  # metres of fingertip motion
#: the kinematic controller's collision-checking resolution, radians (as every arm's: see
#: rrtpi_mj.domains.arm.RESOLUTION)
RESOLUTION = 0.02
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


def reacher_spec(
    target: ArrayLike, target_radius: float, obstacles: Sequence[Region], spec: mujoco.MjSpec | None = None
) -> mujoco.MjSpec:
    """The reacher scene as an MjSpec: dm_control's arm with position servos (``KP``, ``KV``) and
    the implicitfast integrator, the target moved, a ``fingertip`` site at the finger body's
    origin, and the obstacles as geoms ``obstacle_*`` in the arm's plane (vertical slabs of each
    region's shape spanning the links' heights, so that MuJoCo's 3-D collision test is exactly
    the planar one; visual-only in physics, as the suite disables contacts anyway).

    ``rrtpi_mj.domains.arm.MjcfArm`` plans on it as on any MJCF arm (tests/test_arm.py shows it
    grows the same trees as ``Reacher``).

    Args:
        target: (x, y) the target's centre, metres.
        target_radius: its radius, metres.
        obstacles: obstacle regions in the plane.
        spec: the suite's reacher spec to edit (default: loaded from the installed dm_control).
    """
    spec = load_spec(reacher_xml_path()) if spec is None else spec
    use_position_servos(spec, JOINTS, KP, KV)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    geom = spec.geom("target")
    geom.pos = [*(float(c) for c in np.asarray(target, dtype=float).reshape(2)), float(geom.pos[2])]
    geom.size = [float(target_radius), 0, 0]
    geom.rgba = list(TARGET_RGBA)
    tip = spec.body(FINGER).add_site()
    tip.name = SITE
    for i, obstacle in enumerate(obstacles):
        add_region_geom(spec, obstacle, f"obstacle_{i}", OBSTACLE_RGBA, OBSTACLE_Z, thickness=OBSTACLE_HALF_HEIGHT)
    return spec


class Reacher(Robot):
    """dm_control's two-link reacher, planning over (shoulder, wrist) joint angles.

    The arm is the suite's ``reacher.xml`` loaded from the installed dm_control package
    with ``mujoco.MjSpec``. Its two torque motors are replaced by ``<position>`` servos
    (``KP``, ``KV``) and the integrator by implicitfast (dm_control's Euler integrates the
    servo damping explicitly, which these gains would make unstable at its 0.02 s
    timestep); the suite's target sphere is moved to ``target`` and given
    ``target_radius``, and the obstacles are added as geoms in the arm's plane: vertical slabs
    of each region's shape spanning the links' heights. They are visual-only in physics (the
    suite disables contacts, and the arm's dynamics stay the suite's); the terminal detector
    (``rrtpi_mj.domains.terminals.GeomTerminals``) finds contacts on a detection twin of the
    model in which only the arm's geoms (``arm``, ``hand``, ``finger``) and the obstacles collide.

    The shoulder wraps around (angles are kept in [-pi, pi)); the wrist is limited to the joint's range
    (+-160 degrees). The fingertip is the site ``fingertip`` at the ``finger`` body's origin.
    Rewards: ``step_reward`` per transition, ``goal_reward`` when the fingertip enters the
    target disc, and ``obstacle_reward`` when any link (arm, hand or finger) comes within
    ``clearance`` of an obstacle, or two links that are not parent and child penetrate (both
    terminal), tested by MuJoCo on every physics substep of the motion; a motion stops at the
    first substep that is terminal.

    Args:
        start: (shoulder, wrist) start angles, radians.
        target: (x, y) centre of the target, metres; must be within the arm's reach.
        target_radius: radius of the target disc (dm_control's easy 0.05, hard 0.015).
        obstacles: obstacle regions in the plane (Disc, Box or Capsule), metres, terminal for
            every link. One may stick out of the fingertip's reach; one wholly out of reach is
            refused, and so is a target every reachable point of which lies in an obstacle.
        controller: "pd" (joint-space PD servo toward the point ``step`` radians along the
            direction of the sample), "mink" (differential IK moves the fingertip at most
            ``step`` metres toward the sample's fingertip position; a PD servo tracks the
            IK joint targets), "kinematic" (a straight joint-space step of ``step`` radians, no
            physics, checked every ``resolution`` radians; its plan is timed and executed on the
            servos), or a LocalController instance.
        step: the controller's step: radians for pd and kinematic (default 0.1), metres for
            mink (default 0.02).
        gamma: the discount factor, in [0, 1) (default the MDP's).
        step_reward, goal_reward, obstacle_reward: the rewards (default the MDP's).
        noise_std: Gaussian noise on the servo setpoints per extension, radians (default 0,
            at most MAX_NOISE).
        horizon: physics steps per extension (default 25, i.e. 0.5 s; at most MAX_HORIZON).
        resolution: the kinematic controller's collision-checking resolution, radians (default
            RESOLUTION = 0.02).
        mdp: the reward model, "control" (the default: a V whose greedy policy reaches the goal)
            or "paper" (the paper's; see ``rrtpi_mj.mdp``).
        self_collision: the links checked against each other (default True; the arm and the
            finger are the reacher's one pair that is not parent and child).
        clearance: metres every link keeps from every obstacle (default CLEARANCE, 5 mm).
        allow: pairs of geoms never checked (see ``MjcfArm``).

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
        "kinematic": "a straight joint-space step checked every 0.02 rad, no physics; its plan is timed and "
        "executed on the servo (step in radians, default 0.1)",
    }
    hazard_name = "obstacle"
    state_names = ("shoulder", "wrist")
    state_unit = "rad"
    workspace_names = ("finger_x", "finger_y")
    camera = "fixed"  # dm_control's top-down view of the arena
    scene_z = 0.001  # the tree just above the floor
    scene_lift = 0.02  # the fingertip's path above the obstacles
    terminals: GeomTerminals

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
        resolution: float | None = None,
        mdp: str = "control",
        self_collision: bool = True,
        clearance: float = CLEARANCE,
        allow: Sequence[Sequence[str]] | str = (),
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
        self.model = self._build_model(spec, self_collision, clearance, allow, start)
        #: metres every link keeps from every obstacle
        self.clearance = self.terminals.clearance
        self.self_collision = self.terminals.self_collision
        self.qpos_adr = self.joints.qpos_adr
        self.start = self._check_start(start)

        self.controller, self.controller_name = self._make_controller(controller, step, noise_std, horizon, resolution)
        self.step = self.controller.step
        self.step_unit = "m" if self.controller_name == "mink" else "rad"
        self.joint_step = PD_STEP if self.controller_name == "mink" else self.step
        self.min_move = MIN_MOVE
        # a plan's chords between physics substeps are checked at the kinematic resolution
        kinematic = isinstance(self.controller, KinematicController) and self.controller.resolution
        self.plan_resolution = float(kinematic) if kinematic else RESOLUTION

    def _kinematics(self, model: mujoco.MjModel) -> None:
        """The joint group and the links' offsets from the model (for the reach annulus)."""
        arm, hand, finger = (model.body(n) for n in ("arm", "hand", FINGER))
        for body in (hand, finger):
            if abs(float(body.pos[2])) > 1e-12:
                raise ConfigurationError("the reacher's links must lie in the plane")
        self.joints = JointGroup.from_model(model, JOINTS, where="dm_control's reacher")
        if self.joints.space.wrap != (True, False):
            raise ConfigurationError("the reacher's shoulder must be unlimited (it wraps) and its wrist limited")
        self.space = self.joints.space
        self.base = np.asarray(arm.pos[:2], dtype=float)
        self.links = np.stack([np.asarray(hand.pos[:2]), np.asarray(finger.pos[:2])])  # (2, 2) offsets
        lengths = np.linalg.norm(self.links, axis=1)
        low, high = self.space.low[1], self.space.high[1]
        # The reachable annulus: the wrist bent as far as it goes to fully stretched.
        fold = max(abs(low), abs(high))
        c, s = np.cos(fold), np.sin(fold)
        bent_tip = self.links[0] + np.array(
            [c * self.links[1][0] - s * self.links[1][1], s * self.links[1][0] + c * self.links[1][1]]
        )
        bent = float(np.hypot(*bent_tip))
        self.reach = (bent if fold < np.pi else abs(lengths[0] - lengths[1]), float(lengths.sum()))

    def _build_model(
        self, spec: mujoco.MjSpec, self_collision: bool, clearance: float, allow: Any, start: Any
    ) -> mujoco.MjModel:
        """The physics model of ``reacher_spec``; the terminal detector is built from the same spec
        (its allowed pairs taken at ``start``, when it is a valid state)."""
        spec = reacher_spec(self.target, self.target_radius, self.hazards, spec)
        model = compile_spec(spec, reacher_xml_path())
        self.terminals = GeomTerminals(
            spec,
            JointGroup.from_model(model, JOINTS, where="dm_control's reacher"),
            hazards=["obstacle_"] if self.hazards else [],
            site=SITE,
            target=(*self.target, ARM_Z),
            target_radius=self.target_radius,
            robot_geoms=ROBOT_GEOMS,
            self_collision=self_collision,
            clearance=clearance,
            allow=allow,
            reference=_state_or_none(start),
        )
        return model

    def _make_controller(
        self,
        controller: Any,
        step: float | None,
        noise_std: float | None,
        horizon: int | None,
        resolution: float | None = None,
    ) -> tuple[LocalController, str]:
        given = self._passed_controller(controller, step, noise_std, horizon)
        if given is not None:
            if resolution is not None:
                raise ConfigurationError("resolution is set by the LocalController instance you passed; set it there")
            return given, type(given).__name__
        if controller == "kinematic":
            return self._kinematic(step, noise_std, horizon, resolution), "kinematic"
        if resolution is not None:
            raise ConfigurationError(
                f"resolution is the kinematic controller's; controller={controller!r} checks every physics substep"
            )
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
        return MinkIKController(self.model, SITE, "site", servo, step, noise_std=noise), "mink"

    def _kinematic(
        self, step: float | None, noise_std: float | None, horizon: int | None, resolution: float | None
    ) -> KinematicController:
        """The straight joint-space step, checked every ``resolution`` radians (no physics, no noise)."""
        if self._checked_noise(noise_std, MAX_NOISE, "it is at most a few turns", " rad") != 0:
            raise ConfigurationError(
                "noise_std needs a physics controller (pd or mink); the kinematic controller is deterministic"
            )
        if horizon is not None:
            raise ConfigurationError("horizon needs a physics controller (pd or mink); the kinematic one has none")
        wrist = self.space.high[1] - self.space.low[1]
        step = self._checked_step(
            step, PD_STEP, smallest=2 * MIN_MOVE, largest=float(np.hypot(np.pi, wrist)), unit=" rad"
        )
        res = RESOLUTION if resolution is None else finite_float(resolution, "resolution")
        if res <= 0 or res > step:
            raise ConfigurationError(
                f"resolution must be a positive angle no longer than the step {step:g} rad, got {resolution!r}"
            )
        return KinematicController(self.space, step, resolution=res)

    # -- command line ---------------------------------------------------------------------------

    @classmethod
    def add_cli_options(cls, group: Any) -> None:
        add_safety_options(group)

    @classmethod
    def cli_overrides(cls, args: Any) -> dict[str, Any]:
        return safety_overrides(args)

    # -- kinematics (MuJoCo's own) -------------------------------------------------------------

    def arm_points(self, states: np.ndarray) -> np.ndarray:
        """(..., 3, 2) shoulder, wrist and fingertip positions in the plane, metres (mj_kinematics)."""
        q = np.asarray(states, dtype=float)
        flat = q.reshape(-1, 2)
        data = self._kinematics_data
        bodies = [self.model.body(n).id for n in ("arm", "hand", FINGER)]
        out = np.empty((len(flat), 3, 2))
        for i, state in enumerate(flat):
            data.qpos[self.qpos_adr] = state
            mujoco.mj_kinematics(self.model, data)
            out[i] = data.xpos[bodies, :2]
        return out.reshape(*q.shape[:-1], 3, 2)

    def workspace(self, states: np.ndarray) -> np.ndarray:
        """(..., 2) the fingertip position of joint states (..., 2), metres (mj_kinematics)."""
        return self.arm_points(states)[..., 2, :]

    @functools.cached_property
    def _kinematics_data(self) -> mujoco.MjData:
        return mujoco.MjData(self.model)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_kinematics_data", None)
        return state

    def config(self) -> dict[str, Any]:
        import dm_control

        return {
            **self.base_config(),
            "target": self.target.tolist(),
            "target_radius": self.target_radius,
            "obstacles": [o.to_dict() for o in self.hazards],
            "model": f"dm_control {getattr(dm_control, '__version__', '?')} suite/reacher.xml",
            "servo": {"kp": list(KP), "kv": list(KV), "integrator": "implicitfast"},
            "self_collision": self.self_collision,
            "clearance": self.clearance,
        }


def _state_or_none(value: Any) -> np.ndarray | None:
    """``value`` as a float vector, or None where it is not one (the start check then says why)."""
    try:
        return np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None
