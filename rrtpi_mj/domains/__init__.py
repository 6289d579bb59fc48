"""Robot domains: the Domain protocol, the regions they are made of, and the robots.

The robots are imported on first use, so that the algorithm modules, which import
``rrtpi_mj.domains.base``, never load MuJoCo.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from rrtpi_mj.domains.base import Domain, StateSpace, Terminal, Transition
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.regions import Box, Capsule, Disc, Region

if TYPE_CHECKING:
    from rrtpi_mj.domains.robot import Robot

__all__ = [
    "Box",
    "Capsule",
    "Disc",
    "Domain",
    "Jaco",
    "MjcfArm",
    "ROBOTS",
    "PuddleWorld",
    "Reacher",
    "Region",
    "Robot",
    "StateSpace",
    "Terminal",
    "Transition",
    "robot_class",
]

#: The robots by command-line name: (module, class). Adding a robot adds one line here.
ROBOTS: dict[str, tuple[str, str]] = {
    "puddle": ("rrtpi_mj.domains.puddle", "PuddleWorld"),
    "reacher": ("rrtpi_mj.domains.reacher", "Reacher"),
    "jaco": ("rrtpi_mj.domains.jaco", "Jaco"),
    "mjcf": ("rrtpi_mj.domains.arm", "MjcfArm"),
}
_LAZY = {cls: module for module, cls in ROBOTS.values()} | {"Robot": "rrtpi_mj.domains.robot"}


def robot_class(name: str) -> type[Robot]:
    """The Robot class registered under a command-line name ("puddle", "reacher").

    Raises:
        ConfigurationError: on an unknown name.
    """
    if not isinstance(name, str) or name not in ROBOTS:
        raise ConfigurationError(f"unknown robot {name!r}; choose one of {', '.join(ROBOTS)}")
    module, cls = ROBOTS[name]
    return getattr(importlib.import_module(module), cls)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'rrtpi_mj.domains' has no attribute {name!r}")
