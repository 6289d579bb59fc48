"""The visibility graph over the polygons' convex vertices, searched from the start with Dijkstra.

An edge must be tangent to the polygon at each vertex it joins (a shortest path needs no other),
and is dropped only where it certainly crosses a polygon's interior (a proper crossing of an
edge, or a midpoint strictly inside): each test errs only toward "visible".
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from rrtpi_mj.optimal_grid.geometry import Polygon, blocked, cross
from rrtpi_mj.optimal_grid.problem import Problem


class Graph(NamedTuple):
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


def visibility_graph(problem: Problem, polygons: list[Polygon], *, usable_only: bool) -> Graph:
    """Shortest distances from the start over the visibility graph of the polygons' convex
    vertices (only the usable ones within the bounds, with ``usable_only``). An edge must be
    tangent to the polygon at each vertex it joins (a shortest path needs no other), and is
    dropped only where ``blocked`` is certain it crosses a polygon's interior."""
    nodes, prev, nxt = [problem.start[None]], [np.full((1, 2), np.nan)], [np.full((1, 2), np.nan)]
    edges, owner, chords, tips = [], [], [], []
    for number, poly in enumerate(polygons):
        v = poly.vertices
        before, after = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
        convex = cross(v - before, after - v) > 0
        if usable_only:
            convex &= poly.usable & problem.in_bounds(v)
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
    ok = tangent(problem, d, to_prev[i], to_next[i]) & tangent(problem, d, to_prev[j], to_next[j])
    i, j = i[ok], j[ok]
    free = ~blocked(node[i], node[j], edge, own, len(polygons), problem.eps)
    i, j = i[free], j[free]
    weight = np.maximum(np.linalg.norm(node[j] - node[i], axis=1), 1e-300)
    graph = coo_matrix((weight, (i, j)), shape=(size, size)).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    chord = np.concatenate(chords) if chords else np.zeros((0, 2, 2))
    tip = np.concatenate(tips) if tips else np.zeros((0, 2))
    return Graph(node, dist, pred, to_prev, to_next, edge, own, len(polygons), chord, tip)


def tangent(problem: Problem, d: np.ndarray, to_prev: np.ndarray, to_next: np.ndarray) -> np.ndarray:
    """Whether the line along d through a convex vertex stays out of the polygon nearby
    (NaN cones, the start's, always pass)."""
    return np.isnan(to_prev[:, 0]) | ~(into(problem, d, to_prev, to_next) | into(problem, -d, to_prev, to_next))


def into(problem: Problem, d: np.ndarray, to_prev: np.ndarray, to_next: np.ndarray) -> np.ndarray:
    """Whether direction d points strictly into a convex vertex's interior angle (False for NaN)."""
    scale = problem.eps * (np.linalg.norm(d, axis=-1) + 1.0)
    return (cross(to_next, d) > scale) & (cross(d, to_prev) > scale)
