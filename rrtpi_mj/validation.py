"""Argument checks shared by the package: each returns the clean value or raises ConfigurationError."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rrtpi_mj.errors import ConfigurationError

__all__ = [
    "MAX_COORDINATE",
    "MIN_SPAN",
    "MIN_STEP",
    "bounded_float",
    "check_box",
    "discount",
    "finite_float",
    "positive_int",
    "vector3",
]

#: the largest magnitude of a state-space bound: beyond it squared distances overflow, or a
#: step loses every digit it needs
MAX_COORDINATE = 1e9
#: the smallest side of a state space, relative to the magnitude of its bounds (at least 1)
MIN_SPAN = 1e-6
#: the smallest step, relative to the state space's size (its largest side or bound
#: magnitude): below it no move is resolvable in float64
MIN_STEP = 1e-9


def positive_int(value: Any, name: str, *, minimum: int = 1, maximum: int | None = None) -> int:
    """``value`` as an int >= ``minimum`` (and <= ``maximum``, if given); bools, floats with a
    fraction, NaN and None are refused.

    Raises:
        ConfigurationError: naming ``name`` and the bounds.
    """
    wanted = f"an integer >= {minimum}" if maximum is None else f"an integer in [{minimum}, {maximum}]"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer, float, np.floating)):
        raise ConfigurationError(f"{name} must be {wanted}, got {value!r}")
    if isinstance(value, (float, np.floating)) and not (math.isfinite(value) and float(value).is_integer()):
        raise ConfigurationError(f"{name} must be {wanted}, got {value!r}")
    if value < minimum or (maximum is not None and value > maximum):
        raise ConfigurationError(f"{name} must be {wanted}, got {value!r}")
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


def generator(value: Any, name: str = "rng") -> np.random.Generator:
    """A numpy Generator: ``value`` itself if it is one, else a new one seeded by ``value``, a
    non-negative int (bools and floats are refused).

    Raises:
        ConfigurationError: naming ``name``.
    """
    if isinstance(value, np.random.Generator):
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ConfigurationError(f"{name} must be a numpy Generator or a non-negative int seed, got {value!r}")
    return np.random.default_rng(positive_int(value, f"{name} (a seed)", minimum=0))


def discount(value: Any, name: str = "gamma") -> float:
    """``value`` as a discount factor: a finite float in [0, 1).

    Raises:
        ConfigurationError: "gamma must be a number" / "must be finite" (see ``finite_float``),
            or "gamma must lie in [0, 1)", naming ``name``.
    """
    number = finite_float(value, name)
    if not 0 <= number < 1:
        raise ConfigurationError(f"{name} must lie in [0, 1), got {value!r}")
    return number


def bounded_float(
    value: Any, name: str, *, low: float | None = None, high: float | None = None, low_open: bool = False
) -> float:
    """``value`` as a finite float in [low, high] (``(low, high]`` with ``low_open``).

    Raises:
        ConfigurationError: if it is not a finite number within the bounds, naming them.
    """
    number = finite_float(value, name)
    below = low is not None and (number <= low if low_open else number < low)
    above = high is not None and number > high
    if below or above:
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        bracket = "(" if low_open or low is None else "["
        raise ConfigurationError(f"{name} must lie in {bracket}{lo}, {hi}], got {value!r}")
    return number


def check_box(low: np.ndarray, high: np.ndarray, what: str) -> float:
    """Refuse state-space bounds of absurd magnitude or size; return the box's scale.

    Args:
        low, high: (d,) finite bounds with low < high.
        what: how the caller names the bounds, for messages.

    Returns:
        The scale steps are measured against: the largest of the sides and bound magnitudes.

    Raises:
        ConfigurationError: a bound beyond +-MAX_COORDINATE, or a side shorter than
            MIN_SPAN x max(1, largest bound magnitude).
    """
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    magnitude = float(np.max(np.abs(np.concatenate([low, high]))))
    if magnitude > MAX_COORDINATE:
        raise ConfigurationError(
            f"{what} must lie within +-{MAX_COORDINATE:g}, got {low.tolist()}-{high.tolist()}; rescale"
        )
    shortest = MIN_SPAN * max(1.0, magnitude)
    if np.any(high - low < shortest):
        raise ConfigurationError(
            f"{what} {low.tolist()}-{high.tolist()} are too narrow: each side must be at least {shortest:.3g} "
            f"({MIN_SPAN:g} x max(1, largest |bound|)); widen them"
        )
    return max(float(np.max(high - low)), magnitude)


def vector3(value: object, name: str) -> np.ndarray:
    """``value`` as three finite floats (a point in metres), or a ConfigurationError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{name} must be three numbers (x, y, z), got {value!r}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigurationError(f"{name} must be three finite numbers (x, y, z), got {value!r}")
    return arr
