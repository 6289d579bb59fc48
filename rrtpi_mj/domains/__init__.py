"""Robot domains: the Domain protocol, the regions they are made of, and the robots.

The robots are imported on first use, so that the algorithm modules, which import
``rrtpi_mj.domains.base``, never load MuJoCo.
"""

from __future__ import annotations

import importlib
from typing import Any

from rrtpi_mj.domains.base import Domain, StateSpace, Terminal, Transition
from rrtpi_mj.regions import Box, Capsule, Disc, Region

__all__ = [
    "Box",
    "Capsule",
    "Disc",
    "Domain",
    "PuddleWorld",
    "Region",
    "StateSpace",
    "Terminal",
    "Transition",
]

_ROBOTS = {"PuddleWorld": "rrtpi_mj.domains.puddle"}


def __getattr__(name: str) -> Any:
    if name in _ROBOTS:
        return getattr(importlib.import_module(_ROBOTS[name]), name)
    raise AttributeError(f"module 'rrtpi_mj.domains' has no attribute {name!r}")
