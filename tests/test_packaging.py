"""The wheel ships the MJCF models inside the package, so a non-editable install finds them."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(not (ROOT / "pyproject.toml").is_file(), reason="needs the source tree")
def test_wheel_contains_models(tmp_path):
    pytest.importorskip("hatchling")
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "runs", "__pycache__", "*.egg-info"))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp_path / "dist"),
            str(src),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    (wheel,) = (tmp_path / "dist").glob("rrtpi_mj-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "rrtpi_mj/models/point_mass_puddle.xml" in names
    assert "rrtpi_mj/py.typed" in names
    assert not any(n.startswith("tests/") for n in names)


def test_algorithm_modules_never_load_mujoco():
    """The wall: nearest, particles, fpe, rrst and rrtpi import neither MuJoCo, the viz layer nor the commands."""
    code = (
        "import sys\n"
        "import rrtpi_mj.nearest, rrtpi_mj.particles, rrtpi_mj.fpe, rrtpi_mj.rrst, rrtpi_mj.rrtpi\n"
        "from rrtpi_mj import RRTPI\n"
        "bad = [m for m in ('mujoco', 'matplotlib', 'rrtpi_mj.viz', 'rrtpi_mj.cli', 'rrtpi_mj.commands',"
        " 'rrtpi_mj.domains.puddle') if m in sys.modules]\n"
        "print(bad)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
