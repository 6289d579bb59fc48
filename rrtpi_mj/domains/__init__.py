"""Robot domains: the Domain protocol, the regions they are made of, and the robots."""

from rrtpi_mj.domains.base import Domain, StateSpace, Terminal, Transition
from rrtpi_mj.domains.puddle import PuddleWorld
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
