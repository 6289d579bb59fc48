"""Polygons traced round a hazard's or the goal's sampled preimage on the lattice, simplified with
certified chords, and their copies a period away along wrapped coordinates."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from rrtpi_mj.optimal_grid.geometry import Polygon, is_simple, point_segment_distance, signed_area
from rrtpi_mj.optimal_grid.problem import Problem

#: how far (in cells) a simplified polygon edge may stray from the traced points it replaces
_SIMPLIFY_TOLERANCE = 0.0625
#: how many traced points one simplified edge may replace at most
_SIMPLIFY_SPAN = 48


def trace_loops(mask: np.ndarray, wrap: Sequence[bool]) -> list[dict[str, np.ndarray]]:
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


def trace_polygons(
    problem: Problem, shape: Any, values: np.ndarray, *, inner: bool, extra: np.ndarray | None = None
) -> list[Polygon]:
    """Simple polygons traced round the sampled preimage of ``shape``.

    inner: vertices at depth ``-inner_level`` inside the region and edges certified inside it
        (for the lower bound); else vertices at clearance ``outer_level`` outside it and edges
        certified to avoid every hazard (for the upper bound's first guess).
    extra: lattice samples to count as inside as well (outer polygons: the cells the cell
        certificate cannot clear).
    """
    level = problem.inner_level if inner else problem.outer_level
    mask = values < level
    if extra is not None:
        mask |= extra
    loops = trace_loops(mask, tuple(bool(w) for w in problem.wrap))
    out = []
    for loop in loops:
        if np.any(loop["winding"] != 0):
            continue  # winds round a wrapped coordinate: not a polygon (left out)
        a = problem.low + loop["pixel"] * problem.h
        b = a + loop["step"] * problem.h
        points = _crossings(problem, a, b, shape, level, inner, loop["virtual"])
        fresh = np.any(points != np.roll(points, 1, axis=0), axis=1)
        points, virtual = points[fresh], loop["virtual"][fresh]
        if len(points) < 3 or signed_area(points) <= 0:
            continue  # a hole
        certify: Callable[[np.ndarray, np.ndarray], np.ndarray] = (
            functools.partial(problem.certify_inside, shape=shape)
            if inner
            else functools.partial(problem.certify_free, max_depth=0)
        )
        keep = _simplify(problem, points, certify, _SIMPLIFY_TOLERANCE if inner else 1.0)
        poly, usable = points[keep], ~virtual[keep]
        if not is_simple(poly):
            poly, usable = points, ~virtual
            if not is_simple(poly):
                continue
        if inner and not np.all(problem.certify_inside(poly, np.roll(poly, -1, axis=0), shape)):
            continue  # (never seen: every edge is certified by construction) left out, to be safe
        out.append(Polygon(poly, usable))
    return out


def _crossings(
    problem: Problem, a: np.ndarray, b: np.ndarray, shape: Any, level: float, inner: bool, virtual: np.ndarray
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
    problem: Problem, points: np.ndarray, certify: Callable[[np.ndarray, np.ndarray], np.ndarray], tolerance: float
) -> np.ndarray:
    """Indices of a subset of the closed loop's points: each dropped run is replaced by a chord
    that ``certify`` accepts and that strays at most ``tolerance`` cells from it."""
    k = len(points)
    tol = tolerance * float(problem.h.min())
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
        dev = point_segment_distance(closed[inner][None, :, :], closed[i][None, None, :], closed[cand][:, None, :])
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


def lifted_copies(problem: Problem, polygons: list[Polygon], centre: np.ndarray, half: float) -> list[Polygon]:
    """The polygons' copies, shifted by whole periods of the wrapped coordinates, that come
    within ``half`` of ``centre`` on each wrapped axis."""
    out = []
    for poly in polygons:
        lo, hi = poly.vertices.min(axis=0), poly.vertices.max(axis=0)
        shifts = []
        for k in range(2):
            if not problem.wrap[k]:
                shifts.append([0.0])
                continue
            p = problem.period[k]
            first = math.floor((centre[k] - half - hi[k]) / p)
            last = math.ceil((centre[k] + half - lo[k]) / p)
            near = [m * p for m in range(first, last + 1)]
            shifts.append([s for s in near if lo[k] + s <= centre[k] + half and hi[k] + s >= centre[k] - half])
        for s0 in shifts[0]:
            for s1 in shifts[1]:
                out.append(Polygon(poly.vertices + np.array([s0, s1]), poly.usable))
    return out
