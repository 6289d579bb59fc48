"""The shared argument checks, and that counts reach them from every public entry point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rrtpi_mj.domains import StateSpace
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.fpe import Experience, fitted_policy_evaluation
from rrtpi_mj.particles import ParticlePdf
from rrtpi_mj.validation import discount, finite_float, generator, positive_int


@pytest.mark.parametrize("value", [0, -1, 2.5, float("nan"), float("inf"), None, "3", True, [3]])
def test_positive_int_refuses(value):
    with pytest.raises(ConfigurationError, match="count must be an integer >= 1"):
        positive_int(value, "count")


@pytest.mark.parametrize("value,expected", [(1, 1), (3.0, 3), (np.int64(7), 7), (np.float32(2), 2)])
def test_positive_int_accepts(value, expected):
    out = positive_int(value, "count")
    assert out == expected and type(out) is int


def test_minimum_zero():
    assert positive_int(0, "seed", minimum=0) == 0
    with pytest.raises(ConfigurationError, match="seed must be an integer >= 0"):
        positive_int(-1, "seed", minimum=0)


@pytest.mark.parametrize(
    "value,message",
    [(float("nan"), "finite"), ("x", "a number"), (None, "a number"), (True, "a number"), (float("-inf"), "finite")],
)
def test_finite_float(value, message):
    with pytest.raises(ConfigurationError, match=message):
        finite_float(value, "gamma")
    assert finite_float("2.5", "gamma") == 2.5


def test_nan_counts_reach_the_checks():
    space = StateSpace((0.0, 0.0), (1.0, 1.0))
    with pytest.raises(ConfigurationError, match="particles"):
        ParticlePdf.from_value(space, None, float("nan"), np.random.default_rng(0))
    d = Experience(np.zeros((2, 2)), np.ones((2, 2)), np.zeros(2), np.zeros(2, bool))
    for kwargs, name in [
        (dict(max_iterations=float("nan")), "max FPE iterations"),
        (dict(max_iterations=None), "max FPE iterations"),
        (dict(patience=float("nan")), "patience"),
    ]:
        with pytest.raises(ConfigurationError, match=name):
            fitted_policy_evaluation(d, gamma=0.9, **kwargs)


@pytest.mark.parametrize("value", [0, 0.0, 0.5, np.float32(0.25), 0.999999])
def test_discount_accepts_the_half_open_unit_interval(value):
    assert discount(value) == float(value) and isinstance(discount(value), float)


@pytest.mark.parametrize(
    "value, match",
    [
        (1.0, r"gamma must lie in \[0, 1\), got 1.0"),
        (-0.1, r"gamma must lie in \[0, 1\)"),
        (math.nan, "gamma must be finite"),
        ("x", "gamma must be a number"),
        (True, "gamma must be a number"),
    ],
)
def test_discount_refuses_the_rest_with_its_name(value, match):
    with pytest.raises(ConfigurationError, match=match):
        discount(value)
    with pytest.raises(ConfigurationError, match="^discount"):
        discount(value, "discount")


def test_generator_takes_a_generator_or_a_seed():
    rng = np.random.default_rng(7)
    assert generator(rng) is rng
    assert generator(np.int64(3)).random() == np.random.default_rng(3).random()
    for bad in (True, 1.0, -1, None, "3"):
        with pytest.raises(ConfigurationError, match="rng"):
            generator(bad)
