"""Every compiled kernel called once on a tiny input: compiled into the cache, or loaded from it."""

from __future__ import annotations

import time

import numpy as np

from rrtpi_mj.compiled import compile_all, geom_bounds, growth, kdtree, planar, servo, trees
from rrtpi_mj.domains.base import Terminal
from rrtpi_mj.regions import Box, Capsule, Disc
from rrtpi_mj.state_space import StateSpace

__all__ = ["warm_up"]


def warm_up() -> float:
    """Compile (or load from the cache) every kernel, by calling each on a tiny input; the seconds
    it took. A first run on a machine compiles (seconds; ``scripts/bench.py`` reports it), later
    ones load the cache (milliseconds). Run it once where a first tree must not wait for the
    compiler, e.g. when building a container: ``python -m rrtpi_mj.compiled``.
    """
    started = time.perf_counter()
    compile_all()

    rng = np.random.default_rng(0)
    points = rng.uniform(0, 1, (40, 2))
    forest = kdtree.empty_forest(2, np.array([np.inf, 1.0]), 64, leafsize=4, buffer_size=8, growth=2)
    kdtree.add(forest, points)
    dist, ids = np.empty(3), np.empty(3, dtype=np.int64)
    kdtree.query_sq(forest, points[:3], dist, ids)
    kdtree.knn(forest, points[:3], 2, 0.0, np.empty((3, 2)), np.empty((3, 2), dtype=np.int64))
    kdtree.radius(forest, points[0], 0.3, 40, np.empty(40, dtype=np.int64))
    space = StateSpace((0.0, 0.0), (1.0, 1.0))
    regions = [(Box((0.8, 0.8), (1.0, 1.0)), Terminal.GOAL), (Disc((0.5, 0.5), 0.1), Terminal.HAZARD)]
    regions.append((Capsule((0.1, 0.9), (0.3, 0.9), 0.05), Terminal.HAZARD))
    model = planar.planar_model(space, step=0.1, min_move=1e-4, slack=1e-3, regions=regions, rewards=np.zeros(3))
    assert model is not None
    n = 8
    out = np.empty((n, 2)), np.empty(n, dtype=np.int8), np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)
    planar.extend_rows(model, points[:n], points[n : 2 * n], *out)
    planar.finish_rows(model, points[:n], np.stack([points[:n], points[n : 2 * n]], axis=1), *out)
    planar.stop_rows(model, np.stack([points[:n], points[n : 2 * n]], axis=1), out[0], out[1], np.empty(n, np.int64))
    rollout = rng.uniform(0, 1, (n, 3, 5))
    rollout[:, :, 0] = 0.01 * np.arange(1, 4)
    bad = np.zeros(n, dtype=np.bool_)
    servo.servo_motions(
        rollout, points[:n], points[:n], bad, np.array([1, 2]), 3, 2, 0.0, 0.01, np.zeros(2), np.empty((n, 4, 2))
    )
    _warm_geom_bounds()
    parents = np.arange(-1, n - 1)
    trees.depths(parents, np.empty(n, dtype=np.int64))
    trees.accumulate(parents, np.ones(n), np.empty(n))
    # the one-at-a-time loop and a round's settle, on a tree of one node
    states, tree_parents, rewards, codes = np.zeros((n, 2)), np.full(n, -1), np.zeros(n), np.zeros(n, dtype=np.int8)
    index = kdtree.empty_forest(2, np.full(2, np.inf), n, leafsize=4, buffer_size=8, growth=2)
    live = kdtree.empty_forest(2, np.full(2, np.inf), n, leafsize=4, buffer_size=8, growth=2)
    kdtree.add(index, states[:1])
    kdtree.add(live, states[:1])
    counters = np.array([1, 0, 0, 0, 0, 0], dtype=np.int64)
    live_node = np.zeros(n, dtype=np.int64)
    targets = np.ascontiguousarray(points[:4])
    growth.grow_straight(
        model, index, live, live_node, True, False, states, tree_parents, rewards, codes, counters, targets, 0, 3, 100
    )
    r = len(targets)
    t0_sq, t0_id = np.empty(r), np.empty(r, dtype=np.int64)
    kdtree.query_sq(index, targets, t0_sq, t0_id)
    flags = [np.zeros(r, dtype=np.bool_) for _ in range(5)]
    growth.settle_pass(
        index, live, live_node, True, False, 1e-4, 0.1, states, codes, targets, t0_sq, t0_id,
        np.full(r, np.nan), np.full(r, -1), flags[0], np.zeros((r, 2)), np.zeros((r, 2)), flags[1],
        np.zeros(r, dtype=np.int8), np.full(r, np.inf), np.zeros(r, dtype=np.int8), np.full(r, -1),
        np.zeros(r, dtype=np.int64), np.zeros((r, 2)), flags[2], flags[3], flags[4], np.zeros((r, 2)), 0,
    )  # fmt: skip
    return time.perf_counter() - started


#: a hinged box beside a fixed one and a floor: every kernel of ``geom_bounds`` and every rule
_BOXES = """
<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1" pos="0 0 -1"/>
    <geom name="wall" type="box" pos="1 0 0" size="0.1 0.1 0.1"/>
    <body name="arm">
      <joint name="hinge" type="hinge" axis="0 0 1"/>
      <geom name="link" type="box" pos="0.3 0 0" size="0.2 0.05 0.05"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0 0.3 0" size="0.02"/>
      <site name="tip" pos="0.5 0 0"/>
    </body>
  </worldbody>
</mujoco>
"""


def _warm_geom_bounds() -> None:
    import mujoco

    model = mujoco.MjModel.from_xml_string(_BOXES)
    data = mujoco.MjData(model)
    bounds = geom_bounds.bounds_model(model, data, model.qpos0.copy(), np.array([0]), 0, np.zeros(3), 0.1)
    assert bounds is not None
    geom_bounds.certify_rows(bounds, np.linspace(-3.0, 3.0, 8)[:, None], np.empty(8, dtype=np.int8))
    codes = np.full((2, 4), geom_bounds.UNSCANNED, dtype=np.int8)
    paths = np.linspace(-3.0, 3.0, 8).reshape(2, 4, 1)
    scanned, picks = np.zeros(2, dtype=np.int64), np.empty((2, 4), dtype=np.int64)
    geom_bounds.certify_ahead(bounds, paths, np.arange(2), scanned, codes, picks)
    frames = np.empty((model.nbody, 3)), np.empty((model.nbody, 3, 3))
    geom_bounds.forward_kinematics(bounds, model.qpos0.copy(), *frames)
