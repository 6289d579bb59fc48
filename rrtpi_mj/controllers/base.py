"""The LocalController protocol behind ExtendTowards, and the shared steering rule."""

from __future__ import annotations

import abc

import numpy as np

from rrtpi_mj.state_space import StateSpace

__all__ = ["LocalController", "steer"]


def steer(space: StateSpace, states: np.ndarray, targets: np.ndarray, step: float) -> np.ndarray:
    """The point at most ``step`` from each state along the (wrapped) direction to its target.

    A target within ``step`` is returned as it is, as in the paper's code.

    Args:
        space: the planning state space (for wrap-around).
        states: (B, d) start states.
        targets: (B, d) samples to move toward.
        step: the largest move, in state-space units.

    Returns:
        (B, d) setpoints; wrapped coordinates may lie outside [low, high) by up to ``step``.
    """
    diff = space.difference(states, targets)
    dist = np.linalg.norm(diff, axis=1, keepdims=True)
    scale = np.where(dist > step, step / np.where(dist > 0, dist, 1.0), 1.0)
    return states + diff * scale


class LocalController(abc.ABC):
    """Moves a batch of states toward a batch of targets and reports the motion."""

    #: the largest distance one extension intends to move, in state-space units.
    step: float

    #: standard normal numbers one extension draws (0 for a deterministic controller)
    noise_dim: int = 0

    @abc.abstractmethod
    def move(
        self, states: np.ndarray, targets: np.ndarray, rng: np.random.Generator, noise: np.ndarray | None = None
    ) -> np.ndarray:
        """Run one extension from each state toward its target.

        Args:
            states: (B, d) start states.
            targets: (B, d) the random samples to move toward.
            rng: the source of any actuator noise.
            noise: (B, noise_dim) standard normal numbers to use instead of drawing from
                ``rng``: row i is extension i's noise, whatever the rest of the batch (so a
                caller that fixes each extension's noise gets results that do not depend on
                how it batches them). Ignored by a deterministic controller.

        Returns:
            (B, K, d) the states along each motion, K >= 2, first the start, last the end;
            wrapped coordinates are not normalised.
        """

    @property
    def substep_seconds(self) -> float | None:
        """Simulated seconds between two states of a motion; None for a physics-free controller."""
        return None

    def config(self) -> dict[str, object]:
        return {"type": type(self).__name__, "step": self.step}
