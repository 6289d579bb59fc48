"""Diverging simulations: refused, counted, never in the tree or D, and the run goes on."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from rrtpi_mj import RRTPI
from rrtpi_mj.controllers.pd import PDController
from rrtpi_mj.domains import Box, PuddleWorld, Terminal
from rrtpi_mj.domains.base import StateSpace

# MuJoCo appends each of these warnings to MUJOCO_LOG.TXT in the working directory: keep it in tmp_path.
pytestmark = pytest.mark.usefixtures("mujoco_log_in_tmp")

# A point mass on two slide joints with position servos, and a wall across x = 50 whose
# contact is a direct stiffness of 1e13 N/m: any touch accelerates the mass past MuJoCo's
# 1e10 limit, which warns ("Nan, Inf or huge value in QACC") and resets the simulation.
UNSTABLE_WALL = """
<mujoco>
  <option timestep="0.01" integrator="implicitfast"><flag refsafe="disable"/></option>
  <worldbody>
    <geom name="wall" type="box" pos="50 50 1" size="1 50 2" solref="-1e13 -1"/>
    <body name="mass" pos="0 0 1">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <geom type="sphere" size="1" mass="1"/>
    </body>
  </worldbody>
  <actuator>
    <position joint="x" kp="1600" kv="92"/>
    <position joint="y" kp="1600" kv="92"/>
  </actuator>
</mujoco>
"""

# Gains chosen to diverge: kp integrated explicitly at kp dt^2 = 100 grows every motion.
UNSTABLE_GAINS = UNSTABLE_WALL.replace('kp="1600" kv="92"', 'kp="1e6" kv="1"').replace(
    '<geom name="wall" type="box" pos="50 50 1" size="1 50 2" solref="-1e13 -1"/>', ""
)

SPACE = StateSpace((0.0, 0.0), (100.0, 100.0))


def world_with(xml: str, step: float = 6.0) -> PuddleWorld:
    model = mujoco.MjModel.from_xml_string(xml)
    controller = PDController(model, SPACE, step, np.array([0, 1]), horizon=30)
    return PuddleWorld(start=(40.0, 50.0), goal=Box((90, 90), (100, 100)), controller=controller)


def test_touching_the_wall_diverges_and_is_refused(capfd):
    world = world_with(UNSTABLE_WALL)
    starts = np.array([[46.0, 50.0], [40.0, 50.0], [46.0, 20.0], [20.0, 20.0]])
    targets = np.array([[55.0, 50.0], [34.0, 50.0], [52.0, 20.0], [25.0, 25.0]])
    out = world.extend(starts, targets, np.random.default_rng(0))
    np.testing.assert_array_equal(out.diverged, [True, False, True, False])
    np.testing.assert_array_equal(out.valid, [False, True, False, True])
    assert np.all(np.isfinite(out.next_states)) and np.all(np.isfinite(out.rewards))
    # MuJoCo itself saw the instability and said so.
    assert "The simulation is unstable" in capfd.readouterr().err
    # Without our check the reset would have looked like a motion to qpos0 = (0, 0).
    path = world.controller.move(starts[:1], targets[:1], np.random.default_rng(0))
    assert np.all(np.isnan(path[0]))


@pytest.mark.parametrize("batch", [1, 64])
def test_a_run_through_bad_physics_goes_on_and_keeps_it_out_of_the_tree(batch):
    world = world_with(UNSTABLE_WALL)
    result = RRTPI(world, samples=400, seed=0, particles=3000, batch=batch).run(2)
    diverged = [h.diverged_extensions for h in result.history]
    assert all(d > 0 for d in diverged), diverged
    assert all(h.failed_extensions >= h.diverged_extensions for h in result.history)
    assert all(len(t) == 401 for t in result.trees)
    for tree in result.trees:
        d = tree.experience()
        for states in (tree.states, d.states, d.next_states):
            assert np.all(np.isfinite(states))
            # No node or tuple is in or behind the wall: the mass cannot cross it.
            assert np.all(states[:, 0] < 49.0)
        edges = np.linalg.norm(tree.states[1:] - tree.states[tree.parents[1:]], axis=1)
        assert edges.max() <= world.step * 1.001
        np.testing.assert_array_equal(world.classify(tree.states), tree.terminal)
    assert np.all(np.isfinite(result.value(result.trees[-1].states)))


def test_gains_that_diverge_everywhere_stall_with_a_clear_error():
    world = world_with(UNSTABLE_GAINS, step=1.0)
    out = world.extend(
        np.array([[10.0, 10.0]] * 3), np.array([[11.0, 10.0], [10, 11], [9, 9]]), np.random.default_rng(0)
    )
    assert np.all(out.diverged) and not out.valid.any()
    from rrtpi_mj.errors import RRSTStalledError

    with pytest.raises(RRSTStalledError, match="drew"):
        from rrtpi_mj.rrst import construct_rrst

        construct_rrst(world, world.space.sample_uniform, 5, np.random.default_rng(0), max_draws=50)
    assert Terminal.NONE == 0


def test_a_reset_in_the_only_step_is_seen():
    """With horizon 1 the clock cannot show MuJoCo's reset; the state at rest at qpos0 does."""
    model = mujoco.MjModel.from_xml_string(UNSTABLE_WALL)
    controller = PDController(model, SPACE, 6.0, np.array([0, 1]), horizon=1)
    world = PuddleWorld(start=(40.0, 50.0), goal=Box((90, 90), (100, 100)), controller=controller)
    out = world.extend(
        np.array([[49.5, 50.0], [20.0, 20.0]]), np.array([[52.0, 50.0], [25.0, 20.0]]), np.random.default_rng(0)
    )
    np.testing.assert_array_equal(out.diverged, [True, False])
    np.testing.assert_array_equal(out.valid, [False, True])


def test_an_empty_batch_is_empty():
    world = world_with(UNSTABLE_WALL)
    out = world.extend(np.empty((0, 2)), np.empty((0, 2)), np.random.default_rng(0))
    assert out.next_states.shape == (0, 2) and len(out.valid) == 0
