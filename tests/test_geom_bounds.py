"""The oriented-box first pass of the geom detector (rrtpi_mj.compiled.geom_bounds), against
MuJoCo itself: its kinematics (mj_kinematics), its distances (mj_geomDistance), the contacts
its collision detection reports, and the detector's MuJoCo-only reference (classify_each)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from rrtpi_mj.compiled import compile_all, geom_bounds
from rrtpi_mj.domains.joints import JointGroup
from rrtpi_mj.domains.terminals import GeomTerminals

# Every geom type the boxes bound (a mesh, a plane, an ellipsoid, a mocap body's box), joints
# with anchors off their body's origin and reference positions (qpos0), tilted bodies, a slide,
# a margin on a robot geom.
ARM = """
<mujoco>
  <compiler angle="radian"/>
  <asset>
    <mesh name="wedge" vertex="0 0 0  0.12 0 0  0 0.05 0  0 0 0.04  0.12 0.05 0.04"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1" pos="0 0 -0.12"/>
    <body name="base" pos="0 0 0.1" quat="0.96 0.1 0.2 0.15">
      <joint name="j1" type="hinge" axis="0 0.3 1" pos="0.02 0 0"/>
      <geom name="g1" type="capsule" fromto="0 0 0 0.2 0 0" size="0.02"/>
      <body name="b2" pos="0.2 0 0" euler="0.3 0 0.2">
        <joint name="j2" type="hinge" axis="0 1 0" pos="0 0.01 0" range="-2 2" ref="0.3"/>
        <geom name="g2" type="box" pos="0.1 0 0" size="0.1 0.02 0.015" euler="0 0.2 0"/>
        <body name="b3" pos="0.2 0 0">
          <joint name="j3" type="slide" axis="1 0 0.2" range="-0.05 0.1" ref="0.02"/>
          <geom name="g3" type="cylinder" fromto="0 0 0 0.1 0 0" size="0.015" margin="0.003"/>
          <body name="b4" pos="0.1 0 0">
            <joint name="j4" type="hinge" axis="0 0 1" range="-2.5 2.5"/>
            <geom name="g4" type="mesh" mesh="wedge" pos="0.02 0 0"/>
            <geom name="g5" type="ellipsoid" size="0.03 0.02 0.01" pos="0.1 0.02 0"/>
            <site name="tip" pos="0.14 0 0"/>
          </body>
        </body>
      </body>
    </body>
    <geom name="post" type="box" pos="0.3 0.25 0.1" size="0.03 0.03 0.2" euler="0 0 0.4"/>
    <geom name="ball" type="sphere" pos="-0.2 -0.3 0.15" size="0.06"/>
    <body name="marker" mocap="true" pos="0.1 -0.35 0.05" quat="0.9 0 0 0.43">
      <geom name="crate" type="box" size="0.05 0.05 0.05"/>
    </body>
  </worldbody>
</mujoco>
"""
JOINTS = ["j1", "j2", "j3", "j4"]


def _detector(**kw) -> GeomTerminals:
    spec = mujoco.MjSpec.from_string(ARM)
    joints = JointGroup.from_model(spec.compile(), JOINTS)
    options = dict(hazards=["floor", "post", "ball", "crate"], site="tip", target=(0.35, 0.1, 0.1), target_radius=0.08)
    options.update(kw)
    return GeomTerminals(spec, joints, reference=(0.0, 0.0, 0.0, 0.0), **options)


def _states(det: GeomTerminals, n: int, seed: int) -> np.ndarray:
    """Random states and the substeps of random motions between them (many near a contact)."""
    rng = np.random.default_rng(seed)
    low, high = det.joints.space.clip_bounds()
    low, high = np.where(np.isfinite(low), low, -np.pi), np.where(np.isfinite(high), high, np.pi)
    ends = rng.uniform(low, high, (2, n, len(low)))
    f = np.linspace(0.0, 1.0, 25)
    return (ends[0][:, None] + f[None, :, None] * (ends[1] - ends[0])[:, None]).reshape(-1, len(low))


@pytest.fixture(scope="module")
def det() -> GeomTerminals:
    return _detector(clearance=0.01)


def test_the_compiled_kinematics_is_mujocos(det) -> None:
    model, data, bm = det._model, mujoco.MjData(det._model), det.bounds
    assert bm is not None
    xpos, xmat = np.empty((model.nbody, 3)), np.empty((model.nbody, 3, 3))
    for state in _states(det, 20, 0)[::7]:
        qpos = det.hold
        qpos[det.joints.qpos_adr] = state
        geom_bounds.forward_kinematics(bm, qpos, xpos, xmat)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(xpos, data.xpos, atol=1e-12)
        np.testing.assert_allclose(xmat.reshape(-1, 9), data.xmat, atol=1e-12)


def test_every_contact_mujoco_reports_is_a_pair_the_boxes_check(det) -> None:
    model, data = det._model, mujoco.MjData(det._model)
    pairs = {frozenset((a, b)) for a, b, _ in geom_bounds.twin_pairs(model)}
    seen = 0
    for state in _states(det, 40, 1):
        data.qpos[:] = det.hold
        data.qpos[det.joints.qpos_adr] = state
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        for c in data.contact[: data.ncon]:
            assert frozenset((int(c.geom[0]), int(c.geom[1]))) in pairs
            seen += 1
    assert seen > 50  # the motions do run into things


def test_the_box_gap_never_exceeds_mujocos_distance(det) -> None:
    """The independent truth: a pair the boxes call apart by more than its margin is farther apart
    than that by mj_geomDistance (native convex collision), on every checked pair of every state."""
    model, data, bm = det._model, mujoco.MjData(det._model), det.bounds
    pairs = geom_bounds.twin_pairs(model)
    used = sorted({g for a, b, _ in pairs for g in (a, b)})
    checked = 0
    for state in _states(det, 15, 2):
        data.qpos[:] = det.hold
        data.qpos[det.joints.qpos_adr] = state
        mujoco.mj_kinematics(model, data)
        for p, (a, b, margin) in enumerate(pairs):
            one = bm._replace(**{f: getattr(bm, f)[p : p + 1] for f in ("first", "second", "margin", "rule", "reach2")})
            code = np.empty(1, dtype=np.int8)
            geom_bounds.certify_rows(one._replace(goal=np.array([-1.0, 0.0])), state[None], code)
            if code[0] == 0:  # proved apart
                distance = mujoco.mj_geomDistance(model, data, a, b, 10.0, None)
                assert distance > margin, (model.geom(a).name, model.geom(b).name, distance, margin)
                checked += 1
    assert checked > 100 and len(used) == 9


def test_the_first_pass_decides_as_mujoco_does_and_settles_most_states(det) -> None:
    states = _states(det, 120, 3)
    proved = det._certified(states)
    exact = det.classify_each(states)
    settled = proved >= 0
    np.testing.assert_array_equal(proved[settled], exact[settled])
    np.testing.assert_array_equal(det.classify(states), exact)
    assert 0.2 < settled.mean() < 1.0  # it proves many, and leaves the close calls to MuJoCo
    assert set(np.unique(exact)) == {0, 1, 2}


def test_stop_with_the_first_pass_is_stop_without_it(det) -> None:
    states = _states(det, 60, 4).reshape(60, 25, -1)
    fast = det.stop(states)
    keep, det.bounds = det.bounds, None
    try:
        slow = det.stop(states)
    finally:
        det.bounds = keep
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_array_equal(a, b)
    assert np.any(slow.codes == 2) and np.any((slow.segment >= 0) & (slow.segment < 23))


def test_certify_ahead_scans_each_motion_only_as_far_as_its_next_uncertain_substeps(det) -> None:
    """Against ``certify_rows`` state by state and a plain scan written here: the codes it
    writes, the uncertain substeps it picks, and where it stops (at a proved goal, after the
    chunk's last uncertain substep, or at the motion's end); substeps already scanned keep
    their codes and are not scanned again."""
    paths = _states(det, 40, 6).reshape(40, 25, -1)[:, 1:]
    truth = det._certified(paths.reshape(-1, paths.shape[2])).reshape(paths.shape[:2])
    assert np.any(truth == geom_bounds.UNCERTAIN) and np.any(truth == 0)
    rows = np.arange(0, 40, 2)  # every other motion: the others must stay untouched
    codes = np.full(truth.shape, geom_bounds.UNSCANNED, dtype=np.int8)
    scanned = np.zeros(40, dtype=np.int64)
    scanned[rows[::3]] = 5  # some motions resume mid-way
    codes[rows[::3], :5] = truth[rows[::3], :5]
    picks = np.empty((len(rows), 3), dtype=np.int64)
    geom_bounds.certify_ahead(det.bounds, np.ascontiguousarray(paths), rows, scanned, codes, picks)
    for r in range(40):
        if r not in rows:
            assert scanned[r] == 0 and np.all(codes[r] == geom_bounds.UNSCANNED)
    for i, r in enumerate(rows):
        j, expected = (5 if r in rows[::3] else 0), []
        while j < truth.shape[1] and len(expected) < 3:
            j += 1
            if truth[r, j - 1] == geom_bounds.UNCERTAIN:
                expected.append(j - 1)
            elif truth[r, j - 1] > 0:
                break
        assert scanned[r] == j
        np.testing.assert_array_equal(codes[r, :j], truth[r, :j])
        assert np.all(codes[r, j:] == geom_bounds.UNSCANNED)
        np.testing.assert_array_equal(picks[i], expected + [-1] * (3 - len(expected)))


def test_stop_certifies_little_past_a_motions_first_hazard(det) -> None:
    """The substeps of a motion beyond the uncertain ones where MuJoCo found its hazard are
    never certified: motions into the post cost fewer certifications than their substeps."""
    compile_all()  # (the first compile replaces the module's kernels, and would undo the patch)
    scanned = []
    ahead = geom_bounds.certify_ahead

    def counting(bm, paths, rows, done, codes, picks):
        ahead(bm, paths, rows, done, codes, picks)
        scanned.append(int((codes != geom_bounds.UNSCANNED).sum()))

    states = _states(det, 60, 4).reshape(60, 25, -1)
    geom_bounds.certify_ahead = counting
    try:
        stop = det.stop(states)
    finally:
        geom_bounds.certify_ahead = ahead
    assert np.any(stop.codes == 2)
    assert scanned[-1] < 60 * 24


def test_self_pairs_and_margins_are_honoured_by_the_boxes() -> None:
    """Self-collision pairs and a robot geom's own margin: the first pass agrees with MuJoCo."""
    det = _detector(clearance=0.0, self_clearance=0.004)
    assert any(p.kind == "self" for p in det.pairs)
    states = _states(det, 80, 5)
    np.testing.assert_array_equal(det.classify(states), det.classify_each(states))


def test_a_ball_joint_leaves_every_state_to_mujoco() -> None:
    xml = ARM.replace('<joint name="j1" type="hinge" axis="0 0.3 1" pos="0.02 0 0"/>', '<joint name="j0" type="ball"/>')
    spec = mujoco.MjSpec.from_string(xml)
    joints = JointGroup.from_model(spec.compile(), JOINTS[1:])
    det = GeomTerminals(spec, joints, hazards=["post", "ball"], site="tip", target=(0.35, 0.1, 0.1), target_radius=0.08)
    assert det.bounds is None
    states = np.zeros((40, 3))
    np.testing.assert_array_equal(det.classify(states), det.classify_each(states))
