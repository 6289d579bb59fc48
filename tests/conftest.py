"""Fixtures and hooks only; the shared helpers (small worlds, tree checks) live in ``worlds.py`` and ``trees.py``."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
from worlds import CONTROLLERS  # noqa: E402

#: The file MuJoCo appends every warning and error to, in the current working directory.
MUJOCO_LOG = "MUJOCO_LOG.TXT"


@pytest.fixture(params=CONTROLLERS)
def controller(request: pytest.FixtureRequest) -> str:
    """Each puddle-world controller in turn."""
    return request.param


@pytest.fixture
def mujoco_log_in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Run the test in ``tmp_path``, so the MUJOCO_LOG.TXT that MuJoCo writes on a warning lands there.

    For tests that make MuJoCo warn on purpose (an unstable simulation); returns the log's path.
    """
    monkeypatch.chdir(tmp_path)
    return tmp_path / MUJOCO_LOG


def _log_stamp(path: Path) -> tuple[int, int] | None:
    try:
        stat = path.stat()
    except FileNotFoundError:
        return None
    return stat.st_size, stat.st_mtime_ns


@pytest.fixture(scope="session")
def _watched_logs(pytestconfig: pytest.Config) -> list[Path]:
    """Where a stray MUJOCO_LOG.TXT would land: the directory pytest started in and the repository root."""
    return sorted({Path.cwd() / MUJOCO_LOG, Path(pytestconfig.rootpath) / MUJOCO_LOG})


@pytest.fixture(autouse=True)
def _no_mujoco_log_left(request: pytest.FixtureRequest, _watched_logs: list[Path]):
    """Fail a test that makes MuJoCo write MUJOCO_LOG.TXT into the working directory or the repository root.

    A test that warns on purpose uses ``mujoco_log_in_tmp``; one that warns by accident has a bug to look at.
    """
    before = [_log_stamp(path) for path in _watched_logs]
    yield
    for path, stamp in zip(_watched_logs, before, strict=True):
        if _log_stamp(path) != stamp:
            pytest.fail(
                f"{request.node.nodeid} made MuJoCo write {path} (a MuJoCo warning or error, see the file); "
                "run the test in a temporary directory with the mujoco_log_in_tmp fixture, or fix the warning",
                pytrace=False,
            )
