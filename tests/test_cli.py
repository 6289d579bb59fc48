"""The rrtpi-mj command line and the run script, end to end on tiny runs."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rrtpi_mj import cli
from rrtpi_mj.run_directory import write_run

ROOT = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"
TINY = ["--samples", "60", "--iterations", "2", "--particles", "500", "--quiet"]


def read_path(out: Path) -> np.ndarray:
    with open(out / "best_path.csv") as fh:
        rows = list(csv.DictReader(fh))
    return np.array([[float(r["x"]), float(r["y"])] for r in rows])


@pytest.mark.parametrize("controller", ["kinematic", "pd"])
def test_run_puddle_writes_everything(tmp_path, controller, capsys):
    out = tmp_path / "run"
    assert cli.main(["run", "puddle", "--controller", controller, "--out", str(out), "--seed", "3", *TINY]) == 0
    printed = capsys.readouterr().out
    assert "best tree path" in printed and f"wrote {out}" in printed
    for name in ("metrics.json", "best_path.csv", "tree.npz", "tree.png", "value.png", "best_path.png"):
        assert (out / name).is_file(), name
    for name in ("tree.png", "value.png", "best_path.png"):
        assert (out / name).read_bytes()[:8] == PNG
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["config"]["domain"]["controller"] == controller
    assert metrics["config"]["samples"] == 60 and metrics["config"]["seed"] == 3
    assert len(metrics["history"]) == 2 and metrics["history"][0]["tree_size"] == 61
    path = read_path(out)
    np.testing.assert_allclose(path[0], [10, 10])
    assert metrics["path_length"] == pytest.approx(np.linalg.norm(np.diff(path, axis=0), axis=1).sum(), rel=1e-8)
    assert set(metrics["best_paths"]) == {"value", "goal-value", "goal-shortest"}
    tree = np.load(out / "tree.npz")
    assert tree["states"].shape == (61, 2) and tree["parents"][0] == -1
    assert not list(tmp_path.glob(".run.*")), "no staging directory is left behind"


def test_existing_output_needs_force(tmp_path, capsys):
    out = tmp_path / "run"
    base = ["run", "puddle", "--controller", "kinematic", "--out", str(out), *TINY]
    assert cli.main(base) == 0
    first = (out / "metrics.json").read_text()
    assert cli.main(base) == 2
    assert "exists and is not empty; pass --force" in capsys.readouterr().err
    assert cli.main([*base, "--seed", "5", "--force"]) == 0
    assert (out / "metrics.json").read_text() != first, "--force replaces an earlier run"


def test_force_never_replaces_a_directory_that_is_not_a_run(tmp_path, capsys, monkeypatch):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "keep.txt").write_text("mine")
    assert cli.main(["run", "puddle", "--controller", "kinematic", "--out", str(mine), "--force", *TINY]) == 2
    assert "holds no metrics.json, so it is not an earlier run" in capsys.readouterr().err
    assert (mine / "keep.txt").read_text() == "mine"
    monkeypatch.chdir(mine)
    for where in (".", ".."):
        assert cli.main(["run", "puddle", "--controller", "kinematic", "--out", where, "--force", *TINY]) == 2
        assert "refusing to write the run into" in capsys.readouterr().err
    assert sorted(p.name for p in mine.iterdir()) == ["keep.txt"]


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    from rrtpi_mj import RRTPI
    from rrtpi_mj.domains import PuddleWorld
    from rrtpi_mj.viz import plots

    result = RRTPI(PuddleWorld.preset("paper", controller="kinematic"), samples=30, particles=200).run(1)

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(plots, "save_run_figures", broken)
    with pytest.raises(OSError, match="disk full"):
        write_run(result, tmp_path / "run")
    assert list(tmp_path.iterdir()) == [], "neither the run nor its staging directory remains"


@pytest.mark.parametrize(
    "argv,message",
    [
        (["run", "puddle", "--samples", "0"], "expected an integer >= 1, got 0"),
        (["run", "puddle", "--iterations", "-2"], "expected an integer >= 1, got -2"),
        (["run", "puddle", "--samples", "many"], "expected an integer >= 1, got 'many'"),
        (["run", "puddle", "--preset", "nope"], "invalid choice: 'nope'"),
        (["run", "puddle", "--controller", "mpc"], "invalid choice: 'mpc'"),
        (["run", "walker"], "invalid choice: 'walker'"),
        (["run", "puddle", "--noise-std", "nan"], "expected a finite number >= 0"),
        (["run", "puddle", "--seed", "-1"], "expected an integer >= 0"),
    ],
)
def test_bad_arguments(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_domain_errors_are_reported_not_raised(tmp_path, capsys):
    code = cli.main(
        ["run", "puddle", "--controller", "kinematic", "--noise-std", "0.5", "--out", str(tmp_path / "r"), *TINY]
    )
    assert code == 2
    assert "rrtpi-mj: error: noise_std needs controller='pd'" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_help_explains_every_option(capsys):
    with pytest.raises(SystemExit):
        cli.main(["run", "puddle", "--help"])
    text = capsys.readouterr().out
    for option in (
        "--preset",
        "--iterations",
        "--samples",
        "--particles",
        "--controller",
        "--seed",
        "--out",
        "--force",
        "--best",
        "--noise-std",
        "--terminal-nearest",
    ):
        assert option in text
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    assert "run" in capsys.readouterr().out


def test_reacher_script_in_subprocess(tmp_path):
    out = tmp_path / "arm"
    argv = [sys.executable, str(ROOT / "scripts" / "run_reacher.py"), "--out", str(out), "--no-figures", *TINY]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "reacher/easy, pd controller" in done.stdout and (out / "metrics.json").is_file()


def test_script_and_console_entry_in_subprocess(tmp_path):
    """The thin script and `python -m rrtpi_mj` run as a user would run them."""
    out = tmp_path / "script"
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "run_point_mass_puddle.py"),
            "--controller",
            "kinematic",
            "--out",
            str(out),
            *TINY,
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert (out / "metrics.json").is_file()
    proc = subprocess.run(
        [sys.executable, "-m", "rrtpi_mj", "run", "puddle", "--help"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0 and "--controller" in proc.stdout


@pytest.mark.parametrize("controller", ["pd", "mink"])
def test_run_reacher_writes_everything(tmp_path, controller, capsys):
    out = tmp_path / "arm"
    argv = ["run", "reacher", "--controller", controller, "--out", str(out), "--samples", "150", "--iterations", "2"]
    assert cli.main([*argv, "--particles", "1000", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert f"reacher/easy, {controller} controller" in printed and "best tree path (goal-value)" in printed
    for name in ("tree.png", "value.png", "best_path.png", "workspace.png"):
        assert (out / name).read_bytes()[:8] == PNG, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["robot"] == "reacher" and metrics["best_rule"] == "goal-value"
    assert metrics["config"]["domain"]["controller"] == controller
    assert metrics["config"]["domain"]["wrap"] == [True, False]
    with open(out / "best_path.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0])[:5] == ["node", "shoulder", "wrist", "finger_x", "finger_y"]
    q = np.array([[float(r["shoulder"]), float(r["wrist"])] for r in rows])
    tip = np.array([[float(r["finger_x"]), float(r["finger_y"])] for r in rows])
    np.testing.assert_allclose(q[0], [0.0, 0.5])
    # The fingertip columns are the forward kinematics of the joint columns (0.12 m links).
    fk = 0.12 * np.column_stack([np.cos(q[:, 0]) + np.cos(q.sum(1)), np.sin(q[:, 0]) + np.sin(q.sum(1))])
    np.testing.assert_allclose(tip, fk, atol=1e-8)
    # The terminal column agrees with the geometry of the fingertip column.
    in_target = np.hypot(*(tip - [-0.15, 0.10]).T) < 0.05
    in_obstacle = np.hypot(*(tip - [0.06, 0.19]).T) < 0.04
    expected = np.where(in_target, 1, np.where(in_obstacle, 2, 0))
    np.testing.assert_array_equal([int(r["terminal"]) for r in rows], expected)
    assert metrics["reached_goal"] == bool(in_target[-1])


def test_reacher_options_are_checked(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.main(["run", "reacher", "--controller", "kinematic"])
    assert "invalid choice: 'kinematic'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["run", "reacher", "--step", "0"])
    assert "expected a finite number > 0" in capsys.readouterr().err
