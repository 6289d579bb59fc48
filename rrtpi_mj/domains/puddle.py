"""PuddleWorld: a MuJoCo point mass in a 2-D puddle world, and its presets ("paper", "classic")."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from rrtpi_mj.assets import model_path
from rrtpi_mj.controllers.base import LocalController
from rrtpi_mj.controllers.kinematic import KinematicController
from rrtpi_mj.controllers.pd import PDController
from rrtpi_mj.domains.base import StateSpace
from rrtpi_mj.domains.mjcf import add_region_geom
from rrtpi_mj.domains.robot import Robot, as_regions, check_inside
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.regions import Box, Capsule, Region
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


class PuddleWorld(Robot):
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

    name = "puddle"
    summary = "a MuJoCo point mass in the 2-D puddle world"
    PRESETS = PRESETS
    PRESET_HELP = {
        "paper": "one box puddle, start (10,10), goal x,y > 90 (the paper's experiment)",
        "classic": "the RLPy/Sutton capsule puddles scaled to (0,100)",
    }
    DEFAULT_PRESET = "paper"
    CONTROLLERS = CONTROLLERS
    CONTROLLER_HELP = {
        "pd": "MuJoCo point mass, PD position servos (step in paper units, default 1)",
        "kinematic": "the paper code's straight step, no physics",
    }
    hazard_name = "puddle"
    state_names = ("x", "y")
    camera = "top"
    scene_z = 0.12  # above the puddle and goal slabs
    scene_lift = 0.05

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
        self._record_args(locals())
        try:
            lo, hi = bounds
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"bounds must be ((x_lo, y_lo), (x_hi, y_hi)), got {bounds!r}") from exc
        corners = Box(lo, hi)  # type: ignore[arg-type]  # validates the pairs: finite, lo < hi
        lo, hi = corners.lo, corners.hi
        self.space = StateSpace(lo, hi)
        self._set_gamma(gamma)
        self._set_rewards(step_reward, goal_reward, puddle_reward)

        if goal is None:
            goal = Box((90.0, 90.0), (100.0, 100.0))
        puddles = as_regions(puddles, "puddles")
        self._args["puddles"] = puddles  # an iterator is consumed once: keep the tuple
        if not isinstance(goal, Region):
            raise ConfigurationError(f"goal must be a Box, Capsule or Disc, got {goal!r}")
        for region, what in [(goal, "goal"), *((p, f"puddle {i}") for i, p in enumerate(puddles))]:
            check_inside(region, what, lo, hi, "the state space")
        self.goal: Region = goal
        self.hazards: tuple[Region, ...] = puddles
        self.start = self._check_start(start)

        self.model = self._build_model()
        self.qpos_adr = np.array([self.model.joint(n).qposadr[0] for n in ("root_x", "root_y")])
        self.controller, self.controller_name = self._make_controller(controller, step, noise_std, horizon)
        self.step = self.controller.step
        self.min_move = MIN_MOVE * self.step

    def _make_controller(
        self, controller: Any, step: float | None, noise_std: float | None, horizon: int | None
    ) -> tuple[LocalController, str]:
        """The local controller, refusing options that the chosen one would ignore."""
        given = self._passed_controller(controller, step, noise_std, horizon)
        if given is not None:
            return given, type(given).__name__
        step = self._checked_step(step, 1.0)
        if controller == "kinematic":
            if noise_std:
                raise ConfigurationError("noise_std needs controller='pd'; the kinematic controller is deterministic")
            if horizon is not None:
                raise ConfigurationError("horizon needs controller='pd'; the kinematic controller has no physics")
            return KinematicController(self.space, step), "kinematic"
        noise = 0.0 if noise_std is None else finite_float(noise_std, "noise_std")
        return PDController(
            self.model, self.space, step, self.qpos_adr, horizon=30 if horizon is None else horizon, noise_std=noise
        ), "pd"

    @property
    def puddles(self) -> tuple[Region, ...]:
        """The puddles (the hazards)."""
        return self.hazards

    @property
    def puddle_reward(self) -> float:
        return self.hazard_reward

    def workspace(self, states: np.ndarray) -> np.ndarray:
        """The point mass's position is the planning state."""
        return np.asarray(states, dtype=float)

    # -- MuJoCo -----------------------------------------------------------------------------

    def _build_model(self) -> mujoco.MjModel:
        """The point-mass MJCF with the puddles and the goal added as visual geoms."""
        spec = mujoco.MjSpec.from_file(str(model_path("point_mass_puddle.xml")))
        add_region_geom(spec, self.goal, "goal", GOAL_RGBA, 0.06)
        for i, puddle in enumerate(self.puddles):
            add_region_geom(spec, puddle, f"puddle_{i}", PUDDLE_RGBA, 0.05 + 0.002 * i)
        return spec.compile()

    def config(self) -> dict[str, Any]:
        return {**self.base_config(), "puddles": [p.to_dict() for p in self.puddles]}
