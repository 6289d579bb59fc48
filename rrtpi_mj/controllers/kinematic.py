"""The paper code's local controller: a straight step of length <= step, no physics."""

from __future__ import annotations

import numpy as np

from rrtpi_mj.controllers.base import LocalController, steer
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.state_space import StateSpace

__all__ = ["KinematicController"]


class KinematicController(LocalController):
    """Moves straight toward the target by at most ``step`` (to the target if it is closer).

    Args:
        space: the planning state space.
        step: the largest move, positive.
    """

    def __init__(self, space: StateSpace, step: float) -> None:
        if not np.isfinite(step) or step <= 0:
            raise ConfigurationError(f"step must be a positive number, got {step!r}")
        self.space = space
        self.step = float(step)

    def move(
        self, states: np.ndarray, targets: np.ndarray, rng: np.random.Generator, noise: np.ndarray | None = None
    ) -> np.ndarray:
        del rng, noise  # deterministic
        ends = steer(self.space, states, targets, self.step)
        return np.stack([states, ends], axis=1)
