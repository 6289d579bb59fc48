"""The result of the reference optimum solvers: a feasible path, its length and a lower bound."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["OptimalPath"]


@dataclass(frozen=True)
class OptimalPath:
    """The shortest path, with a bound on its error.

    Attributes:
        path: (K, 2) a feasible path from the start to the goal's boundary, around the
            circumscribed polygons (the exact shortest path when every obstacle is a Box).
        length: its length, an upper bound on the optimum.
        lower_bound: the shortest path's length around the inscribed polygons, a lower bound.
        exact: whether every obstacle is a Box (then lower_bound == length).
    """

    path: np.ndarray
    length: float
    lower_bound: float
    exact: bool

    @property
    def error_bound(self) -> float:
        """The optimum lies in [length - error_bound, length]."""
        return self.length - self.lower_bound
