"""PuddleWorld: a MuJoCo point mass in a 2-D puddle world, and its presets ("paper", "classic")."""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from rrtpi_mj.assets import model_path
from rrtpi_mj.controllers.base import LocalController
from rrtpi_mj.controllers.kinematic import KinematicController
from rrtpi_mj.controllers.pd import PDController
from rrtpi_mj.domains.base import Domain, StateSpace, Terminal, Transition, first_region_entry
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.regions import Box, Capsule, Disc, Region
from rrtpi_mj.validation import finite_float

__all__ = ["CONTROLLERS", "PRESETS", "PuddleWorld"]

CONTROLLERS = ("pd", "kinematic")

PRESETS: dict[str, dict[str, Any]] = {
    # The paper's experiment (facts from the authors' code): one box puddle blocking the
    # diagonal, goal x > 90 and y > 90; -1 per transition, +100 goal, -30 puddle; gamma 0.9.
    "paper": dict(start=(10.0, 10.0), puddles=(Box((50, 30), (70, 60)),), goal=Box((90, 90), (100, 100))),
    # The RLPy / Sutton puddles (radius 0.1 in the unit square) scaled to (0, 100).
    "classic": dict(
        start=(10.0, 10.0),
        puddles=(Capsule((10, 75), (45, 75), 10), Capsule((45, 40), (45, 80), 10)),
        goal=Box((90, 90), (100, 100)),
    ),
}

PUDDLE_RGBA = (0.42, 0.44, 0.50, 0.9)
GOAL_RGBA = (0.20, 0.72, 0.30, 0.9)
#: An extension is successful when it moves at least this fraction of ``step``. A sample
#: that a node already (nearly) sits on, which the discrete particle set makes common in
#: dense trees, would otherwise add a duplicate node.
MIN_MOVE = 1e-3
_GOAL, _HAZARD = int(Terminal.GOAL), int(Terminal.HAZARD)


def _add_region_geom(spec: mujoco.MjSpec, region: Region, name: str, rgba: Sequence[float], z: float) -> None:
    """A visual-only geom (no collisions) drawing ``region`` on the floor at height z."""
    geom = spec.worldbody.add_geom()
    geom.name = name
    geom.rgba = list(rgba)
    geom.contype = 0
    geom.conaffinity = 0
    thickness = 0.05
    if isinstance(region, Box):
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.pos = [*region.center, z]
        geom.size = [*region.half_size, thickness]
    elif isinstance(region, Disc):
        geom.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        geom.pos = [*region.center, z]
        geom.size = [region.radius, thickness, 0]
    elif isinstance(region, Capsule):
        if region.a == region.b:
            geom.type = mujoco.mjtGeom.mjGEOM_CYLINDER
            geom.pos = [*region.a, z]
            geom.size = [region.radius, thickness, 0]
        else:
            # A flat stadium: a box between two cylinders, so the drawing matches the region.
            a, b = np.asarray(region.a), np.asarray(region.b)
            length = float(np.linalg.norm(b - a))
            angle = math.atan2(*(b - a)[::-1])
            geom.type = mujoco.mjtGeom.mjGEOM_BOX
            geom.pos = [*((a + b) / 2), z]
            geom.size = [length / 2, region.radius, thickness]
            geom.quat = [math.cos(angle / 2), 0, 0, math.sin(angle / 2)]
            for k, end in enumerate((a, b)):
                cap = spec.worldbody.add_geom()
                cap.name = f"{name}_end{k}"
                cap.type = mujoco.mjtGeom.mjGEOM_CYLINDER
                cap.pos = [*end, z]
                cap.size = [region.radius, thickness, 0]
                cap.rgba = list(rgba)
                cap.contype = 0
                cap.conaffinity = 0
    else:  # pragma: no cover - the Region family is closed
        raise ConfigurationError(f"cannot draw region {region!r}")


class PuddleWorld(Domain):
    """A point mass in a planar world with terminal puddles and a terminal goal region.

    Planning states are the mass's (x, y) position in paper units. The reward of a
    transition is that of the state reached: ``goal_reward`` on entering the goal,
    ``puddle_reward`` on entering a puddle (both terminal), ``step_reward`` otherwise.
    Terminal detection follows the motion: a motion that passes through a region between
    or during its substeps ends there (see ``rrtpi_mj.domains.base.first_region_entry``).

    Args:
        start: (x, y) start state, strictly inside ``bounds`` and outside every region.
        puddles: terminal hazard regions (Box, Capsule, Disc), inside ``bounds``.
        goal: the terminal goal region, inside ``bounds``.
        controller: "pd" (MuJoCo physics, a PD servo), "kinematic" (the paper code's
            straight step, no physics), or a LocalController instance (which brings its own
            step, noise and horizon).
        step: the local controller's largest move per extension (default 1).
        gamma: the discount factor, in [0, 1).
        bounds: ((x_lo, y_lo), (x_hi, y_hi)) of the state space.
        step_reward, goal_reward, puddle_reward: the rewards.
        noise_std: Gaussian setpoint noise of the pd controller, paper units (default 0).
        horizon: physics steps per pd extension (default 30).

    Raises:
        ConfigurationError: on any invalid argument, with what to change.
    """

    state_names = ("x", "y")

    def __init__(
        self,
        start: Sequence[float] = (10.0, 10.0),
        puddles: Sequence[Region] = (),
        goal: Region | None = None,
        *,
        controller: str | LocalController = "pd",
        step: float | None = None,
        gamma: float = 0.9,
        bounds: Sequence[Sequence[float]] = ((0.0, 0.0), (100.0, 100.0)),
        step_reward: float = -1.0,
        goal_reward: float = 100.0,
        puddle_reward: float = -30.0,
        noise_std: float | None = None,
        horizon: int | None = None,
    ) -> None:
        try:
            lo, hi = bounds
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"bounds must be ((x_lo, y_lo), (x_hi, y_hi)), got {bounds!r}") from exc
        corners = Box(lo, hi)  # type: ignore[arg-type]  # validates the pairs: finite, lo < hi
        lo, hi = corners.lo, corners.hi
        self.space = StateSpace(lo, hi)
        self.gamma = finite_float(gamma, "gamma")
        if not 0 <= self.gamma < 1:
            raise ConfigurationError(f"gamma must lie in [0, 1), got {gamma!r}")
        self.step_reward = finite_float(step_reward, "step_reward")
        self.goal_reward = finite_float(goal_reward, "goal_reward")
        self.puddle_reward = finite_float(puddle_reward, "puddle_reward")

        if goal is None:
            goal = Box((90.0, 90.0), (100.0, 100.0))
        if isinstance(puddles, Region):
            puddles = (puddles,)
        try:
            puddles = tuple(puddles)
        except TypeError:
            raise ConfigurationError(f"puddles must be a list of Box, Capsule or Disc, got {puddles!r}") from None
        for region, what in [(goal, "goal"), *((p, f"puddle {i}") for i, p in enumerate(puddles))]:
            if not isinstance(region, Region):
                raise ConfigurationError(f"{what} must be a Box, Capsule or Disc, got {region!r}")
            r_lo, r_hi = region.bounds()
            if np.any(r_lo < np.asarray(lo) - 1e-9) or np.any(r_hi > np.asarray(hi) + 1e-9):
                raise ConfigurationError(
                    f"{what} {region!r} lies partly outside the state space {lo}-{hi}; move or "
                    "shrink it, or widen bounds"
                )
        self.goal: Region = goal
        self.puddles: tuple[Region, ...] = puddles

        try:
            start_arr = np.asarray(start, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"start must be a pair of numbers, got {start!r}") from exc
        if start_arr.shape != (2,) or not np.all(np.isfinite(start_arr)):
            raise ConfigurationError(f"start must be a finite pair (x, y), got {start!r}")
        if not (np.all(start_arr > lo) and np.all(start_arr < hi)):
            raise ConfigurationError(f"start {tuple(start_arr)} must lie strictly inside the state space {lo}-{hi}")
        code = int(self.classify(start_arr[None])[0])
        if code != Terminal.NONE:
            where = "the goal" if code == Terminal.GOAL else "a puddle"
            raise ConfigurationError(f"start {tuple(start_arr)} lies inside {where}; move the start or the region")
        self.start = start_arr

        self.model = self._build_model()
        self.controller, self.controller_name = self._make_controller(controller, step, noise_std, horizon)
        self.step = self.controller.step
        self.min_move = MIN_MOVE * self.step

    def _make_controller(
        self, controller: Any, step: float | None, noise_std: float | None, horizon: int | None
    ) -> tuple[LocalController, str]:
        """The local controller, refusing options that the chosen one would ignore."""
        if isinstance(controller, LocalController):
            for name, value in (("step", step), ("noise_std", noise_std), ("horizon", horizon)):
                if value is not None:
                    raise ConfigurationError(
                        f"{name} is set by the LocalController instance you passed; set it there, not here"
                    )
            return controller, type(controller).__name__
        if controller not in CONTROLLERS:
            raise ConfigurationError(
                f"unknown controller {controller!r}; choose one of {', '.join(CONTROLLERS)} or pass a LocalController"
            )
        step = 1.0 if step is None else finite_float(step, "step")
        if step <= 0:
            raise ConfigurationError(f"step must be positive, got {step!r}")
        if controller == "kinematic":
            if noise_std:
                raise ConfigurationError("noise_std needs controller='pd'; the kinematic controller is deterministic")
            if horizon is not None:
                raise ConfigurationError("horizon needs controller='pd'; the kinematic controller has no physics")
            return KinematicController(self.space, step), "kinematic"
        qpos_adr = [self.model.joint(name).qposadr[0] for name in ("root_x", "root_y")]
        noise = 0.0 if noise_std is None else finite_float(noise_std, "noise_std")
        return PDController(
            self.model, self.space, step, qpos_adr, horizon=30 if horizon is None else horizon, noise_std=noise
        ), "pd"

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> PuddleWorld:
        """A named layout ("paper" or "classic"), with any constructor argument overridden.

        Raises:
            ConfigurationError: on an unknown name.
        """
        if name not in PRESETS:
            raise ConfigurationError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
        known = set(inspect.signature(cls.__init__).parameters) - {"self"}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ConfigurationError(f"unknown PuddleWorld option(s) {unknown}; the options are {sorted(known)}")
        return cls(**{**PRESETS[name], **overrides})

    # -- the generative model ---------------------------------------------------------------

    @property
    def regions(self) -> list[tuple[Region, Terminal]]:
        """Every terminal region with its kind, the goal first."""
        return [(self.goal, Terminal.GOAL), *((p, Terminal.HAZARD) for p in self.puddles)]

    def classify(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=float).reshape(-1, 2)
        codes = np.zeros(len(states), dtype=np.int8)
        for region, code in reversed(self.regions):  # the goal, listed first, wins ties
            codes[region.contains(states)] = code
        return codes

    def reward_of(self, codes: np.ndarray) -> np.ndarray:
        """(B,) the reward of reaching states of these Terminal codes."""
        rewards = np.full(len(codes), self.step_reward)
        rewards[codes == _GOAL] = self.goal_reward
        rewards[codes == _HAZARD] = self.puddle_reward
        return rewards

    def extend(self, states: np.ndarray, targets: np.ndarray, rng: np.random.Generator) -> Transition:
        states = np.asarray(states, dtype=float)
        path = self.controller.move(states, np.asarray(targets, dtype=float), rng)
        regions = self.regions
        entry = first_region_entry(path, [r for r, _ in regions], [int(c) for _, c in regions])
        rows = np.arange(len(path))
        seg = np.maximum(entry.segment, 0)
        p0, p1 = path[rows, seg], path[rows, seg + 1]
        stop = p0 + entry.t[:, None] * (p1 - p0)
        hit = entry.segment >= 0
        next_states = np.where(hit[:, None], stop, path[:, -1])
        codes = entry.code
        valid = np.all(np.isfinite(path), axis=(1, 2)) & (self.space.distance(states, next_states) >= self.min_move)
        return Transition(next_states, self.reward_of(codes), codes, valid)

    # -- MuJoCo -----------------------------------------------------------------------------

    def _build_model(self) -> mujoco.MjModel:
        """The point-mass MJCF with the puddles and the goal added as visual geoms."""
        spec = mujoco.MjSpec.from_file(str(model_path("point_mass_puddle.xml")))
        _add_region_geom(spec, self.goal, "goal", GOAL_RGBA, 0.06)
        for i, puddle in enumerate(self.puddles):
            _add_region_geom(spec, puddle, f"puddle_{i}", PUDDLE_RGBA, 0.05 + 0.002 * i)
        return spec.compile()

    def config(self) -> dict[str, Any]:
        return {
            "type": "PuddleWorld",
            "start": self.start.tolist(),
            "bounds": [list(self.space.low), list(self.space.high)],
            "puddles": [p.to_dict() for p in self.puddles],
            "goal": self.goal.to_dict(),
            "controller": self.controller_name,
            "controller_config": self.controller.config(),
            "step": self.step,
            "gamma": self.gamma,
            "rewards": {"step": self.step_reward, "goal": self.goal_reward, "puddle": self.puddle_reward},
        }
