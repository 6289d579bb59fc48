"""Loading and editing MuJoCo models with MjSpec: clear errors on a bad file, region geoms, and
motors replaced by position servos."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from rrtpi_mj.errors import ConfigurationError, ModelError
from rrtpi_mj.regions import Box, Capsule, Disc, Region

__all__ = ["add_region_geom", "compile_spec", "load_spec", "model_file", "use_position_servos"]

#: how much of MuJoCo's own message a ModelError quotes
_MESSAGE_CHARS = 400


def _trimmed(message: str) -> str:
    """MuJoCo's error message on one line, at most _MESSAGE_CHARS long."""
    text = " ".join(str(message).split())
    return text if len(text) <= _MESSAGE_CHARS else text[: _MESSAGE_CHARS - 3] + "..."


def model_file(path: str | os.PathLike[str]) -> Path:
    """``path`` as an existing, readable file, or a ModelError that says what is wrong with it.

    Raises:
        ModelError: the path is not a str or path, does not exist, is a directory or another
            non-file, or cannot be read.
    """
    if isinstance(path, bytes) or not isinstance(path, str | os.PathLike):
        raise ModelError(f"an MJCF model must be given as a file path (str or pathlib.Path), got {path!r}")
    if not os.fspath(path).strip():
        raise ModelError("the MJCF model path is empty; give the path of an .xml file")
    file = Path(path).expanduser()
    if not file.exists():
        raise ModelError(f"MJCF model {str(file)!r} does not exist; check the path (relative to {os.getcwd()!r})")
    if file.is_dir():
        raise ModelError(f"MJCF model {str(file)!r} is a directory; give the path of an .xml file in it")
    if not file.is_file():
        raise ModelError(f"MJCF model {str(file)!r} is not a regular file")
    if not os.access(file, os.R_OK):
        raise ModelError(f"MJCF model {str(file)!r} cannot be read (permission denied)")
    return file


def load_spec(path: str | os.PathLike[str]) -> mujoco.MjSpec:
    """Parse an MJCF file into a ``mujoco.MjSpec``.

    Args:
        path: the .xml file.

    Raises:
        ModelError: naming the file, when it does not exist, is a directory, cannot be read or
            does not parse (with MuJoCo's parse message, trimmed).
    """
    file = model_file(path)
    try:
        return mujoco.MjSpec.from_file(str(file))
    except (ValueError, RuntimeError, UnicodeError, OSError) as exc:
        raise ModelError(f"MJCF model {str(file)!r} does not parse: {_trimmed(str(exc))}") from exc


def compile_spec(spec: mujoco.MjSpec, source: str | os.PathLike[str]) -> mujoco.MjModel:
    """``spec.compile()``, or a ModelError naming ``source`` with MuJoCo's compiler message.

    Raises:
        ModelError: if MuJoCo cannot compile the model.
    """
    try:
        return spec.compile()
    except (ValueError, RuntimeError) as exc:
        raise ModelError(f"MJCF model {str(source)!r} does not compile: {_trimmed(str(exc))}") from exc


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
