"""Local controllers behind ExtendTowards."""

from rrtpi_mj.controllers.base import LocalController, steer
from rrtpi_mj.controllers.kinematic import KinematicController
from rrtpi_mj.controllers.pd import PDController

__all__ = ["KinematicController", "LocalController", "PDController", "steer"]
