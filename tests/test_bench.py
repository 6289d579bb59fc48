"""scripts/bench.py runs end to end on its quick sizes (it measures; this only checks it works)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load_bench():
    spec = importlib.util.spec_from_file_location("bench", ROOT / "scripts" / "bench.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_quick_benchmark_writes_every_figure(tmp_path, monkeypatch):
    bench = load_bench()
    # Keep OMPL out (it is the optional [bench] extra) and the run short.
    monkeypatch.setattr(bench, "ompl_geometric", lambda *args, **kwargs: (_ for _ in ()).throw(ImportError()))
    out = tmp_path / "bench.json"
    assert bench.main(["--quick", "--json", str(out)]) == 0
    figures = json.loads(out.read_text())
    for key in ("kinematic", "kinematic_batch1", "pd", "pd_batch1", "physics", "fpe", "memory", "targets"):
        assert key in figures
    # the default batch grows exactly batch 1's trees (what bench checks beside its timings)
    assert all(row["identical_to_default"] for row in [*figures["kinematic_batch1"], figures["pd_batch1"]])
    assert all(row["nodes_per_second"] > 0 for row in figures["kinematic"])
    assert figures["physics"]["extensions_per_second"] > 0
    assert figures["memory"]["nodes"] == 10001
    assert 0 < figures["fpe"]["ratio"]


def test_grow_reports_marginal_cost():
    bench = load_bench()
    from rrtpi_mj.domains import PuddleWorld

    row = bench.grow(PuddleWorld.preset("paper", controller="kinematic"), 500, 1)
    assert row["nodes"] == 500 and row["marginal_us_per_node"] > 0
    assert row["seconds"] == pytest.approx(500 * row["us_per_node"] / 1e6)
