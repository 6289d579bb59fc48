"""The Kinova Jaco shelf scene: dm_control's Jaco arm and hand on a table, in front of a shelf of box boards.

The scene is built from dm_control's own Jaco entities (``kinova.JacoArm`` with a ``kinova.JacoHand``
attached at its wrist site, exactly as dm_control attaches them) placed in a ``dm_control.mjcf`` root,
and exported as one MJCF string plus the mesh files it names (read from the installed dm_control
wheel; nothing is downloaded). Both ``mujoco.MjSpec.from_string(scene.xml, assets=scene.assets)`` and
``mujoco.MjModel.from_xml_string(scene.xml, scene.assets)`` compile it.

Frame and units: metres, world z = 0 is the floor, z up. The table top's upper surface is at
z = TABLE_HEIGHT = 0.75; the arm's base stands on it (1 mm above it) at (x, y) = (0, 0). The shelf
stands on the table in front of the arm (+x): its front face is at x = 0.40, its back at x = 0.70,
its side posts at y = +-0.31 (inner faces at +-0.30), three boards whose top surfaces are 0.25, 0.50
and 0.80 m above the table top. The shelf has no back panel.

Names in the compiled model (dm_control prefixes the attached models' names):

- arm joints ``jaco_arm/joint_1`` ... ``jaco_arm/joint_6``: joints 1, 4, 5, 6 are unlimited hinges
  (continuous), joint 2 has range [0.820305, 5.462881] and joint 3 [0.331613, 5.951573] rad;
- finger joints ``jaco_arm/jaco_hand/finger_1`` ... ``finger_3`` (range [0.15, 1.35] rad);
- the pinch site ``jaco_arm/jaco_hand/pinchsite`` (between the finger tips);
- hazards (all box geoms): ``table_top``, ``table_leg_0`` ... ``table_leg_3``, ``shelf_post_left``,
  ``shelf_post_right``, ``shelf_board_low``, ``shelf_board_middle``, ``shelf_board_top``;
- the visual-only target sphere ``target`` (contype = conaffinity = 0; not a hazard), the visual-only
  floor ``floor`` and the camera ``overview`` (fixed; shows the whole arm and the shelf at 640x480).

Contacts are left as dm_control defines them. Every geom of the arm and hand is a collision geom
(contype = 3, conaffinity = 2: they touch the scene's boxes, contype = conaffinity = 1, and each other
where MuJoCo's parent and exclude filters allow): ``jaco_arm/base`` (welded to the world, so it never
collides with the table it stands on), ``jaco_arm/link_1`` ... ``jaco_arm/link_5``, the cylinders
``jaco_arm/ring_1`` ... ``jaco_arm/ring_6``, ``jaco_arm/jaco_hand/link_6_main``,
``jaco_arm/jaco_hand/link_6_insert``, ``jaco_arm/jaco_hand/finger_knuckle_1..3`` and
``jaco_arm/jaco_hand/finger_tip_1..3``. The arm has no visual-only geoms; the only visual-only geoms
of the scene are ``floor`` and ``target``. dm_control's velocity actuators (one per joint) and torque
sensors are kept; a robot wrapper may replace the actuators.

Notes:
    Presets (TABLE_HEIGHT = 0.75, target_radius 0.03 m, start = the arm straight up, fingers held at
    1.0 rad):

    - ``"shelf"``: target (0.55, 0.0, 1.305), 0.055 m above the middle board's top surface (1.25), in
      the upper compartment. The straight joint-space line from the start to collision-free IK
      solutions sweeps the hand down through the top board; a plan must lower the hand in front of
      the shelf before reaching in.
    - ``"under"``: target (0.55, 0.0, 1.175), 0.055 m below the middle board's lower surface (1.23),
      in the lower compartment: the hand comes in beneath the board.

    Verified in tests/test_jaco_scene.py with MuJoCo's collision code on a detection copy (only arm/hand
    geoms vs hazards collide, mjDSBL_FILTERPARENT set): the start touches no hazard (mj_collision, and
    mj_geomDistance > 0; the moving geoms' clearance is 0.147 m, ring_1 above the table top); mink
    position-only IK from 8 seeds finds 5 ("shelf") and 3 ("under") collision-free poses with the site
    within target_radius of the target (all within 0.004 m); for "shelf" the wrap-aware straight
    line from the start to each is blocked at 27 to 85 of 200 points (the top board; some also the
    middle board or a post). For "under" the straight lines are blocked too (69 to 85 of 200), by the
    middle and top boards.

    Collision cost per arm state, 20000 uniform random arm states (28.8 % of them touch a hazard),
    fingers held, one core of a 2-core Intel Xeon, MuJoCo 4.1.0, on the detection copy:
    (a) qpos + mj_kinematics + mj_collision: 10.1 us with native CCD, 16.6 us with libccd (the Jaco's
    own ``nativeccd="disable"``), with identical verdicts; (b) mj_kinematics + mj_geomDistance over all
    20 x 10 = 200 arm-geom x hazard-geom pairs, distmax 0.05: 83 us (native CCD), same verdicts as (a).
    mj_geomDistance is wrong with libccd here (ring_1 to the table top: -0.030 m instead of +0.146 m),
    so a detection copy that measures distances must clear mjDSBL_NATIVECCD.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rrtpi_mj.errors import ConfigurationError

__all__ = [
    "ARM_JOINTS",
    "FINGER_JOINTS",
    "HAZARDS",
    "JACO_PRESETS",
    "SITE",
    "TABLE_HEIGHT",
    "JacoScene",
    "build_jaco_scene",
]

#: height of the table top's upper surface above the floor (world z = 0), metres
TABLE_HEIGHT = 0.75

ARM_JOINTS = tuple(f"jaco_arm/joint_{i}" for i in range(1, 7))
FINGER_JOINTS = tuple(f"jaco_arm/jaco_hand/finger_{i}" for i in range(1, 4))
SITE = "jaco_arm/jaco_hand/pinchsite"
CAMERA = "overview"
TARGET_GEOM = "target"

# Table: the top is a 1.0 x 1.3 m slab 0.04 m thick whose upper surface is at TABLE_HEIGHT.
_TABLE_TOP = dict(pos=(0.2, 0.0, TABLE_HEIGHT - 0.02), size=(0.5, 0.65, 0.02))
_LEG_HALF = 0.025
_LEG_XY = ((-0.25, -0.6), (-0.25, 0.6), (0.65, -0.6), (0.65, 0.6))

#: the arm's base stands this far above the table top, so that it does not touch it (its mesh reaches
#: 5e-6 m below its frame's origin); MuJoCo never collides the two anyway (both are welded to the world)
_MOUNT_GAP = 0.001

# Shelf: standing on the table top, front face x = 0.40, back x = 0.70, posts at y = +-0.31.
_SHELF_X = (0.40, 0.70)
_SHELF_INNER_Y = 0.30
_POST_THICKNESS = 0.02
_BOARD_THICKNESS = 0.02
_SHELF_HEIGHT = 0.80
#: the boards' top surfaces, metres above the table top
_BOARD_TOPS = {"low": 0.25, "middle": 0.50, "top": 0.80}

HAZARDS = (
    "table_top",
    "table_leg_0",
    "table_leg_1",
    "table_leg_2",
    "table_leg_3",
    "shelf_post_left",
    "shelf_post_right",
    "shelf_board_low",
    "shelf_board_middle",
    "shelf_board_top",
)

#: the arm straight up (joint 2 = joint 3 = pi puts the links on joint 1's axis), wrist unrotated
_START = (0.0, math.pi, math.pi, 0.0, 0.0, 0.0)
_FINGER_HOLD = (1.0, 1.0, 1.0)
_TARGET_RADIUS = 0.03
_MIDDLE_TOP = TABLE_HEIGHT + _BOARD_TOPS["middle"]
_MIDDLE_BOTTOM = _MIDDLE_TOP - _BOARD_THICKNESS

_PRESET_TARGETS: dict[str, tuple[float, float, float]] = {
    "shelf": (0.55, 0.0, round(_MIDDLE_TOP + 0.055, 6)),
    "under": (0.55, 0.0, round(_MIDDLE_BOTTOM - 0.055, 6)),
}

JACO_PRESETS: dict[str, str] = {
    "shelf": "target just above the shelf's middle board; the straight joint-space move hits the top board",
    "under": "target just beneath the shelf's middle board, reached from below in the lower compartment",
}

# Camera: behind the arm and to its right, above the table, looking past the arm into the shelf.
_CAMERA_POS = (-1.7, -1.5, 2.1)
_CAMERA_LOOKAT = (0.3, 0.0, 1.2)
_CAMERA_FOVY = 45.0


@dataclass(frozen=True)
class JacoScene:
    """One Jaco shelf scene: the MJCF and its meshes, and the names and numbers a planner needs.

    Attributes:
        xml: the scene's MJCF, one string.
        assets: the files ``xml`` names (mesh file name -> bytes), for MuJoCo's ``assets`` argument.
        arm_joints: the 6 arm hinge joints, base to wrist, as named in the compiled model.
        finger_joints: the 3 finger hinge joints.
        site: the hand's pinch site, the point to bring to the target.
        hazards: the box geoms the arm and hand must not touch (table and shelf).
        target: (3,) world position of the target, metres.
        target_radius: the pinch site reaches the target within this distance, metres.
        start: (6,) arm joint angles of the start pose (radians; the arm raised clear of everything).
        finger_hold: (3,) finger joint angles to hold during planning (radians).
        camera: a fixed camera showing the whole arm and the shelf (made for 640x480).
        preset: the preset's name.
    """

    xml: str
    assets: dict[str, bytes]
    arm_joints: tuple[str, ...]
    finger_joints: tuple[str, ...]
    site: str
    hazards: tuple[str, ...]
    target: tuple[float, float, float]
    target_radius: float
    start: tuple[float, ...]
    finger_hold: tuple[float, ...]
    camera: str
    preset: str


def _xyaxes(pos: tuple[float, float, float], lookat: tuple[float, float, float]) -> list[float]:
    """A camera's ``xyaxes`` for looking from ``pos`` at ``lookat`` with the world's z up on screen."""
    forward = np.subtract(lookat, pos, dtype=float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return [float(v) for v in (*right, *up)]


def _build_root(target: tuple[float, float, float], target_radius: float):  # -> mjcf.RootElement
    """The scene as a dm_control ``mjcf`` root element."""
    from dm_control import mjcf
    from dm_control.entities.manipulators import kinova

    arm = kinova.JacoArm()
    hand = kinova.JacoHand()
    arm.attach(hand)  # at the arm's wrist site, as dm_control does

    root = mjcf.RootElement(model="jaco_shelf")
    root.visual.get_children("global").offwidth = 640
    root.visual.get_children("global").offheight = 480
    root.visual.headlight.ambient = (0.3, 0.3, 0.3)
    root.visual.headlight.diffuse = (0.5, 0.5, 0.5)
    root.asset.add(
        "texture",
        name="grid",
        type="2d",
        builtin="checker",
        width=256,
        height=256,
        rgb1=(0.32, 0.34, 0.38),
        rgb2=(0.26, 0.28, 0.32),
    )
    root.asset.add("material", name="floor", texture="grid", texrepeat=(6, 6), reflectance=0.05)
    root.asset.add("material", name="wood", rgba=(0.62, 0.47, 0.32, 1.0))
    root.asset.add("material", name="shelf", rgba=(0.78, 0.72, 0.6, 1.0))
    root.asset.add("material", name="target", rgba=(0.1, 0.85, 0.2, 0.7))

    world = root.worldbody
    world.add("light", name="key", pos=(0.8, -1.0, 3.0), dir=(-0.3, 0.35, -1.0), diffuse=(0.8, 0.8, 0.8))
    world.add("light", name="fill", pos=(-1.0, 1.0, 2.5), dir=(0.4, -0.4, -1.0), diffuse=(0.3, 0.3, 0.3))
    world.add("geom", name="floor", type="plane", size=(3.0, 3.0, 0.1), material="floor", contype=0, conaffinity=0)

    world.add("geom", name="table_top", type="box", material="wood", **_TABLE_TOP)
    leg_half_height = (TABLE_HEIGHT - 2 * _TABLE_TOP["size"][2]) / 2
    for i, (x, y) in enumerate(_LEG_XY):
        world.add(
            "geom",
            name=f"table_leg_{i}",
            type="box",
            material="wood",
            pos=(x, y, leg_half_height),
            size=(_LEG_HALF, _LEG_HALF, leg_half_height),
        )

    x0, x1 = _SHELF_X
    depth_half = (x1 - x0) / 2
    x_mid = (x0 + x1) / 2
    post_half = _SHELF_HEIGHT / 2
    for side, sign in (("left", 1.0), ("right", -1.0)):
        world.add(
            "geom",
            name=f"shelf_post_{side}",
            type="box",
            material="shelf",
            pos=(x_mid, sign * (_SHELF_INNER_Y + _POST_THICKNESS / 2), TABLE_HEIGHT + post_half),
            size=(depth_half, _POST_THICKNESS / 2, post_half),
        )
    for name, top in _BOARD_TOPS.items():
        world.add(
            "geom",
            name=f"shelf_board_{name}",
            type="box",
            material="shelf",
            pos=(x_mid, 0.0, TABLE_HEIGHT + top - _BOARD_THICKNESS / 2),
            size=(depth_half, _SHELF_INNER_Y, _BOARD_THICKNESS / 2),
        )

    world.add(
        "geom",
        name=TARGET_GEOM,
        type="sphere",
        size=(target_radius,),
        pos=target,
        material="target",
        contype=0,
        conaffinity=0,
        group=0,
    )
    world.add("camera", name=CAMERA, pos=_CAMERA_POS, xyaxes=_xyaxes(_CAMERA_POS, _CAMERA_LOOKAT), fovy=_CAMERA_FOVY)

    mount = world.add("site", name="arm_mount", pos=(0.0, 0.0, TABLE_HEIGHT + _MOUNT_GAP), group=4)
    mount.attach(arm.mjcf_model)
    return root


def build_jaco_scene(preset: str) -> JacoScene:
    """The Jaco shelf scene of one preset.

    Args:
        preset: a key of JACO_PRESETS ("shelf" or "under").

    Returns:
        The scene: its MJCF and mesh assets, the arm's joint, site and hazard names, the target and start.

    Raises:
        ConfigurationError: ``preset`` is not one of JACO_PRESETS.
    """
    if not isinstance(preset, str) or preset not in JACO_PRESETS:
        raise ConfigurationError(f"unknown Jaco preset {preset!r}; choose one of {', '.join(sorted(JACO_PRESETS))}")
    target = _PRESET_TARGETS[preset]
    root = _build_root(target, _TARGET_RADIUS)
    xml = root.to_xml_string()
    assets = {str(name): bytes(data) for name, data in root.get_assets().items()}
    return JacoScene(
        xml=xml,
        assets=assets,
        arm_joints=ARM_JOINTS,
        finger_joints=FINGER_JOINTS,
        site=SITE,
        hazards=HAZARDS,
        target=target,
        target_radius=_TARGET_RADIUS,
        start=_START,
        finger_hold=_FINGER_HOLD,
        camera=CAMERA,
        preset=preset,
    )
