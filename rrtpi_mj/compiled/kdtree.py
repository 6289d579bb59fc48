"""A growing k-d forest on flat arrays (numba): exact, torus-aware nearest neighbours, no 3^w copies.

The forest is the logarithmic method of ``rrtpi_mj.nearest.GrowingKDTree``: the newest points
in a buffer searched by brute force, older points in a few static k-d trees ("levels") whose
sizes fall geometrically from the oldest to the newest; a full buffer becomes a level, merged
with the newer levels smaller than ``growth`` times it. Every array lives in one tuple
(``Forest``) so that the Python class and the compiled growth loop (``rrtpi_mj.compiled.growth``)
share it; nothing here allocates while points are added (``reserve`` first).

Wrapped axes (angles of period P) are searched on the circle itself: the distance between two
coordinates is ``min(|a - b| mod P, P - |a - b| mod P)`` and a k-d cell [lo, hi] is at the
circular distance of its nearer end, so no point or query is ever copied.

Decisions are exact and the same in a batch and alone: every (query, point) distance is one
call of ``dist2`` (the same instructions whatever the query's batch or the point's level), a
cell is pruned only when its lower bound exceeds the best squared distance by a relative 1e-9
(so rounding in a bound never drops a tie), and ties go to the smallest id. So ``query`` equals
brute force over ``dist2``: the nearest node of a tree never depends on how the index was built
or how the queries were batched.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from rrtpi_mj.compiled import inline, inlined_twin, jit

__all__ = [
    "Forest",
    "add",
    "add_one",
    "dist2",
    "empty_forest",
    "grow_capacity",
    "knn",
    "nearest_one",
    "query_sq",
    "radius",
]

#: a cell is pruned only when its lower bound exceeds the best squared distance by this factor
PRUNE = 1.0 + 1e-9
#: the most levels a forest holds (sizes fall by >= 2x, so 64 levels would hold 2^64 points)
MAX_LEVELS = 64
#: the deepest k-d tree (median splits halve each node: depth <= log2(n) + 1)
MAX_DEPTH = 70

# meta fields
N, N_LEVELS, LEAFSIZE, BUFFER, GROWTH, MIN_LEAF = range(6)


class Forest(NamedTuple):
    """The arrays of a growing k-d forest (``cap`` points, ``ncap`` k-d nodes).

    Attributes:
        points: (cap, d) points in insertion order (id = row).
        perm: (cap,) point ids in leaf order, per level.
        leaf_points: (cap, d) ``points[perm]``, per level (for locality).
        lo, hi: (ncap, d) each k-d node's bounding box.
        child: (ncap, 2) a node's two children, -1 for a leaf.
        span: (ncap, 2) a node's [a, b) positions in ``perm``.
        axis: (ncap,) the axis a node splits; split: (ncap,) the coordinate it splits at (the
            left child's points lie at or below it, the right child's at or above).
        levels: (MAX_LEVELS, 3) each level's [start, end) ids and root node, oldest first.
        meta: (6,) n, the number of levels, leafsize, buffer size, growth, the smallest leaf.
        period: (d,) each axis's period (1 where it does not wrap).
        wrapped: (d,) whether each axis wraps.
    """

    points: np.ndarray
    perm: np.ndarray
    leaf_points: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    child: np.ndarray
    span: np.ndarray
    axis: np.ndarray
    split: np.ndarray
    levels: np.ndarray
    meta: np.ndarray
    period: np.ndarray
    wrapped: np.ndarray


def node_capacity(cap: int, min_leaf: int) -> int:
    """k-d nodes needed for ``cap`` points whose levels' leaves hold >= ``min_leaf`` points each:
    a level of m points has at most 2 m / min_leaf - 1 nodes, stored from 2 start // min_leaf."""
    return (2 * cap) // min_leaf + 2


def empty_forest(dim: int, period: np.ndarray, cap: int, *, leafsize: int, buffer_size: int, growth: int) -> Forest:
    """A forest with room for ``cap`` points.

    Args:
        dim: the points' dimension.
        period: (d,) each axis's period, inf where it does not wrap.
        cap: points to allocate for.
        leafsize: the most points in a k-d leaf (>= 1).
        buffer_size: points searched by brute force before they become a level (>= 1).
        growth: the size ratio between consecutive levels (>= 2).
    """
    wrapped = np.isfinite(period)
    min_leaf = max(1, min(buffer_size, (leafsize + 1) // 2))
    ncap = node_capacity(cap, min_leaf)
    meta = np.array([0, 0, leafsize, buffer_size, growth, min_leaf], dtype=np.int64)
    return Forest(
        points=np.empty((cap, dim)),
        perm=np.empty(cap, dtype=np.int64),
        leaf_points=np.empty((cap, dim)),
        lo=np.empty((ncap, dim)),
        hi=np.empty((ncap, dim)),
        child=np.empty((ncap, 2), dtype=np.int64),
        span=np.empty((ncap, 2), dtype=np.int64),
        axis=np.empty(ncap, dtype=np.int64),
        split=np.empty(ncap),
        levels=np.zeros((MAX_LEVELS, 3), dtype=np.int64),
        meta=meta,
        period=np.where(wrapped, period, 1.0).astype(float),
        wrapped=wrapped,
    )


def grow_capacity(forest: Forest, cap: int) -> Forest:
    """The same forest in arrays with room for ``cap`` points (a copy; ``cap`` >= its size)."""
    n = int(forest.meta[N])
    bigger = empty_forest(
        forest.points.shape[1],
        np.where(forest.wrapped, forest.period, np.inf),
        cap,
        leafsize=int(forest.meta[LEAFSIZE]),
        buffer_size=int(forest.meta[BUFFER]),
        growth=int(forest.meta[GROWTH]),
    )
    for name in ("points", "perm", "leaf_points"):
        getattr(bigger, name)[:n] = getattr(forest, name)[:n]
    used = len(forest.lo)
    for name in ("lo", "hi", "child", "span", "axis", "split"):
        getattr(bigger, name)[:used] = getattr(forest, name)
    bigger.levels[:] = forest.levels
    bigger.meta[:] = forest.meta
    return bigger


# -- distances -----------------------------------------------------------------------------------


@inline
def dist2(a, b, period, wrapped):  # pragma: no cover - compiled
    """The squared (wrapped) Euclidean distance between two points, summed axis by axis."""
    s = 0.0
    for k in range(a.shape[0]):
        diff = a[k] - b[k]
        if wrapped[k]:
            per = period[k]
            diff = abs(diff)
            if diff >= per:
                diff = diff - per * math.floor(diff / per)
            if per - diff < diff:
                diff = per - diff
        s += diff * diff
    return s


@inline
def dist2_row(q, points, j, period, wrapped):  # pragma: no cover - compiled
    """``dist2(q, points[j])``, reading the row in place."""
    s = 0.0
    for k in range(q.shape[0]):
        diff = q[k] - points[j, k]
        if wrapped[k]:
            per = period[k]
            diff = abs(diff)
            if diff >= per:
                diff = diff - per * math.floor(diff / per)
            if per - diff < diff:
                diff = per - diff
        s += diff * diff
    return s


@inline
def _box_bound(q, lo, hi, node, period, wrapped):  # pragma: no cover - compiled
    """A lower bound on dist2 from q to any point of node's box [lo, hi] (the circle on wrapped axes)."""
    s = 0.0
    for k in range(q.shape[0]):
        g = 0.0
        a, b = lo[node, k], hi[node, k]
        if wrapped[k]:
            per = period[k]
            t = q[k] - a
            t = t - per * math.floor(t / per)
            w = b - a
            if t > w:
                g = min(t - w, per - t)
        elif q[k] < a:
            g = a - q[k]
        elif q[k] > b:
            g = q[k] - b
        s += g * g
    return s


# -- building ------------------------------------------------------------------------------------


@jit
def _select(ids, data, dim, a, b, m):  # pragma: no cover - compiled
    """Reorder the rows a..b-1 of ``data`` (and ``ids`` with them) so that row m holds the row of
    rank m - a along ``dim``, with no larger coordinate before it and no smaller one after it
    (Wirth's selection, on the rows themselves: sequential memory, no indirection)."""
    d = data.shape[1]
    lo, hi = a, b - 1
    while lo < hi:
        pivot = data[m, dim]
        i, j = lo, hi
        while i <= j:
            while data[i, dim] < pivot:
                i += 1
            while pivot < data[j, dim]:
                j -= 1
            if i <= j:
                ids[i], ids[j] = ids[j], ids[i]
                for k in range(d):
                    data[i, k], data[j, k] = data[j, k], data[i, k]
                i += 1
                j -= 1
        if j < m:
            lo = i
        if m < i:
            hi = j


@jit
def _build(f, start, end, root):  # pragma: no cover - compiled
    """Build the k-d tree of points [start, end) with its nodes from ``root`` on."""
    points, perm, leaf_points, lo, hi, child, span, axis, split = f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8]
    leafsize = f[10][LEAFSIZE]
    d = points.shape[1]
    for i in range(start, end):
        perm[i] = i
        for k in range(d):
            leaf_points[i, k] = points[i, k]
    stack = np.empty(2 * MAX_DEPTH + 2, dtype=np.int64)
    stack[0] = root
    top = 1
    span[root, 0], span[root, 1] = start, end
    free = root + 1
    while top > 0:
        top -= 1
        node = stack[top]
        a, b = span[node, 0], span[node, 1]
        for k in range(d):
            lo[node, k] = np.inf
            hi[node, k] = -np.inf
        for pos in range(a, b):
            for k in range(d):
                x = leaf_points[pos, k]
                if x < lo[node, k]:
                    lo[node, k] = x
                if x > hi[node, k]:
                    hi[node, k] = x
        if b - a <= leafsize:
            child[node, 0], child[node, 1] = -1, -1
            continue
        dim, widest = 0, -1.0
        for k in range(d):
            if hi[node, k] - lo[node, k] > widest:
                dim, widest = k, hi[node, k] - lo[node, k]
        m = (a + b) // 2
        _select(perm, leaf_points, dim, a, b, m)
        axis[node], split[node] = dim, leaf_points[m, dim]
        left, right = free, free + 1
        free += 2
        span[left, 0], span[left, 1] = a, m
        span[right, 0], span[right, 1] = m, b
        child[node, 0], child[node, 1] = left, right
        stack[top] = right
        stack[top + 1] = left
        top += 2


@jit
def _flush(f, end):  # pragma: no cover - compiled
    """Points [indexed end, end) become a level, merged with the newer levels smaller than
    ``growth`` times it."""
    levels, meta = f[9], f[10]
    nl = meta[N_LEVELS]
    start = levels[nl - 1, 1] if nl > 0 else 0
    while nl > 0:
        if levels[nl - 1, 1] - levels[nl - 1, 0] >= meta[GROWTH] * (end - start):
            break
        nl -= 1
        start = levels[nl, 0]
    root = (2 * start) // meta[MIN_LEAF]
    _build(f, start, end, root)
    levels[nl, 0], levels[nl, 1], levels[nl, 2] = start, end, root
    meta[N_LEVELS] = nl + 1


@jit
def add_one(f, p):  # pragma: no cover - compiled
    """Append one (d,) point (room for it must be reserved), turning a full buffer into a level."""
    points, levels, meta = f[0], f[9], f[10]
    n = meta[N]
    for k in range(points.shape[1]):
        points[n, k] = p[k]
    n += 1
    meta[N] = n
    while True:
        nl = meta[N_LEVELS]
        indexed = levels[nl - 1, 1] if nl > 0 else 0
        if n - indexed < meta[BUFFER]:
            break
        _flush(f, indexed + meta[BUFFER])


@jit
def add(f, new):  # pragma: no cover - compiled
    """Append (m, d) points (room for them must be reserved)."""
    for i in range(new.shape[0]):
        add_one(f, new[i])


# -- searching -----------------------------------------------------------------------------------


@jit
def nearest_one(f, q, best_sq, best_id, stack, bounds):  # pragma: no cover - compiled
    """The nearest point to q, starting from a known (best_sq, best_id) (inf, -1 for none):
    (squared distance, id), ties to the smallest id. ``stack``, ``bounds``: scratch space of
    2 * MAX_DEPTH + 2 entries."""
    points, perm, leaf_points, lo, hi, child, span, axis, split, levels, meta, period, wrapped = f
    n, nl = meta[N], meta[N_LEVELS]
    indexed = levels[nl - 1, 1] if nl > 0 else 0
    for j in range(indexed, n):  # the buffer, by brute force
        sq = dist2_row(q, points, j, period, wrapped)
        if sq < best_sq or (sq == best_sq and j < best_id):
            best_sq, best_id = sq, j
    for level in range(nl):  # the oldest (largest) level first: its nearest point bounds the rest
        stack[0] = levels[level, 2]
        bounds[0] = 0.0
        top = 1
        while top > 0:
            top -= 1
            bound = bounds[top]
            if bound > best_sq * PRUNE:
                continue
            node = stack[top]
            left = child[node, 0]
            while left >= 0:  # down the near side; the far side waits with its own bound
                if q[axis[node]] < split[node]:
                    near, far = left, child[node, 1]
                else:
                    near, far = child[node, 1], left
                stack[top], bounds[top] = far, _box_bound(q, lo, hi, far, period, wrapped)
                top += 1
                node = near
                left = child[node, 0]
            for pos in range(span[node, 0], span[node, 1]):
                sq = dist2_row(q, leaf_points, pos, period, wrapped)
                if sq <= best_sq:
                    j = perm[pos]
                    if sq < best_sq or j < best_id:
                        best_sq, best_id = sq, j
    return best_sq, best_id


#: ``nearest_one`` and ``add_one`` inlined, for the growth loop that calls them for every node
#: (``rrtpi_mj.compiled.growth.grow_straight``): the calls themselves cost about a fifth of a
#: node of a 1e3-node tree, measured; inlined into every caller they would add about a third
#: to the first-run compile
nearest_one_inline = inlined_twin(nearest_one, "nearest_one_inline")
add_one_inline = inlined_twin(add_one, "add_one_inline")


@jit
def query_sq(f, queries, out_sq, out_id):  # pragma: no cover - compiled
    """The nearest point to each of (q, d) queries: squared distances (what decisions compare;
    their square roots are the distances) and ids into (q,) arrays."""
    stack = np.empty(2 * MAX_DEPTH + 2, dtype=np.int64)
    bounds = np.empty(2 * MAX_DEPTH + 2)
    for i in range(queries.shape[0]):
        out_sq[i], out_id[i] = nearest_one(f, queries[i], np.inf, -1, stack, bounds)


@jit
def _insert_sorted(keys, ids, count, k, sq, j):  # pragma: no cover - compiled
    """Insert (sq, j) into the ascending (key, id) list of ``count`` <= k entries; the new count."""
    if count == k:
        if sq > keys[k - 1] or (sq == keys[k - 1] and j > ids[k - 1]):
            return count
        count -= 1
    pos = count
    while pos > 0 and (keys[pos - 1] > sq or (keys[pos - 1] == sq and ids[pos - 1] > j)):
        keys[pos] = keys[pos - 1]
        ids[pos] = ids[pos - 1]
        pos -= 1
    keys[pos] = sq
    ids[pos] = j
    return count + 1


@jit
def knn(f, queries, k, beyond, out_dist, out_id):  # pragma: no cover - compiled
    """The k nearest points farther than ``beyond`` from each query, nearest first (ties to the
    smaller id): (q, k) distances and ids, inf and -1 where fewer points qualify."""
    points, perm, leaf_points, lo, hi, child, span, axis, split, levels, meta, period, wrapped = f
    n, nl = meta[N], meta[N_LEVELS]
    indexed = levels[nl - 1, 1] if nl > 0 else 0
    stack = np.empty(2 * MAX_DEPTH + 2, dtype=np.int64)
    bounds = np.empty(2 * MAX_DEPTH + 2)
    keys = np.empty(k)
    ids = np.empty(k, dtype=np.int64)
    for i in range(queries.shape[0]):
        q = queries[i]
        count = 0
        for j in range(indexed, n):
            sq = dist2_row(q, points, j, period, wrapped)
            if math.sqrt(sq) > beyond:
                count = _insert_sorted(keys, ids, count, k, sq, j)
        for level in range(nl - 1, -1, -1):
            stack[0] = levels[level, 2]
            bounds[0] = 0.0
            top = 1
            while top > 0:
                top -= 1
                if count == k and bounds[top] > keys[k - 1] * PRUNE:
                    continue
                node = stack[top]
                left = child[node, 0]
                if left < 0:
                    for pos in range(span[node, 0], span[node, 1]):
                        sq = dist2_row(q, leaf_points, pos, period, wrapped)
                        if math.sqrt(sq) > beyond:
                            count = _insert_sorted(keys, ids, count, k, sq, perm[pos])
                    continue
                right = child[node, 1]
                bl = _box_bound(q, lo, hi, left, period, wrapped)
                br = _box_bound(q, lo, hi, right, period, wrapped)
                if bl <= br:
                    stack[top], bounds[top], stack[top + 1], bounds[top + 1] = right, br, left, bl
                else:
                    stack[top], bounds[top], stack[top + 1], bounds[top + 1] = left, bl, right, br
                top += 2
        for c in range(k):
            if c < count:
                out_dist[i, c] = math.sqrt(keys[c])
                out_id[i, c] = ids[c]
            else:
                out_dist[i, c] = np.inf
                out_id[i, c] = -1


@jit
def radius(f, q, r, limit, out):  # pragma: no cover - compiled
    """The ids of the points within distance ``r`` (inclusive) of q and below id ``limit``, into
    ``out`` (room for every point), in no particular order; how many there are."""
    points, perm, leaf_points, lo, hi, child, span, axis, split, levels, meta, period, wrapped = f
    n, nl = meta[N], meta[N_LEVELS]
    indexed = levels[nl - 1, 1] if nl > 0 else 0
    count = 0
    for j in range(indexed, min(n, limit)):  # the buffer
        if math.sqrt(dist2_row(q, points, j, period, wrapped)) <= r:
            out[count] = j
            count += 1
    r_sq = r * r * PRUNE
    stack = np.empty(2 * MAX_DEPTH + 2, dtype=np.int64)
    bounds = np.empty(2 * MAX_DEPTH + 2)
    for level in range(nl):
        if levels[level, 0] >= limit:
            break
        stack[0] = levels[level, 2]
        bounds[0] = 0.0
        top = 1
        while top > 0:
            top -= 1
            if bounds[top] > r_sq:
                continue
            node = stack[top]
            left = child[node, 0]
            if left >= 0:
                right = child[node, 1]
                stack[top], bounds[top] = left, _box_bound(q, lo, hi, left, period, wrapped)
                stack[top + 1], bounds[top + 1] = right, _box_bound(q, lo, hi, right, period, wrapped)
                top += 2
                continue
            for pos in range(span[node, 0], span[node, 1]):
                j = perm[pos]
                if j < limit and math.sqrt(dist2_row(q, leaf_points, pos, period, wrapped)) <= r:
                    out[count] = j
                    count += 1
    return count
