"""Editing MuJoCo models with MjSpec: region geoms, and motors replaced by position servos."""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.regions import Box, Capsule, Disc, Region

__all__ = ["add_region_geom", "use_position_servos"]


def add_region_geom(
    spec: mujoco.MjSpec, region: Region, name: str, rgba: Sequence[float], z: float, thickness: float = 0.05
) -> None:
    """Visual-only geoms (no collisions) drawing ``region`` as a slab of half-height ``thickness`` at height z."""
    geom = spec.worldbody.add_geom()
    geom.name = name
    geom.rgba = list(rgba)
    geom.contype = 0
    geom.conaffinity = 0
    if isinstance(region, Box):
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.pos = [*region.center, z]
        geom.size = [*region.half_size, thickness]
    elif isinstance(region, Disc):
        geom.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        geom.pos = [*region.center, z]
        geom.size = [region.radius, thickness, 0]
    elif isinstance(region, Capsule):
        if region.a == region.b:
            geom.type = mujoco.mjtGeom.mjGEOM_CYLINDER
            geom.pos = [*region.a, z]
            geom.size = [region.radius, thickness, 0]
        else:
            # A flat stadium: a box between two cylinders, so the drawing matches the region.
            a, b = np.asarray(region.a), np.asarray(region.b)
            length = float(np.linalg.norm(b - a))
            angle = math.atan2(*(b - a)[::-1])
            geom.type = mujoco.mjtGeom.mjGEOM_BOX
            geom.pos = [*((a + b) / 2), z]
            geom.size = [length / 2, region.radius, thickness]
            geom.quat = [math.cos(angle / 2), 0, 0, math.sin(angle / 2)]
            for k, end in enumerate((a, b)):
                cap = spec.worldbody.add_geom()
                cap.name = f"{name}_end{k}"
                cap.type = mujoco.mjtGeom.mjGEOM_CYLINDER
                cap.pos = [*end, z]
                cap.size = [region.radius, thickness, 0]
                cap.rgba = list(rgba)
                cap.contype = 0
                cap.conaffinity = 0
    else:  # pragma: no cover - the Region family is closed
        raise ConfigurationError(f"cannot draw region {region!r}")


def use_position_servos(spec: mujoco.MjSpec, joints: Sequence[str], kp: Sequence[float], kv: Sequence[float]) -> None:
    """Replace every actuator of ``spec`` by one ``<position>`` servo per joint, in order.

    The servos have unit gear and unlimited control (setpoints are joint positions), so any
    motor defaults the model's classes set (gear, ctrlrange) are overridden.
    """
    if not (len(joints) == len(kp) == len(kv)):
        raise ConfigurationError(
            f"need one kp and one kv per joint, got {len(joints)} joints, {len(kp)} kp and {len(kv)} kv"
        )
    for actuator in list(spec.actuators):
        spec.delete(actuator)
    for joint, p, v in zip(joints, kp, kv, strict=True):
        servo = spec.add_actuator()
        servo.name = f"{joint}_servo"
        servo.target = joint
        servo.trntype = mujoco.mjtTrn.mjTRN_JOINT
        servo.set_to_position(kp=float(p), kv=float(v))
        servo.gear = [1.0, 0, 0, 0, 0, 0]
        servo.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        servo.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
