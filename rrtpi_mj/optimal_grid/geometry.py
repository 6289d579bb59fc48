"""Planar primitives of the optimum's search: cross and dot products, point-segment and
segment-segment distances, and the polygon predicates (simple, point inside, proper crossings)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to the closed segments a-b (broadcast over leading axes)."""
    d = b - a
    dd = dot(d, d)
    t = np.clip(dot(p - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.linalg.norm(p - a - t[..., None] * d, axis=-1)


def segment_segment_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Distance between closed segments a-b and c-d; 0 where they meet (or are collinear)."""
    ab, cd = b - a, d - c
    o1, o2 = cross(ab, c - a), cross(ab, d - a)
    o3, o4 = cross(cd, a - c), cross(cd, b - c)
    meet = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    dist = np.minimum(
        np.minimum(point_segment_distance(a, c, d), point_segment_distance(b, c, d)),
        np.minimum(point_segment_distance(c, a, b), point_segment_distance(d, a, b)),
    )
    return np.where(meet, 0.0, dist)


def signed_area(poly: np.ndarray) -> float:
    return 0.5 * float(np.sum(cross(poly, np.roll(poly, -1, axis=0))))


def is_simple(poly: np.ndarray) -> bool:
    """Whether no two non-adjacent edges of the closed polygon meet."""
    k = len(poly)
    if k < 3:
        return False
    a, b = poly, np.roll(poly, -1, axis=0)
    i, j = np.triu_indices(k, k=2)
    keep = ~((i == 0) & (j == k - 1))
    i, j = i[keep], j[keep]
    if not len(i):
        return True
    return not bool(np.any(segments_meet(a[i], b[i], a[j], b[j])))


def segments_meet(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Whether closed segments a-b and c-d share a point (exact orientation tests)."""
    ab, cd = b - a, d - c
    o1, o2 = cross(ab, c - a), cross(ab, d - a)
    o3, o4 = cross(cd, a - c), cross(cd, b - c)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)

    def on(p: np.ndarray, q: np.ndarray, r: np.ndarray, o: np.ndarray) -> np.ndarray:
        # r on segment p-q, given that it is collinear with it (o == 0)
        lo, hi = np.minimum(p, q), np.maximum(p, q)
        return (o == 0) & np.all((r >= lo) & (r <= hi), axis=-1)

    return proper | on(a, b, c, o1) | on(a, b, d, o2) | on(c, d, a, o3) | on(c, d, b, o4)


def points_in_polygons(points: np.ndarray, edges: np.ndarray, owner: np.ndarray, count: int, eps: float) -> np.ndarray:
    """(N,) whether each point lies strictly inside (by more than eps) any of the polygons whose
    edges (E, 2, 2) belong to polygon ``owner`` (E,) of ``count``."""
    if not len(edges) or not len(points):
        return np.zeros(len(points), dtype=bool)
    p = points[:, None, :]
    a, b = edges[None, :, 0], edges[None, :, 1]
    straddle = (a[..., 1] > p[..., 1]) != (b[..., 1] > p[..., 1])
    dy = b[..., 1] - a[..., 1]
    x_cross = a[..., 0] + (p[..., 1] - a[..., 1]) * (b[..., 0] - a[..., 0]) / np.where(dy != 0, dy, 1.0)
    hits = (straddle & (x_cross > p[..., 0])).astype(np.int64)
    per_polygon = np.zeros((len(points), count), dtype=np.int64)
    np.add.at(per_polygon.T, owner, hits.T)
    inside = np.any(per_polygon % 2 == 1, axis=1)
    near = np.min(point_segment_distance(p, a, b), axis=1) <= eps
    return inside & ~near


def proper_crossings(p: np.ndarray, q: np.ndarray, edges: np.ndarray, eps: float) -> np.ndarray:
    """(N, E) whether each segment p-q crosses each edge properly (at an interior point of both,
    by more than the tolerance)."""
    a, b = p[:, None, :], q[:, None, :]
    c, d = edges[None, :, 0], edges[None, :, 1]
    ab, cd = b - a, d - c
    scale = eps * (np.linalg.norm(ab, axis=-1) + np.linalg.norm(cd, axis=-1) + eps)
    o1, o2 = cross(ab, c - a), cross(ab, d - a)
    o3, o4 = cross(cd, a - c), cross(cd, b - c)
    return (((o1 > scale) & (o2 < -scale)) | ((o1 < -scale) & (o2 > scale))) & (
        ((o3 > scale) & (o4 < -scale)) | ((o3 < -scale) & (o4 > scale))
    )


def blocked(p: np.ndarray, q: np.ndarray, edges: np.ndarray, owner: np.ndarray, count: int, eps: float) -> np.ndarray:
    """(N,) whether each segment p-q certainly passes through a polygon's interior: it crosses an
    edge properly, or its midpoint lies strictly inside. (Other contacts count as free.)"""
    out = np.zeros(len(p), dtype=bool)
    if not len(edges) or not len(p):
        return out
    chunk = max(1, 2_000_000 // len(edges))
    for s in range(0, len(p), chunk):
        proper = proper_crossings(p[s : s + chunk], q[s : s + chunk], edges, eps).any(axis=1)
        mid = 0.5 * (p[s : s + chunk] + q[s : s + chunk])
        out[s : s + chunk] = proper | points_in_polygons(mid, edges, owner, count, eps)
    return out


@dataclass
class Polygon:
    """A simple counter-clockwise polygon (K, 2) in unwrapped planning coordinates."""

    vertices: np.ndarray
    #: (K,) whether a path may use the vertex (False where it stands in for the lattice's edge)
    usable: np.ndarray
