#!/usr/bin/env python
"""The performance benchmark (a script, not a test): every figure measured in one run, here.

    python scripts/bench.py [--quick] [--skip-reproduction] [--json bench.json]

1. RRST growth, nodes per second: kinematic at 1e3, 1e4, 1e5, 1e6 nodes (batched), plus the
   exact Algorithm 2 (batch 1) at 1e3 and 1e4; pd (MuJoCo physics) at 15000 nodes on the paper
   preset, batch 1 and batched. Samples are uniform over the state space (a first iteration).
2. The physics limit: the same number of extensions with the same 30 substeps as raw
   mujoco.rollout calls with precomputed setpoints on all cores, and nothing else.
3. OMPL (pip install ".[bench]"): geometric RRT (range 1, the same puddle as validity
   checker) and control::RRT whose propagator runs the same MuJoCo point mass for the same
   30 substeps, nodes of tree growth per second (3 s each, a goal they never reach).
4. FPE: seconds per iteration against one plain fit of the same regressor on the same data.
5. The whole reproduction (15 runs of 1 x 15000 and of 5 x 3000, kinematic), wall time, with
   the exact Algorithm 2 (batch 1) and with batch "auto".
6. Peak memory (tracemalloc) while growing a 1e6-node tree.
Ratios against the targets of the performance issue are printed at the end.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from rrtpi_mj.domains import PuddleWorld
from rrtpi_mj.rrst import construct_rrst

HORIZON = 30


def uniform_sampler(world):
    return lambda n, rng: world.space.sample_uniform(n, rng)


def grow(world, nodes: int, batch: int, seed: int = 0) -> dict:
    """Grow a tree of ``nodes`` new nodes; the average and the marginal (last tenth) cost per node."""
    marks: list[tuple[int, float]] = []

    def progress(done: int, total: int) -> None:
        marks.append((done, time.perf_counter()))

    started = time.perf_counter()
    tree, stats = construct_rrst(
        world,
        uniform_sampler(world),
        nodes,
        np.random.default_rng(seed),
        batch=batch,
        max_draws=100 * nodes,
        progress=progress,
    )
    seconds = time.perf_counter() - started
    done = np.array([m[0] for m in marks])
    times = np.array([m[1] for m in marks])
    i = int(np.searchsorted(done, 0.9 * nodes))
    # The marginal cost needs a few progress reports in the last tenth (not one big batch).
    marginal = (times[-1] - times[i]) / (done[-1] - done[i]) if len(done) - i >= 5 else seconds / nodes
    return {
        "nodes": nodes,
        "batch": batch,
        "seconds": seconds,
        "nodes_per_second": nodes / seconds,
        "us_per_node": 1e6 * seconds / nodes,
        "marginal_us_per_node": 1e6 * marginal,
        "draws": stats.samples_drawn,
    }


def physics_limit(world, extensions: int, chunk: int = 256) -> dict:
    import mujoco
    from mujoco import rollout

    m = world.model
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(m, spec)
    offset = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME)
    rng = np.random.default_rng(0)
    init = np.zeros((extensions, nstate))
    init[:, offset + world.qpos_adr] = rng.uniform(0, 100, (extensions, 2))
    setpoints = init[:, offset + world.qpos_adr] + rng.uniform(-0.7, 0.7, (extensions, 2))
    control = np.ascontiguousarray(setpoints[:, None, :])
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    datas = [mujoco.MjData(m) for _ in range(cores)]
    started = time.perf_counter()
    for i in range(0, extensions, chunk):
        rollout.rollout(m, datas, init[i : i + chunk], control[i : i + chunk], nstep=HORIZON, persistent_pool=True)
    seconds = time.perf_counter() - started
    return {
        "extensions": extensions,
        "threads": cores,
        "seconds": seconds,
        "extensions_per_second": extensions / seconds,
        "steps_per_second": extensions * HORIZON / seconds,
    }


def ompl_geometric(seconds: float) -> dict:
    from ompl import base as ob
    from ompl import geometric as og

    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0)
    bounds.setHigh(100)
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda s: not (50 < s[0] < 70 and 30 < s[1] < 60))
    start, goal = space.allocState(), space.allocState()
    start[0], start[1], goal[0], goal[1] = 10.0, 10.0, 95.0, 95.0
    setup.setStartAndGoalStates(start, goal, 1e-12)  # never reached: the planner grows for the whole time
    planner = og.RRT(setup.getSpaceInformation())
    planner.setRange(1.0)
    planner.setGoalBias(0.0)
    setup.setPlanner(planner)
    began = time.perf_counter()
    setup.solve(seconds)
    took = time.perf_counter() - began
    data = ob.PlannerData(setup.getSpaceInformation())
    planner.getPlannerData(data)
    return {"nodes": data.numVertices(), "seconds": took, "nodes_per_second": data.numVertices() / took}


def ompl_control(world, seconds: float) -> dict:
    import mujoco
    from ompl import base as ob
    from ompl import control as oc

    m, d, adr = world.model, mujoco.MjData(world.model), world.qpos_adr
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0)
    bounds.setHigh(100)
    space.setBounds(bounds)
    controls = oc.RealVectorControlSpace(space, 2)
    cbounds = ob.RealVectorBounds(2)
    cbounds.setLow(-1)
    cbounds.setHigh(1)
    controls.setBounds(cbounds)
    setup = oc.SimpleSetup(controls)
    setup.setStateValidityChecker(lambda s: space.satisfiesBounds(s) and not (50 < s[0] < 70 and 30 < s[1] < 60))

    def propagate(start, control, duration, result):
        # The same point mass, servos and substeps as the pd controller: at rest at the node,
        # setpoint = node + control, 30 physics steps.
        mujoco.mj_resetData(m, d)
        d.qpos[adr[0]], d.qpos[adr[1]] = start[0], start[1]
        d.ctrl[0], d.ctrl[1] = start[0] + control[0], start[1] + control[1]
        for _ in range(HORIZON):
            mujoco.mj_step(m, d)
        result[0], result[1] = d.qpos[adr[0]], d.qpos[adr[1]]

    setup.setStatePropagator(propagate)
    info = setup.getSpaceInformation()
    info.setPropagationStepSize(1.0)
    info.setMinMaxControlDuration(1, 1)
    start, goal = space.allocState(), space.allocState()
    start[0], start[1], goal[0], goal[1] = 10.0, 10.0, 95.0, 95.0
    setup.setStartAndGoalStates(start, goal, 1e-12)
    planner = oc.RRT(info)
    planner.setGoalBias(0.0)
    setup.setPlanner(planner)
    began = time.perf_counter()
    setup.solve(seconds)
    took = time.perf_counter() - began
    data = ob.PlannerData(info)
    planner.getPlannerData(data)
    return {"nodes": data.numVertices(), "seconds": took, "nodes_per_second": data.numVertices() / took}


def fpe_cost(world, nodes: int, iterations: int = 30) -> dict:
    """FPE's seconds per iteration, against one plain fit of the same regressor on the same
    data: the targets of FPE's last iteration (a tree fitted to V's real structure)."""
    from rrtpi_mj.fpe import default_regressor, fitted_policy_evaluation

    tree, _ = construct_rrst(world, uniform_sampler(world), nodes, np.random.default_rng(1), batch=256)
    data = tree.experience()
    started = time.perf_counter()
    result = fitted_policy_evaluation(
        data, gamma=0.9, tolerance=0.0, patience=None, max_iterations=iterations, random_state=0
    )
    per_iteration = (time.perf_counter() - started) / result.iterations
    targets = data.rewards + 0.9 * np.where(data.terminal, 0.0, result.value(data.next_states))
    started = time.perf_counter()
    for _ in range(5):
        default_regressor().set_params(random_state=0).fit(data.states, targets)
    plain = (time.perf_counter() - started) / 5
    return {
        "samples": len(data.states),
        "seconds_per_iteration": per_iteration,
        "plain_fit_seconds": plain,
        "ratio": per_iteration / plain,
    }


def reproduction(batch: int | str) -> dict:
    from rrtpi_mj.experiments import reproduce_jobs, run_sweep

    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        jobs = reproduce_jobs(15, "kinematic", batch=batch)
        records = run_sweep(jobs, Path(tmp) / "results.jsonl", progress=False)
        seconds = time.perf_counter() - started
    ok = [r for r in records if not r.get("error")]
    return {
        "batch": batch,
        "runs": len(records),
        "failed": len(records) - len(ok),
        "seconds": seconds,
        "goal_rate": float(np.mean([r["tree_reached_goal"] for r in ok])),
    }


def peak_memory(nodes: int) -> dict:
    world = PuddleWorld.preset("paper", controller="kinematic")
    tracemalloc.start()
    tree, _ = construct_rrst(
        world, uniform_sampler(world), nodes, np.random.default_rng(2), batch=256, max_draws=100 * nodes
    )
    current, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    held = sum(a.nbytes for a in (tree.states, tree.parents, tree.rewards, tree.terminal))
    return {"nodes": len(tree), "peak_mb": peak / 2**20, "after_mb": current / 2**20, "tree_arrays_mb": held / 2**20}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes: a fast check of the script")
    parser.add_argument("--skip-reproduction", action="store_true", help="skip the 2-minute reproduction")
    parser.add_argument(
        "--batch",
        type=lambda t: t if t == "auto" else int(t),
        default=256,
        help="the batched runs' batch (default 256)",
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the figures as JSON here")
    args = parser.parse_args(argv)
    sizes = [1000, 10000] if args.quick else [1000, 10000, 100000, 1000000]
    pd_nodes = 2000 if args.quick else 15000
    out: dict = {"machine": {"cores": os.cpu_count(), "python": sys.version.split()[0]}}
    kinematic = PuddleWorld.preset("paper", controller="kinematic")
    pd = PuddleWorld.preset("paper", controller="pd")

    print("1. RRST growth", flush=True)
    out["kinematic"] = [grow(kinematic, n, args.batch) for n in sizes]
    out["kinematic_exact"] = [grow(kinematic, n, 1) for n in sizes[:2]]
    out["pd"] = [grow(pd, pd_nodes, 1), grow(pd, pd_nodes, args.batch)]
    for row in out["kinematic_exact"] + out["kinematic"] + out["pd"]:
        print(
            f"   {row['nodes']:>8} nodes, batch {row['batch']:>4}: {row['nodes_per_second']:>9.0f} nodes/s "
            f"({row['us_per_node']:.1f} us/node, marginal {row['marginal_us_per_node']:.1f})",
            flush=True,
        )
    print("2. physics limit", flush=True)
    out["physics"] = physics_limit(pd, pd_nodes)
    print(
        f"   {out['physics']['extensions_per_second']:.0f} extensions/s "
        f"({out['physics']['steps_per_second'] / 1e6:.2f} M steps/s on {out['physics']['threads']} threads)"
    )
    print("3. OMPL", flush=True)
    try:
        out["ompl_geometric"] = ompl_geometric(1.0 if args.quick else 3.0)
        out["ompl_control"] = ompl_control(pd, 1.0 if args.quick else 3.0)
        print(
            f"   geometric RRT {out['ompl_geometric']['nodes_per_second']:.0f} nodes/s, "
            f"control::RRT {out['ompl_control']['nodes_per_second']:.0f} nodes/s"
        )
    except ImportError:
        print('   OMPL is not installed: pip install ".[bench]"')
    print("4. FPE", flush=True)
    out["fpe"] = fpe_cost(kinematic, 3000 if args.quick else 15000)
    print(
        f"   {out['fpe']['seconds_per_iteration'] * 1e3:.1f} ms per iteration, one plain fit "
        f"{out['fpe']['plain_fit_seconds'] * 1e3:.1f} ms ({out['fpe']['ratio']:.2f}x), {out['fpe']['samples']} samples"
    )
    if not args.skip_reproduction and not args.quick:
        print("5. the reproduction (15 + 15 runs, kinematic)", flush=True)
        out["reproduction"] = [reproduction(1), reproduction("auto")]
        for row in out["reproduction"]:
            print(
                f"   batch {row['batch']}: {row['seconds']:.1f} s for {row['runs']} runs "
                f"({row['failed']} failed; tree path in the goal on {row['goal_rate']:.0%})"
            )
    print("6. memory", flush=True)
    out["memory"] = peak_memory(sizes[-1])
    print(
        f"   {out['memory']['nodes']} nodes: peak {out['memory']['peak_mb']:.1f} MB while growing, "
        f"tree arrays {out['memory']['tree_arrays_mb']:.1f} MB"
    )

    pd_batched = out["pd"][1]["nodes_per_second"]
    kin = {row["nodes"]: row for row in out["kinematic"]}
    largest, smallest = max(kin), min(kin)
    targets = {
        "pd growth / physics limit (>= 0.70)": pd_batched / out["physics"]["extensions_per_second"],
        # Marginal costs (the last tenth of the growth): the average of a small tree is
        # inflated by start-up costs, which would flatter the ratio.
        f"marginal cost per node at {largest:.0e} / at {smallest:.0e} nodes (<= 2)": kin[largest][
            "marginal_us_per_node"
        ]
        / kin[smallest]["marginal_us_per_node"],
        "peak MB of the largest tree (< 200)": out["memory"]["peak_mb"],
    }
    if 10000 in kin and largest > 10000:
        targets[f"marginal cost per node at {largest:.0e} / at 1e+04 nodes"] = (
            kin[largest]["marginal_us_per_node"] / kin[10000]["marginal_us_per_node"]
        )
    if "ompl_control" in out:
        targets["pd growth / OMPL control::RRT (>= 2.5)"] = pd_batched / out["ompl_control"]["nodes_per_second"]
        for n in sorted(kin):
            targets[f"kinematic growth at {n:.0e} nodes / OMPL geometric RRT (>= 1)"] = (
                kin[n]["nodes_per_second"] / out["ompl_geometric"]["nodes_per_second"]
            )
    if "reproduction" in out:
        targets["reproduction seconds, batch 1 (< 60)"] = out["reproduction"][0]["seconds"]
        targets["reproduction seconds, batch auto (< 60)"] = out["reproduction"][1]["seconds"]
    out["targets"] = targets
    print("\ntargets")
    for name, value in targets.items():
        print(f"   {name}: {value:.2f}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
