"""The Jaco shelf scene: it compiles, its start is clear, its target is reachable without collision, and
the "shelf" preset's straight joint-space move is blocked, all judged by MuJoCo's own collision code."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mink  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from rrtpi_mj.domains.jaco_scene import JACO_PRESETS, JacoScene, build_jaco_scene  # noqa: E402
from rrtpi_mj.errors import ConfigurationError  # noqa: E402

PRESETS = ("shelf", "under")
#: joints 1, 4, 5, 6 of the Jaco are continuous: a straight line between two angles takes the short way
WRAPS = np.array([True, False, False, True, True, True])
LINE_POINTS = 200


class Checker:
    """A scene compiled twice: as built, and as a detection copy where only arm/hand geoms meet hazards."""

    def __init__(self, scene: JacoScene):
        self.scene = scene
        self.model = mujoco.MjModel.from_xml_string(scene.xml, scene.assets)
        self.det = mujoco.MjModel.from_xml_string(scene.xml, scene.assets)
        det = self.det
        self.robot = np.array([g for g in range(det.ngeom) if det.geom(g).name.startswith("jaco_arm/")])
        self.hazards = np.array([det.geom(name).id for name in scene.hazards])
        det.geom_contype[:] = 0
        det.geom_conaffinity[:] = 0
        det.geom_contype[self.robot] = 1  # robot meets conaffinity 1 only: the hazards
        det.geom_conaffinity[self.hazards] = 1
        det.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
        # dm_control's Jaco disables MuJoCo's native CCD (libccd then); mj_geomDistance is wrong with libccd
        # here (ring_1 to the table top: -0.030 m instead of +0.146 m), so the detection copy uses native CCD
        det.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_NATIVECCD)
        self.data = mujoco.MjData(det)
        self.arm_adr = np.array([det.jnt_qposadr[det.joint(n).id] for n in scene.arm_joints])
        self.finger_adr = np.array([det.jnt_qposadr[det.joint(n).id] for n in scene.finger_joints])
        self.site = det.site(scene.site).id

    def pose(self, q) -> None:
        self.data.qpos[:] = 0.0
        self.data.qpos[self.arm_adr] = q
        self.data.qpos[self.finger_adr] = self.scene.finger_hold
        mujoco.mj_kinematics(self.det, self.data)

    def contacts(self, q) -> list[tuple[str, str]]:
        """The (robot geom, hazard geom) pairs MuJoCo's collision pipeline reports in arm pose ``q``."""
        self.pose(q)
        mujoco.mj_collision(self.det, self.data)
        names = []
        for c in self.data.contact[: self.data.ncon]:
            a, b = self.det.geom(c.geom1).name, self.det.geom(c.geom2).name
            names.append((a, b) if a.startswith("jaco_arm/") else (b, a))
        return names

    def min_distance(self, q, distmax: float = 0.5) -> float:
        """The smallest signed distance over every robot x hazard pair (mj_geomDistance), capped at distmax."""
        self.pose(q)
        return min(
            mujoco.mj_geomDistance(self.det, self.data, int(r), int(h), distmax, None)
            for r in self.robot
            for h in self.hazards
        )

    def site_position(self, q) -> np.ndarray:
        self.pose(q)
        return self.data.site_xpos[self.site].copy()

    def line(self, q0, q1, n: int = LINE_POINTS) -> np.ndarray:
        """(n, 6) points of the straight joint-space line q0 -> q1, short way round on the continuous joints."""
        delta = np.subtract(q1, q0)
        delta[WRAPS] = (delta[WRAPS] + math.pi) % (2 * math.pi) - math.pi
        return np.asarray(q0) + np.linspace(0.0, 1.0, n)[:, None] * delta


def ik_solutions(checker: Checker, seeds: int = 8) -> list[np.ndarray]:
    """Collision-free arm poses with the site within target_radius of the target, by mink position-only IK.

    Each seed starts near the start pose (Gaussian, 0.6 rad), fingers held; mink's collision-avoidance limit
    keeps robot geoms off the hazards; every answer is then re-checked by MuJoCo's collision pipeline.
    """
    scene, model = checker.scene, checker.model
    robot = [int(g) for g in checker.robot if model.geom(int(g)).name != "jaco_arm/base"]  # base: welded
    pairs = [(robot, [int(h) for h in checker.hazards])]
    limits = [
        mink.ConfigurationLimit(model),
        mink.CollisionAvoidanceLimit(model, pairs, minimum_distance_from_collisions=0.01,
                                     collision_detection_distance=0.05),
    ]
    fingers = [int(model.jnt_dofadr[model.joint(n).id]) for n in scene.finger_joints]
    hold = [mink.DofFreezingTask(model, dof_indices=fingers)]
    task = mink.FrameTask(scene.site, "site", position_cost=1.0, orientation_cost=0.0)
    task.set_target(mink.SE3.from_translation(np.array(scene.target)))
    lo, hi = model.jnt_range[[model.joint(n).id for n in scene.arm_joints]].T
    found = []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        q0 = np.zeros(model.nq)
        arm = np.asarray(scene.start) + rng.normal(0.0, 0.6, 6)
        arm[1:3] = np.clip(arm[1:3], lo[1:3] + 0.05, hi[1:3] - 0.05)
        q0[checker.arm_adr] = arm
        q0[checker.finger_adr] = scene.finger_hold
        configuration = mink.Configuration(model, q0)
        for _ in range(300):
            velocity = mink.solve_ik(configuration, [task], 0.05, "daqp", damping=1e-3, limits=limits,
                                       constraints=hold)
            configuration.integrate_inplace(velocity, 0.05)
            if np.linalg.norm(configuration.data.site_xpos[checker.site] - scene.target) < 0.005:
                break
        q = configuration.q[checker.arm_adr].copy()
        assert np.allclose(configuration.q[checker.finger_adr], scene.finger_hold)  # the fingers stayed put
        close = np.linalg.norm(checker.site_position(q) - scene.target) < scene.target_radius
        if close and not checker.contacts(q):
            found.append(q)
    return found


@pytest.fixture(scope="module", params=PRESETS)
def checker(request: pytest.FixtureRequest) -> Checker:
    return Checker(build_jaco_scene(request.param))


@pytest.fixture(scope="module")
def solutions(checker: Checker) -> list[np.ndarray]:
    return ik_solutions(checker)


def test_presets_are_listed_and_unknown_ones_refused():
    assert set(JACO_PRESETS) == set(PRESETS)
    assert all(isinstance(text, str) and text for text in JACO_PRESETS.values())
    with pytest.raises(ConfigurationError, match=r"unknown Jaco preset 'shelves'.*shelf, under"):
        build_jaco_scene("shelves")


@pytest.mark.parametrize("preset", PRESETS)
def test_compiles_from_spec_and_string_with_the_named_parts(preset):
    scene = build_jaco_scene(preset)
    spec_model = mujoco.MjSpec.from_string(scene.xml, assets=scene.assets).compile()
    model = mujoco.MjModel.from_xml_string(scene.xml, scene.assets)
    assert spec_model.nq == model.nq == 9 and spec_model.ngeom == model.ngeom
    for compiled in (spec_model, model):  # the same names either way
        assert [compiled.joint(i).name for i in range(compiled.njnt)] == [*scene.arm_joints, *scene.finger_joints]
        assert compiled.site(scene.site).id >= 0 and all(compiled.geom(h).id >= 0 for h in scene.hazards)
    assert scene.arm_joints == tuple(f"jaco_arm/joint_{i}" for i in range(1, 7))
    assert scene.finger_joints == tuple(f"jaco_arm/jaco_hand/finger_{i}" for i in range(1, 4))
    assert scene.site == "jaco_arm/jaco_hand/pinchsite"
    hinge = mujoco.mjtJoint.mjJNT_HINGE
    limited = [bool(model.jnt_limited[model.joint(n).id]) for n in scene.arm_joints]
    assert limited == [False, True, True, False, False, False]
    assert all(model.jnt_type[model.joint(n).id] == hinge for n in scene.arm_joints + scene.finger_joints)
    np.testing.assert_allclose(model.jnt_range[model.joint("jaco_arm/joint_2").id], (0.820305, 5.462881))
    np.testing.assert_allclose(model.jnt_range[model.joint("jaco_arm/joint_3").id], (0.331613, 5.951573))
    assert model.site(scene.site).id >= 0 and model.camera(scene.camera).id >= 0
    assert len(scene.start) == 6 and len(scene.finger_hold) == 3
    for name in scene.hazards:
        geom = model.geom(name)
        assert geom.type[0] == mujoco.mjtGeom.mjGEOM_BOX and geom.contype[0] and geom.conaffinity[0], name
    target = model.geom("target")
    assert "target" not in scene.hazards and target.contype[0] == target.conaffinity[0] == 0
    np.testing.assert_allclose(target.pos, scene.target)
    # every arm/hand geom is a collision geom, as the module docstring says
    robot = [g for g in range(model.ngeom) if model.geom(g).name.startswith("jaco_arm/")]
    assert len(robot) == 20 and all(model.geom_contype[g] == 3 and model.geom_conaffinity[g] == 2 for g in robot)
    assert 0.02 <= scene.target_radius <= 0.04


@pytest.mark.parametrize("preset", PRESETS)
def test_target_and_start_are_constants(preset):
    a, b = build_jaco_scene(preset), build_jaco_scene(preset)
    assert a == b
    assert a.start == (0.0, math.pi, math.pi, 0.0, 0.0, 0.0)
    assert a.finger_hold == (1.0, 1.0, 1.0)
    assert a.target == {"shelf": (0.55, 0.0, 1.305), "under": (0.55, 0.0, 1.175)}[preset]
    assert a.target_radius == 0.03


def test_targets_sit_just_above_and_just_below_the_middle_board():
    model = Checker(build_jaco_scene("shelf")).model
    board = model.geom("shelf_board_middle")
    centre, half = board.pos, board.size
    for preset, side in (("shelf", 1.0), ("under", -1.0)):
        target = np.array(build_jaco_scene(preset).target)
        assert np.all(np.abs(target[:2] - centre[:2]) < half[:2] - 0.05), preset  # over the board, not its edge
        gap = side * (target[2] - centre[2]) - half[2]  # from the board's near face to the target
        assert 0.03 < gap < 0.08, (preset, gap)


def test_start_pose_touches_no_hazard(checker):
    assert checker.contacts(checker.scene.start) == []
    assert checker.min_distance(checker.scene.start) > 0.0  # clear, by the other MuJoCo distance code too


def test_detection_copy_sees_a_pose_inside_the_shelf(checker):
    # joint 2 at pi/2 lays the arm out horizontally towards +x at shoulder height (1.025 m): the forearm
    # then reaches x = 0.62, into the shelf; with joint 3 folded down (pi/2) the wrist points at the table
    pose = (0.0, math.pi / 2, math.pi / 2, 0.0, math.pi, 0.0)
    hits = checker.contacts(pose)
    assert hits and checker.min_distance(pose) < 0.0
    assert {hazard for _, hazard in hits} <= set(checker.scene.hazards)


def test_a_collision_free_pose_reaches_the_target(checker, solutions):
    assert solutions, f"no collision-free IK solution for preset {checker.scene.preset!r}"
    for q in solutions:
        assert np.linalg.norm(checker.site_position(q) - checker.scene.target) < checker.scene.target_radius
        assert checker.min_distance(q) > 0.0


def test_shelf_straight_move_hits_the_shelf():
    checker = Checker(build_jaco_scene("shelf"))
    shelf = ik_solutions(checker)
    assert shelf
    for q in shelf:
        points = checker.line(checker.scene.start, q)
        blocked = [i for i, p in enumerate(points) if checker.contacts(p)]
        assert blocked, f"straight line start -> {np.round(q, 3)} is collision-free"
        assert 0 < blocked[0] and blocked[-1] < LINE_POINTS - 1  # both ends clear, the middle blocked
        assert checker.min_distance(points[blocked[len(blocked) // 2]]) < 0.0


def test_camera_renders_a_frame():
    scene = build_jaco_scene("shelf")
    model = mujoco.MjModel.from_xml_string(scene.xml, scene.assets)
    data = mujoco.MjData(model)
    data.qpos[[model.jnt_qposadr[model.joint(n).id] for n in scene.arm_joints]] = scene.start
    mujoco.mj_forward(model, data)
    try:
        renderer = mujoco.Renderer(model, 240, 320)
    except Exception as error:  # no EGL/OSMesa/GLFW context on this machine
        pytest.skip(f"no OpenGL context for mujoco.Renderer (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {error}")
    try:
        renderer.update_scene(data, camera=scene.camera)
        image = renderer.render()
    finally:
        renderer.close()
    assert image.shape == (240, 320, 3)
    assert image.std() > 10.0  # not a blank frame
