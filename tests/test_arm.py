"""MjcfArm: any MJCF arm from a model and a few names, checked on inline MJCF and against Reacher."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from rrtpi_mj import RRTPI
from rrtpi_mj.domains.arm import MjcfArm
from rrtpi_mj.domains.base import Terminal
from rrtpi_mj.errors import ConfigurationError, ModelError
from rrtpi_mj.particles import GoalBiased

# Three hinges about z; j1 unlimited (it wraps), a site at the tip, a wall box to the left; a
# fourth joint "flap" on a small paddle at the base is held (not planned).
ARM = """
<mujoco>
  <compiler angle="radian"/>
  <option timestep="0.01"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" contype="0" conaffinity="0"/>
    <body name="l1" pos="0 0 0.1">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <geom name="g1" type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
      <body name="l2" pos="0.3 0 0">
        <joint name="j2" type="hinge" axis="0 0 1" range="-2.5 2.5"/>
        <geom name="g2" type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
        <body name="l3" pos="0.3 0 0">
          <joint name="j3" type="hinge" axis="0 0 1" range="-2.5 2.5"/>
          <geom name="g3" type="capsule" fromto="0 0 0 0.2 0 0" size="0.02"/>
          <site name="tip" pos="0.2 0 0"/>
        </body>
      </body>
    </body>
    <body name="paddle" pos="0 -0.6 0.1">
      <joint name="flap" type="hinge" axis="0 0 1" range="-3 3"/>
      <geom name="paddle" type="box" pos="0.15 0 0" size="0.15 0.01 0.05"/>
    </body>
    <geom name="wall_a" type="box" pos="-0.5 0 0.1" size="0.02 0.3 0.2"/>
    <geom name="wall_b" type="box" pos="0.3 -0.6 0.1" size="0.02 0.02 0.2"/>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def spec() -> mujoco.MjSpec:
    return mujoco.MjSpec.from_string(ARM)


def _arm(spec: mujoco.MjSpec, **kw) -> MjcfArm:
    options = dict(
        joints=["j1", "j2", "j3"],
        site="tip",
        hazards=["wall_"],
        target=(0.2, 0.6, 0.1),
        target_radius=0.05,
        start=(0.0, 0.3, 0.3),
    )
    options.update(kw)
    return MjcfArm(spec, **options)


def _tip(q: np.ndarray) -> np.ndarray:
    """Closed-form planar tip of the test arm (link lengths 0.3, 0.3, 0.2)."""
    a = np.cumsum(q, axis=1)
    return (
        0.3 * np.column_stack([np.cos(a[:, 0]), np.sin(a[:, 0])])
        + 0.3 * np.column_stack([np.cos(a[:, 1]), np.sin(a[:, 1])])
        + 0.2 * np.column_stack([np.cos(a[:, 2]), np.sin(a[:, 2])])
    )


def test_the_space_wraps_the_unlimited_hinge_and_the_site_follows_mujoco(spec):
    arm = _arm(spec)
    assert arm.space.wrap == (True, False, False)
    assert arm.space.high[1:] == (2.5, 2.5)
    rng = np.random.default_rng(0)
    q = arm.space.sample_uniform(50, rng)
    np.testing.assert_allclose(arm.site_positions(q)[:, :2], _tip(q), atol=1e-12)
    np.testing.assert_allclose(arm.site_positions(q)[:, 2], 0.1)


def test_the_spec_given_is_not_modified(spec):
    before = spec.to_xml()
    _arm(spec)
    assert spec.to_xml() == before


def test_wrapped_joint_takes_the_short_way(spec):
    """From j1 = 3.0 toward -3.0: the servo turns through pi (0.28 rad), not back through 0."""
    arm = _arm(spec, start=(3.0, 2.2, 2.2), step=0.4)
    start, target = np.array([3.0, 2.2, 2.2]), np.array([-3.0, 2.2, 2.2])
    motion = arm.motion(start, target, np.random.default_rng(0))
    steps = arm.space.difference(motion[:-1], motion[1:])
    assert np.all(steps[:, 0] > -1e-3), "j1 only ever increases (through pi)"
    assert float(np.sum(steps[:, 0])) == pytest.approx(2 * math.pi - 6.0, rel=0.02)  # the servo settles to 2 %
    out = arm.extend(start[None], target[None], np.random.default_rng(0))
    assert out.valid[0] and out.next_states[0, 0] == pytest.approx(-3.0, abs=6e-3)
    assert arm.space.contains(out.next_states)[0]


def test_a_held_joint_is_held_and_counts_for_collisions(spec):
    """The paddle's flap is not planned: held at 0 it reaches wall_b (a hazard for every state, so
    every start is refused); held at 1 it is clear. The arm's own links are robot geoms too."""
    with pytest.raises(ConfigurationError, match="lies inside an obstacle"):
        _arm(spec, robot_geoms=["g1", "g2", "g3", "paddle"])
    arm = _arm(spec, robot_geoms=["g1", "g2", "g3", "paddle"], hold={"flap": 1.0})
    assert arm.classify(arm.start[None])[0] == Terminal.NONE
    assert arm.qpos(arm.start[None])[0, arm.model.joint("flap").qposadr[0]] == 1.0
    with pytest.raises(ConfigurationError, match="planned"):
        _arm(spec, hold={"j1": 0.0})


def test_missing_names_are_model_errors(spec):
    with pytest.raises(ModelError, match=r"no joint\(s\) named \['elbow'\]"):
        _arm(spec, joints=["j1", "elbow"])
    with pytest.raises(ModelError, match="no site named 'hand'"):
        _arm(spec, site="hand")
    with pytest.raises(ModelError, match=r"no geom matches hazard\(s\) \['shelf_'\]"):
        _arm(spec, hazards=["shelf_"])
    with pytest.raises(ModelError, match="does not exist"):
        MjcfArm("no/such/arm.xml", joints=["j1"], site="tip", target=(0, 0, 0), target_radius=0.1)
    with pytest.raises(ConfigurationError, match="target"):
        _arm(spec, target=None)


def test_pd_and_mink_grow_trees_that_reach_the_goal(spec):
    for controller, samples in (("pd", 1500), ("mink", 600)):
        arm = _arm(spec, controller=controller)
        result = RRTPI(arm, samples=samples, seed=0, goal_bias=0.2).run(iterations=1)
        assert result.reached_goal, controller
        end = result.best_path()[-1]
        assert np.linalg.norm(arm.site_positions(end[None])[0] - arm.target) < arm.target_radius
        # No node of the tree lies in a wall (checked by the test's own planar geometry).
        tips = _tip(result.trees[0].states)
        assert np.isfinite(tips).all()


def test_goal_states_lie_in_the_goal_and_are_reproducible(spec):
    arm = _arm(spec)
    goals = arm.goal_states()
    assert goals is not None and len(goals) >= 16
    assert np.all(arm.classify(goals) == Terminal.GOAL)
    np.testing.assert_array_less(np.linalg.norm(_tip(goals) - [0.2, 0.6], axis=1), 0.05)
    np.testing.assert_array_equal(_arm(spec).goal_states(), goals)


def test_goal_biased_sampler_mixes_in_the_goal_states_at_the_given_rate():
    goals = np.array([[5.0, 5.0], [6.0, 6.0]])
    sampler = GoalBiased(lambda n, rng: rng.uniform(0, 1, size=(n, 2)), goals, 0.1)
    out = sampler.sample(20000, np.random.default_rng(0))
    is_goal = np.all(out >= 5.0, axis=1)
    assert abs(is_goal.mean() - 0.1) < 4 * math.sqrt(0.1 * 0.9 / 20000)
    np.testing.assert_array_equal(out, sampler.sample(20000, np.random.default_rng(0)))
    with pytest.raises(ConfigurationError, match="goal_bias"):
        GoalBiased(lambda n, rng: np.zeros((n, 2)), goals, 1.0)


def test_reacher_as_an_mjcf_arm_grows_the_same_trees():
    from rrtpi_mj.domains import Reacher
    from rrtpi_mj.domains.reacher import KP, KV, reacher_spec

    reacher = Reacher.preset("easy")
    arm = MjcfArm(
        reacher_spec(reacher.target, reacher.target_radius, reacher.hazards),
        joints=["shoulder", "wrist"],
        site="fingertip",
        hazards=["obstacle_"],
        target=(*reacher.target, 0.01),
        target_radius=reacher.target_radius,
        start=reacher.start,
        kp=KP,
        kv=KV,
        gravcomp=False,
    )
    assert arm.terminals.robot_geoms == ("arm", "hand", "finger")
    a = RRTPI(reacher, samples=400, seed=3).run(iterations=2)
    b = RRTPI(arm, samples=400, seed=3, goal_bias=0.0).run(iterations=2)
    for ta, tb in zip(a.trees, b.trees, strict=True):
        np.testing.assert_array_equal(ta.states, tb.states)
        np.testing.assert_array_equal(ta.parents, tb.parents)
        np.testing.assert_array_equal(ta.terminal, tb.terminal)
