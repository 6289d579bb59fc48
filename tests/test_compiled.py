"""The compiled kernels against the plain numpy code they replace, on random inputs.

Decisions (terminal codes, validity, nearest nodes, tree walks over integers) must be equal;
floats within a tolerance (the two paths are written to round alike, but a CPU may round a
numpy vector differently)."""

from __future__ import annotations

import numpy as np
import pytest
from worlds import small_world

from rrtpi_mj import compiled
from rrtpi_mj.domains import Box, Capsule, Disc, PuddleWorld, Terminal
from rrtpi_mj.domains.robot import Robot
from rrtpi_mj.nearest import nearest_reference
from rrtpi_mj.policy import GreedyPolicy
from rrtpi_mj.rrst import Tree
from rrtpi_mj.rrtpi import best_leaf

WORLDS = {
    "small": lambda c: small_world(c),
    "classic": lambda c: PuddleWorld.preset("classic", controller=c, step=3.0),
    "discs": lambda c: PuddleWorld(
        start=(5, 5),
        puddles=[Disc((30, 30), 12), Capsule((60, 10), (60, 10), 5), Box((0, 80), (40, 120))],
        goal=Disc((90, 90), 8),
        controller=c,
        step=7.0,
    ),
}


def random_motions(world, rng, n):
    low, high = np.asarray(world.space.low), np.asarray(world.space.high)
    states = rng.uniform(low - 0.02 * world.step, high + 0.02 * world.step, size=(n, 2))
    targets = rng.uniform(low - world.step, high + world.step, size=(n, 2))
    targets[: n // 10] = states[: n // 10]  # motions that do not move
    targets[n // 10 : n // 5] = states[n // 10 : n // 5] + rng.normal(0, 1e-4, (n // 10, 2))
    return states, targets


def assert_same_transition(a, b):
    for field in ("terminal", "valid", "diverged"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    np.testing.assert_allclose(a.next_states, b.next_states, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.rewards, b.rewards, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", list(WORLDS))
def test_kinematic_extension_equals_the_numpy_path(name):
    world = WORLDS[name]("kinematic")
    assert world.straight_line_model is not None
    rng = np.random.default_rng(1)
    states, targets = random_motions(world, rng, 4000)
    out, ref = world.extend(states, targets, rng), Robot.extend(world, states, targets, rng)
    assert_same_transition(out, ref)
    assert len(np.unique(ref.terminal)) == 3 and 0 < ref.valid.mean() < 1  # every outcome met
    # A row alone is the row in the batch.
    for i in range(0, 4000, 397):
        alone = world.extend(states[i : i + 1], targets[i : i + 1], rng)
        assert (alone.terminal[0], alone.valid[0]) == (out.terminal[i], out.valid[i])


@pytest.mark.parametrize("name", ["small", "discs"])
def test_physics_extension_equals_the_numpy_path(name, monkeypatch):
    """The pd servo's extension: its motions, then bounds, region stops and validity compiled,
    against Robot.extend in numpy (with large setpoint noise)."""
    world = WORLDS[name]("pd")
    world = world.with_options(noise_std=2.0 * world.step)
    rng = np.random.default_rng(6)
    states, targets = random_motions(world, rng, 300)
    states = np.clip(states, world.space.low, world.space.high)
    noise = rng.standard_normal((300, 2))
    noise[:30] = 0.0  # toward the state itself, without noise: no move, invalid
    out = world.extend(states, targets, rng, noise=noise)
    monkeypatch.setattr(world, "stop", world.terminals.stop)
    ref = Robot.extend(world, states, targets, rng, noise=noise)
    assert_same_transition(out, ref)
    assert not ref.valid.all() and ref.valid.any()


@pytest.mark.parametrize("name", list(WORLDS))
def test_region_stops_equal_the_numpy_path(name):
    """Polylines as the pd servo's substeps make them: RegionTerminals.stop in numpy and compiled."""
    world = WORLDS[name]("pd")
    rng = np.random.default_rng(2)
    low, high = np.asarray(world.space.low), np.asarray(world.space.high)
    starts = rng.uniform(low, high, size=(1500, 2))
    path = starts[:, None, :] + np.cumsum(rng.normal(0, world.step / 4, size=(1500, 31, 2)), axis=1)
    path = np.clip(path, low, high)
    out, ref = world.stop(path), world.terminals.stop(path)
    np.testing.assert_array_equal(out.codes, ref.codes)
    np.testing.assert_array_equal(out.segment, ref.segment)
    np.testing.assert_allclose(out.next_states, ref.next_states, rtol=0, atol=1e-9)
    assert {0, 1, 2} <= set(np.unique(ref.codes).tolist())


def random_tree(rng, n):
    parents = np.array([-1, *(int(rng.integers(0, i)) for i in range(1, n))])
    terminal = np.where(rng.random(n) < 0.1, Terminal.GOAL, 0).astype(np.int8)
    terminal[0] = 0
    return Tree(states=rng.uniform(0, 10, (n, 2)), parents=parents, rewards=rng.normal(size=n), terminal=terminal)


def test_tree_walks_equal_the_paths():
    rng = np.random.default_rng(3)
    tree = random_tree(rng, 300)
    depths, costs = tree.depths(), tree.costs()
    for node in range(0, 300, 7):
        path = tree.path(node)
        assert depths[node] == len(path) - 1
        assert costs[node] == pytest.approx(-tree.rewards[path[1:]].sum(), abs=1e-9)


def test_goal_shortest_is_the_shortest_goal_path():
    rng = np.random.default_rng(4)
    world = small_world("kinematic")
    tree = random_tree(rng, 300)
    goals = np.flatnonzero(tree.terminal == Terminal.GOAL)
    lengths = [world.space.path_length(tree.states[tree.path(g)]) for g in goals]
    assert best_leaf(tree, np.zeros(len(tree)), "goal-shortest", world.space) == goals[int(np.argmin(lengths))]


@pytest.mark.parametrize("wrap", [False, True])
def test_the_policy_s_nearest_nodes_are_the_brute_force_ones(wrap):
    from rrtpi_mj.domains import Reacher

    world = Reacher.preset("easy") if wrap else small_world("kinematic")
    rng = np.random.default_rng(5)
    nodes = world.space.sample_uniform(700, rng)
    policy = GreedyPolicy(world, lambda s: np.zeros(len(s)), nodes=nodes, node_candidates=6)
    states = world.space.sample_uniform(40, rng)
    states[:5] = nodes[:5]  # a node at the state itself is not a candidate
    for state in states:
        _, ids = nearest_reference(nodes, state[None], world.space.period, k=6, beyond=world.min_move)
        np.testing.assert_array_equal(policy.nearest_nodes(state), nodes[np.sort(ids[0])])


def test_the_cache_directory_falls_back_to_a_temporary_one(monkeypatch, tmp_path):
    monkeypatch.setattr(compiled.tempfile, "gettempdir", lambda: str(tmp_path))
    environ = {"NUMBA_CACHE_DIR": "/mine"}
    assert compiled.cache_dir_fallback(environ) is None and environ == {"NUMBA_CACHE_DIR": "/mine"}
    monkeypatch.setattr(compiled, "_writable", lambda path: False)  # a read-only package and home
    environ = {"XDG_CACHE_HOME": "/nowhere"}
    found = compiled.cache_dir_fallback(environ)
    assert found is not None and environ["NUMBA_CACHE_DIR"] == found and found.startswith(str(tmp_path))
    monkeypatch.setattr(compiled, "_writable", lambda path: "numba" in str(path))  # the user cache works
    assert compiled.cache_dir_fallback({}) is None


def test_servo_motions_equal_the_numpy_reference():
    """What PDController.simulate makes of a rollout: the joints' path, NaN where it diverged
    (non-finite, a clock reset, at rest at qpos0), compiled and in numpy."""
    from rrtpi_mj.compiled import servo

    controller = small_world("pd").controller
    rng = np.random.default_rng(7)
    n, h = 60, controller.horizon
    nstate = controller._nstate
    out = rng.uniform(0, 20, (n, h, nstate))
    out[:, :, 0] = controller._template[0] + controller.model.opt.timestep * np.arange(1, h + 1)
    out[5:10, 7, 1] = np.nan  # non-finite
    out[10:15, 3, 0] = 0.0  # the clock reset mid-way
    cols = controller._qpos_offset + controller.qpos_adr
    out[15:20, -1, cols] = controller.model.qpos0[controller.qpos_adr]  # at rest at qpos0 ...
    out[15:20, -1, controller._qvel_offset : controller._qvel_offset + controller.model.nv] = 0.0
    states = rng.uniform(0, 20, (n, 2))
    start = states.copy()
    start[17:20] = controller.model.qpos0[controller.qpos_adr]  # ... which is a reset only from elsewhere
    bad = np.zeros(n, dtype=bool)
    bad[20:22] = True
    path = np.empty((n, h + 1, 2))
    args = (cols, controller._qvel_offset, controller.model.nv, float(controller._template[0]))
    qpos0 = controller.model.qpos0[controller.qpos_adr]
    count = servo.servo_motions(out, states, start, bad, *args, float(controller.model.opt.timestep), qpos0, path)
    ref = controller._motions(out, states, start, bad)
    np.testing.assert_array_equal(np.isnan(path), np.isnan(ref))
    np.testing.assert_allclose(path[~np.isnan(ref)], ref[~np.isnan(ref)], rtol=0, atol=0)
    assert count == 5 + 5 + 2 + 2 == np.isnan(ref[:, 0, 0]).sum()


def test_caches_compiled_from_other_sources_are_emptied(tmp_path):
    """A cache directory whose stamp names other kernel sources (or none) is emptied once and
    stamped; one stamped with these sources is left alone; an unwritable one is skipped."""

    class Cache:
        def __init__(self, path):
            self._cache_path = str(path)
            self.flushed = 0

        def flush(self):
            self.flushed += 1

    class Dispatcher:
        def __init__(self, path):
            self._cache = Cache(path)

    kernels = [Dispatcher(tmp_path / "a"), Dispatcher(tmp_path / "a"), Dispatcher(tmp_path / "b")]
    digest = compiled.sources_digest()
    assert len(digest) == 64 and digest == compiled.sources_digest()
    compiled._drop_stale_caches(kernels, digest)  # no stamps yet
    assert [k._cache.flushed for k in kernels] == [1, 1, 1]
    assert (tmp_path / "a" / compiled.STAMP).read_text().strip() == digest
    compiled._drop_stale_caches(kernels, digest)  # stamped with these sources
    assert [k._cache.flushed for k in kernels] == [1, 1, 1]
    (tmp_path / "b" / compiled.STAMP).write_text("an older version\n")
    compiled._drop_stale_caches(kernels, digest)
    assert [k._cache.flushed for k in kernels] == [1, 1, 2]
    blocked = tmp_path / "file"
    blocked.write_text("")
    compiled._drop_stale_caches([Dispatcher(blocked / "c")], digest)  # cannot be written: skipped
