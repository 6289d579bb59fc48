"""Experiments: methods, resumable sweeps (local pool and Ray), summaries, the command line."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import rrtpi_mj
from rrtpi_mj import cli
from rrtpi_mj.domains import PuddleWorld
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.experiments import METHODS, PAPER, Job, compare_jobs, read_results, reproduce_jobs, run_job, run_sweep
from rrtpi_mj.experiments import sweep as sweep_module
from rrtpi_mj.experiments.methods import TREE_METHODS, random_state_experience, random_walk_experience
from rrtpi_mj.experiments.report import markdown_table, plot_against_samples, plot_configurations, summarize
from rrtpi_mj.experiments.reproduce import run_experiment

TINY = dict(iterations=1, samples=120)


def strip(record):
    return {k: v for k, v in record.items() if not k.endswith("seconds")}


def test_job_keys_round_trip_and_bad_methods():
    job = Job("rrtpi", controller="pd", iterations=5, samples=3000, seed=3, robot_options=(("noise_std", 0.1),))
    assert Job.from_key(job.key()) == job and job.config == "5x3000" and job.transitions == 15000
    assert Job("rrtpi", seed=1).key() != Job("rrtpi", seed=2).key()
    with pytest.raises(ConfigurationError, match="unknown method 'sarsa'"):
        Job("sarsa")


@pytest.mark.parametrize("method", METHODS)
def test_every_method_runs_and_repeats(method):
    a, b = run_job(Job(method, **TINY, seed=4)), run_job(Job(method, **TINY, seed=4))
    assert strip(a) == strip(b)
    assert a["method"] == method and a["transitions"] == 120
    assert a["rollout_length"] > 0 and a["rollout_stopped"] in ("terminal", "cap", "stuck")
    has_tree = method in TREE_METHODS
    assert (a["tree_path_length"] is not None) == has_tree
    json.dumps(a)  # JSON-able


def test_random_state_experience_is_unlinked_single_steps():
    world = PuddleWorld.preset("paper", controller="kinematic")
    data = random_state_experience(world, 500, np.random.default_rng(0))
    assert len(data.states) == 500
    assert not world.classify(data.states).any(), "no transition starts in a terminal state"
    steps = np.linalg.norm(data.next_states - data.states, axis=1)
    assert steps.max() <= 1.0 + 1e-9 and steps.min() > 0
    np.testing.assert_array_equal(world.classify(data.next_states) != 0, data.terminal)
    # Not a tree: hardly any transition starts where another ended.
    ends = {tuple(np.round(s, 9)) for s in data.next_states}
    assert sum(tuple(np.round(s, 9)) in ends for s in data.states) < 5


def test_random_walks_are_trajectories_from_the_start():
    world = PuddleWorld.preset("paper", controller="kinematic")
    data = random_walk_experience(world, 3000, np.random.default_rng(1))
    np.testing.assert_allclose(data.states[0], world.start)
    for i in range(len(data.states) - 1):
        expected = world.start if data.terminal[i] else data.next_states[i]
        np.testing.assert_allclose(data.states[i + 1], expected)
    np.testing.assert_array_equal(world.classify(data.next_states) != 0, data.terminal)


def test_sweep_appends_each_run_and_resumes(tmp_path, monkeypatch):
    results = tmp_path / "results.jsonl"
    jobs = [Job("random-walk", **TINY, seed=s) for s in range(4)]
    calls = []

    def counting(job):
        calls.append(job.seed)
        if len(calls) == 3:
            raise KeyboardInterrupt  # Ctrl-C during the third run
        return run_job(job)

    monkeypatch.setattr(sweep_module, "run_job_safely", counting)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(jobs, results, workers=1, progress=False)
    assert len(read_results(results)) == 2, "the two finished runs are on disk"
    with open(results, "a") as fh:
        fh.write('{"key": "cut short by a ki')  # a kill in the middle of a write
    calls.clear()
    monkeypatch.setattr(sweep_module, "run_job_safely", lambda job: (calls.append(job.seed), run_job(job))[1])
    records = run_sweep(jobs, results, workers=1, progress=False)
    assert calls == [2, 3], "only the unfinished runs run again"
    assert [r["seed"] for r in records] == [0, 1, 2, 3]
    assert len(read_results(results)) == 4
    calls.clear()
    run_sweep(jobs, results, workers=1, progress=False)
    assert calls == []


def test_the_cache_key_follows_every_source_byte(tmp_path):
    package = Path(rrtpi_mj.__file__).resolve().parent
    copy = tmp_path / "copy" / "rrtpi_mj"
    shutil.copytree(package, copy, ignore=shutil.ignore_patterns("__pycache__"))
    digest = sweep_module.source_digest(copy)
    assert len(digest) == 64 and digest == sweep_module.source_digest(package), "the same sources, anywhere"
    (copy / "notes.txt").write_text("not code")
    (copy / "__pycache__").mkdir(exist_ok=True)
    (copy / "__pycache__" / "x.pyc").write_bytes(b"\0")
    assert sweep_module.source_digest(copy) == digest, "only .py files count"
    victim = copy / "policy.py"
    source = victim.read_bytes()
    victim.write_bytes(source[:-1] + bytes([source[-1] ^ 1]))  # one bit of one byte
    changed = sweep_module.source_digest(copy)
    assert changed != digest
    victim.write_bytes(source)
    assert sweep_module.source_digest(copy) == digest
    victim.rename(copy / "policy2.py")
    assert sweep_module.source_digest(copy) not in (digest, changed), "a file's name counts too"
    # the models count as well; and the installed package's digest is computed once
    models = tmp_path / "models"
    models.mkdir()
    (models / "arm.xml").write_text("<mujoco/>")
    with_models = sweep_module.source_digest(package, models)
    (models / "arm.xml").write_text("<mujoco />")
    assert sweep_module.source_digest(package, models) != with_models != digest
    assert sweep_module.source_digest() is sweep_module.source_digest()


def test_a_sweep_reruns_what_other_code_made(tmp_path, monkeypatch):
    results = tmp_path / "results.jsonl"
    jobs = [Job("random-walk", **TINY, seed=0)]
    calls = []
    monkeypatch.setattr(sweep_module, "run_job_safely", lambda job: (calls.append(job.seed), run_job(job))[1])
    (first,) = run_sweep(jobs, results, workers=1, progress=False)
    assert first["code"] == sweep_module.source_digest() and calls == [0]
    run_sweep(jobs, results, workers=1, progress=False)
    assert calls == [0], "the same code: reused"
    monkeypatch.setattr(sweep_module, "source_digest", lambda: "edited")
    (again,) = run_sweep(jobs, results, workers=1, progress=False)
    assert calls == [0, 0] and again["code"] == "edited", "an edit of the code runs it again"
    assert read_results(results, code="edited")[again["key"]] == again
    assert len(read_results(results)) == 1 and len(read_results(results, code=first["code"])) == 1


def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    from rrtpi_mj.errors import RRSTStalledError
    from rrtpi_mj.experiments import methods

    real = methods.run_job

    def stalls_on_seed_1(job):
        if job.seed == 1:
            raise RRSTStalledError("ConstructRRST drew 310000 samples but added only 1671 of 3000 nodes")
        return real(job)

    monkeypatch.setattr(methods, "run_job", stalls_on_seed_1)
    jobs = [Job("random-walk", **TINY, seed=s) for s in range(3)]
    records = run_sweep(jobs, tmp_path / "r.jsonl", workers=1, progress=False)
    assert "RRSTStalledError" in records[1]["error"] and records[1]["rollout_length"] is None
    assert not records[0].get("error") and not records[2].get("error")
    (row,) = summarize(records, optimum=114.0)
    assert row["runs"] == 2 and row["failed"] == 1
    assert "2 (+1 failed)" in markdown_table([row], 114.0)


def test_process_pool_matches_inline(tmp_path):
    jobs = [Job("rrtpi", **TINY, seed=s) for s in range(2)] + [Job("random-states", **TINY, seed=0)]
    pooled = run_sweep(jobs, tmp_path / "a.jsonl", workers=2, progress=False)
    inline = run_sweep(jobs, tmp_path / "b.jsonl", workers=1, progress=False)
    assert [strip(r) for r in pooled] == [strip(r) for r in inline]


def test_ray_cluster_matches_the_local_backend(tmp_path):
    ray = pytest.importorskip("ray")
    jobs = [Job("rrtpi", **TINY, seed=s) for s in range(2)]
    local = run_sweep(jobs, tmp_path / "local.jsonl", workers=1, progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = run_sweep(jobs, tmp_path / "ray.jsonl", backend="ray", progress=False)
    finally:
        ray.shutdown()
    assert [strip(r) for r in remote] == [strip(r) for r in local]


def test_bad_sweep_options(tmp_path):
    with pytest.raises(ConfigurationError, match="backend"):
        run_sweep([Job("rrtpi")], tmp_path / "r.jsonl", backend="slurm")
    with pytest.raises(ConfigurationError, match="workers"):
        run_sweep([Job("rrtpi")], tmp_path / "r.jsonl", workers=0)
    with pytest.raises(ConfigurationError, match="address"):
        run_sweep([Job("rrtpi")], tmp_path / "r.jsonl", address="1.2.3.4:6379")


def test_job_lists():
    jobs = reproduce_jobs(runs=15)
    assert len(jobs) == 30 and {j.config for j in jobs} == set(PAPER)
    assert sorted({j.seed for j in jobs}) == list(range(15))
    jobs = compare_jobs(runs=2, budgets=(3000, 15000))
    assert len(jobs) == len(METHODS) * 2 * 2
    assert all(j.transitions in (3000, 15000) for j in jobs)
    assert {j.iterations for j in jobs if j.method == "random-walk"} == {1}


def test_summary_statistics_by_hand(tmp_path):
    def record(config, tree, reached, rollout, goal):
        return {
            "method": "rrtpi",
            "config": config,
            "transitions": 15000,
            "tree_path_length": tree,
            "tree_reached_goal": reached,
            "rollout_length": rollout,
            "rollout_reached_goal": goal,
            "seconds": 2.0,
            "seed": 0,
        }

    records = [record("1x15000", 120.0, True, 200.0, True), record("1x15000", 130.0, False, 300.0, False)]
    records += [record("5x3000", 110.0, True, 150.0, True)]
    (a, b) = summarize(records, optimum=100.0, paper=PAPER)
    assert a["runs"] == 2 and a["tree_mean"] == 125.0 and a["tree_std"] == pytest.approx(np.std([120, 130], ddof=1))
    assert a["tree_goal_rate"] == 0.5 and a["tree_ratio"] == 1.25 and a["rollout_goal_rate"] == 0.5
    assert a["paper"] == 173.27 and math.isnan(b["tree_std"]), "one run has no spread"
    assert a["tree_goal_mean"] == 120.0, "the mean over goal-reaching runs only"
    table = markdown_table([a, b], 100.0)
    assert "125.00 ± 7.07 (1.250)" in table and "173.27" in table and "147.84" in table
    plot_configurations(records, 100.0, tmp_path / "c.png", PAPER)
    plot_against_samples(records, 100.0, tmp_path / "s.png")
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG" and (tmp_path / "s.png").stat().st_size > 0


def test_run_experiment_writes_its_files(tmp_path):
    jobs = [Job("rrtpi", **TINY, seed=s) for s in range(2)]
    rows, table = run_experiment(jobs, tmp_path, title="tiny", workers=1, progress=False)
    assert rows[0]["runs"] == 2 and "114.03" in table
    for name in ("results.jsonl", "summary.md", "summary.csv", "plot.png"):
        assert (tmp_path / name).is_file()


def test_compare_command(tmp_path, capsys):
    argv = ["compare", "--runs", "1", "--budgets", "100", "--methods", "rrtpi,random-walk", "--workers", "1"]
    assert cli.main([*argv, "--out", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "| rrtpi | 5 x 20 |" in out and "| random-walk | 1 x 100 |" in out
    assert cli.main(["compare", "--budgets", "abc", "--out", str(tmp_path)]) == 2
    assert "--budgets must be integers" in capsys.readouterr().err


def test_reached_goal_means_a_goal_node():
    for seed in range(3):
        record = run_job(Job("rrtpi", iterations=2, samples=400, seed=seed))
        assert (record["goal_nodes"] > 0) == (record["shortest_goal_path"] is not None)
        assert not record["tree_reached_goal"] or record["goal_nodes"] > 0


def test_batch_is_a_speed_knob_not_part_of_the_key():
    exact, auto = Job("rrtpi", **TINY, batch=1), Job("rrtpi", **TINY, batch="auto")
    assert '"batch"' not in exact.key() and exact.key() == auto.key()
    assert Job.from_key(auto.key()) == auto and Job.from_key(exact.key()).key() == exact.key()
    with pytest.raises(ConfigurationError, match="batch"):
        Job("rrtpi", batch=0)
    record = run_job(auto)
    assert record["batch"] == "auto" and record["tree_path_length"] is not None


def test_job_batch_is_normalised():
    assert Job("rrtpi", batch=2.0).key() == Job("rrtpi", batch=2).key()
    assert Job("rrtpi", batch=np.int64(4)).batch == 4 and isinstance(Job("rrtpi", batch=np.int64(4)).batch, int)
    for bad in (True, "AUTO", 0, 1.5):
        with pytest.raises(ConfigurationError, match="batch"):
            Job("rrtpi", batch=bad)
