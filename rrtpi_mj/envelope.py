"""EnvelopeRegressor: the upper envelope of nearby targets, a regressor that makes FPE a max backup.

Fitted Policy Evaluation regresses the targets r + gamma V(s') of the tuples (s, s', r). A
mean regressor (the paper's regression tree, kNN, forests) averages the targets of the
transitions that start near s, so FPE evaluates the tree's own policy: from a node, follow a
random branch. Most branches of an RRST never reach the goal, so that value sits at the
worst return -1 / (1 - gamma) over most of the world and has no slope a greedy policy can
follow (docs/plans-and-policy.md, "A V that steers", gives the measured values).

This regressor takes the best of them instead. Its prediction at x is::

    V(x) = max over the k tuples whose start s_j is nearest x of  y_j - penalty * |x - s_j|,

the upper envelope of the targets y_j, each lowered by the cost of walking from x to s_j.
FPE with it is fitted value iteration over the sampled transitions: a state is worth the
best transition that starts near it. The map is a monotone non-expansion of the targets (a
max of shifted values), so FPE converges geometrically at rate gamma, and the values are
bounded by the targets. The penalty keeps the borrowing from a neighbour honest: with
``penalty = |step_reward| / step`` (one step's reward per step length of distance) a state
gains nothing by borrowing from a tuple farther away than a step would take it.

Wrapped coordinates (angles) are embedded on a circle of the same circumference, so the
neighbours of a state near the seam are found across it.
"""

from __future__ import annotations

import copy
import hashlib
from collections import OrderedDict
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin

from rrtpi_mj.errors import ConfigurationError

__all__ = ["EnvelopeRegressor"]

#: the neighbour searches of the last few (training set, queries) pairs. FPE refits on the
#: same states and predicts at the same states every iteration, only the targets change, so
#: the k-d tree's answer is looked up instead of searched again (a 20x speed-up of FPE).
_SEARCHES: OrderedDict[bytes, tuple[np.ndarray, np.ndarray]] = OrderedDict()
_SEARCHES_KEPT = 4


def _digest(*arrays: np.ndarray) -> bytes:
    h = hashlib.blake2b(digest_size=20)
    for a in arrays:
        h.update(str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.digest()


class EnvelopeRegressor(RegressorMixin, BaseEstimator):  # type: ignore[misc]
    """V(x) = max_j over the k nearest training points of y_j - penalty * distance(x, x_j).

    Args:
        n_neighbors: k, the neighbours of each query (>= 1; fewer when fewer were fitted).
        penalty: the value lost per unit of distance to a neighbour, >= 0.
        period: (d,) the period of each wrapped coordinate, None or inf for the others; None:
            no coordinate wraps.
    """

    def __init__(self, n_neighbors: int = 8, penalty: float = 1.0, period: Any = None) -> None:
        self.n_neighbors = n_neighbors
        self.penalty = penalty
        self.period = period

    def _embed(self, X: np.ndarray) -> np.ndarray:
        """(n, d') the points with every wrapped coordinate replaced by a circle of its period."""
        X = np.asarray(X, dtype=float)
        if self.period is None:
            return X
        period = np.asarray(self.period, dtype=float).reshape(-1)
        if period.shape != (X.shape[1],):
            raise ConfigurationError(f"period must have one entry per coordinate ({X.shape[1]}), got {self.period!r}")
        wrap = np.isfinite(period)
        if not wrap.any():
            return X
        radius = period[wrap] / (2 * np.pi)
        angle = X[:, wrap] * (2 * np.pi / period[wrap])
        return np.column_stack([X[:, ~wrap], radius * np.cos(angle), radius * np.sin(angle)])

    def fit(self, X: np.ndarray, y: np.ndarray) -> EnvelopeRegressor:
        """Store the training points and targets (X: (n, d), y: (n,))."""
        if isinstance(self.n_neighbors, bool) or not isinstance(self.n_neighbors, int | np.integer):
            raise ValueError(f"n_neighbors must be an integer >= 1, got {self.n_neighbors!r}")
        if self.n_neighbors < 1:
            raise ValueError(f"n_neighbors must be >= 1, got {self.n_neighbors!r}")
        if not (np.isfinite(self.penalty) and self.penalty >= 0):
            raise ValueError(f"penalty must be a finite number >= 0, got {self.penalty!r}")
        X = np.asarray(X, dtype=float)
        y = np.asarray(y, dtype=float).reshape(-1)
        if X.ndim != 2 or len(X) != len(y) or len(X) == 0:
            raise ValueError(f"X must be (n, d) and y (n,) with n >= 1, got {X.shape} and {y.shape}")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(y))):
            raise ValueError("X and y must be finite")
        self.points_ = np.ascontiguousarray(self._embed(X))
        self.targets_ = y
        self.index_: Any = None  # built on the first search that is not remembered
        self.n_features_in_ = X.shape[1]
        self._key = _digest(self.points_)
        return self

    def _neighbours(self, points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(n, k) distances and indices of the k training points nearest each query point."""
        from scipy.spatial import cKDTree

        key = _digest(np.array([k]), points) + self._key
        found = _SEARCHES.get(key)
        if found is not None:
            _SEARCHES.move_to_end(key)
            return found
        if self.index_ is None:
            self.index_ = cKDTree(self.points_)
        # One thread: the policy asks for a few dozen points at a time, where a thread pool's
        # start-up costs more than the search (pykdtree's OpenMP: 15 ms against 0.4 ms here).
        dist, idx = self.index_.query(points, k=k, workers=1)
        found = (dist.reshape(len(points), k), idx.reshape(len(points), k).astype(np.int64))
        for a in found:
            a.setflags(write=False)
        _SEARCHES[key] = found
        while len(_SEARCHES) > _SEARCHES_KEPT:
            _SEARCHES.popitem(last=False)
        return found

    def with_targets(self, y: np.ndarray) -> EnvelopeRegressor:
        """This fitted regressor with other targets at the same training points: ``fit(X, y)``
        with the X it was fitted to, sharing its embedded points and neighbour index."""
        y = np.asarray(y, dtype=float).reshape(-1)
        if y.shape != self.targets_.shape or not np.all(np.isfinite(y)):
            raise ValueError(f"y must be {self.targets_.shape[0]} finite targets, got shape {y.shape}")
        out = copy.copy(self)
        out.targets_ = y
        return out

    def neighbours(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, k) distances and indices of the training points nearest each (n, d) query point,
        as ``predict`` finds them (k = min(n_neighbors, training points))."""
        points = np.ascontiguousarray(self._embed(np.asarray(X, dtype=float).reshape(-1, self.n_features_in_)))
        return self._neighbours(points, int(min(self.n_neighbors, len(self.targets_))))

    def envelope(self, dist: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """(n,) the envelope over given neighbours: ``neighbours``' (n, k) distances and indices."""
        return np.max(self.targets_[idx] - self.penalty * dist, axis=1)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """(n,) the envelope at the (n, d) query points."""
        return self.envelope(*self.neighbours(X))
