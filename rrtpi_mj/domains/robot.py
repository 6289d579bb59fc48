"""The Robot protocol: a MuJoCo model, a joint group, a terminal detector and local controllers.

A ``Robot`` is a ``Domain`` (what the algorithm needs) plus what the command line, the
figures and the experiments need: a name, presets, controllers and the compiled MuJoCo model.
It is made of four parts, each its own object:

* ``model``: the compiled MuJoCo scene (physics, rendering);
* the planned joints (``space``, ``qpos_adr``; ``rrtpi_mj.domains.joints.JointGroup`` for
  arms): a planning state is their positions, every other joint is held;
* ``terminals``: a ``TerminalDetector`` (``rrtpi_mj.domains.terminals``) that says where a
  simulated motion first becomes terminal: analytic regions (the point mass) or the model's
  own geometry found by MuJoCo's collision detection (the arms);
* ``controller``: the local controller behind ExtendTowards (``rrtpi_mj.controllers``).

The generative model is shared: ``extend`` runs the controller, hands every physics substep
of the motion to the detector and stops the motion where it first becomes terminal. A robot
module therefore only builds its model, its joint group, its detector and its controller.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from rrtpi_mj.domains.base import Domain, Terminal, Transition
from rrtpi_mj.domains.terminals import GeomTerminals, RegionTerminals, Stop, TerminalDetector
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.mdp import CONTROL, MDP, get_mdp
from rrtpi_mj.regions import Region, find_point, region_from_dict
from rrtpi_mj.validation import discount, finite_float, positive_int

if TYPE_CHECKING:
    import mujoco

    from rrtpi_mj.controllers.base import LocalController
    from rrtpi_mj.controllers.pd import PDController
    from rrtpi_mj.domains.execution import Execution
    from rrtpi_mj.trajectory import Trajectory

__all__ = ["MAX_HORIZON", "MAX_REWARD", "Robot", "Stop", "as_regions", "check_regions"]

_GOAL, _HAZARD = int(Terminal.GOAL), int(Terminal.HAZARD)
RobotT = TypeVar("RobotT", bound="Robot")

#: the most physics steps one extension may simulate: a larger horizon makes every extension
#: (and the rollout's state buffer, batch x horizon x state) so long that a run never ends
MAX_HORIZON = 10_000
#: the largest reward magnitude: V is bounded by ``max |r| / (1 - gamma)``, and the regressor's
#: squared errors of larger values overflow float64 (scikit-learn then refuses the targets)
MAX_REWARD = 1e100


def as_regions(regions: Any, what: str) -> tuple[Region, ...]:
    """A tuple of Regions from a Region, a list or any iterable of them, or a clear error."""
    if isinstance(regions, Region):
        return (regions,)
    try:
        out = tuple(regions)
    except TypeError:
        raise ConfigurationError(f"{what} must be a list of Box, Capsule or Disc, got {regions!r}") from None
    for i, region in enumerate(out):
        if not isinstance(region, Region):
            raise ConfigurationError(f"{what} {i} must be a Box, Capsule or Disc, got {region!r}")
    return out


class Robot(Domain):
    """A Domain backed by a MuJoCo model: planned joints, a terminal detector, local controllers.

    Subclasses set, in their constructor: ``space``, ``start``, ``gamma``, ``min_move``,
    ``model``, ``qpos_adr``, ``terminals``, ``controller``, ``controller_name``, ``step``,
    ``step_unit``, ``joint_step`` and the three rewards (``_set_mdp``). Robots whose terminals
    are analytic regions also set ``goal`` and ``hazards`` (Regions) and ``workspace``. A robot
    is immutable once built: for other options build a new one (``with_options``). Class
    attributes name the robot for the command line and list its presets and controllers.
    """

    #: the robot's name on the command line (``rrtpi-mj run NAME``) and in run directories
    name: ClassVar[str]
    #: one line for ``rrtpi-mj run --help``
    summary: ClassVar[str]
    #: named layouts: constructor arguments
    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]]
    #: one line per preset, for ``--help``
    PRESET_HELP: ClassVar[Mapping[str, str]]
    DEFAULT_PRESET: ClassVar[str]
    #: the controller names the constructor accepts (the first is the default)
    CONTROLLERS: ClassVar[tuple[str, ...]]
    #: one line per controller, for ``--help``
    CONTROLLER_HELP: ClassVar[Mapping[str, str]]
    #: the best-node rule the command line uses by default: rrtpi_mj.rrtpi.DEFAULT_BEST, the
    #: same for every robot (see rrtpi_mj.rrtpi.BEST_LEAF_RULES)
    DEFAULT_BEST: ClassVar[str] = "goal-value"
    #: names of the workspace coordinates when they differ from the state's (else empty)
    workspace_names: ClassVar[tuple[str, ...]] = ()
    #: what a hazard is called in messages and plots
    hazard_name: ClassVar[str] = "hazard"
    #: the unit of the planning states (and path lengths), and of the workspace, for what a person reads
    state_unit: str = "state units"
    workspace_unit: ClassVar[str] = "m"
    #: the model's camera for videos
    camera: str
    #: the height (world z) at which the tree is drawn into the scene, and how far above it the path
    scene_z: ClassVar[float] = 0.0
    scene_lift: ClassVar[float] = 1e-3

    #: qpos addresses of the planning coordinates (for rendering a state)
    qpos_adr: np.ndarray
    #: the constructor's arguments, for ``config`` and ``from_config``
    _args: dict[str, Any]

    model: mujoco.MjModel
    #: where a simulated motion first becomes terminal (rrtpi_mj.domains.terminals)
    terminals: TerminalDetector
    controller: LocalController
    controller_name: str
    #: the controller's step, in ``step_unit`` (radians or metres in joint space, metres in task space)
    step: float
    step_unit: str = ""
    #: the step in planning-state units: the policy's candidate radius and the bounds' slack
    #: (equal to ``step`` for a joint-space controller)
    joint_step: float
    goal: Region
    hazards: tuple[Region, ...]
    step_reward: float
    goal_reward: float
    hazard_reward: float
    #: the reward model and the RRTPI settings it recommends (rrtpi_mj.mdp)
    mdp: MDP = CONTROL
    #: a plan's chord check (``extend_motions``): where two consecutive substeps of a motion are
    #: farther apart than this (state units), the straight chord between them is checked at
    #: this resolution too, so that a plan never passes through a hazard thinner than a physics
    #: substep (None: no chord check; the point mass's regions are exact on chords already)
    plan_resolution: float | None = None
    #: the default limits of timed trajectories (``Plan.trajectory``): the largest absolute velocity
    #: (state units per second) and acceleration (per second squared) of each planning
    #: coordinate, one number for all or one per coordinate. MJCF has no velocity limits, so
    #: each robot says its own; an arm of your own gets 1 rad/s and 2 rad/s^2 unless you pass
    #: limits to ``trajectory``.
    MAX_VELOCITY: ClassVar[float | tuple[float, ...]] = 1.0
    MAX_ACCELERATION: ClassVar[float | tuple[float, ...]] = 2.0

    @property
    def max_velocity(self) -> np.ndarray:
        """(d,) the default velocity limits of timed trajectories (``MAX_VELOCITY``), state units per second."""
        return np.broadcast_to(np.asarray(self.MAX_VELOCITY, dtype=float), (self.space.dim,)).copy()

    @property
    def max_acceleration(self) -> np.ndarray:
        """(d,) the default acceleration limits (``MAX_ACCELERATION``), state units per second squared."""
        return np.broadcast_to(np.asarray(self.MAX_ACCELERATION, dtype=float), (self.space.dim,)).copy()

    @property
    def trajectory_dt(self) -> float:
        """A trajectory's default sample spacing: the model's physics timestep, seconds (the
        servos get one setpoint per physics step, and every one of them was checked)."""
        return float(self.model.opt.timestep)

    @functools.cached_property
    def servo(self) -> PDController:
        """The joint servos that execute trajectories (``execute``): the pd controller (mink's own
        servo), or a PDController on the model's position servos when the controller is
        physics-free (``rrtpi_mj.domains.execution.servo_of``)."""
        from rrtpi_mj.domains.execution import servo_of

        return servo_of(self)

    def execute(self, trajectory: Trajectory, *, settle: float | None = None, feedforward: bool = True) -> Execution:
        """The robot's servos track ``trajectory`` in MuJoCo physics, every substep checked by the
        terminal detector; see ``rrtpi_mj.domains.execution.execute``.

        Args:
            trajectory: a timed trajectory of this robot (``plan.trajectory()``).
            settle: seconds the last setpoint is held after it ends (default 0.5).
            feedforward: the servos also get the reference's inverse-dynamics torque (default);
                False: its positions and velocities only.
        """
        from rrtpi_mj.domains.execution import execute

        return execute(self, trajectory, settle=settle, feedforward=feedforward)

    def workspace(self, states: np.ndarray) -> np.ndarray:
        """(..., 2) the planar point of planning states (..., d) that a 2-D figure draws (the
        point mass, the reacher's fingertip); robots without one raise NotImplementedError."""
        raise NotImplementedError(f"{type(self).__name__} has no planar workspace point")

    def scene_points(self, states: np.ndarray) -> np.ndarray:
        """(N, 3) where a video draws planning states (N, d) in the scene: the planar point at
        height ``scene_z`` (an arm with a site in 3-D draws the site itself)."""
        points = np.asarray(self.workspace(np.asarray(states, dtype=float).reshape(-1, self.space.dim)), dtype=float)
        return np.column_stack([points, np.full(len(points), float(self.scene_z))])

    def qpos(self, states: np.ndarray) -> np.ndarray:
        """(N, nq) the model's full qpos at planning states (N, d), the other joints held (for rendering)."""
        states = np.asarray(states, dtype=float).reshape(-1, self.space.dim)
        out = np.tile(self.model.qpos0, (len(states), 1))
        out[:, self.qpos_adr] = states
        return out

    # -- command line -----------------------------------------------------------------------

    @classmethod
    def add_cli_options(cls, group: Any) -> None:
        """Add the robot's own options to its ``rrtpi-mj run NAME`` argument group (none by default)."""

    @classmethod
    def cli_overrides(cls, args: Any) -> dict[str, Any]:
        """The constructor arguments that the robot's own command-line options give."""
        return {}

    # -- construction helpers ---------------------------------------------------------------

    @classmethod
    def preset(cls: type[RobotT], name: str, **overrides: Any) -> RobotT:
        """A named layout with any constructor argument overridden.

        Raises:
            ConfigurationError: on an unknown preset or option name.
        """
        if not isinstance(name, str) or name not in cls.PRESETS:
            raise ConfigurationError(f"unknown preset {name!r}; choose one of {', '.join(cls.PRESETS)}")
        known = set(inspect.signature(cls.__init__).parameters) - {"self"}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ConfigurationError(f"unknown {cls.__name__} option(s) {unknown}; the options are {sorted(known)}")
        return cls(**{**cls.PRESETS[name], **overrides})

    def _passed_controller(
        self, controller: Any, step: float | None, noise_std: float | None, horizon: int | None
    ) -> LocalController | None:
        """A LocalController instance the caller passed (refusing the options it would ignore),
        or None after checking that ``controller`` names one of ``CONTROLLERS``."""
        from rrtpi_mj.controllers.base import LocalController

        if isinstance(controller, LocalController):
            for name, value in (("step", step), ("noise_std", noise_std), ("horizon", horizon)):
                if value is not None:
                    raise ConfigurationError(
                        f"{name} is set by the LocalController instance you passed; set it there, not here"
                    )
            given_step = getattr(controller, "step", None)
            if (
                isinstance(given_step, bool)
                or not isinstance(given_step, int | float | np.number)
                or not np.isfinite(given_step)
                or given_step <= 0
            ):
                raise ConfigurationError(
                    f"the LocalController you passed must have a positive finite step, got {given_step!r}"
                )
            space = getattr(controller, "space", None)
            if space is not None and space != self.space:
                raise ConfigurationError(
                    f"the LocalController you passed plans in {space}, not in this robot's {self.space}; "
                    "build it with the robot's state space"
                )
            return controller
        if not isinstance(controller, str) or controller not in self.CONTROLLERS:
            raise ConfigurationError(
                f"unknown controller {controller!r}; choose one of {', '.join(self.CONTROLLERS)} "
                "or pass a LocalController"
            )
        return None

    @staticmethod
    def _checked_step(
        step: float | None, default: float, *, smallest: float = 0.0, largest: float = np.inf, unit: str = ""
    ) -> float:
        """The controller's step: ``default`` when unset, else a positive finite number.

        Args:
            step: the caller's step, or None.
            default: the robot's default step.
            smallest: refuse a step below this (a step too small for floating point, or for
                any extension to move ``min_move``).
            largest: clip the step to this: the longest move any extension can ask for (a
                step longer than every distance in the space moves to the target itself, so
                clipping changes no motion, only keeps ``min_move`` and the bounds' slack,
                which scale with the step, sane).
            unit: the step's unit, for messages.
        """
        value = default if step is None else finite_float(step, "step")
        if value <= 0:
            raise ConfigurationError(f"step must be positive, got {step!r}")
        if value < smallest:
            raise ConfigurationError(
                f"step {value:g}{unit} is too small: no extension could move the smallest counted distance; "
                f"use a step >= {smallest:.3g}{unit}"
            )
        return float(min(value, largest))

    @staticmethod
    def _checked_noise(noise_std: float | None, largest: float, why: str, unit: str = "") -> float:
        """The controller's setpoint noise: 0 when unset, else a finite number in [0, largest].

        Args:
            noise_std: the caller's noise, or None.
            largest: the most the robot accepts.
            why: why larger noise makes no sense, for the message.
            unit: the noise's unit, for messages.
        """
        if noise_std is None:
            return 0.0
        value = finite_float(noise_std, "noise_std")
        if value < 0:
            raise ConfigurationError(f"noise_std must be >= 0, got {noise_std!r}")
        if value > largest:
            raise ConfigurationError(
                f"noise_std {value:g}{unit} is too large ({why}); use noise_std <= {largest:.4g}{unit}"
            )
        return value

    @staticmethod
    def _checked_horizon(horizon: int | None, default: int) -> int:
        """The physics steps per extension: ``default`` when unset, else an int in [1, MAX_HORIZON]."""
        return default if horizon is None else positive_int(horizon, "horizon", maximum=MAX_HORIZON)

    def _set_rewards(self, step: float, goal: float, hazard: float) -> None:
        rewards = []
        for value, name in ((step, "step_reward"), (goal, "goal_reward"), (hazard, f"{self.hazard_name}_reward")):
            number = finite_float(value, name)
            if abs(number) > MAX_REWARD:
                raise ConfigurationError(
                    f"{name} must have magnitude <= {MAX_REWARD:g} (V would overflow), got {value!r}; rescale them"
                )
            rewards.append(number)
        self.step_reward, self.goal_reward, self.hazard_reward = rewards

    def _set_mdp(
        self, mdp: str, gamma: float | None, step: float | None, goal: float | None, hazard: float | None
    ) -> None:
        """The MDP named ``mdp``, with the gamma and rewards given overriding its own."""
        self.mdp = get_mdp(mdp)
        self._set_gamma(self.mdp.gamma if gamma is None else gamma)
        self._set_rewards(*self.mdp.rewards(self.gamma, step, goal, hazard)[1:])

    def _set_gamma(self, gamma: float) -> None:
        self.gamma = discount(gamma)

    def _check_start(self, start: Any) -> np.ndarray:
        """The start as a (d,) array: finite, inside the state space, not terminal."""
        d = self.space.dim
        try:
            raw = np.asarray(start)
            if raw.dtype.kind not in "iuf":  # no bools, strings or arbitrary objects
                raise TypeError("start")
            arr = raw.astype(float)
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"start must be {d} numbers, got {start!r}") from exc
        if arr.shape != (d,) or not np.all(np.isfinite(arr)):
            raise ConfigurationError(f"start must be {d} finite numbers {self.state_names}, got {start!r}")
        low, high, wrap = np.asarray(self.space.low), np.asarray(self.space.high), np.asarray(self.space.wrap)
        if not np.all(wrap | ((arr > low) & (arr < high))):
            raise ConfigurationError(
                f"start {tuple(arr.tolist())} must lie strictly inside the state space "
                f"{self.space.low}-{self.space.high}"
            )
        arr = self.space.normalize(arr)
        code = int(self.classify(arr[None])[0])
        if code != Terminal.NONE:
            article = "an" if self.hazard_name[0] in "aeiou" else "a"
            where = "the goal" if code == Terminal.GOAL else f"{article} {self.hazard_name}"
            why = self.terminals.explain(arr) if code == Terminal.HAZARD else ""
            where += f": {why}" if why else ""
            raise ConfigurationError(f"start {tuple(arr.tolist())} lies inside {where}; move the start or the region")
        return arr

    # -- the generative model ---------------------------------------------------------------

    @property
    def regions(self) -> list[tuple[Region, Terminal]]:
        """The robot's goal and hazards as planar regions with their kinds, the goal first, for
        figures (the reacher's obstacles, whose terminal test is MuJoCo's geometry, are drawn
        from these); empty for a robot whose terminals are its model's geoms alone."""
        goal = getattr(self, "goal", None)
        if not isinstance(goal, Region):
            return []
        return [(goal, Terminal.GOAL), *((h, Terminal.HAZARD) for h in self.hazards)]

    def classify(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=float).reshape(-1, self.space.dim)
        return self.terminals.classify(states)

    def reward_of(self, codes: np.ndarray) -> np.ndarray:
        """(B,) the reward of reaching states of these Terminal codes."""
        return self._reward_table[np.asarray(codes, dtype=np.intp)]

    @functools.cached_property
    def _reward_table(self) -> np.ndarray:
        """(3,) the reward of each Terminal code (NONE, GOAL, HAZARD)."""
        table = np.full(max(_GOAL, _HAZARD) + 1, float(self.step_reward))
        table[_GOAL], table[_HAZARD] = self.goal_reward, self.hazard_reward
        return table

    def stop(self, path: np.ndarray) -> Stop:
        """Where each motion (B, K, d) ends: the terminal detector's first terminal state, or
        its last state (see ``TerminalDetector.stop``)."""
        return self.terminals.stop(np.asarray(path, dtype=float))

    def motion(
        self, state: np.ndarray, target: np.ndarray, rng: np.random.Generator, noise: np.ndarray | None = None
    ) -> np.ndarray:
        """(K, d) the simulated substeps of one extension from ``state`` toward ``target``, ending
        at its first terminal state, as ``extend`` runs it (not clipped or normalised); a
        diverged motion comes back as its start alone."""
        state = np.asarray(state, dtype=float)
        extra = () if noise is None else (np.asarray(noise, dtype=float).reshape(1, -1),)
        moved = np.asarray(self.controller.move(state[None], np.asarray(target, dtype=float)[None], rng, *extra)[0])
        if not np.all(np.isfinite(moved)):
            return state[None].copy()
        stop = self.stop(moved[None])
        segment = int(stop.segment[0])
        if segment >= 0:
            moved = np.concatenate([moved[: segment + 1], stop.next_states[:1]])
        return moved

    def blocked_legs(self, starts: np.ndarray, ends: np.ndarray, tolerance: float) -> np.ndarray:
        """See ``Domain.blocked_legs``: known for a robot whose controller moves on the straight
        state-space line (the kinematic controller, an isotropic noise-free PD servo) and whose
        terminals are analytic regions of the state itself (``rrtpi_mj.domains.blocking``);
        False everywhere for the others."""
        starts = np.asarray(starts, dtype=float).reshape(-1, self.space.dim)
        ends = np.asarray(ends, dtype=float).reshape(-1, self.space.dim)
        if not self._straight_legs:
            return super().blocked_legs(starts, ends, tolerance)
        from rrtpi_mj.domains.blocking import blocked_straight_legs

        terminals = self.terminals
        assert isinstance(terminals, RegionTerminals)
        limits = self._straight_limits
        return blocked_straight_legs(
            starts, ends, float(tolerance), goal=terminals.goal, hazards=terminals.hazards, **limits
        )

    def leg_bound(
        self, starts: np.ndarray, ends: np.ndarray, tolerance: float, *, goal_only: bool = False
    ) -> np.ndarray:
        """See ``Domain.leg_bound``: for a straight-leg robot (``blocked_legs``) the way along the
        line into the goal (``blocking.straight_leg_bound``); the default otherwise."""
        starts = np.asarray(starts, dtype=float).reshape(-1, self.space.dim)
        ends = np.asarray(ends, dtype=float).reshape(-1, self.space.dim)
        if not self._straight_legs:
            return super().leg_bound(starts, ends, tolerance, goal_only=goal_only)
        from rrtpi_mj.domains.blocking import straight_leg_bound

        terminals = self.terminals
        assert isinstance(terminals, RegionTerminals)
        limits = self._straight_limits
        return straight_leg_bound(starts, ends, float(tolerance), goal=terminals.goal, goal_only=goal_only, **limits)

    @functools.cached_property
    def _straight_limits(self) -> dict[str, Any]:
        """The bounds, margin and slack of the straight-leg tests (``blocking``)."""
        low, high = (np.asarray(b, dtype=float) for b in (self.space.low, self.space.high))
        size = float(np.max(np.abs(np.concatenate([low, high]))) + np.max(high - low))
        slack = self.BOUNDS_SLACK * self.joint_step * np.sqrt(self.space.dim)
        return {"low": low, "high": high, "margin": 1e-9 * size, "slack": slack}

    #: how much deeper than a joint-space move of ``radius`` can undo a robot geom must lie in a
    #: hazard geom for ``inside_hazard`` (metres: more than MuJoCo's collision tolerances)
    HAZARD_MARGIN: ClassVar[float] = 1e-4

    def inside_hazard(self, states: np.ndarray, radius: float) -> np.ndarray:
        """See ``Domain.inside_hazard``. Analytic regions of the state itself: a hazard deeper
        than ``radius`` that the goal (which wins ties) does not come within ``radius`` of.
        MuJoCo geometry (``GeomTerminals``): a robot geom deeper in a hazard geom
        (``blocking.HazardDepth``, MuJoCo's signed distance) than ``L radius + HAZARD_MARGIN``,
        where no point of a robot geom moves farther than ``L |dq|`` (``blocking.reach_bound``)."""
        states = np.asarray(states, dtype=float).reshape(-1, self.space.dim)
        out = np.zeros(len(states), dtype=bool)
        radius = float(radius)
        terminals = self.terminals
        if not len(states) or not np.isfinite(radius) or radius < 0:
            return out
        if isinstance(terminals, RegionTerminals) and getattr(terminals, "_point", True) is None:
            if any(self.space.wrap) or self.space.dim != 2:
                return out
            margin = radius + 1e-9 * float(np.max(np.abs([self.space.low, self.space.high])) + 1.0)
            deep = np.zeros(len(states), dtype=bool)
            for hazard in terminals.hazards:
                deep |= hazard.signed_distance(states) < -margin
            return deep & (terminals.goal.signed_distance(states) > margin)
        if isinstance(terminals, GeomTerminals):
            reach = self._reach_bound
            if not np.isfinite(reach):
                return out
            rows = np.flatnonzero(np.asarray(self.classify(states)) == _HAZARD)
            if len(rows):
                out[rows] = self._hazard_depth.deeper(states[rows], reach * radius + self.HAZARD_MARGIN)
        return out

    @functools.cached_property
    def _hazard_depth(self) -> Any:
        """``blocking.HazardDepth`` of the terminal detector's robot and hazard geoms."""
        import mujoco

        from rrtpi_mj.domains.blocking import HazardDepth

        terminals = self.terminals
        assert isinstance(terminals, GeomTerminals)

        def ids(names: Sequence[str]) -> list[int]:
            return [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, name) for name in names]

        robot, hazards = ids(terminals.robot_geoms), ids(terminals.hazard_geoms)
        return HazardDepth(self.model, terminals.joints.qpos_adr.tolist(), terminals.hold, robot, hazards)

    def goal_distance(self, states: np.ndarray) -> np.ndarray:
        """See ``Domain.goal_distance``. Analytic regions of the state itself: the distance to the
        goal region. MuJoCo geometry: how far the site lies outside the goal ball, divided by
        the most it can move per unit of joint-space distance (``blocking.site_reach_bound``)."""
        states = np.asarray(states, dtype=float).reshape(-1, self.space.dim)
        terminals = self.terminals
        if isinstance(terminals, RegionTerminals) and getattr(terminals, "_point", True) is None:
            if any(self.space.wrap) or self.space.dim != 2:
                return super().goal_distance(states)
            return np.maximum(terminals.goal.signed_distance(states), 0.0)
        if isinstance(terminals, GeomTerminals) and np.isfinite(self._site_reach) and self._site_reach > 0:
            gap = np.linalg.norm(terminals.site_positions(states) - terminals.target, axis=1) - terminals.target_radius
            return np.maximum(gap, 0.0) / self._site_reach
        return super().goal_distance(states)

    @functools.cached_property
    def _site_reach(self) -> float:
        """L: the goal site moves no farther than ``L |dq|`` (``blocking.site_reach_bound``)."""
        import mujoco

        from rrtpi_mj.domains.blocking import site_reach_bound

        terminals = self.terminals
        assert isinstance(terminals, GeomTerminals)
        site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, terminals.site)
        if site < 0:
            return float("inf")
        return site_reach_bound(self.model, [int(j) for j in terminals.joints.joint_ids], site)

    @functools.cached_property
    def _reach_bound(self) -> float:
        """L: no point of a robot geom moves farther than ``L |dq|`` (``blocking.reach_bound``)."""
        import mujoco

        from rrtpi_mj.domains.blocking import reach_bound

        terminals = self.terminals
        assert isinstance(terminals, GeomTerminals)
        geoms = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, name) for name in terminals.robot_geoms]
        if min(geoms, default=-1) < 0:
            return float("inf")
        return reach_bound(self.model, [int(j) for j in terminals.joints.joint_ids], geoms)

    @functools.cached_property
    def _straight_legs(self) -> bool:
        """Whether ``blocked_legs`` can tell: planar states tested by analytic regions as they are
        (no wrapping, no point map) and a controller that moves on the straight line."""
        from rrtpi_mj.domains.blocking import moves_straight

        terminals = self.terminals
        return (
            isinstance(terminals, RegionTerminals)
            and getattr(terminals, "_point", True) is None  # regions tested on the state itself
            and self.space.dim == 2
            and not any(self.space.wrap)
            and moves_straight(self.controller)
        )

    @property
    def noise_dim(self) -> int:
        """Standard normal numbers one extension draws (the controller's; 0 when deterministic)."""
        return int(self.controller.noise_dim)

    def extend(
        self, states: np.ndarray, targets: np.ndarray, rng: np.random.Generator, noise: np.ndarray | None = None
    ) -> Transition:
        """ExtendTowards for a batch (see ``Domain.extend``).

        ``noise`` (B, noise_dim) gives each extension its own standard normals instead of
        drawing them from ``rng`` (ConstructRRST does, so that its trees do not depend on
        how it batches extensions).

        Next states come back normalised (wrapped angles in [low, high)). An extension is
        invalid (it never enters the tree) when its simulation diverged (the controller
        returns NaN for it, e.g. after MuJoCo's instability reset; ``Transition.diverged``
        says which), when its motion leaves the state space's bounds on a coordinate that
        does not wrap by more than ``BOUNDS_SLACK`` times the step or turns a wrapped one by
        a full period or more (signs of an unstable simulation), or when it moves less than
        ``min_move``. A motion within the slack is clipped back in before it is tested
        against the regions, so its next state and terminal code are those of the clipped motion.
        """
        return self._simulate(states, targets, rng, noise)[0]

    def extend_motions(
        self, states: np.ndarray, targets: np.ndarray, rng: np.random.Generator, noise: np.ndarray | None = None
    ) -> tuple[Transition, list[np.ndarray]]:
        """``extend``, and every physics substep of each extension from the same simulation (see
        ``Domain.extend_motions``): the motion clipped into the bounds as ``extend`` tests it,
        ending at its first terminal state (wrapped coordinates not normalised)."""
        out, path, stop = self._simulate(states, targets, rng, noise)
        if self.plan_resolution is not None:
            out, stop = self._check_chords(states, out, path, stop, self.plan_resolution)
        motions = []
        for i, (ok, segment) in enumerate(zip(out.valid, stop.segment, strict=True)):
            if not ok:
                motions.append(path[i, :1])
            elif segment < 0:
                motions.append(path[i])
            else:
                motions.append(np.concatenate([path[i, : segment + 1], stop.next_states[i : i + 1]]))
        return out, motions

    def _simulate(
        self, states: np.ndarray, targets: np.ndarray, rng: np.random.Generator, noise: np.ndarray | None
    ) -> tuple[Transition, np.ndarray, Stop]:
        """``extend``'s Transition, with the motions (B, K, d) clipped into the bounds and where
        the detector stopped them."""
        states = np.asarray(states, dtype=float)
        path = self.controller.move(states, np.asarray(targets, dtype=float), rng, *(() if noise is None else (noise,)))
        # A diverged simulation (the controllers return NaN for it) is refused and counted;
        # its row is replaced by a motion that stays at its start, so nothing below sees NaN.
        diverged = ~np.all(np.isfinite(path), axis=(1, 2))
        if diverged.any():
            path = np.where(diverged[:, None, None], states[:, None, :], path)
        inside = self._motion_in_bounds(states, path)
        # Regions are tested on the motion clipped into the bounds (the slack past them is
        # clipped back below anyway): a region that crosses the border is region ∩ space, and a
        # terminal next state always classifies as the region it entered.
        path = np.clip(path, *self._free_bounds)
        stop = self.stop(path)
        next_states = self.space.normalize(np.clip(stop.next_states, *self._free_bounds))
        valid = ~diverged & inside & (self.space.distance(states, next_states) >= self.min_move)
        return Transition(next_states, self.reward_of(stop.codes), stop.codes, valid, diverged), path, stop

    def _check_chords(
        self, states: np.ndarray, out: Transition, path: np.ndarray, stop: Stop, resolution: float
    ) -> tuple[Transition, Stop]:
        """A plan's motions with their chords checked (see ``plan_resolution``): each chord
        between two substeps longer than ``resolution`` is sampled at that spacing (the
        substeps excluded) up to where the motion stopped, and a motion whose chord holds a
        hazard stops at the first such state, a HAZARD (a plan drops a leg that enters one, so
        no state of a kept plan lies off the controller's own substeps)."""
        k = path.shape[1]
        gaps = np.diff(path, axis=1)
        squared = (gaps * gaps).sum(axis=2)  # (n, k - 1)
        if not len(squared) or not squared.max() > resolution * resolution:
            return out, stop  # no chord is longer than the resolution: the usual case
        ends = np.where(stop.segment >= 0, stop.segment + 1, k - 1)
        steps = np.sqrt(squared)  # each chord's length
        inner = np.maximum(np.ceil(steps / resolution - 1e-9).astype(np.int64) - 1, 0)
        valid = np.asarray(out.valid, dtype=bool)
        inner[np.arange(k - 1)[None, :] >= ends[:, None]] = 0  # chords after the motion's end
        inner[~valid] = 0
        if not inner.any():
            return out, stop
        rows, chords = np.nonzero(inner)
        counts = inner[rows, chords]
        row_of, chord_of = np.repeat(rows, counts), np.repeat(chords, counts)
        # the j-th of c inner points of a chord lies at (j + 1) / (c + 1) along it
        first = np.repeat(np.cumsum(counts) - counts, counts)
        j = np.arange(len(row_of)) - first
        frac = ((j + 1) / (np.repeat(counts, counts) + 1))[:, None]
        points = path[row_of, chord_of] + frac * (path[row_of, chord_of + 1] - path[row_of, chord_of])
        hazard = np.asarray(self.classify(np.clip(points, *self._free_bounds))) == _HAZARD
        if not hazard.any():
            return out, stop
        next_states, codes, segments = stop.next_states.copy(), stop.codes.copy(), stop.segment.copy()
        hit = np.flatnonzero(hazard)
        # the first hazard point of each row (points are in row, chord, fraction order)
        rows_hit, at = np.unique(row_of[hit], return_index=True)
        first_hit = hit[at]
        next_states[rows_hit] = points[first_hit]
        codes[rows_hit] = _HAZARD
        segments[rows_hit] = chord_of[first_hit]
        stop = Stop(next_states, codes, segments)
        moved = self.space.normalize(np.clip(next_states[rows_hit], *self._free_bounds))
        new_next = np.asarray(out.next_states, dtype=float).copy()
        new_next[rows_hit] = moved
        terminal, valid = np.asarray(out.terminal).copy(), valid.copy()
        terminal[rows_hit] = _HAZARD
        valid[rows_hit] &= self.space.distance(states[rows_hit], moved) >= self.min_move
        out = Transition(new_next, self.reward_of(terminal), terminal, valid, out.diverged)
        return out, stop

    #: how far (in steps) a motion may stray past a bound before the extension is refused
    BOUNDS_SLACK: ClassVar[float] = 0.01

    def _motion_in_bounds(self, states: np.ndarray, path: np.ndarray) -> np.ndarray:
        """(B,) whether each motion stays within the bounds (plus slack) of the coordinates
        that do not wrap, and turns each wrapped one by less than a full period."""
        low, high, wrap, period = self._motion_limits
        if not wrap.any():
            return np.all((path >= low) & (path <= high), axis=(1, 2))
        bounded = (path >= low) & (path <= high)
        turned = np.abs(path - states[:, None, :]) < period
        return np.all(np.where(wrap, turned, bounded), axis=(1, 2))

    @functools.cached_property
    def _motion_limits(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        # the wrapped coordinates' bounds (infinite) are not used: their turn is tested instead
        low, high = self.space.clip_bounds(self.BOUNDS_SLACK * self.joint_step)
        return low, high, np.asarray(self.space.wrap), self.space.period

    @functools.cached_property
    def _free_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.space.clip_bounds()

    def config(self) -> dict[str, Any]:
        """A JSON-able description; ``from_config`` rebuilds the robot from it."""
        return self.base_config()

    def __repr__(self) -> str:
        start = ", ".join(f"{x:.4g}" for x in self.start)
        where = f" {self.workspace_unit}" if self.workspace_names else ""
        return (
            f"{type(self).__name__}(start=({start}) {self.state_unit}, goal={self.goal!r}{where}, "
            f"{self.hazard_name}s=[{', '.join(map(repr, self.hazards))}]{where}, "
            f"controller={self.controller_name!r}, step={self.step:.4g}{self.step_unit and ' ' + self.step_unit})"
        )

    def with_options(self: RobotT, **overrides: Any) -> RobotT:
        """A new robot with the same constructor arguments except ``overrides`` (e.g. noise_std).

        Raises:
            ConfigurationError: an unknown option, or one the controller cannot take.
        """
        known = set(self._args)
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ConfigurationError(
                f"unknown {type(self).__name__} option(s) {unknown}; the options are {sorted(known)}"
            )
        return type(self)(**{**self._args, **overrides})

    @property
    def policy_radius(self) -> float:
        """How far from a state the closed-loop policy's candidate targets lie (state units)."""
        return self.joint_step

    def _record_args(self, arguments: Mapping[str, Any]) -> None:
        """Keep the constructor's arguments (call first in ``__init__`` with ``locals()``)."""
        self._args = {k: v for k, v in arguments.items() if k not in ("self", "__class__")}

    @classmethod
    def from_config(cls: type[RobotT], config: Mapping[str, Any]) -> RobotT:
        """The robot that ``config()`` described (e.g. read back from a run's metrics.json).

        Raises:
            ConfigurationError: the config is not this robot's, or was made with a custom
                LocalController instance (which cannot be rebuilt from JSON).
        """
        if not isinstance(config, Mapping):
            raise ConfigurationError(f"a {cls.__name__} config must be a mapping (from config()), got {config!r}")
        if config.get("type") != cls.__name__ or not isinstance(config.get("args"), Mapping):
            raise ConfigurationError(f"not a {cls.__name__} config (type {config.get('type')!r}, or no 'args' mapping)")
        known = set(inspect.signature(cls.__init__).parameters) - {"self"}
        unknown = sorted(set(config["args"]) - known)
        if unknown:
            raise ConfigurationError(
                f"unknown {cls.__name__} option(s) {unknown} in the config; the options are {sorted(known)}"
            )
        args = {k: _decode(v) for k, v in config["args"].items()}
        if not isinstance(args.get("controller", ""), str):
            raise ConfigurationError("this robot was built with a custom LocalController; rebuild it in Python")
        return cls(**args)

    def base_config(self) -> dict[str, Any]:
        """The config fields every robot shares."""
        return {
            "type": type(self).__name__,
            "robot": self.name,
            "args": {k: _encode(v) for k, v in self._args.items()},
            "start": self.start.tolist(),
            "bounds": [list(self.space.low), list(self.space.high)],
            "wrap": list(self.space.wrap),
            **(
                {"goal": self.goal.to_dict(), "hazards": [h.to_dict() for h in self.hazards]}
                if isinstance(getattr(self, "goal", None), Region)
                else {}
            ),
            "controller": self.controller_name,
            "controller_config": self.controller.config(),
            "step": self.step,
            "step_unit": self.step_unit,
            "joint_step": self.joint_step,
            "terminals": self.terminals.config(),
            "gamma": self.gamma,
            "mdp": self.mdp.name,
            "rewards": {"step": self.step_reward, "goal": self.goal_reward, self.hazard_name: self.hazard_reward},
        }


def _encode(value: Any) -> Any:
    """A constructor argument as JSON: regions as their dicts, sequences as lists."""
    if isinstance(value, Region):
        return {"region": value.to_dict()}
    if isinstance(value, str | bool | int | float) or value is None:
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return {str(k): _encode(v) for k, v in value.items()}
    try:
        return [_encode(v) for v in value]
    except TypeError:
        return f"<{type(value).__name__}>"  # e.g. a LocalController instance


def _decode(value: Any) -> Any:
    if isinstance(value, dict) and set(value) == {"region"}:
        return region_from_dict(value["region"])
    if isinstance(value, dict):
        return {k: _decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v) for v in value]
    if isinstance(value, str) and value.startswith("<") and value.endswith(">"):
        raise ConfigurationError(f"a constructor argument was a Python object {value}; rebuild this robot in Python")
    return value


#: how many times the workspace's size a region may reach beyond it (see ``check_regions``)
FAR_FACTOR = 1e6


def check_regions(
    regions: Sequence[tuple[Region, str]],
    space: Callable[[np.ndarray], np.ndarray],
    low: ArrayLike,
    high: ArrayLike,
    where: str,
) -> None:
    """Refuse a region wholly outside the space, and a goal that no free state lies in.

    A region may cross the space's border: what counts is its part inside (a puddle drawn from
    a wall is region ∩ space). So a region is refused only when it does not meet the space at
    all, and the goal (the first region) when every state of goal ∩ space lies in a hazard
    (the other regions): then no extension could ever reach it. Both tests are the quadtree
    search of ``rrtpi_mj.regions.find_point`` on the regions' signed distances.

    Args:
        regions: (region, name) pairs, the goal first, e.g. ``(goal, "goal"), (p, "puddle 0")``.
        space: the signed distance of the workspace points the robot can reach (the state
            box for a point robot, the arm's reach annulus for an arm), negative inside.
        low, high: (2,) a box holding that set.
        where: the set's name in messages, e.g. "the state space (0, 0)-(100, 100)".

    Raises:
        ConfigurationError: naming the region, or the goal and the hazards covering it.
    """
    low_arr, high_arr = np.asarray(low, dtype=float), np.asarray(high, dtype=float)

    def within(region: Region) -> tuple[np.ndarray, np.ndarray]:
        r_lo, r_hi = region.bounds()
        return np.maximum(r_lo, low_arr), np.minimum(r_hi, high_arr)

    # Beyond this a region's arithmetic (lengths, squared distances) can overflow; no region
    # that reaches so far is needed to cover any part of the space.
    reach = FAR_FACTOR * float(np.max(high_arr - low_arr)) + float(np.max(np.abs([low_arr, high_arr])))
    for region, what in regions:
        with np.errstate(over="ignore", invalid="ignore"):
            r_lo, r_hi = region.bounds()
        if not (np.all(np.abs(r_lo) <= reach) and np.all(np.abs(r_hi) <= reach)):
            raise ConfigurationError(
                f"{what} {region!r} reaches more than {FAR_FACTOR:.0e} times the size of {where} beyond it; "
                "keep regions within that (only their part inside counts)"
            )
        box = within(region)
        if find_point([region.signed_distance, space], lo=box[0], hi=box[1])[0] is None:
            raise ConfigurationError(
                f"{what} {region!r} lies wholly outside {where}; move it so that part of it lies inside "
                "(a region may cross the border: only its part inside counts)"
            )
    (goal, goal_name), hazards = regions[0], regions[1:]
    box = within(goal)
    point, resolution = find_point(
        [goal.signed_distance, space], [h.signed_distance for h, _ in hazards], lo=box[0], hi=box[1]
    )
    if point is None:
        covering = [
            name
            for h, name in hazards
            if find_point([goal.signed_distance, space, h.signed_distance], lo=box[0], hi=box[1])[0] is not None
        ]
        thin = f" (none wider than about {resolution:.3g})" if resolution > 0 else ""
        raise ConfigurationError(
            f"no free state reaches the {goal_name}: every state of {goal_name} {goal!r} within {where} lies "
            f"inside {', '.join(covering)}{thin}; move or shrink them"
        )
