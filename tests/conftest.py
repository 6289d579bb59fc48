"""Shared fixtures: small worlds and runs."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from rrtpi_mj.domains import Box, PuddleWorld  # noqa: E402

CONTROLLERS = ("kinematic", "pd")


@pytest.fixture(params=CONTROLLERS)
def controller(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def paper_world(controller: str) -> PuddleWorld:
    return PuddleWorld.preset("paper", controller=controller)


def small_world(controller: str, **overrides) -> PuddleWorld:
    """A 20 x 20 world with a puddle and a goal near the start, so tiny trees hit both."""
    kwargs = dict(
        start=(2.0, 2.0),
        puddles=[Box((6.0, 0.0), (8.0, 12.0))],
        goal=Box((14.0, 14.0), (20.0, 20.0)),
        bounds=((0.0, 0.0), (20.0, 20.0)),
        controller=controller,
    )
    kwargs.update(overrides)
    return PuddleWorld(**kwargs)
