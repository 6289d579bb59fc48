"""FreeSpace: an empty box with the paper's kinematic step and no terminal states (an RRT's world)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from rrtpi_mj.controllers.kinematic import KinematicController
from rrtpi_mj.domains.base import Domain, Terminal, Transition
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.state_space import StateSpace
from rrtpi_mj.validation import MIN_STEP, check_box, discount, finite_float

__all__ = ["FreeSpace"]


class FreeSpace(Domain):
    """A point moving by straight steps of at most ``step`` in an empty box; nothing is terminal.

    With a uniform g, ConstructRRST in FreeSpace is a plain RRT (the paper's Figure 1).

    Args:
        low, high: the box's corners.
        start: the root, strictly inside the box.
        step: the largest step.
        gamma: the discount (rewards are -1 per transition).
    """

    def __init__(
        self,
        low: Sequence[float] = (0.0, 0.0),
        high: Sequence[float] = (100.0, 100.0),
        start: Sequence[float] = (50.0, 50.0),
        *,
        step: float = 1.0,
        gamma: float = 0.9,
    ) -> None:
        try:
            lo, hi = (np.asarray(b, dtype=float).reshape(-1) for b in (low, high))
        except (TypeError, ValueError):
            raise ConfigurationError(f"low and high must be sequences of numbers, got {low!r}, {high!r}") from None
        self.space = StateSpace(tuple(lo.tolist()), tuple(hi.tolist()))
        scale = check_box(lo, hi, "low and high")
        span = hi - lo
        try:
            start_arr = np.asarray(start, dtype=float)
        except (TypeError, ValueError):
            raise ConfigurationError(f"start must be {self.space.dim} numbers, got {start!r}") from None
        if start_arr.shape != (self.space.dim,) or not np.all((start_arr > lo) & (start_arr < hi)):
            raise ConfigurationError(f"start {start!r} must lie strictly inside {self.space.low}-{self.space.high}")
        gamma = discount(gamma)
        step = finite_float(step, "step")
        if step <= 0:
            raise ConfigurationError(f"step must be positive, got {step!r}")
        if step < MIN_STEP * scale:
            raise ConfigurationError(f"step {step:g} is too small for a box of this size; use a larger step")
        self.start = start_arr
        self.gamma = gamma
        # A step beyond the diagonal moves straight to every target: the same motion, a sane min_move.
        self.controller = KinematicController(self.space, min(step, float(np.linalg.norm(span))))
        self.step = self.controller.step
        self.min_move = 1e-3 * self.step
        self.state_names = tuple(f"x{i}" for i in range(self.space.dim)) if self.space.dim != 2 else ("x", "y")

    def extend(self, states: np.ndarray, targets: np.ndarray, rng: np.random.Generator) -> Transition:
        states = np.asarray(states, dtype=float)
        ends = self.controller.move(states, np.asarray(targets, dtype=float), rng)[:, -1]
        n = len(states)
        valid = self.space.distance(states, ends) >= self.min_move
        return Transition(ends, np.full(n, -1.0), np.zeros(n, dtype=np.int8), valid)

    @property
    def policy_radius(self) -> float:
        """One step: how far the closed-loop policy's candidate targets lie."""
        return self.step

    def __repr__(self) -> str:
        start = ", ".join(f"{x:.4g}" for x in self.start)
        return f"FreeSpace(start=({start}), bounds={self.space.low}-{self.space.high}, step={self.step:.4g})"

    def classify(self, states: np.ndarray) -> np.ndarray:
        return np.full(len(np.asarray(states).reshape(-1, self.space.dim)), Terminal.NONE, dtype=np.int8)

    def config(self) -> dict[str, Any]:
        return {
            "type": "FreeSpace",
            "low": list(self.space.low),
            "high": list(self.space.high),
            "start": self.start.tolist(),
            "step": self.step,
        }
