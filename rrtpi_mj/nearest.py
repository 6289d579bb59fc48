"""GrowingKDTree: exact nearest neighbours over a point set that grows one batch at a time.

pykdtree's k-d trees are static, so the index is a logarithmic method (Bentley and Saxe):
the newest points sit in a buffer, and older points in a few
static k-d trees ("levels") whose sizes fall geometrically from the oldest to the newest.
When the buffer fills it becomes a level, and a level is merged into the one before it while
that one is less than ``growth`` times its size. So there are at most about
``log_growth(n / buffer_size) + 1`` levels, each point is rebuilt about
``growth / 2 * log_growth(n / buffer_size)`` times in all, and a query costs a few k-d tree
descents plus the buffer: nearly flat as n grows. A small query scans the buffer by brute
force; a large one (more than 8192 query-point pairs, as ConstructRRST's rounds ask) searches
it through a k-d tree built for it and kept until the buffer changes, so a large buffer is
cheap, and a large buffer means fewer levels and fewer rebuilds. The defaults (growth 4, a
buffer of 4096) are the fastest measured (docs/performance.md, "The nearest-node index").

Wrapped coordinates (angles) are handled exactly by also querying each point shifted by
plus and minus the period on every wrapped axis.
"""

from __future__ import annotations

import itertools

import numpy as np
from pykdtree.kdtree import KDTree

from rrtpi_mj.errors import ConfigurationError

__all__ = ["GrowingKDTree", "nearest"]

#: a query of more than this many (query, buffer point) pairs searches the buffer through a
#: k-d tree built for it (kept until the buffer changes) instead of by brute force
_BUFFER_TREE_PAIRS = 8192


class GrowingKDTree:
    """Exact Euclidean nearest-neighbour index supporting insertion.

    Args:
        dim: the dimension d of the points.
        period: (d,) period of each wrapped coordinate, ``inf`` (or None for all) where the
            coordinate does not wrap. Points must lie within one period on wrapped axes.
        buffer_size: points kept in the brute-force buffer before it becomes a k-d tree.
        growth: the size ratio between consecutive levels.
        leafsize: pykdtree's leaf size.
    """

    def __init__(
        self,
        dim: int,
        *,
        period: np.ndarray | None = None,
        buffer_size: int = 4096,
        growth: int = 4,
        leafsize: int = 16,
    ) -> None:
        if dim < 1:
            raise ConfigurationError(f"dim must be >= 1, got {dim}")
        if buffer_size < 1 or growth < 2:
            raise ConfigurationError("buffer_size must be >= 1 and growth >= 2")
        self.dim = int(dim)
        self.buffer_size = int(buffer_size)
        self.growth = int(growth)
        self.leafsize = int(leafsize)
        period = np.full(dim, np.inf) if period is None else np.asarray(period, dtype=float)
        if period.shape != (dim,) or np.any(period <= 0):
            raise ConfigurationError(f"period must be (dim,) positive values or inf, got {period}")
        self.period = period
        wrapped = np.flatnonzero(np.isfinite(period))
        shifts = []
        for combo in itertools.product((0.0, 1.0, -1.0), repeat=len(wrapped)):
            shift = np.zeros(dim)
            shift[wrapped] = np.asarray(combo) * period[wrapped]
            shifts.append(shift)
        self._shifts = np.array(shifts)  # (S, d), the zero shift first
        self._points = np.empty((max(1024, buffer_size), dim))
        self._n = 0
        self._levels: list[tuple[int, int, KDTree]] = []  # (start, end, tree), oldest first
        self._buffer_tree: tuple[int, KDTree] | None = None  # (end, tree) over the buffer, if built

    def __len__(self) -> int:
        return self._n

    @property
    def n_levels(self) -> int:
        """The number of static k-d trees currently held."""
        return len(self._levels)

    @property
    def points(self) -> np.ndarray:
        """(n, d) every point, in insertion order (a view: do not modify)."""
        return self._points[: self._n]

    def add(self, points: np.ndarray) -> None:
        """Insert (m, d) points; their ids continue the insertion order."""
        points = np.asarray(points, dtype=float).reshape(-1, self.dim)
        while self._n + len(points) > len(self._points):
            grown = np.empty((2 * len(self._points), self.dim))
            grown[: self._n] = self._points[: self._n]
            self._points = grown
        self._points[self._n : self._n + len(points)] = points
        self._n += len(points)
        while self._n - self._indexed_end >= self.buffer_size:
            self._flush(self._indexed_end + self.buffer_size)

    @property
    def _indexed_end(self) -> int:
        return self._levels[-1][1] if self._levels else 0

    def _flush(self, end: int) -> None:
        """Turn points [indexed_end, end) into a level, merging smaller levels into it."""
        start = self._indexed_end
        while self._levels:
            prev_start, prev_end, _ = self._levels[-1]
            if prev_end - prev_start >= self.growth * (end - start):
                break
            self._levels.pop()
            start = prev_start
        data = np.ascontiguousarray(self._points[start:end])
        self._levels.append((start, end, KDTree(data, leafsize=self.leafsize)))

    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nearest inserted point to each query point.

        Args:
            points: (q, d) query points.

        Returns:
            dist: (q,) Euclidean (wrapped) distances; idx: (q,) int64 insertion ids.
            Between levels a tie goes to the older point; within one k-d tree, to any of
            the tied points.

        Raises:
            ConfigurationError: if the index is empty.
        """
        if self._n == 0:
            raise ConfigurationError("query on an empty GrowingKDTree: add points first")
        queries = np.asarray(points, dtype=float).reshape(-1, self.dim)
        n_q = len(queries)
        best_d = np.full(n_q, np.inf)
        best_i = np.zeros(n_q, dtype=np.int64)
        n_s = len(self._shifts)
        if n_s == 1:  # nothing wraps: query the points themselves (the common, fast case)
            shifted = np.ascontiguousarray(queries)
            for start, _end, tree in self._levels:
                d, i = tree.query(shifted, k=1)
                better = d < best_d
                best_d = np.where(better, d, best_d)
                best_i = np.where(better, i.astype(np.int64) + start, best_i)
        else:
            shifted = np.ascontiguousarray((queries[None, :, :] + self._shifts[:, None, :]).reshape(-1, self.dim))
            columns = np.arange(n_q)
            for start, _end, tree in self._levels:
                dist, idx = tree.query(shifted, k=1)
                dist = dist.reshape(n_s, n_q)
                which = dist.argmin(axis=0)
                d = dist[which, columns]
                i = idx.reshape(n_s, n_q)[which, columns].astype(np.int64) + start
                better = d < best_d
                best_d = np.where(better, d, best_d)
                best_i = np.where(better, i, best_i)
        lo = self._indexed_end
        if lo < self._n:
            if n_q * (self._n - lo) > _BUFFER_TREE_PAIRS and self._n - lo >= 32:
                d, j = self._query_buffer_tree(lo, shifted, n_q)
            else:
                d, j = self._query_buffer(lo, queries)
            better = d < best_d
            best_d = np.where(better, d, best_d)
            best_i = np.where(better, j + lo, best_i)
        return best_d, best_i

    def _query_buffer(self, lo: int, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Brute force over the buffer: (q,) distances and buffer offsets."""
        buf = self._points[lo : self._n]
        diff = buf[None, :, :] - queries[:, None, :]
        if len(self._shifts) > 1:
            wrap = np.isfinite(self.period)
            p = np.where(wrap, self.period, 1.0)
            diff = np.where(wrap, diff - p * np.floor(diff / p + 0.5), diff)
        sq = np.einsum("qnd,qnd->qn", diff, diff)
        j = sq.argmin(axis=1)
        return np.sqrt(sq[np.arange(len(queries)), j]), j

    def _query_buffer_tree(self, lo: int, shifted: np.ndarray, n_q: int) -> tuple[np.ndarray, np.ndarray]:
        """The buffer through a k-d tree of its own (built once per buffer content)."""
        if self._buffer_tree is None or self._buffer_tree[0] != self._n or self._indexed_end != lo:
            data = np.ascontiguousarray(self._points[lo : self._n])
            self._buffer_tree = (self._n, KDTree(data, leafsize=self.leafsize))
        tree = self._buffer_tree[1]
        dist, idx = tree.query(shifted, k=1)
        n_s = len(self._shifts)
        if n_s == 1:
            return dist, idx.astype(np.int64)
        dist, idx = dist.reshape(n_s, n_q), idx.reshape(n_s, n_q)
        which = dist.argmin(axis=0)
        columns = np.arange(n_q)
        return dist[which, columns], idx[which, columns].astype(np.int64)

    def query_radius(self, point: np.ndarray, radius: float, *, k: int = 16) -> np.ndarray:
        """The insertion ids of every point within ``radius`` (wrapped distance, inclusive) of one point.

        Args:
            point: (d,) the query point.
            radius: the radius, >= 0.
            k: neighbours asked of each k-d tree level at first (doubled while a level is full).

        Returns:
            (m,) int64 ids, sorted, without repeats.
        """
        if self._n == 0:
            return np.empty(0, dtype=np.int64)
        query = np.asarray(point, dtype=float).reshape(self.dim)
        radius = float(radius)
        shifted = np.ascontiguousarray(query[None, :] + self._shifts)
        found: list[np.ndarray] = []
        for start, end, tree in self._levels:
            kk = min(k, end - start)
            while True:
                # distance_upper_bound is exclusive: nudge it so points exactly at the radius count.
                d, i = tree.query(shifted, k=kk, distance_upper_bound=np.nextafter(radius, np.inf))
                d, i = d.reshape(len(shifted), kk), i.reshape(len(shifted), kk)
                if kk == end - start or not np.isfinite(d[:, -1]).any():
                    break
                kk = min(2 * kk, end - start)
            found.append(i[np.isfinite(d) & (d <= radius)].astype(np.int64) + start)
        lo = self._indexed_end
        if lo < self._n:
            diff = self._points[lo : self._n] - query
            if len(self._shifts) > 1:
                wrap = np.isfinite(self.period)
                p = np.where(wrap, self.period, 1.0)
                diff = np.where(wrap, diff - p * np.floor(diff / p + 0.5), diff)
            found.append(np.flatnonzero(np.einsum("nd,nd->n", diff, diff) <= radius * radius) + lo)
        return np.unique(np.concatenate(found)) if found else np.empty(0, dtype=np.int64)


def nearest(
    points: np.ndarray, queries: np.ndarray, period: np.ndarray | None = None, *, k: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """The k nearest of a fixed set of points to each query (exact, wrapped), nearest first.

    Args:
        points: (n, d) points, within one period on wrapped axes.
        queries: (q, d) query points, within one period on wrapped axes.
        period: (d,) period of each wrapped coordinate, inf where it does not wrap (None: none).
        k: neighbours per query, >= 1.

    Returns:
        dist: (q, k) distances; idx: (q, k) int64 point ids. On a wrapped axis each point is
        also found at its images one period away, so a point may come back more than once
        (then with a larger distance); missing neighbours (fewer than k points) are inf, -1.
    """
    points = np.asarray(points, dtype=float)
    queries = np.ascontiguousarray(queries, dtype=float)
    n = len(points)
    if n == 0:
        return np.full((len(queries), k), np.inf), np.full((len(queries), k), -1, dtype=np.int64)
    if period is not None and np.isfinite(period).any():
        period = np.asarray(period, dtype=float)
        wrapped = np.flatnonzero(np.isfinite(period))
        copies = []
        for combo in itertools.product((0.0, 1.0, -1.0), repeat=len(wrapped)):
            shift = np.zeros(points.shape[1])
            shift[wrapped] = np.asarray(combo) * period[wrapped]
            copies.append(points + shift)
        points = np.concatenate(copies)
    tree = KDTree(np.ascontiguousarray(points), leafsize=16)
    dist, idx = tree.query(queries, k=k)
    dist = np.asarray(dist, dtype=float).reshape(len(queries), k)
    idx = np.asarray(idx, dtype=np.int64).reshape(len(queries), k)
    found = idx < len(points)  # pykdtree marks a missing neighbour with the id len(points)
    return np.where(found, dist, np.inf), np.where(found, idx % n, -1)
