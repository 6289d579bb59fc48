"""The planning state space: an axis-aligned box whose wrapped coordinates are angles on a circle."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from rrtpi_mj.errors import ConfigurationError

__all__ = ["StateSpace"]


class _Arrays(NamedTuple):
    """What a StateSpace's methods use on every call, computed once (the space is frozen)."""

    wraps: bool  # whether any coordinate wraps
    wrap: np.ndarray  # (d,) the wrap mask
    low: np.ndarray
    high: np.ndarray
    period: np.ndarray  # (d,) the period of a wrapped coordinate, inf for the others
    period_or_one: np.ndarray  # the same with 1 for the others (finite everywhere: no inf * 0)


@dataclass(frozen=True)
class StateSpace:
    """An axis-aligned box of planning states; coordinates with ``wrap`` are angles on a circle.

    Args:
        low: (d,) lower bounds.
        high: (d,) upper bounds. A wrapped coordinate has period ``high - low``.
        wrap: (d,) which coordinates wrap around; default none.
    """

    low: tuple[float, ...]
    high: tuple[float, ...]
    wrap: tuple[bool, ...] = ()

    def __post_init__(self) -> None:
        low = np.asarray(self.low, dtype=float).reshape(-1)
        high = np.asarray(self.high, dtype=float).reshape(-1)
        wrap = np.zeros(len(low), bool) if len(self.wrap) == 0 else np.asarray(self.wrap, bool)
        if low.shape != high.shape or wrap.shape != low.shape or len(low) == 0:
            raise ConfigurationError(
                f"StateSpace low, high and wrap need the same length >= 1, got {self.low}, {self.high}, {self.wrap}"
            )
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(low < high)):
            raise ConfigurationError(f"StateSpace bounds must be finite with low < high, got {self.low}, {self.high}")
        object.__setattr__(self, "low", tuple(low.tolist()))
        object.__setattr__(self, "high", tuple(high.tolist()))
        object.__setattr__(self, "wrap", tuple(bool(w) for w in wrap))

    @property
    def dim(self) -> int:
        return len(self.low)

    @property
    def period(self) -> np.ndarray:
        """(d,) the period of each wrapped coordinate, inf for the others."""
        return self._arrays.period.copy()

    @functools.cached_property
    def _arrays(self) -> _Arrays:
        low, high = np.asarray(self.low, dtype=float), np.asarray(self.high, dtype=float)
        wrap = np.asarray(self.wrap, dtype=bool)  # (d,): __post_init__ made it one per coordinate
        period = np.where(wrap, high - low, np.inf)
        return _Arrays(bool(wrap.any()), wrap, low, high, period, np.where(wrap, period, 1.0))

    @property
    def volume(self) -> float:
        return float(np.prod(np.asarray(self.high) - np.asarray(self.low)))

    def sample_uniform(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, d) states drawn uniformly from the box."""
        return rng.uniform(self.low, self.high, size=(n, self.dim))

    def difference(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """b - a, with wrapped coordinates taken the short way round, in [-period/2, period/2)."""
        diff = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
        arrays = self._arrays
        if arrays.wraps:
            period = arrays.period_or_one
            wrapped = diff - period * np.floor(diff / period + 0.5)
            diff = np.where(arrays.wrap, wrapped, diff)
        return diff

    def distance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Euclidean distance with wrap-around, over the last axis."""
        return np.linalg.norm(self.difference(a, b), axis=-1)

    def normalize(self, states: np.ndarray) -> np.ndarray:
        """Wrapped coordinates mapped back into [low, high); the others are left as they are."""
        states = np.asarray(states, dtype=float)
        arrays = self._arrays
        if not arrays.wraps:
            return states
        low = arrays.low
        wrapped = low + np.mod(states - low, arrays.period_or_one)
        # np.mod of a value just below 0 can round up to a whole period: that is low again.
        wrapped = np.where(wrapped >= arrays.high, low, wrapped)
        return np.where(arrays.wrap, wrapped, states)

    def clip_bounds(self, slack: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(d,) low and high bounds to clip states into: the box widened by ``slack`` on each side,
        -inf and inf on wrapped coordinates (``normalize`` brings those back instead)."""
        low, high = np.asarray(self.low, dtype=float), np.asarray(self.high, dtype=float)
        if slack:
            low, high = low - slack, high + slack
        return np.where(self.wrap, -np.inf, low), np.where(self.wrap, np.inf, high)

    def contains(self, states: np.ndarray) -> np.ndarray:
        """(N,) whether each state lies in the closed box (wrapped coordinates always do)."""
        s = np.asarray(states, dtype=float).reshape(-1, self.dim)
        inside = (s >= np.asarray(self.low)) & (s <= np.asarray(self.high))
        return np.all(inside | np.asarray(self.wrap), axis=1)

    def path_length(self, path: np.ndarray) -> float:
        """Length of a polyline of states (K, d): the sum of its wrapped segment lengths."""
        path = np.asarray(path, dtype=float)
        if len(path) < 2:
            return 0.0
        return float(self.distance(path[:-1], path[1:]).sum())
