"""The wheel ships the MJCF models inside the package, so a non-editable install finds them."""

from __future__ import annotations

import ast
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
        "import rrtpi_mj.state_space, rrtpi_mj.tree_arrays, rrtpi_mj.optimum\n"
        "import rrtpi_mj.plan, rrtpi_mj.policy, rrtpi_mj.mdp, rrtpi_mj.envelope\n"
        "from rrtpi_mj import RRTPI\n"
        "bad = [m for m in ('mujoco', 'matplotlib', 'rrtpi_mj.viz', 'rrtpi_mj.cli', 'rrtpi_mj.commands',"
        " 'rrtpi_mj.domains.puddle', 'rrtpi_mj.envs', 'gymnasium', 'dm_env')"
        " if m in sys.modules]\n"
        "print(bad)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def _imports() -> dict[str, set[str]]:
    """Module -> the package modules it imports anywhere (at the top, in a function, or lazily)."""
    package = ROOT / "rrtpi_mj"
    modules = {}
    for file in package.rglob("*.py"):
        parts = file.relative_to(ROOT).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = file
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, file in modules.items():
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("rrtpi_mj"):
                graph[name] |= {f"{node.module}.{a.name}" for a in node.names} & modules.keys()
                graph[name] |= {node.module} & modules.keys()
            elif isinstance(node, ast.Import):
                graph[name] |= {a.name for a in node.names} & modules.keys()
    return graph


@pytest.mark.skipif(not (ROOT / "pyproject.toml").is_file(), reason="needs the source tree")
def test_no_module_imports_itself_through_others():
    """No import cycle in the package, not even a lazy one inside a function."""
    graph = _imports()
    cycles = []
    for start in graph:
        seen, todo = set(), list(graph[start])
        while todo:
            name = todo.pop()
            if name == start:
                cycles.append(start)
                break
            if name not in seen:
                seen.add(name)
                todo.extend(graph[name])
    assert cycles == []


@pytest.mark.skipif(not (ROOT / "pyproject.toml").is_file(), reason="needs the source tree")
def test_controllers_sit_below_the_domains():
    """The local controllers take a StateSpace (rrtpi_mj.state_space), never a domain module."""
    graph = _imports()
    controllers = [name for name in graph if name.startswith("rrtpi_mj.controllers")]
    assert len(controllers) >= 4
    upward = {name: sorted(m for m in graph[name] if m.startswith("rrtpi_mj.domains")) for name in controllers}
    assert all(not found for found in upward.values()), upward
    assert "rrtpi_mj.state_space" in graph["rrtpi_mj.controllers.base"]
def test_environments_render_only_when_asked():
    """``import rrtpi_mj.envs`` (and stepping) loads neither the viz layer nor matplotlib."""
    code = (
        "import sys, numpy as np, gymnasium as gym\n"
        "import rrtpi_mj.envs\n"
        "env = gym.make('rrtpi_mj/Puddle-paper-v0', controller='kinematic')\n"
        "env.reset(seed=0); env.step(np.array([20.0, 20.0]))\n"
        "print([m for m in ('matplotlib', 'rrtpi_mj.viz', 'rrtpi_mj.cli') if m in sys.modules])\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
