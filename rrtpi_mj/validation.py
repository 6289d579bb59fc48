"""Argument checks shared by the package: each returns the clean value or raises ConfigurationError."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rrtpi_mj.errors import ConfigurationError

__all__ = ["finite_float", "positive_int"]


def positive_int(value: Any, name: str, *, minimum: int = 1) -> int:
    """``value`` as an int >= ``minimum``; bools, floats with a fraction, NaN and None are refused.

    Raises:
        ConfigurationError: naming ``name`` and the bound.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer, float, np.floating)):
        raise ConfigurationError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if isinstance(value, (float, np.floating)) and not (math.isfinite(value) and float(value).is_integer()):
        raise ConfigurationError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ConfigurationError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def finite_float(value: Any, name: str) -> float:
    """``value`` as a finite float.

    Raises:
        ConfigurationError: if it is not a number or not finite.
    """
    if isinstance(value, (bool, np.bool_)):
        raise ConfigurationError(f"{name} must be a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ConfigurationError(f"{name} must be finite, got {value!r}")
    return number
