"""The reference optimum of a 2-D robot whose goal and hazards live in a workspace (the reacher arm).

``grid_optimal_path(robot)`` brackets the length of the shortest path in the planning space
(Euclidean, wrapped coordinates the short way: ``robot.space.path_length``) from the robot's
start to a state whose workspace point ``robot.workspace(q)`` (the fingertip) touches the goal,
through states in which no part of the robot touches a hazard. The parts (``links``, the
default): every geom of the arm, read from the robot's MuJoCo model (``robot.model``: the
capsules "arm" and "hand" and the sphere "finger" of dm_control's reacher); a state is a hazard
when some geom's planar axis segment (a sphere's: its centre) comes closer than the geom's radius
to an obstacle (obstacles are vertical extrusions of planar regions, so in the plane this test is
exact). With ``links=False``, the fingertip point alone, as before. Regions are open sets, as
everywhere in the project: a path may touch a hazard's boundary (a link at exactly its radius
from it), and the goal counts as reached on touching its boundary (the infimum over paths that
enter it). Non-wrapped coordinates keep to their bounds (the reacher's wrist range); wrapped
ones (its shoulder) go round. It returns an ``OptimalPath``: a feasible path, its length (the
upper bound) and a lower bound, so that ``lower_bound <= optimum <= length``.

Certificates. The workspace map f is known in closed form for the project's two robots: the
identity (the point mass) and a planar two-link chain (``robot.base``, ``robot.links``; both
checked against ``robot.workspace``), with its Jacobian J and the bound
``|d^2/dt^2 f(q + t d)| <= M(d) = |l1| d1^2 + |l2| (d1 + d2)^2`` (0 for the identity). Every
region (Box, Disc, Capsule) is convex, so its signed distance sd is convex and 1-Lipschitz.

* A straight joint-space segment maps to a workspace curve within ``M(d) / 8`` of the chord
  between its ends' images (the linear-interpolation error bound). So a segment avoids an open
  convex region when that chord's exact distance to the region exceeds ``M(d) / 8``, and lies
  inside it when both ends lie deeper than ``M(d) / 8`` (sd is convex along the chord). A
  segment is cut into pieces, halved where needed, until every piece passes; else it is refused.
* A lattice cell (a box of half-widths w around c) misses a region when
  ``sd(f(c)) - |J^T grad sd| . w - M(w) / 2 > 0`` (convexity of sd and the Taylor remainder),
  and lies inside it when the largest sd at the corners of the linearised image, plus
  ``M(w) / 2``, is negative.

Links. A geom of the arm is a segment ``p(q, s) = base + R(q1) u(s) + R(q1 + q2) v(s)``, s in
[0, 1], u and v affine in s: the arm capsule's axis has v = 0 and u from its one end to the
other; the hand's has u = the first link and v along the hand; the finger sphere is a point (u,
v constant). Its geometry is read from MuJoCo's own forward kinematics (``mj_kinematics`` at
q = 0: the joints' anchors and axes, the geoms' frames, half-lengths and radii) and checked
against it on probe states (``ConfigurationError`` where the closed form disagrees, a joint is
not a hinge about +z, or a geom is not a capsule or sphere in the plane). For each fixed s,
p(., s) is a two-link map, so the same bound holds with ``M_L(d) = max over s = 0, 1 of
|u(s)| d1^2 + |v(s)| (d1 + d2)^2`` (the terms are convex in s; on the reacher at most the
fingertip's M(d)). A link of radius r touches a region K exactly when
``g(q) = min_s sd_K(p(q, s)) < r`` (sd of K dilated by r is sd_K - r), and the certificates
above carry over to g:

* A segment q(t) = a + t d keeps the link out when the convex hull of the link's ends at a and
  at b (four points) is farther than ``r + M_L(d) / 8`` from K: for each s, p(q(t), s) lies
  within ``M_L(d) / 8`` of the chord point ``(1 - t) p(a, s) + t p(b, s)``, which is bilinear
  in (s, t) and so lies in that hull. The hull's distance is exact: the least over the six
  segments between the four points (the hull's edges are among them), or 0 where the hull
  holds a fixed point of K (a hull that meets K while its edges miss it holds all of K;
  the hull is the union of the four triangles of three of the points). (A cheaper bound
  is tried first: ``(d_a + d_b - D) / 2``, with d_a, d_b the link's distances at the two ends
  and D the larger move of its two ends.)
* A segment stays in the link's hazard when for one s (tried: the nearest points of the link at
  both ends and at the middle of the piece) ``sd_K(p(., s)) < r - M_L(d) / 8`` at both ends:
  sd_K is convex along that point's chord. Pieces are halved up to 4 times to find one.
* A cell misses the link's hazard when ``min over the 8 points p(c, s) + J_s(c) (+-w) (s = 0,
  1) of u . x - h_K(u) - M_L(w) / 2 > r`` for the unit u = grad sd_K at the centre's nearest
  link point and h_K the support function of K: the linearisation is bilinear in (s, offset),
  so over the cell and the link it lies in the hull of those 8 points, and
  ``sd_K(x) >= u . x - h_K(u)``. It lies inside it when the corners' largest sd at the
  centre's nearest s, plus ``M_L(w) / 2``, is below r.

An obstacle's hazard is the union of its links' (``value`` the least of theirs; a cell or piece
keeps out when it keeps out for every link, stays in when it stays in for one). The upper bound
traces the union; the lower bound traces one polygon per (obstacle, link) pair (they overlap,
which the relaxation below allows: a union's inner boundary would cut across the notches where
two links' preimages cross, which lie outside both; where two polygons' boundaries cross, their
union has a reflex corner, at which no shortest path bends, so the relaxed optimum still bends
only at convex vertices of single polygons). A link that the cell test clears on every
cell (e.g. the arm capsule, which cannot reach the presets' obstacle) is dropped.

Upper bound: a path every segment of which is certified. The hazards' sampled preimages,
dilated by a margin and by every cell the cell test cannot clear, are traced into polygons; the
shortest path around them (visibility graph, Dijkstra) to the goal's traced preimage is the
first guess, the lower bound's relaxed route pushed out of the hazards the second. Each is
certified segment by segment and pulled tight: vertices move toward their neighbours' midpoint
or slide along a segment, as far as the certificate allows; midpoints are inserted and straight
runs merged; the end slides along the goal's boundary to the nearest point seen from the last
vertex (the first entry into the goal along the last leg, found by bisection, so the end lies
inside the goal: ``robot.classify`` says GOAL). ``length`` is the shorter tightened path's.

Lower bound: the optimum of a relaxed problem, which is no longer than the true one.

* Each hazard's preimage is traced, at a depth ``1.01 max M / 8`` inside it, into simple
  polygons whose edges are certified inside the hazard; a feasible path starts outside a polygon
  and can never cross its boundary, so it never enters it. Polygons that wind round a wrapped
  coordinate or hold the start are left out, and so are the bounds of non-wrapped coordinates:
  each only relaxes the problem further.
* The goal's preimage is covered by boxes: the lattice cells the cell test does not clear,
  refined 16 x 16 where it cannot decide, less the sub-cells it clears.
* The relaxed optimum is a polyline that bends only at convex polygon vertices, each edge
  tangent to the polygon at its ends; its last leg leaves the last vertex v tangentially and
  crosses no polygon. So the lower bound is the minimum over the start and those vertices of
  (v's visibility-graph distance from the start) + (the distance from v to the nearest covering
  box that is not certainly hidden from v). A box is hidden when the directions to its four
  corners all point into v's polygon (or all out of its opposite side), or when the segments to
  its corners all cross properly one polygon edge, or the chord between the two neighbours of a
  polygon vertex that bulges toward v (either region is a convex shadow that no straight leg
  crosses without passing through the polygon). A visibility edge is dropped only when it
  certainly crosses a polygon's interior (a proper crossing of an edge, or a midpoint strictly
  inside). Each of these tests errs only toward "visible", which can only lower the bound.

Both bounds are therefore rigorous up to floating-point rounding (every test carries a small
tolerance, 1e-10 relative), with links as with the fingertip; nothing is fitted or estimated,
and ``exact`` is False. The gap shrinks roughly as 1/cells: on the reacher presets at the
default 512 cells it is about 0.004 rad (easy) and 0.002 rad (hard) for the fingertip alone,
for about 1.5 s of CPU time and 0.4 GB of memory, and about 0.002 rad for every link, for
about 5 to 6 s (two links bind, the hand and the finger, each costlier to test).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.optimal import OptimalPath
from rrtpi_mj.regions import Box, Capsule, Disc, Region
from rrtpi_mj.validation import positive_int

__all__ = ["DEFAULT_CELLS", "grid_optimal_path"]

#: lattice samples along the state space's longest axis
DEFAULT_CELLS = 512
MIN_CELLS = 16
MAX_CELLS = 4096
#: sub-cells per side where the goal's boundary cells are refined for the lower bound
_REFINE = 16
#: how far (in cells) a simplified polygon edge may stray from the traced points it replaces
_SIMPLIFY_TOLERANCE = 0.0625
#: how many traced points one simplified edge may replace at most
_SIMPLIFY_SPAN = 48
#: halvings of a segment piece before the certificate gives up on it
_MAX_DEPTH = 12
#: halvings of a piece before the inside certificate of a link (not a point) gives up on it
_INSIDE_DEPTH = 4
#: rounds of the upper bound's tightening (insert midpoints, relax, merge)
_ROUNDS = 5
_SWEEPS = 12


# -- geometry helpers --------------------------------------------------------------------------


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to the closed segments a-b (broadcast over leading axes)."""
    d = b - a
    dd = _dot(d, d)
    t = np.clip(_dot(p - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.linalg.norm(p - a - t[..., None] * d, axis=-1)


def _segment_segment_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Distance between closed segments a-b and c-d; 0 where they meet (or are collinear)."""
    ab, cd = b - a, d - c
    o1, o2 = _cross(ab, c - a), _cross(ab, d - a)
    o3, o4 = _cross(cd, a - c), _cross(cd, b - c)
    meet = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    dist = np.minimum(
        np.minimum(_point_segment_distance(a, c, d), _point_segment_distance(b, c, d)),
        np.minimum(_point_segment_distance(c, a, b), _point_segment_distance(d, a, b)),
    )
    return np.where(meet, 0.0, dist)


class _Shape:
    """A convex region's signed distance, a subgradient of it, and chord-region distances."""

    def __init__(self, region: Region) -> None:
        self.box: tuple[np.ndarray, np.ndarray] | None = None
        if isinstance(region, Disc):
            c = np.asarray(region.center, dtype=float)
            self.core, self.radius = (c, c), float(region.radius)
        elif isinstance(region, Capsule):
            self.core = (np.asarray(region.a, dtype=float), np.asarray(region.b, dtype=float))
            self.radius = float(region.radius)
        elif isinstance(region, Box):
            lo, hi = np.asarray(region.lo, dtype=float), np.asarray(region.hi, dtype=float)
            self.box = (lo, hi)
            self.core, self.radius = ((lo + hi) / 2, (lo + hi) / 2), 0.0
        else:
            raise ConfigurationError(f"grid_optimal_path handles Box, Disc and Capsule regions, not {region!r}")

    def _foot(self, p: np.ndarray) -> np.ndarray:
        a, b = self.core
        d = b - a
        dd = float(d @ d)
        t = np.clip(((p - a) @ d) / dd, 0.0, 1.0) if dd > 0 else np.zeros(p.shape[:-1])
        return a + t[..., None] * d

    def sd(self, p: np.ndarray) -> np.ndarray:
        """Signed distance of workspace points (..., 2): negative inside."""
        if self.box is not None:
            lo, hi = self.box
            q = np.abs(p - (lo + hi) / 2) - (hi - lo) / 2
            outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
            return outside + np.minimum(np.max(q, axis=-1), 0.0)
        return np.linalg.norm(p - self._foot(p), axis=-1) - self.radius

    def grad(self, p: np.ndarray) -> np.ndarray:
        """A subgradient of ``sd`` at p (..., 2)."""
        if self.box is not None:
            lo, hi = self.box
            rel = p - (lo + hi) / 2
            sign = np.where(rel >= 0, 1.0, -1.0)
            q = np.abs(rel) - (hi - lo) / 2
            pos = np.maximum(q, 0.0)
            norm = np.linalg.norm(pos, axis=-1, keepdims=True)
            inner = np.where(np.argmax(q, axis=-1)[..., None] == np.arange(2), sign, 0.0)
            return np.where(norm > 0, sign * pos / np.where(norm > 0, norm, 1.0), inner)
        v = p - self._foot(p)
        norm = np.linalg.norm(v, axis=-1, keepdims=True)
        return np.where(norm > 0, v / np.where(norm > 0, norm, 1.0), 0.0)

    def chord_distance(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Distance from the closed segments p0-p1 to the region's closure (0 where they meet)."""
        if self.box is None and self.core[0] is self.core[1]:  # a disc: its centre's distance
            return np.maximum(_point_segment_distance(self.core[0], p0, p1) - self.radius, 0.0)
        if self.box is None:
            a, b = self.core
            dist = _segment_segment_distance(p0, p1, np.broadcast_to(a, p0.shape), np.broadcast_to(b, p0.shape))
            return np.maximum(dist - self.radius, 0.0)
        # a segment meets the closed box where its slab intervals overlap (Liang-Barsky); else the
        # nearest pair of the two disjoint convex sets holds an end of the segment or a corner
        lo, hi = self.box
        d = p1 - p0
        enter, leave = np.zeros(p0.shape[:-1]), np.ones(p0.shape[:-1])
        miss = np.zeros(p0.shape[:-1], dtype=bool)
        for k in range(2):
            still = d[..., k] == 0
            miss |= still & ((p0[..., k] < lo[k]) | (p0[..., k] > hi[k]))
            step = np.where(still, 1.0, d[..., k])
            ta, tb = (lo[k] - p0[..., k]) / step, (hi[k] - p0[..., k]) / step
            enter = np.where(still, enter, np.maximum(enter, np.minimum(ta, tb)))
            leave = np.where(still, leave, np.minimum(leave, np.maximum(ta, tb)))
        meet = ~miss & (enter <= leave)
        dist = np.minimum(self._box_distance(p0), self._box_distance(p1))
        for x in (lo[0], hi[0]):
            for y in (lo[1], hi[1]):
                dist = np.minimum(dist, _point_segment_distance(np.array([x, y]), p0, p1))
        return np.where(meet, 0.0, dist)

    def _box_distance(self, p: np.ndarray) -> np.ndarray:
        assert self.box is not None
        lo, hi = self.box
        return np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0), axis=-1)


    # -- what the link-aware certificates need ---------------------------------------------------

    def anchor(self) -> np.ndarray:
        """(2,) a point of the region (a region meets a convex set holding it)."""
        if self.box is not None:
            return (self.box[0] + self.box[1]) / 2
        return self.core[0]

    def support(self, u: np.ndarray) -> np.ndarray:
        """(...) the support function max over the region's closure of u . y, for directions u (..., 2)."""
        if self.box is not None:
            lo, hi = self.box
            return u @ ((lo + hi) / 2) + np.abs(u) @ ((hi - lo) / 2)
        a, b = self.core
        return np.maximum(u @ a, u @ b) + self.radius * np.linalg.norm(u, axis=-1)

    def _line_candidates(self, p0: np.ndarray, e: np.ndarray) -> np.ndarray:
        """(..., k) parameters s in [0, 1] among which lies a minimiser of sd(p0 + s e) over [0, 1].

        sd is convex along the segment. Where the minimum is positive (the segment misses the
        region) the nearest pair of points of two disjoint convex sets, one a segment, has an end
        of the segment or (a region's vertex or core end projected on it) in it; where it is not,
        a disc's or capsule's minimiser is the nearest point to (or a crossing of) its core, and a
        box's sd is there the maximum of four affine functions, minimised at an end or where two
        of them cross.
        """
        ee = _dot(e, e)
        safe = np.where(ee > 0, ee, 1.0)

        def project(x: np.ndarray) -> np.ndarray:
            return np.where(ee > 0, np.clip(_dot(x - p0, e) / safe, 0.0, 1.0), 0.0)

        cands = [np.zeros(p0.shape[:-1]), np.ones(p0.shape[:-1])]
        if self.box is not None:
            lo, hi = self.box
            for x in (lo[0], hi[0]):
                for y in (lo[1], hi[1]):
                    cands.append(project(np.broadcast_to(np.array([x, y]), p0.shape)))
            c, w = (lo + hi) / 2, (hi - lo) / 2
            # the four affine functions alpha + beta s of the box's interior sd along the line
            x, y = p0[..., 0] - c[0], p0[..., 1] - c[1]
            alpha = [x - w[0], -x - w[0], y - w[1], -y - w[1]]
            beta = [e[..., 0], -e[..., 0], e[..., 1], -e[..., 1]]
            for i in range(4):
                for j in range(i + 1, 4):
                    den = beta[i] - beta[j]
                    s = np.where(den != 0, (alpha[j] - alpha[i]) / np.where(den != 0, den, 1.0), 0.0)
                    cands.append(np.clip(s, 0.0, 1.0))
        else:
            a, b = self.core
            for x in (a, b):
                cands.append(project(np.broadcast_to(x, p0.shape)))
            ab = np.broadcast_to(b - a, p0.shape)
            den = _cross(e, ab)
            s = np.where(den != 0, _cross(np.broadcast_to(a, p0.shape) - p0, ab) / np.where(den != 0, den, 1.0), 0.0)
            cands.append(np.clip(s, 0.0, 1.0))
        return np.stack(cands, axis=-1)

    def segment_sd(self, p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The least sd over the closed segments p0-p1 (..., 2), and where on them it is (s in [0, 1])."""
        e = p1 - p0
        s = self._line_candidates(p0, e)
        values = self.sd(p0[..., None, :] + s[..., None] * e[..., None, :])
        best = np.argmin(values, axis=-1)[..., None]
        return np.take_along_axis(values, best, -1)[..., 0], np.take_along_axis(s, best, -1)[..., 0]

    def hull_distance(self, points: np.ndarray) -> np.ndarray:
        """(...) the distance from the convex hull of four points (..., 4, 2) to the region's closure.

        Two disjoint convex sets are nearest at their boundaries, and the hull's edges are among
        the six segments between the points; they meet when one of those segments meets the region
        or the hull, the union of the four triangles of three points, holds the region's anchor.
        """
        dist = np.full(points.shape[:-2], np.inf)
        for i in range(4):
            for j in range(i + 1, 4):
                dist = np.minimum(dist, self.chord_distance(points[..., i, :], points[..., j, :]))
        x = np.broadcast_to(self.anchor(), points.shape[:-2] + (2,))
        for skip in range(4):
            a, b, c = (points[..., k, :] for k in range(4) if k != skip)
            d1, d2, d3 = _cross(b - a, x - a), _cross(c - b, x - b), _cross(a - c, x - c)
            inside = ((d1 >= 0) & (d2 >= 0) & (d3 >= 0)) | ((d1 <= 0) & (d2 <= 0) & (d3 <= 0))
            dist = np.where(inside, 0.0, dist)
        return dist


class _Kinematics:
    """The workspace map of a point robot (the identity) or a planar two-link arm, with its
    Jacobian and a bound on its second derivative along straight lines."""

    def __init__(self, robot: Any) -> None:
        self.robot = robot
        space = robot.space
        low, high = np.asarray(space.low, dtype=float), np.asarray(space.high, dtype=float)
        probe = np.stack(np.meshgrid(np.linspace(0.05, 0.95, 5), np.linspace(0.05, 0.95, 5)), -1).reshape(-1, 2)
        probe = low + probe * (high - low)
        tips = np.asarray(robot.workspace(probe), dtype=float)
        self.l1 = self.l2 = 0.0
        self.base = np.zeros(2)
        self.links = np.zeros((2, 2))
        if not getattr(robot, "workspace_names", ()):
            self.identity = True
            expected = probe
        else:
            self.identity = False
            links, base = getattr(robot, "links", None), getattr(robot, "base", None)
            if links is None or base is None or np.shape(links) != (2, 2) or np.shape(base) != (2,):
                raise ConfigurationError(
                    f"grid_optimal_path knows the workspace maps of point robots and planar two-link arms "
                    f"(with base and links); {type(robot).__name__} is neither"
                )
            self.links = np.asarray(links, dtype=float)
            self.base = np.asarray(base, dtype=float)
            self.l1, self.l2 = (float(x) for x in np.linalg.norm(self.links, axis=1))
            expected = self._chain(probe)
        scale = 1.0 + float(np.max(np.abs(expected)))
        if tips.shape != expected.shape or not np.allclose(tips, expected, rtol=0, atol=1e-9 * scale):
            raise ConfigurationError(
                f"the workspace map of {type(robot).__name__} is not the one grid_optimal_path assumes "
                "(the identity, or a planar two-link chain from base with links)"
            )
        #: a Lipschitz constant of the map, for messages and the outer margin
        self.lipschitz = 1.0 if self.identity else math.hypot(self.l1 + self.l2, self.l2)

    def _chain(self, q: np.ndarray) -> np.ndarray:
        e1, e2 = self._elbow_hand(q)
        return self.base + e1 + e2

    def _elbow_hand(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        def rotate(v: np.ndarray, angle: np.ndarray) -> np.ndarray:
            c, s = np.cos(angle), np.sin(angle)
            return np.stack([c * v[0] - s * v[1], s * v[0] + c * v[1]], axis=-1)

        return rotate(self.links[0], q[..., 0]), rotate(self.links[1], q[..., 0] + q[..., 1])

    def tip(self, q: np.ndarray) -> np.ndarray:
        """(..., 2) the robot's own workspace map."""
        q = np.asarray(q, dtype=float)
        return np.asarray(self.robot.workspace(q.reshape(-1, 2)), dtype=float).reshape(q.shape)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """(..., 2, 2) d tip / d q (column k: the derivative along coordinate k)."""
        if self.identity:
            return np.broadcast_to(np.eye(2), (*q.shape[:-1], 2, 2))
        e1, e2 = self._elbow_hand(q)

        def perp(v: np.ndarray) -> np.ndarray:
            return np.stack([-v[..., 1], v[..., 0]], axis=-1)

        return np.stack([perp(e1 + e2), perp(e2)], axis=-1)

    def curvature(self, d: np.ndarray) -> np.ndarray:
        """(...) a bound on |d^2/dt^2 f(q + t d)| for displacements d (..., 2), at any q."""
        if self.identity:
            return np.zeros(d.shape[:-1])
        return self.l1 * d[..., 0] ** 2 + self.l2 * (d[..., 0] + d[..., 1]) ** 2


def _rotate(v: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(..., 2) the planar vector v (2,) rotated by the angles (...)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[0] - s * v[1], s * v[0] + c * v[1]], axis=-1)


def _perp(v: np.ndarray) -> np.ndarray:
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


class _Link:
    """A part of the robot in the workspace, a point or a segment moving with the joints.

    A chain link is the set of points ``p(q, s) = base + R(q1) u(s) + R(q1 + q2) v(s)``, s in
    [0, 1], with u and v affine in s (given at s = 0 and s = 1): the arm's capsule axis has
    v = 0, the hand's u = the first link, the finger is a point (u, v constant). For every
    fixed s this is a two-link map, so ``|d^2/dt^2 p(q + t d, s)| <= |u(s)| d1^2 +
    |v(s)| (d1 + d2)^2``, and the largest over s is at s = 0 or 1 (|u(s)|, |v(s)| are convex).
    The robot's own workspace point (``tip``) is a point link too, evaluated by ``kin``.
    """

    def __init__(
        self, name: str, radius: float, base: np.ndarray, u: np.ndarray, v: np.ndarray, kin: _Kinematics | None = None
    ) -> None:
        self.name, self.radius, self.kin = name, float(radius), kin
        self.base, self.u, self.v = np.asarray(base, float), np.asarray(u, float), np.asarray(v, float)
        self.point = bool(np.array_equal(self.u[0], self.u[1]) and np.array_equal(self.v[0], self.v[1]))
        nu, nv = np.linalg.norm(self.u, axis=1), np.linalg.norm(self.v, axis=1)
        if kin is not None:
            self.unit = kin.l1 + 2 * kin.l2
            self.lipschitz = kin.lipschitz
        else:
            #: M(d) <= unit |d|^2, and |J| <= lipschitz
            self.unit = float(np.max(nu + 2 * nv))
            self.lipschitz = float(np.max(np.hypot(nu + nv, nv)))

    @classmethod
    def tip(cls, kin: _Kinematics) -> _Link:
        """The robot's own workspace point (``robot.workspace``), radius 0."""
        return cls("tip", 0.0, kin.base, np.stack([kin.links[0]] * 2), np.stack([kin.links[1]] * 2), kin)

    def at(self, q: np.ndarray, end: int) -> np.ndarray:
        """(..., 2) p(q, s) at s = end (0 or 1)."""
        if self.kin is not None:
            return self.kin.tip(q)
        return self.base + _rotate(self.u[end], q[..., 0]) + _rotate(self.v[end], q[..., 0] + q[..., 1])

    def ends(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p0 = self.at(q, 0)
        return p0, (p0 if self.point else self.at(q, 1))

    def jacobian(self, q: np.ndarray, end: int) -> np.ndarray:
        """(..., 2, 2) d p(q, s) / d q at s = end."""
        if self.kin is not None:
            return self.kin.jacobian(q)
        e1, e2 = _rotate(self.u[end], q[..., 0]), _rotate(self.v[end], q[..., 0] + q[..., 1])
        return np.stack([_perp(e1 + e2), _perp(e2)], axis=-1)

    def curvature(self, d: np.ndarray) -> np.ndarray:
        """(...) a bound on |d^2/dt^2 p(q + t d, s)| over all q and s, for displacements d (..., 2)."""
        if self.kin is not None:
            return self.kin.curvature(d)
        out = np.zeros(d.shape[:-1])
        for end in (0, 1):
            nu, nv = float(np.linalg.norm(self.u[end])), float(np.linalg.norm(self.v[end]))
            out = np.maximum(out, nu * d[..., 0] ** 2 + nv * (d[..., 0] + d[..., 1]) ** 2)
        return out


class _Constraint:
    """One link against one region: ``value(q) = min_s sd(p(q, s)) - clearance``, negative where
    the link (dilated by its radius) enters the region (for the goal: the tip inside it).

    The region's sd is convex and 1-Lipschitz, so sd of the region dilated by r is sd - r, and the
    link touches the open region dilated by its radius exactly when ``value < 0``.
    """

    def __init__(self, shape: _Shape, link: _Link) -> None:
        self.shape, self.link, self.clearance = shape, link, link.radius
        #: halvings of a piece before the inside certificate gives up on it
        self.halvings = 0 if link.point else _INSIDE_DEPTH

    def touching(self, q: np.ndarray) -> list[str]:
        return [self.link.name] if self.value(q[None])[0] < 0 else []

    def value(self, q: np.ndarray) -> np.ndarray:
        p0, p1 = self.link.ends(q)
        if self.link.point:
            return self.shape.sd(p0) - self.clearance
        return self.shape.segment_sd(p0, p1)[0] - self.clearance

    def _witness(self, q: np.ndarray) -> np.ndarray:
        """(...) where on the link (s) its least sd lies."""
        p0, p1 = self.link.ends(q)
        return self.shape.segment_sd(p0, p1)[1]

    def _phi(self, q: np.ndarray, s: np.ndarray) -> np.ndarray:
        p0, p1 = self.link.ends(q)
        return self.shape.sd(p0 + s[..., None] * (p1 - p0))

    def cell_bounds(self, centres: np.ndarray, half: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of ``value`` over the boxes of half-widths ``half`` around centres.

        Per s, p(c + D, s) lies within ``M(half) / 2`` of its linearisation p(c, s) + J(c, s) D,
        which is bilinear in (s, D): over the box and s in [0, 1] it lies in the hull of its eight
        vertices. So (lower) sd >= u . x - support(u) for any unit u, at the least over those
        vertices, less the remainder; and (upper) value <= sd(p(q, s*)) - clearance for the s*
        of the centre, whose linearisation is convex in D (its largest sd is at a corner).
        """
        remainder = 0.5 * float(self.link.curvature(half))
        signs = [np.array([sx, sy]) for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]
        if self.link.point:
            p = self.link.at(centres, 0)
            jac = self.link.jacobian(centres, 0)
            s = self.shape.sd(p)
            g = np.einsum("...ij,...i->...j", jac, self.shape.grad(p))
            lower = s - np.abs(g) @ half - remainder
            upper = np.full(s.shape, -np.inf)
            for sign in signs:
                upper = np.maximum(upper, self.shape.sd(p + np.einsum("...ij,j->...i", jac, sign * half)))
        else:
            p0, p1 = self.link.ends(centres)
            j0, j1 = self.link.jacobian(centres, 0), self.link.jacobian(centres, 1)
            star = self.shape.segment_sd(p0, p1)[1]
            ps = p0 + star[..., None] * (p1 - p0)
            js = j0 + star[..., None, None] * (j1 - j0)
            u = self.shape.grad(ps)
            least = np.full(ps.shape[:-1], np.inf)
            upper = np.full(ps.shape[:-1], -np.inf)
            for sign in signs:
                for p, jac in ((p0, j0), (p1, j1)):
                    least = np.minimum(least, _dot(u, p + np.einsum("...ij,j->...i", jac, sign * half)))
                upper = np.maximum(upper, self.shape.sd(ps + np.einsum("...ij,j->...i", js, sign * half)))
            # a unit u only (the core of a disc or capsule has grad 0): else no bound
            lower = np.where(np.linalg.norm(u, axis=-1) > 0.5, least - self.shape.support(u), -np.inf) - remainder
        return lower - self.clearance - tol, upper - self.clearance + remainder + tol

    def clear(self, x0: np.ndarray, x1: np.ndarray, tol: float) -> np.ndarray:
        """(N,) whether the link certainly keeps out along each straight piece x0-x1 (N, 2).

        Per s the curve p(x(t), s) lies within ``M(x1 - x0) / 8`` of its chord, whose points
        (1 - t) p(x0, s) + t p(x1, s) are bilinear in (s, t): in the hull of the four ends.
        """
        need = self.link.curvature(x1 - x0) / 8 + tol + self.clearance
        a0, a1 = self.link.ends(x0)
        b0, b1 = self.link.ends(x1)
        if self.link.point:
            return self.shape.chord_distance(a0, b0) > need
        # First a cheaper bound: a hull point (1 - t) A + t B (A on the link at x0, B at x1, the
        # same s) lies within t D of A and (1 - t) D of B, D = the ends' largest move, so its
        # distance is at least max(dA - t D, dB - (1 - t) D) >= (dA + dB - D) / 2.
        da, db = self.shape.chord_distance(a0, a1), self.shape.chord_distance(b0, b1)
        move = np.maximum(np.linalg.norm(b0 - a0, axis=-1), np.linalg.norm(b1 - a1, axis=-1))
        ok = (da + db - move) / 2 > need
        rest = np.flatnonzero(~ok)
        if len(rest):
            quad = np.stack([a0[rest], a1[rest], b1[rest], b0[rest]], axis=-2)
            ok[rest] = self.shape.hull_distance(quad) > need[rest]
        return ok

    def deep(self, x0: np.ndarray, x1: np.ndarray, tol: float) -> np.ndarray:
        """(N,) whether the link certainly stays inside along each straight piece x0-x1: one point
        of it (one s, tried at the ends' and the middle's witnesses) lies deeper than
        ``M(x1 - x0) / 8`` at both ends, so deeper than 0 all along (sd is convex on the chord)."""
        need = self.link.curvature(x1 - x0) / 8 + tol - self.clearance
        if self.link.point:
            return (self.shape.sd(self.link.at(x0, 0)) < -need) & (self.shape.sd(self.link.at(x1, 0)) < -need)
        out = np.zeros(len(x0), dtype=bool)
        for s in (self._witness(x0), self._witness(x1), self._witness(0.5 * (x0 + x1))):
            out |= (self._phi(x0, s) < -need) & (self._phi(x1, s) < -need)
        return out


class _Union:
    """One obstacle against several links: its hazard is the union of theirs, ``value`` the least
    of theirs. A cell bound is the least of theirs; a piece keeps out when it keeps out of each,
    and stays in when it stays in one (so one polygon per obstacle traces the union)."""

    def __init__(self, members: list[_Constraint]) -> None:
        self.members = members
        self.halvings = _INSIDE_DEPTH

    def value(self, q: np.ndarray) -> np.ndarray:
        return np.min([c.value(q) for c in self.members], axis=0)

    def touching(self, q: np.ndarray) -> list[str]:
        """The names of the links that touch the obstacle at state q (2,)."""
        return [c.link.name for c in self.members if c.value(q[None])[0] < 0]

    def cell_bounds(self, centres: np.ndarray, half: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
        bounds = [c.cell_bounds(centres, half, tol) for c in self.members]
        return np.min([b[0] for b in bounds], axis=0), np.min([b[1] for b in bounds], axis=0)

    def keep_active(self, lows: list[np.ndarray]) -> None:
        """Drop the members whose cell lower bounds (one array each) clear every cell."""
        self.members = [c for c, low in zip(self.members, lows, strict=True) if np.any(low <= 0)]

    def clear(self, x0: np.ndarray, x1: np.ndarray, tol: float) -> np.ndarray:
        out = np.ones(len(x0), dtype=bool)
        for c in self.members:
            rest = np.flatnonzero(out)
            if len(rest):
                out[rest] = c.clear(x0[rest], x1[rest], tol)
        return out

    def deep(self, x0: np.ndarray, x1: np.ndarray, tol: float) -> np.ndarray:
        out = np.zeros(len(x0), dtype=bool)
        for c in self.members:
            rest = np.flatnonzero(~out)
            if len(rest):
                out[rest] = c.deep(x0[rest], x1[rest], tol)
        return out


def _mujoco_links(robot: Any, kin: _Kinematics) -> list[_Link]:
    """Every geom of the arm (the bodies its two planning joints move) as a link, from ``robot.model``.

    The geometry is read from MuJoCo's own forward kinematics at q = 0 (``mj_kinematics``: the
    joints' anchors and axes, the geoms' frames and sizes) and then checked against it on probe
    states; the fingertip chain of ``kin`` must share the base and the first link.

    Raises:
        ConfigurationError: the robot has no model, a joint is not a planar hinge about +z, a geom
            is not a sphere or a capsule in the plane, another joint moves the arm, or the closed
            form disagrees with MuJoCo.
    """
    import mujoco

    model = getattr(robot, "model", None)
    names = tuple(getattr(robot, "state_names", ()))
    if not isinstance(model, mujoco.MjModel) or len(names) != 2:
        raise ConfigurationError(
            f"grid_optimal_path(links=True) reads the arm's geoms from a MuJoCo model (robot.model) and its "
            f"two joints (robot.state_names); {type(robot).__name__} has none: pass links=False for the fingertip"
        )
    try:
        joints = [model.joint(n) for n in names]
    except KeyError as exc:
        raise ConfigurationError(f"robot.model has no joint named in {names}: {exc}") from None
    ids = [int(j.id) for j in joints]
    for j in joints:
        if int(j.type[0]) != mujoco.mjtJoint.mjJNT_HINGE:
            raise ConfigurationError(f"joint {j.name!r} must be a hinge for the planar arm's optimum")
    bodies = [int(j.bodyid[0]) for j in joints]

    def below(body: int, top: int) -> bool:
        while body > 0:
            if body == top:
                return True
            body = int(model.body_parentid[body])
        return False

    if not below(bodies[1], bodies[0]):
        raise ConfigurationError(f"joint {names[1]!r} must move a body below joint {names[0]!r}'s")
    for jid in range(model.njnt):
        if jid not in ids and below(int(model.jnt_bodyid[jid]), bodies[0]):
            raise ConfigurationError(
                f"joint {model.joint(jid).name!r} also moves the arm; the link-aware optimum knows two joints"
            )
    adr = np.array([int(j.qposadr[0]) for j in joints])
    data = mujoco.MjData(model)

    def forward(q: np.ndarray) -> None:
        data.qpos[:] = model.qpos0
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)

    geoms = [g for g in range(model.ngeom) if below(int(model.geom_bodyid[g]), bodies[0])]
    if not geoms:
        raise ConfigurationError("the arm has no geoms below its first joint")

    def axis_ends(g: int) -> np.ndarray:
        """(2, 3) the ends of geom g's segment (a sphere: its centre twice), world frame."""
        centre = data.geom_xpos[g]
        if int(model.geom_type[g]) == mujoco.mjtGeom.mjGEOM_SPHERE:
            return np.stack([centre, centre])
        half = float(model.geom_size[g][1]) * data.geom_xmat[g].reshape(3, 3)[:, 2]
        return np.stack([centre - half, centre + half])

    forward(np.zeros(2))
    for jid in ids:
        if not np.allclose(data.xaxis[jid], [0, 0, 1], atol=1e-9):
            raise ConfigurationError(f"joint {model.joint(jid).name!r} must turn about +z (the arm's plane)")
    base, elbow = data.xanchor[ids[0]][:2].copy(), data.xanchor[ids[1]][:2].copy()
    scale = 1.0 + float(np.max(np.abs(data.xanchor[ids])))
    tol = 1e-9 * scale
    if not (np.allclose(base, kin.base, atol=tol) and np.allclose(elbow - base, kin.links[0], atol=tol)):
        raise ConfigurationError(
            f"the workspace chain of {type(robot).__name__} (base {kin.base}, first link {kin.links[0]}) is not "
            f"MuJoCo's (shoulder at {base}, wrist at {elbow})"
        )
    links = []
    for g in geoms:
        kind = int(model.geom_type[g])
        if kind not in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE):
            raise ConfigurationError(
                f"geom {model.geom(g).name!r} of the arm is neither a sphere nor a capsule; "
                "the link-aware optimum knows those (pass links=False for the fingertip only)"
            )
        ends = axis_ends(g)
        if abs(ends[1, 2] - ends[0, 2]) > 1e-9 * scale:
            raise ConfigurationError(f"geom {model.geom(g).name!r} of the arm must lie in the plane")
        if below(int(model.geom_bodyid[g]), bodies[1]):
            u, v = np.stack([elbow - base] * 2), ends[:, :2] - elbow
        else:
            u, v = ends[:, :2] - base, np.zeros((2, 2))
        links.append(_Link(model.geom(g).name, float(model.geom_size[g][0]), base, u, v))
    # the closed form against MuJoCo's forward kinematics on probe states
    rng = np.random.default_rng(0)
    low, high = np.asarray(robot.space.low, float), np.asarray(robot.space.high, float)
    for q in np.concatenate([np.zeros((1, 2)), low + rng.random((12, 2)) * (high - low)]):
        forward(q)
        for g, link in zip(geoms, links, strict=True):
            ends = axis_ends(g)
            mine = np.stack([link.at(q, 0), link.at(q, 1)])
            if not np.allclose(mine, ends[:, :2], rtol=0, atol=1e-9 * scale):
                raise ConfigurationError(
                    f"the closed-form kinematics of geom {model.geom(g).name!r} disagrees with MuJoCo's at q = {q}"
                )
    return links


# -- polygons ------------------------------------------------------------------------------------


@dataclass
class _Polygon:
    """A simple counter-clockwise polygon (K, 2) in unwrapped planning coordinates."""

    vertices: np.ndarray
    #: (K,) whether a path may use the vertex (False where it stands in for the lattice's edge)
    usable: np.ndarray


def _signed_area(poly: np.ndarray) -> float:
    return 0.5 * float(np.sum(_cross(poly, np.roll(poly, -1, axis=0))))


def _is_simple(poly: np.ndarray) -> bool:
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
    return not bool(np.any(_segments_meet(a[i], b[i], a[j], b[j])))


def _segments_meet(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Whether closed segments a-b and c-d share a point (exact orientation tests)."""
    ab, cd = b - a, d - c
    o1, o2 = _cross(ab, c - a), _cross(ab, d - a)
    o3, o4 = _cross(cd, a - c), _cross(cd, b - c)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)

    def on(p: np.ndarray, q: np.ndarray, r: np.ndarray, o: np.ndarray) -> np.ndarray:
        # r on segment p-q, given that it is collinear with it (o == 0)
        lo, hi = np.minimum(p, q), np.maximum(p, q)
        return (o == 0) & np.all((r >= lo) & (r <= hi), axis=-1)

    return proper | on(a, b, c, o1) | on(a, b, d, o2) | on(c, d, a, o3) | on(c, d, b, o4)


def _points_in_polygons(points: np.ndarray, edges: np.ndarray, owner: np.ndarray, count: int, eps: float) -> np.ndarray:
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
    near = np.min(_point_segment_distance(p, a, b), axis=1) <= eps
    return inside & ~near


def _proper_crossings(p: np.ndarray, q: np.ndarray, edges: np.ndarray, eps: float) -> np.ndarray:
    """(N, E) whether each segment p-q crosses each edge properly (at an interior point of both,
    by more than the tolerance)."""
    a, b = p[:, None, :], q[:, None, :]
    c, d = edges[None, :, 0], edges[None, :, 1]
    ab, cd = b - a, d - c
    scale = eps * (np.linalg.norm(ab, axis=-1) + np.linalg.norm(cd, axis=-1) + eps)
    o1, o2 = _cross(ab, c - a), _cross(ab, d - a)
    o3, o4 = _cross(cd, a - c), _cross(cd, b - c)
    return (((o1 > scale) & (o2 < -scale)) | ((o1 < -scale) & (o2 > scale))) & (
        ((o3 > scale) & (o4 < -scale)) | ((o3 < -scale) & (o4 > scale))
    )


def _blocked(p: np.ndarray, q: np.ndarray, edges: np.ndarray, owner: np.ndarray, count: int, eps: float) -> np.ndarray:
    """(N,) whether each segment p-q certainly passes through a polygon's interior: it crosses an
    edge properly, or its midpoint lies strictly inside. (Other contacts count as free.)"""
    out = np.zeros(len(p), dtype=bool)
    if not len(edges) or not len(p):
        return out
    chunk = max(1, 2_000_000 // len(edges))
    for s in range(0, len(p), chunk):
        proper = _proper_crossings(p[s : s + chunk], q[s : s + chunk], edges, eps).any(axis=1)
        mid = 0.5 * (p[s : s + chunk] + q[s : s + chunk])
        out[s : s + chunk] = proper | _points_in_polygons(mid, edges, owner, count, eps)
    return out


def _trace_loops(mask: np.ndarray, wrap: Sequence[bool]) -> list[dict[str, np.ndarray]]:
    """The boundary loops of the 4-connected components of a boolean lattice ``mask``.

    Each loop walks the staircase between inside and outside samples with the inside on its
    left (outer boundaries counter-clockwise, holes clockwise). Returns per loop: ``pixel``
    (K, 2) the unwrapped index of the inside sample of each boundary step, ``step`` (K, 2) the
    unit step from it to its outside neighbour, ``virtual`` (K,) where that neighbour is off a
    non-wrapped edge of the lattice, and ``winding`` (2,) the loop's net turn in samples.
    """
    n = np.array(mask.shape)
    dirs = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]])
    start_offset = np.array([[1, 0], [1, 1], [0, 1], [0, 0]])
    inside = np.argwhere(mask)
    pix_list, dir_list, virt_list = [], [], []
    for k, d in enumerate(dirs):
        nb = inside + d
        virtual = np.zeros(len(inside), dtype=bool)
        for ax in range(2):
            if wrap[ax]:
                nb[:, ax] %= n[ax]
            else:
                virtual |= (nb[:, ax] < 0) | (nb[:, ax] >= n[ax])
        nb_c = np.clip(nb, 0, n - 1)
        outside = virtual | ~mask[nb_c[:, 0], nb_c[:, 1]]
        pix_list.append(inside[outside])
        dir_list.append(np.full(int(outside.sum()), k))
        virt_list.append(virtual[outside])
    pixel = np.concatenate(pix_list)
    kind = np.concatenate(dir_list)
    virtual = np.concatenate(virt_list)
    if not len(pixel):
        return []
    corners = n + np.where(np.asarray(wrap), 0, 1)
    edge_dir = np.array([[0, 1], [-1, 0], [0, -1], [1, 0]])[kind]
    start = pixel + start_offset[kind]
    end = start + edge_dir
    for ax in range(2):
        if wrap[ax]:
            start[:, ax] %= corners[ax]
            end[:, ax] %= corners[ax]
    start_id = start[:, 0] * corners[1] + start[:, 1]
    end_id = end[:, 0] * corners[1] + end[:, 1]
    order = np.argsort(start_id, kind="stable")
    sorted_ids = start_id[order]
    first = np.searchsorted(sorted_ids, end_id, side="left")
    last = np.searchsorted(sorted_ids, end_id, side="right")
    successor = order[np.minimum(first, len(order) - 1)]
    two = (last - first) == 2
    if two.any():  # a saddle: turn left, keeping diagonal neighbours apart
        alt = order[np.minimum(first + 1, len(order) - 1)]
        left = np.stack([-edge_dir[:, 1], edge_dir[:, 0]], axis=1)
        pick_alt = np.all(edge_dir[alt] == left, axis=1)
        successor = np.where(two & pick_alt, alt, successor)
    visited = np.zeros(len(pixel), dtype=bool)
    loops = []
    for e0 in range(len(pixel)):
        if visited[e0]:
            continue
        members = []
        e = e0
        while not visited[e]:
            visited[e] = True
            members.append(e)
            e = int(successor[e])
        idx = np.array(members)
        steps = edge_dir[idx]
        unwrapped = start[idx[0]] + np.concatenate([[np.zeros(2, dtype=int)], np.cumsum(steps, axis=0)[:-1]])
        loops.append(
            {
                "pixel": unwrapped - start_offset[kind[idx]],
                "step": dirs[kind[idx]],
                "virtual": virtual[idx],
                "winding": steps.sum(axis=0),
            }
        )
    return loops


class _Graph(NamedTuple):
    """A visibility graph searched from the start (node 0)."""

    node: np.ndarray  # (V, 2)
    dist: np.ndarray  # (V,) shortest distance from the start
    pred: np.ndarray  # (V,) predecessor on that path (-9999 for none)
    to_prev: np.ndarray  # (V, 2) from a polygon vertex to its neighbours (NaN for the start)
    to_next: np.ndarray
    edges: np.ndarray  # (E, 2, 2) the polygons' edges
    owner: np.ndarray  # (E,) which polygon each edge bounds
    n_polygons: int  # how many polygons
    chords: np.ndarray  # (E, 2, 2) for each polygon vertex, the segment between its two neighbours
    corners: np.ndarray  # (E, 2) that vertex

    def route(self, end: int) -> np.ndarray:
        nodes = [end]
        while nodes[-1] != 0:
            nodes.append(int(self.pred[nodes[-1]]))
        return self.node[nodes[::-1]]


# -- the problem ---------------------------------------------------------------------------------


class _Problem:
    """The lattice, the regions and the certificates of one robot at one resolution."""

    def __init__(self, robot: Any, cells: Any, links: bool = True) -> None:
        space = getattr(robot, "space", None)
        if space is None or space.dim != 2:
            raise ConfigurationError(
                f"grid_optimal_path needs a robot with a 2-D state space; {type(robot).__name__} has "
                f"{getattr(space, 'dim', 'no')} dimensions"
            )
        if not hasattr(robot, "goal") or not hasattr(robot, "hazards"):
            raise ConfigurationError(f"{type(robot).__name__} has no goal and hazards regions in its workspace")
        self.robot = robot
        self.space = space
        self.kin = _Kinematics(robot)
        tip = _Link.tip(self.kin)
        #: the parts of the robot that a hazard must not touch: every geom of the arm, or the tip
        self.links = _mujoco_links(robot, self.kin) if links and not self.kin.identity else [tip]
        #: per obstacle, its constraints on the links (a union of them where there are several)
        self.hazards: list[Any] = [
            _Union([_Constraint(_Shape(r), link) for link in self.links])
            if len(self.links) > 1
            else _Constraint(_Shape(r), self.links[0])
            for r in robot.hazards
        ]
        self.goal = _Constraint(_Shape(robot.goal), tip)
        self.low = np.asarray(space.low, dtype=float)
        self.high = np.asarray(space.high, dtype=float)
        self.wrap = np.asarray(space.wrap, dtype=bool)
        self.period = np.where(self.wrap, self.high - self.low, np.inf)
        self.start = space.normalize(np.asarray(robot.start, dtype=float))

        span = self.high - self.low
        if isinstance(cells, Sequence) and not isinstance(cells, str):
            if len(cells) != 2:
                raise ConfigurationError(f"cells must be an integer or a pair of integers, got {cells!r}")
            counts = [positive_int(c, "cells", minimum=MIN_CELLS, maximum=MAX_CELLS) for c in cells]
        else:
            longest = positive_int(cells, "cells", minimum=MIN_CELLS, maximum=MAX_CELLS)
            counts = [max(MIN_CELLS, math.ceil(longest * s / span.max() - 1e-9)) for s in span]
        self.n_int = np.array(counts)
        self.h = span / self.n_int
        #: samples per axis: a wrapped axis has one per cell, a bounded one also its far end
        self.n = self.n_int + np.where(self.wrap, 0, 1)
        axes = [self.low[k] + self.h[k] * np.arange(self.n[k]) for k in range(2)]
        self.samples = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
        self.tips = self.kin.tip(self.samples)
        self.r = 0.5 * float(np.hypot(*self.h))
        #: the curvature bound over any lattice chord no longer than a cell's diagonal
        unit_max = max(link.unit for link in [tip, *self.links])
        lipschitz = max(link.lipschitz for link in [tip, *self.links])
        self.delta0 = unit_max * (2 * self.r) ** 2 / 8
        self.tol = 1e-10 * (1.0 + float(np.max(np.abs(self.tips))))
        self.eps = 1e-9 * float(self.h.min())
        #: depth of the inner polygons, and clearance of the outer ones (workspace units)
        self.inner_level = -(1.01 * self.delta0 + 4 * self.tol)
        self.outer_level = max(4 * self.delta0, 0.25 * float(self.h.min()) * lipschitz) + 4 * self.tol

    # -- lattice helpers ---------------------------------------------------------------------

    def diff(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """b - a with wrapped coordinates the short way."""
        d = b - a
        period = np.where(self.wrap, self.period, 1.0)
        return np.where(self.wrap, d - period * np.floor(d / period + 0.5), d)

    def cell_bounds(
        self, centres: np.ndarray, half: np.ndarray, constraint: Any
    ) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the constraint's value over the boxes of half-widths ``half``."""
        return constraint.cell_bounds(centres, half, self.tol)

    # -- certificates --------------------------------------------------------------------------

    def certify_free(self, a: np.ndarray, b: np.ndarray, max_depth: int = _MAX_DEPTH) -> np.ndarray:
        """(N,) whether each straight segment a-b (unwrapped) certainly avoids every hazard and
        keeps within the bounds of the non-wrapped coordinates."""
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        ok = self.in_bounds(a) & self.in_bounds(b)
        if not self.hazards:
            return ok
        d = b - a
        length = np.linalg.norm(d, axis=1)
        pieces = np.maximum(1, np.ceil(length / (2 * self.r)).astype(int))
        seg = np.repeat(np.arange(len(a)), pieces)
        offset = np.arange(len(seg)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
        t0 = offset / pieces[seg]
        t1 = (offset + 1) / pieces[seg]
        keep = ok[seg]
        seg, t0, t1 = seg[keep], t0[keep], t1[keep]
        for depth in range(max_depth + 1):
            if not len(seg):
                break
            x0 = a[seg] + t0[:, None] * d[seg]
            x1 = a[seg] + t1[:, None] * d[seg]
            good = np.ones(len(seg), dtype=bool)
            for constraint in self.hazards:
                good &= constraint.clear(x0, x1, self.tol)
            bad = ~good
            if not bad.any():
                break
            if depth == max_depth:
                ok[seg[bad]] = False
                break
            # a piece whose end lies inside a hazard can never pass: give up on its segment now
            hopeless = bad.copy()
            hopeless[bad] = (self.value_min(x0[bad]) <= 0) | (self.value_min(x1[bad]) <= 0)
            ok[seg[hopeless]] = False
            bad &= ok[seg]
            mid = 0.5 * (t0 + t1)
            seg, t0, t1 = (
                np.concatenate([seg[bad], seg[bad]]),
                np.concatenate([t0[bad], mid[bad]]),
                np.concatenate([mid[bad], t1[bad]]),
            )
        return ok

    def in_bounds(self, q: np.ndarray) -> np.ndarray:
        """(N,) whether states (N, 2) keep within the bounds of the non-wrapped coordinates."""
        ok = np.ones(len(q), dtype=bool)
        for k in range(2):
            if not self.wrap[k]:
                slack = 1e-12 * (1 + max(abs(self.low[k]), abs(self.high[k])))
                ok &= (q[:, k] >= self.low[k] - slack) & (q[:, k] <= self.high[k] + slack)
        return ok

    def value_min(self, q: np.ndarray) -> np.ndarray:
        return np.min([c.value(q) for c in self.hazards], axis=0)

    def certify_inside(self, a: np.ndarray, b: np.ndarray, shape: Any) -> np.ndarray:
        """(N,) whether each segment a-b lies certainly inside the (open) preimage of ``shape``:
        pieces of at most a cell's diagonal, halved (links only) where a piece does not pass."""
        ok = np.ones(len(a), dtype=bool)
        d = b - a
        length = np.linalg.norm(d, axis=1)
        pieces = np.maximum(1, np.ceil(length / (2 * self.r)).astype(int))
        seg = np.repeat(np.arange(len(a)), pieces)
        offset = np.arange(len(seg)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
        t0 = offset / pieces[seg]
        t1 = (offset + 1) / pieces[seg]
        max_depth = shape.halvings
        for depth in range(max_depth + 1):
            if not len(seg):
                break
            x0 = a[seg] + t0[:, None] * d[seg]
            x1 = a[seg] + t1[:, None] * d[seg]
            bad = ~shape.deep(x0, x1, self.tol)
            if not bad.any():
                break
            if depth == max_depth:
                ok[seg[bad]] = False
                break
            hopeless = bad.copy()
            hopeless[bad] = (shape.value(x0[bad]) >= 0) | (shape.value(x1[bad]) >= 0)
            ok[seg[hopeless]] = False
            bad &= ok[seg]
            mid = 0.5 * (t0 + t1)
            seg, t0, t1 = (
                np.concatenate([seg[bad], seg[bad]]),
                np.concatenate([t0[bad], mid[bad]]),
                np.concatenate([mid[bad], t1[bad]]),
            )
        return ok

    # -- polygons ------------------------------------------------------------------------------

    def polygons(
        self, shape: Any, values: np.ndarray, *, inner: bool, extra: np.ndarray | None = None
    ) -> list[_Polygon]:
        """Simple polygons traced round the sampled preimage of ``shape``.

        inner: vertices at depth ``-inner_level`` inside the region and edges certified inside it
            (for the lower bound); else vertices at clearance ``outer_level`` outside it and edges
            certified to avoid every hazard (for the upper bound's first guess).
        extra: lattice samples to count as inside as well (outer polygons: the cells the cell
            certificate cannot clear).
        """
        level = self.inner_level if inner else self.outer_level
        mask = values < level
        if extra is not None:
            mask |= extra
        loops = _trace_loops(mask, tuple(bool(w) for w in self.wrap))
        out = []
        for loop in loops:
            if np.any(loop["winding"] != 0):
                continue  # winds round a wrapped coordinate: not a polygon (left out)
            a = self.low + loop["pixel"] * self.h
            b = a + loop["step"] * self.h
            points = self._crossings(a, b, shape, level, inner, loop["virtual"])
            fresh = np.any(points != np.roll(points, 1, axis=0), axis=1)
            points, virtual = points[fresh], loop["virtual"][fresh]
            if len(points) < 3 or _signed_area(points) <= 0:
                continue  # a hole
            certify: Callable[[np.ndarray, np.ndarray], np.ndarray] = (
                functools.partial(self.certify_inside, shape=shape)
                if inner
                else functools.partial(self.certify_free, max_depth=0)
            )
            keep = self._simplify(points, certify, _SIMPLIFY_TOLERANCE if inner else 1.0)
            poly, usable = points[keep], ~virtual[keep]
            if not _is_simple(poly):
                poly, usable = points, ~virtual
                if not _is_simple(poly):
                    continue
            if inner and not np.all(self.certify_inside(poly, np.roll(poly, -1, axis=0), shape)):
                continue  # (never seen: every edge is certified by construction) left out, to be safe
            out.append(_Polygon(poly, usable))
        return out

    def _crossings(
        self, a: np.ndarray, b: np.ndarray, shape: Any, level: float, inner: bool, virtual: np.ndarray
    ) -> np.ndarray:
        """Points on the lattice steps a -> b (a inside at ``level``): inner, the last point found
        still below it; outer, the first point found at or above it (b where a is not below)."""
        lo, hi = np.zeros(len(a)), np.ones(len(a))
        fa = shape.value(a) - level
        fb = shape.value(b) - level
        search = (fa < 0) & (fb >= 0) & ~virtual
        idx = np.flatnonzero(search)
        for _ in range(40):
            if not len(idx):
                break
            mid = 0.5 * (lo[idx] + hi[idx])
            f = shape.value(a[idx] + mid[:, None] * (b[idx] - a[idx])) - level
            below = f < 0
            lo[idx] = np.where(below, mid, lo[idx])
            hi[idx] = np.where(below, hi[idx], mid)
        if inner:
            t = np.where(search, lo, 0.0)
        else:
            # no sign change (a is in the mask as an undecided cell): a point of b's cell, which is
            # certified free, short of b so that the points of different steps stay apart
            t = np.where(search, hi, np.where(virtual, 0.0, 0.55))
        return a + t[:, None] * (b - a)

    def _simplify(
        self, points: np.ndarray, certify: Callable[[np.ndarray, np.ndarray], np.ndarray], tolerance: float
    ) -> np.ndarray:
        """Indices of a subset of the closed loop's points: each dropped run is replaced by a chord
        that ``certify`` accepts and that strays at most ``tolerance`` cells from it."""
        k = len(points)
        tol = tolerance * float(self.h.min())
        closed = np.concatenate([points, points[:1]])
        keep = [0]
        i = 0
        while i < k:
            top = min(i + _SIMPLIFY_SPAN, k)
            cand = np.arange(i + 2, top + 1)
            if not len(cand):
                keep.append(i + 1)
                i += 1
                continue
            inner = np.arange(i + 1, top)
            dev = _point_segment_distance(closed[inner][None, :, :], closed[i][None, None, :], closed[cand][:, None, :])
            dev = np.where(inner[None, :] < cand[:, None], dev, 0.0)
            ok = np.max(dev, axis=1) <= tol
            ok &= np.cumprod(ok).astype(bool)
            good = np.zeros(len(cand), dtype=bool)
            if ok.any():
                good[ok] = certify(np.broadcast_to(closed[i], (int(ok.sum()), 2)), closed[cand[ok]])
            j = int(cand[np.flatnonzero(good)[-1]]) if good.any() else i + 1
            keep.append(j)
            i = j
        keep_arr = np.array(keep[:-1]) if keep[-1] == k else np.array(keep)
        return np.unique(keep_arr % k)

    def lifted(self, polygons: list[_Polygon], centre: np.ndarray, half: float) -> list[_Polygon]:
        """The polygons' copies, shifted by whole periods of the wrapped coordinates, that come
        within ``half`` of ``centre`` on each wrapped axis."""
        out = []
        for poly in polygons:
            lo, hi = poly.vertices.min(axis=0), poly.vertices.max(axis=0)
            shifts = []
            for k in range(2):
                if not self.wrap[k]:
                    shifts.append([0.0])
                    continue
                p = self.period[k]
                first = math.floor((centre[k] - half - hi[k]) / p)
                last = math.ceil((centre[k] + half - lo[k]) / p)
                near = [m * p for m in range(first, last + 1)]
                shifts.append([s for s in near if lo[k] + s <= centre[k] + half and hi[k] + s >= centre[k] - half])
            for s0 in shifts[0]:
                for s1 in shifts[1]:
                    out.append(_Polygon(poly.vertices + np.array([s0, s1]), poly.usable))
        return out

    # -- the visibility graph ------------------------------------------------------------------

    def visibility(self, polygons: list[_Polygon], *, usable_only: bool) -> _Graph:
        """Shortest distances from the start over the visibility graph of the polygons' convex
        vertices (only the usable ones within the bounds, with ``usable_only``). An edge must be
        tangent to the polygon at each vertex it joins (a shortest path needs no other), and is
        dropped only where ``_blocked`` is certain it crosses a polygon's interior."""
        nodes, prev, nxt = [self.start[None]], [np.full((1, 2), np.nan)], [np.full((1, 2), np.nan)]
        edges, owner, chords, tips = [], [], [], []
        for number, poly in enumerate(polygons):
            v = poly.vertices
            before, after = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
            convex = _cross(v - before, after - v) > 0
            if usable_only:
                convex &= poly.usable & self.in_bounds(v)
            nodes.append(v[convex])
            prev.append((before - v)[convex])
            nxt.append((after - v)[convex])
            edges.append(np.stack([v, after], axis=1))
            owner.append(np.full(len(v), number))
            chords.append(np.stack([before, after], axis=1))
            tips.append(v)
        node = np.concatenate(nodes)
        to_prev, to_next = np.concatenate(prev), np.concatenate(nxt)
        edge = np.concatenate(edges) if edges else np.zeros((0, 2, 2))
        own = np.concatenate(owner) if owner else np.zeros(0, dtype=int)
        size = len(node)
        i, j = np.triu_indices(size, k=1)
        d = node[j] - node[i]
        ok = self._tangent(d, to_prev[i], to_next[i]) & self._tangent(d, to_prev[j], to_next[j])
        i, j = i[ok], j[ok]
        free = ~_blocked(node[i], node[j], edge, own, len(polygons), self.eps)
        i, j = i[free], j[free]
        weight = np.maximum(np.linalg.norm(node[j] - node[i], axis=1), 1e-300)
        graph = coo_matrix((weight, (i, j)), shape=(size, size)).tocsr()
        dist, pred = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
        chord = np.concatenate(chords) if chords else np.zeros((0, 2, 2))
        tip = np.concatenate(tips) if tips else np.zeros((0, 2))
        return _Graph(node, dist, pred, to_prev, to_next, edge, own, len(polygons), chord, tip)

    def _tangent(self, d: np.ndarray, to_prev: np.ndarray, to_next: np.ndarray) -> np.ndarray:
        """Whether the line along d through a convex vertex stays out of the polygon nearby
        (NaN cones, the start's, always pass)."""
        return np.isnan(to_prev[:, 0]) | ~(self._into(d, to_prev, to_next) | self._into(-d, to_prev, to_next))

    def _into(self, d: np.ndarray, to_prev: np.ndarray, to_next: np.ndarray) -> np.ndarray:
        """Whether direction d points strictly into a convex vertex's interior angle (False for NaN)."""
        scale = self.eps * (np.linalg.norm(d, axis=-1) + 1.0)
        return (_cross(to_next, d) > scale) & (_cross(d, to_prev) > scale)

    # -- the two bounds --------------------------------------------------------------------------

    def reachable(self) -> None:
        """Refuse a goal that no path can reach: the lattice cells that a feasible path may cross
        (those not certified inside a hazard) must connect the start to a cell that may meet the goal."""
        centres = self.samples.reshape(-1, 2)
        half = self.h / 2
        blocked = np.zeros(len(centres), dtype=bool)
        self.hazard_cells = []
        active = []
        for shape in self.hazards:
            if isinstance(shape, _Union):
                # a link that the cell test clears on every cell (they cover the space) never binds
                bounds = [c.cell_bounds(centres, half, self.tol) for c in shape.members]
                shape.keep_active([b[0] for b in bounds])
                bounds = [b for b in bounds if np.any(b[0] <= 0)]
                if not bounds:
                    continue
                low, high = np.min([b[0] for b in bounds], axis=0), np.min([b[1] for b in bounds], axis=0)
            else:
                low, high = self.cell_bounds(centres, half, shape)
            if not np.any(low <= 0):
                continue  # certified clear on every cell: it never binds
            active.append(shape)
            self.hazard_cells.append(low)
            blocked |= high < 0
        self.hazards = active
        goal_low, goal_high = self.cell_bounds(centres, half, self.goal)
        self.goal_cells = (goal_low, goal_high)
        maybe_goal = goal_low <= 0
        dims = tuple(int(x) for x in self.n)
        free = ~blocked.reshape(dims)
        labels, count = ndimage.label(free, structure=np.ones((3, 3), dtype=int))
        if count:
            pairs = []
            for k in range(2):
                if self.wrap[k]:
                    edge_a = np.take(labels, 0, axis=k)
                    edge_b = np.take(labels, -1, axis=k)
                    for shift in (-1, 0, 1):
                        rolled = np.roll(edge_b, shift)
                        both = (edge_a > 0) & (rolled > 0)
                        if not self.wrap[1 - k] and shift:  # no diagonal step round a bounded axis
                            both[0 if shift > 0 else -1] = False
                        pairs.append(np.stack([edge_a[both], rolled[both]], axis=1))
            if pairs and sum(len(p) for p in pairs):
                pr = np.concatenate(pairs)
                graph = coo_matrix((np.ones(len(pr)), (pr[:, 0], pr[:, 1])), shape=(count + 1, count + 1))
                _, merged = connected_components(graph, directed=False)
                labels = np.where(labels > 0, merged[labels] + 1, 0)
        index = np.rint((self.start - self.low) / self.h).astype(int) % np.where(self.wrap, self.n, 1 << 60)
        index = np.clip(index, 0, self.n - 1)
        mine = labels[index[0], index[1]]
        if mine == 0 or not np.any(maybe_goal.reshape(dims) & (labels == mine)):
            raise ConfigurationError(
                f"the goal cannot be reached from the start {tuple(self.start.tolist())} without crossing "
                f"{'a' if self.hazards else 'no'} hazard (or leaving the bounds); move the goal or the hazards"
            )

    def upper(self) -> np.ndarray:
        """A certified feasible path (K, 2) in unwrapped coordinates, from the start into the goal."""
        polygons = []
        for shape, low in zip(self.hazards, self.hazard_cells, strict=True):
            values = shape.value(self.samples)
            polygons += self.polygons(shape, values, inner=False, extra=(low <= 0).reshape(values.shape))
        goal_polys = self.goal_polygons()
        if not goal_polys:
            raise ConfigurationError(
                f"the goal's preimage is too thin for this lattice ({self.n_int[0]} x {self.n_int[1]} cells); "
                "raise cells"
            )
        half = float(np.max(np.where(self.wrap, self.period / 2, 0.0))) + 2 * float(self.h.max())
        path = None
        for _ in range(3):
            path = self._guess(polygons, goal_polys, half)
            if path is None:
                half = 2 * half
                continue
            length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
            if length <= half or not self.wrap.any():
                break
            half = length + 2 * float(self.h.max())
        if path is None:
            raise ConfigurationError(
                "no path around the hazards could be certified at this resolution "
                f"({self.n_int[0]} x {self.n_int[1]} cells); raise cells"
            )
        return self._tighten(path)

    def _guess(self, polygons: list[_Polygon], goal_polys: list[_Polygon], half: float) -> np.ndarray | None:
        lifted = [p for p in self.lifted(polygons, self.start, half)]
        # a polygon that holds the start (it lies within the outer margin) would block it
        holds = []
        for poly in lifted:
            edges = np.stack([poly.vertices, np.roll(poly.vertices, -1, axis=0)], axis=1)
            holds.append(bool(_points_in_polygons(self.start[None], edges, np.zeros(len(edges), int), 1, 0.0)[0]))
        lifted = [p for p, h in zip(lifted, holds, strict=True) if not h]
        graph = self.visibility(lifted, usable_only=True)
        node, dist = graph.node, graph.dist
        edge, own, count = graph.edges, graph.owner, graph.n_polygons
        # the last leg: to the nearest point of the goal's inner polygons, if visible
        reach = np.flatnonzero(np.isfinite(dist))
        if not len(reach):
            return None
        feet = self._goal_feet(node[reach], goal_polys)
        leg_free = ~_blocked(node[reach], feet, edge, own, count, self.eps)
        total = np.where(leg_free, dist[reach] + np.linalg.norm(feet - node[reach], axis=1), np.inf)
        order = np.argsort(total)
        for pick in order[:8]:
            if not np.isfinite(total[pick]):
                break
            path = np.concatenate([graph.route(int(reach[pick])), feet[pick][None]])
            if np.all(self.certify_free(path[:-1], path[1:])) and self._in_goal(path[-1:])[0]:
                return path
        return None

    def _goal_feet(self, points: np.ndarray, goal_polys: list[_Polygon]) -> np.ndarray:
        """(N, 2) the nearest point of the goal's inner polygons (their nearest copies) to each point."""
        goal_edges = np.concatenate(
            [np.stack([p.vertices, np.roll(p.vertices, -1, axis=0)], axis=1) for p in goal_polys]
        )
        a, b = goal_edges[:, 0], goal_edges[:, 1]
        shift = self.diff(points[:, None, :], a[None]) - (a[None] - points[:, None, :])
        foot_d = _point_segment_distance(points[:, None, :], a[None] + shift, b[None] + shift)
        best = np.argmin(foot_d, axis=1)
        rows = np.arange(len(points))
        aa, bb = a[best] + shift[rows, best], b[best] + shift[rows, best]
        seg = bb - aa
        t = np.clip(_dot(points - aa, seg) / np.maximum(_dot(seg, seg), 1e-300), 0, 1)
        return aa + t[:, None] * seg

    def from_route(self, route: np.ndarray, cones: np.ndarray) -> np.ndarray | None:
        """A certified path along the lower bound's relaxed route (its polygon vertices pushed out
        of the hazards along their bisectors until every segment certifies), tightened; None if
        no push up to a few cells certifies."""
        goal_polys = self.goal_polygons()
        unit = cones / np.maximum(np.linalg.norm(cones, axis=2, keepdims=True), 1e-300)
        outward = -(unit[:, 0] + unit[:, 1])
        norm = np.linalg.norm(outward, axis=1, keepdims=True)
        outward = np.where(np.isfinite(norm) & (norm > 1e-12), outward / np.where(norm > 0, norm, 1.0), 0.0)
        for push in (0.25, 0.5, 1.0, 2.0, 4.0):
            body = route + push * float(self.h.min()) * outward
            body[0] = self.start
            end = self._goal_feet(body[-1:], goal_polys)
            path = np.concatenate([body, end])
            if np.all(self.certify_free(path[:-1], path[1:])) and self._in_goal(path[-1:])[0]:
                return self._tighten(path)
        return None

    def goal_polygons(self) -> list[_Polygon]:
        if not hasattr(self, "_goal_polys"):
            self._goal_polys = self.polygons(self.goal, self.goal.value(self.samples), inner=True)
        return self._goal_polys

    def _in_goal(self, q: np.ndarray) -> np.ndarray:
        return self.goal.value(q) < -self.tol

    def _first_entry(self, p: np.ndarray, e: np.ndarray) -> np.ndarray:
        """(N, 2) the first point found inside the goal on each segment p -> e (e inside)."""
        samples = 64
        t = np.linspace(0, 1, samples + 1)
        x = p[:, None, :] + t[None, :, None] * (e - p)[:, None, :]
        inside = self.goal.value(x) < -self.tol
        inside[:, -1] = True
        first = np.argmax(inside, axis=1)
        lo = t[np.maximum(first - 1, 0)]
        hi = t[first]
        lo = np.where(first == 0, 0.0, lo)
        for _ in range(32):
            mid = 0.5 * (lo + hi)
            m_in = self._in_goal(p + mid[:, None] * (e - p))
            hi = np.where(m_in, mid, hi)
            lo = np.where(m_in, lo, mid)
        return p + hi[:, None] * (e - p)

    def _tighten(self, path: np.ndarray) -> np.ndarray:
        """Pull a certified path tight: every accepted move keeps it certified."""

        def length(p: np.ndarray) -> float:
            return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())

        for round_ in range(_ROUNDS):
            start = length(path)
            if round_:
                path = self._insert_midpoints(path)
            path = self._end(path)
            for _ in range(_SWEEPS):
                before = length(path)
                for parity in (1, 2):
                    path = self._relax(path, parity)
                path = self._merge(path)
                if before - length(path) < 1e-9 * (1 + before):
                    break
            path = self._end(path)
            if round_ and start - length(path) < 1e-9 * (1 + start):
                break
        return path

    def _insert_midpoints(self, path: np.ndarray) -> np.ndarray:
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        split = seg > 2 * float(self.h.max())
        out = [path[0]]
        for k in range(len(seg)):
            if split[k]:
                out.append(0.5 * (path[k] + path[k + 1]))
            out.append(path[k + 1])
        return np.array(out)

    def _merge(self, path: np.ndarray) -> np.ndarray:
        """Drop interior vertices whose neighbours see each other (alternate ones at a time)."""
        for parity in (1, 2):
            if len(path) < 3:
                return path
            idx = np.arange(parity, len(path) - 1, 2)
            if not len(idx):
                continue
            ok = self.certify_free(path[idx - 1], path[idx + 1])
            path = np.delete(path, idx[ok], axis=0)
        return path

    def _relax(self, path: np.ndarray, parity: int) -> np.ndarray:
        """Move alternate interior vertices, each to the shortest of its certified candidates:
        toward its neighbours' midpoint, or along either of its segments toward that neighbour
        (fractions 1, 1/2, ... 1/2^14 of the way)."""
        idx = np.arange(parity, len(path) - 1, 2)
        if not len(idx):
            return path
        before, here, after = path[idx - 1], path[idx], path[idx + 1]
        lams = 0.5 ** np.arange(15)
        targets = np.stack([0.5 * (before + after), after, before], axis=1)  # (n, 3, 2)
        new = here[:, None, None, :] + lams[None, None, :, None] * (targets - here[:, None, :])[:, :, None, :]
        new = new.reshape(len(idx), -1, 2)  # (n, 45, 2)
        old_len = np.linalg.norm(here - before, axis=1) + np.linalg.norm(after - here, axis=1)
        new_len = np.linalg.norm(new - before[:, None], axis=2) + np.linalg.norm(after[:, None] - new, axis=2)
        better = new_len < old_len[:, None] - 1e-15
        rows, cols = np.nonzero(better)
        if not len(rows):
            return path
        kind = cols // len(lams)
        # sliding along a segment keeps that segment's remainder, already certified
        ok_a = np.where(kind == 2, True, False)
        ok_b = np.where(kind == 1, True, False)
        need_a, need_b = ~ok_a, ~ok_b
        cand = new[rows, cols]
        ok_a[need_a] = self.certify_free(before[rows[need_a]], cand[need_a])
        ok_b[need_b] = self.certify_free(cand[need_b], after[rows[need_b]])
        ok = ok_a & ok_b
        score = np.full(better.shape, np.inf)
        score[rows[ok], cols[ok]] = new_len[rows[ok], cols[ok]]
        best = np.argmin(score, axis=1)
        move = np.isfinite(score[np.arange(len(idx)), best])
        out = path.copy()
        out[idx[move]] = new[np.flatnonzero(move), best[move]]
        return out

    def _end(self, path: np.ndarray) -> np.ndarray:
        """Shorten the last leg to its first entry into the goal, then slide its end along the
        goal's boundary to the nearest point seen from the last vertex."""
        p, e = path[-2], path[-1]
        e = self._first_entry(p[None], e[None])[0]
        base = e - p
        dist0 = float(np.linalg.norm(base))
        if dist0 <= 0:
            return np.concatenate([path[:-1], e[None]])
        angle0 = math.atan2(base[1], base[0])
        best, best_len = e, dist0
        width = 0.25
        for _ in range(6):
            angles = angle0 + np.linspace(-width, width, 17)
            dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
            far = p + 1.5 * dist0 * dirs
            hit = self._ray_hits(p, far)
            lengths = np.where(np.isfinite(hit[:, 0]), np.linalg.norm(hit - p, axis=1), np.inf)
            order = np.argsort(lengths)
            for k in order[:3]:
                if lengths[k] >= best_len or not np.isfinite(lengths[k]):
                    break
                if self.certify_free(p[None], hit[k][None])[0] and self._in_goal(hit[k][None])[0]:
                    best, best_len = hit[k], float(lengths[k])
                    angle0 = float(angles[k])
                    break
            width /= 8
        return np.concatenate([path[:-1], best[None]])

    def _ray_hits(self, p: np.ndarray, far: np.ndarray) -> np.ndarray:
        """(N, 2) the first point inside the goal along p -> far[i] (NaN where none is seen)."""
        samples = 128
        t = np.linspace(0, 1, samples + 1)
        x = p[None, None, :] + t[None, :, None] * (far - p)[:, None, :]
        inside = self.goal.value(x) < -self.tol
        seen = inside.any(axis=1)
        out = np.full(far.shape, np.nan)
        rows = np.flatnonzero(seen)
        if len(rows):
            first = np.argmax(inside[rows], axis=1)
            ends = x[rows, first]
            out[rows] = self._first_entry(np.broadcast_to(p, ends.shape).copy(), ends)
        return out

    def lower(self, upper_length: float) -> tuple[float, np.ndarray, np.ndarray]:
        """The relaxed problem's optimum: no longer than the true one (see the module docstring)."""
        polygons = []
        # one polygon per link of a union: a union's traced boundary cuts across the notches where
        # two links' preimages cross (outside both), so it could not be certified inside
        for shape in [m for h in self.hazards for m in getattr(h, "members", [h])]:
            polygons += self.polygons(shape, shape.value(self.samples), inner=True)
        half = upper_length + 2 * float(self.h.max())
        lifted = self.lifted(polygons, self.start, half)
        kept = []
        for poly in lifted:
            edges = np.stack([poly.vertices, np.roll(poly.vertices, -1, axis=0)], axis=1)
            if not _points_in_polygons(self.start[None], edges, np.zeros(len(edges), int), 1, -1.0)[0]:
                kept.append(poly)
        graph = self.visibility(kept, usable_only=False)
        reach = np.flatnonzero(np.isfinite(graph.dist))
        totals = self._goal_legs(reach, graph)
        best = int(reach[np.argmin(totals)])
        # the route's nodes, with their polygon corners (for the upper bound's second guess)
        nodes = [best]
        while nodes[-1] != 0:
            nodes.append(int(graph.pred[nodes[-1]]))
        nodes = nodes[::-1]
        cones = np.stack([graph.to_prev[nodes], graph.to_next[nodes]], axis=1)
        return float(np.min(totals)), graph.node[nodes], cones

    def _goal_boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The lattice cells that may meet the goal's preimage, and within them a finer cover.

        Returns the cells' centres (C, 2), a mask (C, R*R) of their ``_REFINE`` x ``_REFINE``
        sub-cells that may meet it (all True for cells certified inside the goal), and the
        sub-cells' offsets from their cell's centre (R*R, 2). Every point of the preimage lies
        in a kept sub-cell.
        """
        low, high = self.goal_cells
        centres = self.samples.reshape(-1, 2)
        maybe = low <= 0
        cells = centres[maybe]
        sub = self.h / 2 / _REFINE
        offsets = (np.arange(_REFINE) - (_REFINE - 1) / 2) * 2
        grid = np.stack(np.meshgrid(offsets, offsets, indexing="ij"), -1).reshape(-1, 2) * sub
        keep = np.ones((len(cells), len(grid)), dtype=bool)
        unsure = ~(high[maybe] < 0)
        if unsure.any():
            fine = (cells[unsure][:, None, :] + grid[None]).reshape(-1, 2)
            keep[unsure] = (self.cell_bounds(fine, sub, self.goal)[0] <= 0).reshape(-1, len(grid))
        used = keep.any(axis=1)
        return cells[used], keep[used], grid

    def _goal_legs(self, nodes: np.ndarray, graph: _Graph) -> np.ndarray:
        """(N,) lower bounds on (distance from the start) + (the last leg) for the graph's nodes.

        The last leg of a shortest relaxed path leaves its last vertex tangentially (like every
        edge of it) in a straight line that crosses no polygon, to a point of the goal's
        preimage. So it is at least the distance to the nearest kept sub-cell (see
        ``_goal_boxes``, with the copies a period away) whose cell is not excluded: a cell is
        excluded when the directions to its four corners all point into the vertex's interior
        angle (or all out of its opposite), or when the segments to its four corners all cross
        one polygon edge properly (the cell then lies in that edge's convex shadow, and a proper
        crossing of an edge passes through the polygon), or all cross properly the chord between
        the two neighbours A, B of a polygon vertex w that lies strictly on the point's side of
        AB (to reach that chord a segment crosses the chain A-w-B properly or passes through w
        into the polygon, so the chord's convex shadow is hidden too). Nodes whose bound cannot
        beat the best found so far are skipped (left at inf).
        """
        points, base = graph.node[nodes], graph.dist[nodes]
        to_prev, to_next = graph.to_prev[nodes], graph.to_next[nodes]
        cells, keep, grid = self._goal_boxes()
        edges = graph.edges
        half, sub = self.h / 2, self.h / 2 / _REFINE
        shifts = [np.zeros(2)]
        for k in range(2):
            if self.wrap[k]:
                step = np.zeros(2)
                step[k] = self.period[k]
                shifts = [s + m * step for s in shifts for m in (-1, 0, 1)]
        corner_signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)

        def rect_distance(v: np.ndarray, centre: np.ndarray, width: np.ndarray) -> np.ndarray:
            return np.linalg.norm(np.maximum(np.abs(centre - v) - width, 0.0), axis=-1)

        lifted = []  # per point: the cells' copies (nearest and a period either way), their distances
        floor = np.full(len(points), np.inf)
        for n, v in enumerate(points):
            near = v + self.diff(v, cells)
            copies = np.concatenate([near + s for s in shifts])
            gap = rect_distance(v, copies, half)
            lifted.append((copies, gap))
            floor[n] = base[n] + gap.min()
        # the chords whose vertex bulges toward each point
        a, b = graph.chords[:, 0], graph.chords[:, 1]
        ab = b - a
        scale = self.eps * (np.linalg.norm(ab, axis=1) + 1.0)
        side_w = _cross(ab, graph.corners - a)
        bulging = []
        for v in points:
            side_v = _cross(ab, v - a)
            bulging.append(
                np.flatnonzero(((side_w > scale) & (side_v > scale)) | ((side_w < -scale) & (side_v < -scale)))
            )
        out = np.full(len(points), np.inf)
        best = np.inf
        tile = np.tile(keep, (len(shifts), 1))

        def hidden(n: int, centres: np.ndarray, width: np.ndarray) -> np.ndarray:
            v = points[n]
            corners = (centres[:, None, :] + corner_signs[None] * width).reshape(-1, 2)
            out = np.zeros(len(centres), dtype=bool)
            if not np.isnan(to_prev[n, 0]):
                d = corners - v
                cone = np.broadcast_to(to_prev[n], d.shape), np.broadcast_to(to_next[n], d.shape)
                out |= np.all(self._into(d, *cone).reshape(-1, 4), axis=1)
                out |= np.all(self._into(-d, *cone).reshape(-1, 4), axis=1)
            if len(edges):
                origin = np.broadcast_to(v, corners.shape)
                for segs in (edges, graph.chords[bulging[n]]):
                    if len(segs):
                        crossed = _proper_crossings(origin, corners, segs, self.eps)
                        out |= np.any(np.all(crossed.reshape(len(centres), 4, -1), axis=1), axis=1)
            return out

        for n in np.argsort(floor):
            if floor[n] >= best:
                break
            v = points[n]
            copies, gap = lifted[n]
            order = np.argsort(gap)
            leg = np.inf
            for s in range(0, len(order), 128):
                rows = order[s : s + 128]
                rows = rows[gap[rows] < leg]
                if not len(rows) or base[n] + gap[rows[0]] >= best:
                    break
                rows = rows[~hidden(n, copies[rows], half)]
                if not len(rows):
                    continue
                # the visible cells' kept sub-cells, nearest first, each tested in turn
                centres = (copies[rows][:, None, :] + grid[None])[tile[rows]]
                d = rect_distance(v, centres, sub)
                sub_order = np.argsort(d)
                for t in range(0, len(sub_order), 256):
                    pick = sub_order[t : t + 256]
                    pick = pick[d[pick] < leg]
                    if not len(pick):
                        break
                    seen = ~hidden(n, centres[pick], sub)
                    if seen.any():
                        leg = min(leg, float(d[pick[np.argmax(seen)]]))
                        break
            out[n] = base[n] + leg
            best = min(best, out[n])
        return out

    def finish(self, path: np.ndarray) -> np.ndarray:
        """The path in normalised coordinates, cut so that no wrapped step reaches half a period."""
        out = [path[0]]
        for a, b in zip(path[:-1], path[1:], strict=True):
            span = np.abs(b - a)
            pieces = int(np.max(np.where(self.wrap, np.ceil(span / (0.4 * np.where(self.wrap, self.period, 1.0))), 1)))
            for k in range(1, max(pieces, 1) + 1):
                out.append(a + (b - a) * k / max(pieces, 1))
        return self.space.normalize(np.array(out))


def grid_optimal_path(robot: Any, cells: int | Sequence[int] = DEFAULT_CELLS, *, links: bool = True) -> OptimalPath:
    """The shortest hazard-free path of a 2-D robot from its start to its goal, bracketed.

    See the module docstring for the method and why both bounds hold.

    Args:
        robot: a Robot (or any object with ``space`` of dimension 2, ``start``, ``goal``,
            ``hazards``, ``workspace`` and ``classify``) whose workspace map is the identity
            (a point robot, e.g. PuddleWorld) or a planar two-link chain (the Reacher).
        cells: lattice samples along the state space's longest axis (the others in proportion),
            or a pair (samples per axis), each in [16, 4096]. The error bound shrinks roughly
            as 1/cells; the time grows roughly as cells.
        links: whether every geom of the arm must keep out of the hazards (read from
            ``robot.model``, MuJoCo; the default, as the robots' hazard test counts every geom),
            or only the workspace point (the fingertip: the original reference). The goal is
            always the workspace point's. Nothing changes for a point robot.

    Returns:
        An OptimalPath: ``path`` (K, 2) a feasible path in normalised states (every straight
        segment certified to avoid every hazard, its end inside the goal), ``length`` its
        length (an upper bound), ``lower_bound`` a rigorous lower bound, ``exact`` False (and
        True, with length 0, when the start already lies in the goal).

    Raises:
        ConfigurationError: the state space is not 2-D, the workspace map or a region is not one
            this handles, ``cells`` is not valid, the start lies inside a hazard, the goal cannot
            be reached, or no path could be certified at this resolution (raise ``cells``); with
            ``links``, the robot has no MuJoCo model, or its arm is not a planar chain of
            capsules and spheres that MuJoCo's forward kinematics confirms.
    """
    problem = _Problem(robot, cells, links)
    start = problem.start[None]
    touching = [name for c in problem.hazards for name in c.touching(problem.start)]
    if touching:
        what = "the fingertip" if not links or problem.kin.identity else f"the arm's {', '.join(sorted(set(touching)))}"
        raise ConfigurationError(
            f"the start {tuple(problem.start.tolist())} lies inside a hazard ({what} touches one); move it"
        )
    if problem.goal.value(start)[0] < 0:
        return OptimalPath(start, 0.0, 0.0, True)
    problem.reachable()
    path = problem.upper()
    length = _length(path)
    lower, route, cones = problem.lower(length)
    other = problem.from_route(route, cones)
    if other is not None and _length(other) < length:
        path, length = other, _length(other)
    return OptimalPath(problem.finish(path), length, min(lower, length), False)


def _length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
