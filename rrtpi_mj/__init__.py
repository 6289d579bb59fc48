"""rrtpi_mj: RRTPI, policy iteration with samples from Rapidly-exploring Random Trees, on MuJoCo robots."""

import os as _os
import sys as _sys

# MuJoCo reads MUJOCO_GL when its GL layer is first imported: on Linux with no display, pick
# the headless EGL backend before anything imports it. A user's own setting always wins;
# macOS and Windows keep MuJoCo's own default.
if _sys.platform.startswith("linux") and "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

from rrtpi_mj.errors import ConfigurationError, RRSTStalledError, RRTPIError  # noqa: E402
from rrtpi_mj.rrtpi import RRTPI, IterationRecord, Result  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "RRTPI",
    "ConfigurationError",
    "IterationRecord",
    "RRSTStalledError",
    "RRTPIError",
    "Result",
    "__version__",
]
