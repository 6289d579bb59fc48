"""MjcfArm: any MJCF arm as a robot, from a model file (or MjSpec) and a few names."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import mujoco
import numpy as np

from rrtpi_mj.assets import model_path
from rrtpi_mj.controllers.base import LocalController
from rrtpi_mj.controllers.kinematic import KinematicController
from rrtpi_mj.controllers.pd import PDController, is_position_servo
from rrtpi_mj.domains.joints import JointGroup
from rrtpi_mj.domains.mjcf import compile_spec, load_spec, use_position_servos
from rrtpi_mj.domains.robot import Robot
from rrtpi_mj.domains.terminals import (
    CLEARANCE,
    GeomTerminals,
    add_safety_options,
    match_geoms,
    safety_overrides,
)
from rrtpi_mj.errors import ConfigurationError, ModelError
from rrtpi_mj.validation import finite_float, positive_int, vector3

__all__ = ["MjcfArm", "Reach", "reach_bound", "servo_gains"]

CONTROLLERS = ("pd", "mink", "kinematic")
#: the default steps: radians of joint motion (pd, kinematic), metres of site motion (mink)
PD_STEP = 0.1
MINK_STEP = 0.02
#: the kinematic controller's collision-checking resolution: the largest joint-space distance
#: between two checked substeps of a straight step, radians (or metres for a slide joint).
#: Chosen from a measurement (scripts/kinematic_resolution.py, docs/results/resolution.md): of
#: random 0.25 rad steps on the Jaco's scenes that a 0.001 rad check finds colliding, 0.02 and
#: 0.03 missed none and stopped within one substep of the first contact; 0.05 once stopped
#: 0.13 rad late (it passed through the first contact), and 0.1 missed one. 0.02 keeps a margin
#: at about 55 % of 0.01's cost (13 checked states per Jaco step instead of 25). OMPL checks at
#: about 1 % of the space's extent, VAMP at 1/32 of a radian (its default inverse resolution, 32).
RESOLUTION = 0.02
HORIZON = 25
#: an extension must move the joints at least this far (radians or metres) to count
MIN_MOVE = 1e-4
#: the largest setpoint noise, radians: beyond a few turns every noisy extension spins the arm
MAX_NOISE = 100.0
#: the default servos: natural frequency SETTLE / (horizon x timestep), damping ratio DAMPING_RATIO.
#: Overdamped, because a chain's joints are coupled through its mass matrix while each servo
#: sees only its own diagonal inertia: on the packaged three-link arm a critically damped servo
#: overshoots a 0.1 rad step by 24 %, these by < 1 %, and settle to within about 2 % of the
#: step in one horizon (1 % on the Jaco), over random poses (tests/test_arm.py measures it)
SETTLE = 16.0
DAMPING_RATIO = 2.0
TARGET_RGBA = (0.20, 0.72, 0.30, 0.6)
#: goal biasing for arms: the fraction of tree samples drawn from goal states found by IK
GOAL_BIAS = 0.05
#: how many goal states ``goal_states`` finds (by IK from random joint states; ``MjcfArm.goal_pool``), and its seed
GOAL_POOL = 64
#: IK tries per goal state wanted, at most, before ``goal_states`` makes do with fewer
GOAL_TRIES = 8
GOAL_POOL_SEED = 20261216
_MOVABLE = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


def servo_gains(
    model: mujoco.MjModel, dofs: Sequence[int], horizon: int, qpos: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kv) per dof: a servo on the dof's own inertia at ``qpos`` (default qpos0) with natural
    frequency ``SETTLE / (horizon * timestep)`` and damping ratio ``DAMPING_RATIO``.

    The inertia is the diagonal of the joint-space mass matrix (armature included); it changes
    with the pose, so the servo is only about critically damped elsewhere.
    """
    data = mujoco.MjData(model)
    if qpos is not None:
        data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    inertia = np.maximum(np.diag(full)[list(dofs)], 1e-9)
    omega = SETTLE / (horizon * float(model.opt.timestep))
    return inertia * omega**2, 2.0 * DAMPING_RATIO * inertia * omega


#: the packaged example arm (models/three_link_arm.xml): the tip must reach past the wall's end
THREE_LINK: dict[str, Any] = dict(
    model=str(model_path("three_link_arm.xml")),
    joints=("j1", "j2", "j3"),
    site="tip",
    hazards=("wall_",),
    target=(0.2, 0.6, 0.1),
    target_radius=0.05,
    start=(0.0, 0.3, 0.3),
)
#: what `run mjcf --model FILE` starts from instead of the example's names
_BLANK: dict[str, Any] = dict(joints=(), site=None, hazards=(), target=None, target_radius=None, start=None)


class MjcfArm(Robot):
    """Any MuJoCo arm: plan over a joint group to bring a site into a goal ball, hazards from geoms.

    The planning state is the positions of ``joints`` (hinges without limits wrap on
    [-pi, pi); limited joints keep to their range); every other joint is held at ``hold``.
    A state is terminal when any of the robot's geoms comes within ``clearance`` of a
    ``hazards`` geom, or two of its links that may not touch penetrate (``self_collision``)
    (HAZARD), or when ``site`` lies within ``target_radius`` of ``target`` (GOAL), as MuJoCo's
    collision detection finds it on every physics substep
    (``rrtpi_mj.domains.terminals.GeomTerminals``, which also names the pair that touched). A
    target no state can bring the site to (farther from the first planned joint than the links
    reach, ``reach_bound``) is refused before any planning.

    The physics model is the given one with: contacts disabled (see ``contacts``), a position
    servo on every planned and held hinge/slide joint (its own ``<position>`` actuators when it
    has one on every planned joint and no gains are given; else all actuators are replaced by
    servos with gains ``kp``, ``kv``, by default overdamped on each joint's inertia to settle
    within one extension, see SETTLE), gravity compensation on every body (``gravcomp``: the
    servos then track exactly), the implicitfast integrator, and a visual-only sphere showing
    the target.

    Args:
        model: an MJCF file path, or a ``mujoco.MjSpec`` (copied, never modified).
        joints: the joints to plan over, in order (names, or one comma-separated string).
        site: the site that must reach the goal (e.g. a gripper's pinch site).
        hazards: hazard geoms: names, prefixes or globs (e.g. ``["table", "shelf_"]``).
        target: (x, y, z) the goal ball's centre, metres. Give this and ``target_radius``,
            or ``goal_geom``.
        target_radius: the goal ball's radius, metres.
        goal_geom: a sphere geom of the model whose ball is the goal (instead of target).
        start: the start joint positions (default: the model's qpos0 for those joints).
        hold: {joint: position} for joints that are not planned (default: their qpos0).
        controller: "pd" (joint-space PD servo toward the point ``step`` radians along the
            direction of the sample), "mink" (mink differential IK moves the site at most
            ``step`` metres toward the sample's site position, fingers and other held joints
            frozen; the PD servo tracks the IK solution), "kinematic" (a straight joint-space
            step of ``step`` radians, no physics, checked every ``resolution`` radians: the
            geometric planner's step; its plans are timed, ``Plan.trajectory``, and executed
            on the servos, ``Robot.execute``), or a LocalController instance.
        step: the controller's step: radians (pd and kinematic, default 0.1) or metres (mink,
            default 0.02).
        resolution: the kinematic controller's collision-checking resolution, radians (default
            RESOLUTION = 0.02): the largest joint-space distance between two substeps the
            terminal detector checks.
        noise_std: Gaussian noise on the servo setpoints per extension, radians (default 0).
        horizon: physics steps per extension (default 25).
        kp, kv: servo gains, one number for every joint or one per planned joint.
        robot_geoms: the robot's collision geoms (default: every colliding geom on a body a
            planned joint moves).
        gravcomp: compensate gravity on every body (default True), so that the servos track
            their setpoints exactly under gravity.
        contacts: keep the model's contacts in physics (default False: a motion is a free-space
            servo motion, as in dm_control's reacher; contact with a hazard ends it anyway,
            found by the terminal detector, and self-contacts would only push the servos off
            their setpoints; self-collision ends it too, see ``self_collision``).
        self_collision: two robot geoms on bodies that move relative to each other penetrating
            is a hazard (default True), except the allowed pairs: parent and child bodies, the
            model's ``<exclude>`` body pairs, pairs already touching at the start, and ``allow``.
        clearance: metres every robot geom keeps from every hazard geom (default CLEARANCE,
            5 mm; an MJCF ``margin`` on a geom, if larger, counts instead); 0: they may touch.
        allow: pairs of geoms never checked, e.g. ``[("link1", "link3")]`` (names, prefixes or
            globs; also lifts a robot x hazard pair).
        goal_pool: how many goal states ``goal_states`` finds by IK for goal biasing (default
            the class's ``goal_pool``: 64, 512 on the Jaco).
        gamma, step_reward, goal_reward, hazard_reward: override the MDP's.
        mdp: the reward model, "control" (the default: a V whose greedy policy reaches the goal)
            or "paper" (the paper's; see ``rrtpi_mj.mdp``).

    Raises:
        ModelError: the model lacks a named joint, site or geom (the message names it and
            lists what the model has), or does not load or compile.
        ConfigurationError: any other invalid argument, with what to change.
    """

    name = "mjcf"
    summary = "any MJCF arm: plan over named joints to bring a site to a target, hazards from its geoms"
    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]] = {"three_link": THREE_LINK}
    PRESET_HELP: ClassVar[Mapping[str, str]] = {
        "three_link": "the packaged planar three-link arm beside a wall (models/three_link_arm.xml); "
        "--model and the names replace it with your arm"
    }
    DEFAULT_PRESET = "three_link"
    CONTROLLERS = CONTROLLERS
    CONTROLLER_HELP: ClassVar[Mapping[str, str]] = {
        "pd": "joint-space PD servo in MuJoCo physics (step in radians, default 0.1)",
        "mink": "mink differential IK on the site, tracked by the PD servo (step in metres, default 0.02)",
        "kinematic": "a straight joint-space step checked every 0.02 rad, no physics; its plan is timed and "
        "executed on the servos (step in radians, default 0.1)",
    }
    hazard_name = "obstacle"
    state_unit = "rad"
    camera = ""  # the model's first camera, else MuJoCo's free camera (set per instance)
    goal_bias = GOAL_BIAS
    #: how many goal states ``goal_states`` finds for goal biasing
    goal_pool: int = GOAL_POOL
    scene_lift = 0.0
    terminals: GeomTerminals
    #: the hazard geoms' names (the patterns given, matched in the model)
    hazard_geoms: tuple[str, ...]
    #: the default step of each controller: radians of joint motion (pd), metres of site motion (mink)
    DEFAULT_STEPS: ClassVar[Mapping[str, float]] = {"pd": PD_STEP, "mink": MINK_STEP, "kinematic": PD_STEP}
    #: the kinematic controller's default resolution (see RESOLUTION)
    RESOLUTION: ClassVar[float] = RESOLUTION

    def __init__(
        self,
        model: str | os.PathLike[str] | mujoco.MjSpec | None = None,
        joints: Sequence[str] | str = (),
        site: str | None = None,
        hazards: Sequence[str] | str = (),
        target: Sequence[float] | None = None,
        target_radius: float | None = None,
        *,
        goal_geom: str | None = None,
        start: Sequence[float] | None = None,
        hold: Mapping[str, float] | None = None,
        controller: str | LocalController = "pd",
        step: float | None = None,
        noise_std: float | None = None,
        horizon: int | None = None,
        resolution: float | None = None,
        kp: float | Sequence[float] | None = None,
        kv: float | Sequence[float] | None = None,
        robot_geoms: Sequence[str] | None = None,
        gravcomp: bool = True,
        contacts: bool = False,
        self_collision: bool = True,
        clearance: float = CLEARANCE,
        allow: Sequence[Sequence[str]] | str = (),
        goal_pool: int | None = None,
        gamma: float | None = None,
        step_reward: float | None = None,
        goal_reward: float | None = None,
        hazard_reward: float | None = None,
        mdp: str = "control",
    ) -> None:
        self._record_args(locals())
        self._set_mdp(mdp, gamma, step_reward, goal_reward, hazard_reward)
        spec, where = self._load(model)
        if isinstance(hazards, str):
            hazards = [h.strip() for h in hazards.split(",") if h.strip()]
        if site is None or not str(site).strip():
            raise ConfigurationError(
                "name the site that must reach the goal (site=... in Python, --site on the command line)"
            )
        self.site = str(site)
        if goal_pool is not None:
            self.goal_pool = positive_int(goal_pool, "goal_pool", maximum=100_000)
        plain = compile_spec(spec.copy(), where)
        self.joints = JointGroup.from_model(plain, joints, where=where)
        self._args["joints"] = list(self.joints.names)
        self._args["hazards"] = list(hazards)
        self.space = self.joints.space
        self.state_names = self.joints.names
        self.state_unit = self.joints.unit
        self.qpos_adr = self.joints.qpos_adr
        self.target, self.target_radius = self._goal(plain, target, target_radius, goal_geom, where)
        hold_qpos = self._hold(plain, hold)
        self.horizon = self._checked_horizon(horizon, HORIZON)
        pose = hold_qpos.copy()  # where the default servo gains are taken: the start pose
        given = _floats(start)
        if given is not None and given.shape == (self.joints.dim,):
            pose[self.qpos_adr] = given
        if not contacts:
            spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self.model = self._build(spec, plain, kp, kv, bool(gravcomp), pose, where)
        self.hold_qpos = hold_qpos
        self.terminals = GeomTerminals(
            spec,  # as _build edited it into the physics model
            self.joints,
            hazards=list(hazards),
            site=self.site,
            target=self.target,
            target_radius=self.target_radius,
            hold=hold_qpos,
            robot_geoms=robot_geoms,
            where=where,
            self_collision=self_collision,
            clearance=clearance,
            allow=allow,
            reference=given if given is not None else plain.qpos0[self.qpos_adr],
        )
        self.hazard_geoms = self.terminals.hazard_geoms
        #: metres every robot geom keeps from every hazard geom
        self.clearance = self.terminals.clearance
        self.self_collision = self.terminals.self_collision
        self.reach = reach_bound(plain, self.joints, self.site, hold_qpos)
        self._check_reach(where)
        cameras = [self.model.camera(i).name for i in range(self.model.ncam)]
        self.camera = cameras[0] if cameras else ""
        self.start = self._check_start(plain.qpos0[self.qpos_adr] if start is None else start)
        self.controller, self.controller_name = self._make_controller(controller, step, noise_std, resolution)
        self.step = self.controller.step
        self.step_unit = "m" if self.controller_name == "mink" else self.joints.unit
        self.joint_step = self.DEFAULT_STEPS["pd"] if self.controller_name == "mink" else self.step
        self.min_move = MIN_MOVE
        # a plan's chords between physics substeps are checked at the kinematic resolution
        kinematic = isinstance(self.controller, KinematicController) and self.controller.resolution
        self.plan_resolution = float(kinematic) if kinematic else self.RESOLUTION

    # -- command line -----------------------------------------------------------------------------

    @classmethod
    def add_cli_options(cls, group: Any) -> None:
        own = "required with --model"
        group.add_argument(
            "--model",
            default=None,
            metavar="FILE.xml",
            help="your arm's MJCF file in place of the packaged three_link example; then none of the example's "
            "names is kept: give --joints, --site and the goal (--target and --target-radius, or --goal-geom), "
            "and --hazards and --start if you want them (default: the example's models/three_link_arm.xml)",
        )
        group.add_argument(
            "--joints",
            default=None,
            metavar="J1,J2,...",
            help=f"the joints to plan over, comma-separated ({own}; default the example's j1,j2,j3)",
        )
        group.add_argument(
            "--site", default=None, help=f"the site that must reach the target ({own}; default the example's tip)"
        )
        group.add_argument(
            "--hazards",
            default="",
            metavar="G1,PREFIX_,...",
            help="hazard geoms: names, prefixes or globs, comma-separated (default the example's wall_; none "
            "with --model)",
        )
        group.add_argument(
            "--target",
            default=None,
            metavar="X,Y,Z",
            help=f"the goal ball's centre, metres; with --target-radius, or give --goal-geom ({own}, one of the "
            "two; a negative first coordinate may be written as it is: --target -0.5,0.2,0.1)",
        )
        group.add_argument(
            "--target-radius",
            type=float,
            default=None,
            help="the goal ball's radius, metres (with --target)",
        )
        group.add_argument(
            "--goal-geom", default=None, help="a sphere geom whose ball is the goal (instead of --target)"
        )
        group.add_argument(
            "--start",
            default=None,
            metavar="Q1,Q2,...",
            help="start joint positions, one per --joints (default the model's qpos0; the example's 0,0.3,0.3)",
        )
        add_safety_options(group)

    @classmethod
    def cli_overrides(cls, args: Any) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key in ("model", "joints", "site", "goal_geom"):
            if getattr(args, key, None) is not None:
                out[key] = getattr(args, key)
        if getattr(args, "hazards", ""):
            out["hazards"] = args.hazards
        for key in ("target", "start"):
            text = getattr(args, key, None)
            if text is not None:
                try:
                    out[key] = [float(x) for x in str(text).split(",") if x.strip()]
                except ValueError:
                    raise ConfigurationError(f"--{key} takes comma-separated numbers, got {text!r}") from None
        if getattr(args, "target_radius", None) is not None:
            out["target_radius"] = args.target_radius
        return {**out, **safety_overrides(args)}

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> Any:
        """A preset with constructor arguments overridden; a ``model`` of your own replaces the
        preset's arm whole: none of its names (joints, site, hazards, target, start) is kept, so
        ``MjcfArm.preset("three_link", model="arm.xml", joints=..., site=..., target=...,
        target_radius=...)`` (and ``gym.make("rrtpi_mj/Mjcf-three_link-v0", model=...)``) starts
        from your model's own qpos0, not the example's three-joint start.

        Raises:
            ConfigurationError: on an unknown preset or option name.
        """
        example = cls.PRESETS.get(name, {}) if isinstance(name, str) else {}
        if "model" in example and overrides.get("model") is not None and overrides["model"] != example["model"]:
            overrides = {**_BLANK, **overrides}
        return super().preset(name, **overrides)

    @classmethod
    def run_label(cls, options: Mapping[str, Any]) -> str | None:
        """What a run with these constructor ``options`` is named after instead of its preset:
        the stem of a model file of your own (``--model arms/myarm.xml``: "myarm"; an MjSpec:
        its model name), else None (the preset's name)."""
        model = options.get("model")
        if model is None:
            return None
        if isinstance(model, mujoco.MjSpec):
            return str(model.modelname or "model")
        return Path(model).stem or None

    @property
    def model_name(self) -> str:
        """The arm's model: its file's stem (or the MjSpec's model name) when built from a file."""
        model = self._args.get("model")
        if isinstance(model, mujoco.MjSpec):
            return str(model.modelname or "model")
        return Path(str(model)).stem if model is not None else ""

    # -- construction ---------------------------------------------------------------------------

    def _load(self, model: Any) -> tuple[mujoco.MjSpec, str]:
        if isinstance(model, mujoco.MjSpec):
            return model.copy(), "the given MjSpec"
        if model is None:
            raise ConfigurationError(
                "give the arm's model: an MJCF file path or a mujoco.MjSpec (model=..., or --model)"
            )
        path = Path(model).expanduser()
        self._args["model"] = str(path.resolve()) if path.exists() else str(model)
        return load_spec(path), f"MJCF model {str(model)!r}"

    def _goal(
        self, model: mujoco.MjModel, target: Any, radius: Any, goal_geom: str | None, where: str
    ) -> tuple[np.ndarray, float]:
        if goal_geom is not None:
            if target is not None or radius is not None:
                raise ConfigurationError("give either target and target_radius, or goal_geom, not both")
            gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, goal_geom)
            if gid < 0:
                match_geoms(model, [goal_geom], "goal_geom")  # raises, listing the geoms
            if int(model.geom_type[gid]) != int(mujoco.mjtGeom.mjGEOM_SPHERE) or model.geom_bodyid[gid] != 0:
                raise ModelError(f"{where}: goal_geom {goal_geom!r} must be a sphere geom of the world body")
            data = mujoco.MjData(model)
            mujoco.mj_kinematics(model, data)
            return data.geom_xpos[gid].copy(), float(model.geom_size[gid, 0])
        if target is None or radius is None:
            raise ConfigurationError(
                "give the goal: target=(x, y, z) and target_radius=r in metres, or goal_geom "
                "(--target X,Y,Z --target-radius R or --goal-geom NAME on the command line)"
            )
        centre = vector3(target, "target")
        r = finite_float(radius, "target_radius")
        if r <= 0:
            raise ConfigurationError(f"target_radius must be a positive number of metres, got {radius!r}")
        self._args["target"] = centre.tolist()
        return centre, r

    def _hold(self, model: mujoco.MjModel, hold: Mapping[str, float] | None) -> np.ndarray:
        qpos = model.qpos0.copy()
        for name, value in dict(hold or {}).items():
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise ModelError(f"hold names joint {name!r}, which the model does not have")
            if name in self.joints.names:
                raise ConfigurationError(f"joint {name!r} is planned; hold only joints that are not")
            if int(model.jnt_type[jid]) not in _MOVABLE:
                raise ConfigurationError(f"hold takes hinge and slide joints; {name!r} is neither")
            qpos[model.jnt_qposadr[jid]] = finite_float(value, f"hold[{name!r}]")
        return qpos

    def _build(
        self,
        spec: mujoco.MjSpec,
        plain: mujoco.MjModel,
        kp: Any,
        kv: Any,
        gravcomp: bool,
        pose: np.ndarray,
        where: str,
    ) -> mujoco.MjModel:
        """The physics model: ``spec`` edited in place (servos, gravity compensation, implicitfast,
        the target drawn) and compiled."""
        own = self._own_servos(plain)
        if own is None or kp is not None or kv is not None:
            servoed = [j for j in range(plain.njnt) if int(plain.jnt_type[j]) in _MOVABLE and plain.joint(j).name]
            planned = set(self.joints.joint_ids.tolist())
            dofs = [int(plain.jnt_dofadr[j]) for j in servoed]
            default_kp, default_kv = servo_gains(plain, dofs, self.horizon, pose)
            gains_kp = self._gains(kp, default_kp, servoed, planned, "kp")
            gains_kv = self._gains(kv, default_kv, servoed, planned, "kv")
            use_position_servos(spec, [plain.joint(j).name for j in servoed], gains_kp.tolist(), gains_kv.tolist())
        if gravcomp:
            for body in spec.bodies:
                if body.name != "world":
                    body.gravcomp = 1.0
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        marker = spec.worldbody.add_geom()
        marker.name = _unique(spec, "rrtpi_target")
        marker.type = mujoco.mjtGeom.mjGEOM_SPHERE
        marker.pos = self.target.tolist()
        marker.size = [self.target_radius, 0, 0]
        marker.rgba = list(TARGET_RGBA)
        marker.contype = 0
        marker.conaffinity = 0
        model = compile_spec(spec, where)
        if own is not None and kp is None and kv is None:
            self._actuators = own
        else:
            self._actuators = np.array(
                [next(i for i in range(model.nu) if model.actuator_trnid[i, 0] == j) for j in self.joints.joint_ids]
            )
        return model

    def _own_servos(self, model: mujoco.MjModel) -> np.ndarray | None:
        """The model's own position servo on each planned joint, or None if one lacks one."""
        out = []
        for j in self.joints.joint_ids:
            found = [
                i
                for i in range(model.nu)
                if is_position_servo(model, i) and model.actuator_trnid[i, 0] == j and model.actuator_gear[i, 0] == 1.0
            ]
            if not found:
                return None
            out.append(found[0])
        return np.asarray(out)

    @staticmethod
    def _gains(value: Any, default: np.ndarray, servoed: list[int], planned: set[int], name: str) -> np.ndarray:
        if value is None:
            return default
        arr = np.atleast_1d(np.asarray(value, dtype=float))
        n_planned = sum(j in planned for j in servoed)
        if arr.shape == (1,):
            out = np.full(len(servoed), float(arr[0]))
        elif arr.shape == (n_planned,):
            it = iter(arr.tolist())
            out = np.array([next(it) if j in planned else d for j, d in zip(servoed, default, strict=True)])
        else:
            raise ConfigurationError(f"{name} must be one number or one per planned joint ({n_planned}), got {value!r}")
        if not np.all(np.isfinite(out)) or np.any(out <= 0):
            raise ConfigurationError(f"{name} must be positive and finite, got {value!r}")
        return out

    def _make_controller(
        self, controller: Any, step: float | None, noise_std: float | None, resolution: float | None = None
    ) -> tuple[LocalController, str]:
        given = self._passed_controller(controller, step, noise_std, None)
        if given is not None:
            if resolution is not None:
                raise ConfigurationError("resolution is set by the LocalController instance you passed; set it there")
            return given, type(given).__name__
        half = np.where(self.space.wrap, self.space.period / 2, np.asarray(self.space.high) - self.space.low)
        diameter = float(np.linalg.norm(half))
        unit = f" {self.joints.unit}"
        defaults = self.DEFAULT_STEPS
        if controller == "kinematic":
            return self._kinematic(step, noise_std, resolution, diameter, unit), "kinematic"
        if resolution is not None:
            raise ConfigurationError(
                f"resolution is the kinematic controller's; controller={controller!r} checks every physics substep"
            )
        if controller == "pd":
            step = self._checked_step(step, defaults["pd"], smallest=2 * MIN_MOVE, largest=diameter, unit=unit)
        else:
            step = self._checked_step(step, defaults["mink"], smallest=1e-6, largest=100.0, unit=" m")
        noise = self._checked_noise(noise_std, MAX_NOISE, "beyond a few turns every noisy extension spins the arm")
        servo_step = step if controller == "pd" else defaults["pd"]
        pd = PDController(
            self.model,
            self.space,
            servo_step,
            self.qpos_adr,
            horizon=self.horizon,
            noise_std=noise if controller == "pd" else 0.0,
            actuators=self._actuators,
            hold_qpos=self.hold_qpos,
        )
        if controller == "pd":
            return pd, "pd"
        from rrtpi_mj.controllers.mink_ik import MinkIKController  # imports mink: only when used

        return MinkIKController(self.model, self.site, "site", pd, step, noise_std=noise), "mink"

    def _kinematic(
        self, step: float | None, noise_std: float | None, resolution: float | None, diameter: float, unit: str
    ) -> KinematicController:
        """The straight joint-space step, checked every ``resolution`` (no physics, no noise)."""
        if self._checked_noise(noise_std, MAX_NOISE, "it is at most a few turns") != 0:
            raise ConfigurationError(
                "noise_std needs a physics controller (pd or mink); the kinematic controller is deterministic"
            )
        step = self._checked_step(
            step, self.DEFAULT_STEPS["kinematic"], smallest=2 * MIN_MOVE, largest=diameter, unit=unit
        )
        res = self.RESOLUTION if resolution is None else finite_float(resolution, "resolution")
        if res <= 0 or res > step:
            raise ConfigurationError(
                f"resolution must be a positive distance no longer than the step {step:g}{unit}, got {resolution!r}"
            )
        return KinematicController(self.space, step, resolution=res)

    def _check_reach(self, where: str) -> None:
        """Refuse a target that no state brings the site to (see ``reach_bound``)."""
        reach = self.reach
        distance = float(np.linalg.norm(self.target - reach.base))
        if not reach.joint and distance >= self.target_radius:
            raise ConfigurationError(
                f"{where}: none of the planned joints {list(self.joints.names)} moves the site {self.site!r}, "
                "which lies outside the goal ball; plan over the joints that carry the site"
            )
        if distance - self.target_radius > reach.length + 1e-9:
            target = ", ".join(f"{x:.3g}" for x in self.target)
            base = ", ".join(f"{x:.3g}" for x in reach.base)
            raise ConfigurationError(
                f"{where}: the target ({target}) is {distance:.2f} m from the base (joint {reach.joint!r} at "
                f"({base})), and the site {self.site!r} reaches at most {reach.length:.2f} m from there (the links "
                f"from {reach.joint!r} to the site, stretched out): no state of the arm brings the site within "
                f"{self.target_radius:g} m of the target; move the target within reach"
            )

    # -- goal states -----------------------------------------------------------------------------

    def goal_states(self) -> np.ndarray | None:
        """(G, d) collision-free joint states with the site in the goal ball (G <= ``goal_pool``), for
        goal-biased sampling; None if IK finds none.

        Found once and kept: mink position-only IK on the site (held joints frozen, joint limits
        respected) from random joint states toward random points of the inner half of the goal
        ball, drawn from a generator seeded with GOAL_POOL_SEED, so every run of this robot
        uses the same set; each solution is checked by the terminal detector (GOAL, not HAZARD).
        """
        pool = self.__dict__.get("_goal_pool")
        if pool is None:
            pool = self._find_goal_states(self.goal_pool, np.random.default_rng(GOAL_POOL_SEED))
            self.__dict__["_goal_pool"] = pool
        return None if len(pool) == 0 else pool.copy()

    def _find_goal_states(self, n: int, rng: np.random.Generator, tries: int | None = None) -> np.ndarray:
        from rrtpi_mj.controllers.mink_ik import MinkIKController  # imports mink: only when used

        try:
            servo = self.servo  # the pd controller, mink's servo, or the servos a kinematic plan runs on
        except ModelError:
            return np.empty((0, self.space.dim))
        ik = MinkIKController(self.model, self.site, "site", servo, 1e3, ik_iterations=100, tolerance=1e-4)
        found: list[np.ndarray] = []
        batch = 16
        for _ in range(max(40, GOAL_TRIES * n // batch) if tries is None else tries):
            if len(found) >= n:
                break
            seeds = self.space.sample_uniform(batch, rng)
            direction = rng.normal(size=(batch, 3))
            direction /= np.linalg.norm(direction, axis=1, keepdims=True)
            depth = 0.5 * self.target_radius * rng.uniform(size=(batch, 1)) ** (1 / 3)
            solutions = self.space.normalize(ik.ik_toward(seeds, self.target + direction * depth))
            ok = self.space.contains(solutions) & (self.terminals.classify(solutions) == 1)
            found.extend(solutions[ok])
        return np.asarray(found[:n], dtype=float).reshape(-1, self.space.dim)

    # -- kinematics (MuJoCo's own) ------------------------------------------------------------

    def site_positions(self, states: np.ndarray) -> np.ndarray:
        """(N, 3) the goal site's world position at planning states (N, d), metres."""
        return self.terminals.site_positions(states)

    def scene_points(self, states: np.ndarray) -> np.ndarray:
        """(N, 3) the site's positions: a video draws the tree and the path where the site goes."""
        return self.site_positions(states)

    def qpos(self, states: np.ndarray) -> np.ndarray:
        return self.joints.qpos(states, self.hold_qpos)

    def __repr__(self) -> str:
        start = ", ".join(f"{x:.4g}" for x in self.start)
        target = ", ".join(f"{x:.4g}" for x in self.target)
        return (
            f"{type(self).__name__}(joints={list(self.joints.names)}, start=({start}) {self.state_unit}, "
            f"site={self.site!r}, target=({target}) m, target_radius={self.target_radius:.4g} m, "
            f"{len(self.hazard_geoms)} hazard geoms, controller={self.controller_name!r}, "
            f"step={self.step:.4g} {self.step_unit})"
        )

    def config(self) -> dict[str, Any]:
        return {
            **self.base_config(),
            "joints": list(self.joints.names),
            "site": self.site,
            "target": self.target.tolist(),
            "target_radius": self.target_radius,
            "hazard_geoms": list(self.hazard_geoms),
            "robot_geoms": list(self.terminals.robot_geoms),
            "self_collision": self.self_collision,
            "clearance": self.clearance,
            "reach": {"joint": self.reach.joint, "base": self.reach.base.tolist(), "length": self.reach.length},
        }


class Reach(NamedTuple):
    """How far a site can get from a fixed point, over every state of the planned joints.

    Attributes:
        joint: the first planned joint on the site's chain (the one nearest the world).
        base: (3,) its anchor, world frame, metres: no planned joint moves it.
        length: metres: no state puts the site farther from ``base`` than this.
    """

    joint: str
    base: np.ndarray
    length: float


def reach_bound(model: mujoco.MjModel, joints: JointGroup, site: str, qpos: np.ndarray | None = None) -> Reach:
    """A true upper bound of the distance from the first planned joint to ``site``, from the model.

    The planned joints on the chain from the world to the site's body, in order, have anchors
    p_1 ... p_k (``mj_kinematics`` at ``qpos``: the held joints held); the site is p_(k+1). A
    hinge turns everything after it about an axis through its own anchor, so it changes no
    distance ``|p_(i+1) - p_i|``; a slide moves everything after it by at most its travel (the
    largest distance of its bounds from its position in ``qpos``). By the triangle inequality the
    site stays within ``sum |p_(i+1) - p_i|`` + sum of the slides' travels of p_1, which no planned
    joint moves. Planned joints off the chain do not move the site.

    Args:
        model: the compiled model.
        joints: the planned joints.
        site: the site's name.
        qpos: (nq,) the pose the anchors are read at (default qpos0).
    """
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0 if qpos is None else qpos
    mujoco.mj_kinematics(model, data)
    site_id = model.site(site).id
    planned = {int(j): i for i, j in enumerate(joints.joint_ids)}
    chain: list[int] = []
    body = int(model.site_bodyid[site_id])
    while body > 0:
        first, count = int(model.body_jntadr[body]), int(model.body_jntnum[body])
        chain = [j for j in range(first, first + count) if j in planned] + chain
        body = int(model.body_parentid[body])
    tip = data.site_xpos[site_id].copy()
    if not chain:
        return Reach("", tip, 0.0)
    points = np.array([*(data.xanchor[j] for j in chain), tip])
    length = float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    low, high = np.asarray(joints.space.low, dtype=float), np.asarray(joints.space.high, dtype=float)
    for j in chain:
        if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_SLIDE):
            i, q = planned[j], float(data.qpos[model.jnt_qposadr[j]])
            length += max(abs(high[i] - q), abs(q - low[i]))
    return Reach(model.joint(chain[0]).name, points[0].copy(), length)


def _floats(value: Any) -> np.ndarray | None:
    """``value`` as a finite float vector, or None (then the start check explains what is wrong)."""
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None
    return arr if np.all(np.isfinite(arr)) else None


def _unique(spec: mujoco.MjSpec, name: str) -> str:
    taken = {g.name for g in spec.geoms}
    out, k = name, 1
    while out in taken:
        out, k = f"{name}_{k}", k + 1
    return out
