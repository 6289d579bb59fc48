"""A layout file: a robot's start, bounds, goal and hazards in JSON or TOML (``rrtpi-mj run ROBOT --layout FILE``).

The fields are those of a run's ``metrics.json`` ``config.domain`` (``Robot.base_config``), each
optional (a field left out keeps the preset's)::

    {
      "start": [10, 10],
      "bounds": [[0, 0], [100, 100]],
      "goal": {"type": "box", "lo": [90, 90], "hi": [100, 100]},
      "hazards": [{"type": "box", "lo": [45, 0], "hi": [55, 70]}]
    }

Regions are written as ``Region.to_dict()`` writes them: ``{"type": "box", "lo", "hi"}``,
``{"type": "disc", "center", "radius"}``, ``{"type": "capsule", "a", "b", "radius"}``, in
the robot's workspace (paper units for the puddle world, metres for the reacher's
fingertip). ``start`` is a planning state (the reacher's (shoulder, wrist) in radians). An
optional ``"robot"`` names the robot the file is for. The robot's constructor takes them:
``hazards`` is its ``puddles`` or ``obstacles`` (``hazard_name + "s"``), ``goal`` its
``goal``, or for a robot with a target disc (the reacher) its ``target`` and
``target_radius``; a robot whose state space is fixed (the reacher's joint ranges) takes no
``bounds``.

TOML files are read with ``tomllib`` (Python 3.11+) or, on Python 3.10, the ``tomli``
package if installed.
"""

from __future__ import annotations

import inspect
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.regions import Disc, Region, region_from_dict

__all__ = ["LAYOUT_FIELDS", "layout_arguments", "read_layout", "robot_from_layout"]

#: the fields a layout may give (and "robot", the robot it is for)
LAYOUT_FIELDS = ("start", "bounds", "goal", "hazards")
_REGION_FIELDS = {"box": ("lo", "hi"), "disc": ("center", "radius"), "capsule": ("a", "b", "radius")}


def _load_toml(text: str, where: str) -> Any:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib  # type: ignore[no-redef]
        except ModuleNotFoundError:
            raise ConfigurationError(
                f"layout {where}: reading TOML needs Python 3.11 or the tomli package (pip install tomli); "
                "or write the layout as JSON"
            ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError(f"layout {where} is not valid TOML: {exc}") from None


def read_layout(path: str | Path) -> dict[str, Any]:
    """Read a layout file (``.json`` or ``.toml``) into a JSON-able dict, its structure checked.

    Raises:
        ConfigurationError: the file is missing, does not parse, or has a field of the wrong
            form; the message names the file and the field.
    """
    file = Path(path)
    where = str(path)
    suffix = file.suffix.lower()
    if suffix not in (".json", ".toml"):
        raise ConfigurationError(f"layout {where}: the file must end in .json or .toml")
    try:
        text = file.read_text()
    except FileNotFoundError:
        raise ConfigurationError(f"layout {where}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigurationError(f"layout {where} cannot be read ({exc})") from None
    if suffix == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigurationError(f"layout {where} is not valid JSON: {exc}") from None
    else:
        data = _load_toml(text, where)
    return check_layout(data, where)


def check_layout(data: Any, where: str = "layout") -> dict[str, Any]:
    """``data`` as a layout: a mapping of the known fields, each of the right form.

    Raises:
        ConfigurationError: naming the field that is wrong.
    """
    if not isinstance(data, Mapping):
        raise ConfigurationError(f"layout {where}: must be a mapping of {', '.join(LAYOUT_FIELDS)}, got {data!r}")
    unknown = sorted(set(data) - {*LAYOUT_FIELDS, "robot"})
    if unknown:
        raise ConfigurationError(
            f"layout {where}: unknown field(s) {', '.join(map(repr, unknown))}; a layout has "
            f"{', '.join(LAYOUT_FIELDS)} (and optionally robot)"
        )
    if "robot" in data and not isinstance(data["robot"], str):
        raise ConfigurationError(f"layout {where}: field 'robot' must be a robot's name, got {data['robot']!r}")
    if "start" in data:
        _numbers(data["start"], f"layout {where}: field 'start'")
    if "bounds" in data:
        bounds = data["bounds"]
        if not isinstance(bounds, list | tuple) or len(bounds) != 2:
            raise ConfigurationError(
                f"layout {where}: field 'bounds' must be [[x_lo, y_lo], [x_hi, y_hi]], got {bounds!r}"
            )
        for i, corner in enumerate(bounds):
            _numbers(corner, f"layout {where}: field 'bounds[{i}]'")
    if "goal" in data:
        _region(data["goal"], f"layout {where}: field 'goal'")
    if "hazards" in data:
        if not isinstance(data["hazards"], list | tuple):
            raise ConfigurationError(
                f"layout {where}: field 'hazards' must be a list of regions, got {data['hazards']!r}"
            )
        for i, hazard in enumerate(data["hazards"]):
            _region(hazard, f"layout {where}: field 'hazards[{i}]'")
    return json.loads(json.dumps(dict(data)))  # plain JSON types (TOML may hold dates, tuples are lists)


def _numbers(value: Any, what: str) -> None:
    ok = isinstance(value, list | tuple) and all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
    if not ok:
        raise ConfigurationError(f"{what} must be a list of numbers, got {value!r}")


def _region(value: Any, what: str) -> Region:
    if not isinstance(value, Mapping):
        raise ConfigurationError(f'{what} must be a region like {{"type": "box", "lo": [x, y], "hi": [x, y]}}')
    kind = value.get("type")
    if kind not in _REGION_FIELDS:
        raise ConfigurationError(f"{what}: unknown region type {kind!r}; use 'box', 'disc' or 'capsule'")
    fields = _REGION_FIELDS[kind]
    missing = [f for f in fields if f not in value]
    extra = sorted(set(value) - {"type", *fields})
    if missing or extra:
        problem = f"lacks {', '.join(missing)}" if missing else f"has unknown field(s) {', '.join(extra)}"
        raise ConfigurationError(f"{what}: a {kind} {problem}; a {kind} has type, {', '.join(fields)}")
    try:
        return region_from_dict(value)
    except ConfigurationError as exc:
        raise ConfigurationError(f"{what}: {exc}") from None


def layout_arguments(cls: Any, layout: Mapping[str, Any], where: str = "layout") -> dict[str, Any]:
    """The constructor arguments of robot class ``cls`` that a (checked) layout gives.

    Raises:
        ConfigurationError: a field this robot cannot take, naming it.
    """
    params = set(inspect.signature(cls.__init__).parameters) - {"self"}
    robot = layout.get("robot")
    if robot is not None and robot != cls.name:
        raise ConfigurationError(f"layout {where}: field 'robot' says {robot!r}, but this is a {cls.name} run")
    args: dict[str, Any] = {}
    if "start" in layout:
        args["start"] = tuple(layout["start"])
    if "bounds" in layout:
        if "bounds" not in params:
            raise ConfigurationError(
                f"layout {where}: field 'bounds': the {cls.name}'s state space is fixed (its joint ranges); drop it"
            )
        args["bounds"] = tuple(tuple(corner) for corner in layout["bounds"])
    if "goal" in layout:
        goal = _region(layout["goal"], f"layout {where}: field 'goal'")
        if "goal" in params:
            args["goal"] = goal
        elif {"target", "target_radius"} <= params:
            if not isinstance(goal, Disc):
                raise ConfigurationError(
                    f"layout {where}: field 'goal': the {cls.name}'s goal is a target disc "
                    f'({{"type": "disc", "center": [x, y], "radius": r}}), got a {goal.kind}'
                )
            args["target"], args["target_radius"] = goal.center, goal.radius
        else:
            raise ConfigurationError(f"layout {where}: field 'goal': the {cls.name} takes no goal region")
    if "hazards" in layout:
        name = f"{cls.hazard_name}s"
        if name not in params:
            raise ConfigurationError(f"layout {where}: field 'hazards': the {cls.name} takes no hazard regions")
        args[name] = tuple(_region(h, f"layout {where}: field 'hazards[{i}]'") for i, h in enumerate(layout["hazards"]))
    return args


def robot_from_layout(
    cls: Any, layout: Mapping[str, Any], *, preset: str | None = None, where: str = "layout", **overrides: Any
) -> Any:
    """The robot ``cls.preset(preset)`` with the layout's fields (and ``overrides``) in place of the preset's.

    Raises:
        ConfigurationError: the layout is malformed or describes an invalid task (the message
            names the file and what to change).
    """
    layout = check_layout(layout, where)
    args = layout_arguments(cls, layout, where)
    try:
        return cls.preset(preset or cls.DEFAULT_PRESET, **{**args, **overrides})
    except ConfigurationError as exc:
        raise ConfigurationError(f"layout {where}: {exc}") from None
