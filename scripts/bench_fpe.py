#!/usr/bin/env python
"""FPE's seconds per iteration against one plain fit, before and after, in one run.

    python scripts/bench_fpe.py [--nodes 3000 15000] [--regressor tree] [--repeat 3] [--profile]
    python scripts/bench_fpe.py --reproduction 15    # FPE's share of the reproduction's runs

The data are RRTPI's own on the paper preset (kinematic): for each size, the first two
iterations of ``RRTPI(world, nodes, seed=0)``, so one FPE starts from V = 0 on a tree grown
from the uniform g and one is warm-started from that V on a tree grown from g ~ V. On each,
FPE runs with RRTPI's settings and random_state, timed three ways on the same data:

- before: the plain loop FPE used to be (kept below as ``plain_fpe``: a ``clone()`` of the
  regressor fitted each iteration, one checked ``predict`` of [s; s']);
- after: ``rrtpi_mj.fpe.fitted_policy_evaluation``;
- one plain fit: ``regressor.fit(s, targets)`` (scikit-learn's checks included, no clone),
  timed as the fits of every iteration's targets in a row, per iteration.

Both FPEs must give the same iterations, stop reason, changes and V bit for bit (at the
tree's states and on a grid), or the script fails. ``--profile`` adds cProfile's breakdown of
each FPE's time per iteration (inflated by cProfile's overhead on every Python call).
Timings on a shared machine are noisy: read the ratios, which come from the same run.
"""

from __future__ import annotations

import argparse
import cProfile
import functools
import pstats
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from sklearn.base import clone

from rrtpi_mj.domains import PuddleWorld
from rrtpi_mj.errors import RRTPIError
from rrtpi_mj.fpe import Experience, ValueFunction, fitted_policy_evaluation, prepare_regressor
from rrtpi_mj.rrtpi import RRTPI


def plain_fpe(
    experience: Experience,
    *,
    gamma: float,
    regressor: Any | None = None,
    tolerance: float = 1e-3,
    max_iterations: int = 500,
    patience: int | None = 20,
    mask_terminal: bool = True,
    initial: ValueFunction | None = None,
    random_state: int | None = None,
    record: list[np.ndarray] | None = None,
) -> tuple[ValueFunction, int, str, np.ndarray]:
    """FPE as it was before this benchmark's change (the reference): (V, iterations, stopped, deltas).

    ``record`` receives each iteration's targets."""
    states = np.asarray(experience.states, dtype=float)
    next_states = np.asarray(experience.next_states, dtype=float)
    rewards = np.asarray(experience.rewards, dtype=float)
    terminal = np.asarray(experience.terminal, dtype=bool)
    base = prepare_regressor(regressor, random_state)
    n = len(states)
    both = np.concatenate([states, next_states])
    value = initial if initial is not None else ValueFunction(None)
    v_both = value(both)
    continuation = gamma * np.where(terminal, 0.0, 1.0) if mask_terminal else np.full(n, gamma)
    deltas: list[float] = []
    stopped = "cap"
    best_delta, since_best = np.inf, 0
    for _ in range(int(max_iterations)):
        targets = rewards + continuation * v_both[n:]
        if record is not None:
            record.append(targets)
        value = ValueFunction(clone(base).fit(states, targets))
        new_both = value(both)
        delta = float(np.max(np.abs(new_both[:n] - v_both[:n])))
        deltas.append(delta)
        v_both = new_both
        if delta < tolerance:
            stopped = "tolerance"
            break
        if delta < best_delta:
            best_delta, since_best = delta, 0
        else:
            since_best += 1
            if patience is not None and since_best >= patience:
                stopped = "plateau"
                break
    return value, len(deltas), stopped, np.array(deltas)


def make_regressor(name: str) -> Any:
    if name == "tree":
        return None  # the paper's (rrtpi_mj.fpe.default_regressor)
    if name == "extra-trees":
        from sklearn.ensemble import ExtraTreesRegressor

        return ExtraTreesRegressor(n_estimators=10, min_samples_split=30, n_jobs=1)  # the "extra-trees" method's
    if name == "knn":
        from sklearn.neighbors import KNeighborsRegressor

        return KNeighborsRegressor(n_neighbors=10)
    raise SystemExit(f"unknown regressor {name!r}")


def cases(world: PuddleWorld, nodes: int, regressor: Any) -> list[tuple[str, Experience, dict]]:
    """The first and the warm-started FPE of RRTPI's first two iterations: (label, D, options)."""
    planner = RRTPI(world, nodes, seed=0, regressor=regressor)
    result = planner.run(2)
    out = []
    for it, tree in enumerate(result.trees, start=1):
        options = dict(
            gamma=planner.gamma,
            regressor=regressor,
            tolerance=planner.tolerance,
            max_iterations=planner.max_fpe_iterations,
            patience=planner.fpe_patience,
            mask_terminal=planner.mask_terminal,
            initial=result.values[it - 2] if it > 1 else None,
            random_state=int(planner._streams(it)[2].generate_state(1)[0] >> 1),
        )
        out.append((f"{nodes} nodes, " + ("first (V0 = 0)" if it == 1 else "warm-started"), tree.experience(), options))
    return out


def check_same(after, before, points: list[np.ndarray]) -> None:
    value, iterations, stopped, deltas = before
    assert (after.iterations, after.stopped) == (iterations, stopped), "iterations or stop reason differ"
    assert after.deltas.tobytes() == deltas.tobytes(), "the changes differ"
    for x in points:
        assert after.value(x).tobytes() == value(x).tobytes(), "V differs"


CLOCKS = {"cpu": time.process_time, "wall": time.perf_counter}


def best_seconds(run: Callable[[], Any], repeat: int, clock: str = "cpu") -> tuple[float, Any]:
    """The least time of ``repeat`` runs (the run least disturbed by other load), and its output."""
    times, out = [], None
    now = CLOCKS[clock]
    for _ in range(repeat):
        started = now()
        out = run()
        times.append(now() - started)
    return min(times), out


def fit_each(regressor: Any, experience: Experience, targets: list[np.ndarray]) -> None:
    """Fit ``regressor`` to each of ``targets`` in turn: the fits FPE makes, and nothing else."""
    for y in targets:
        regressor.fit(experience.states, y)


def breakdown(run: Callable[[], Any], iterations: int, clock: str = "cpu") -> dict[str, float]:
    """cProfile's milliseconds per iteration: the scikit-learn calls FPE makes, by kind."""
    profile = cProfile.Profile(CLOCKS[clock])
    profile.enable()
    run()
    profile.disable()
    stats = pstats.Stats(profile).stats  # type: ignore[attr-defined]
    ours = ("rrtpi_mj/fpe.py", "bench_fpe.py")
    parts = dict.fromkeys(["fit", "predict", "clone", "other calls into scikit-learn"], 0.0)
    total = build = checks = distinct = 0.0
    for (path, _, name), (_, _, own, cumulative, callers) in stats.items():
        total += own
        if path.endswith("sklearn/tree/_classes.py") and name == "_fit":
            build += own  # the Cython builder runs inside _fit
        if path.endswith("sklearn/utils/validation.py") and name == "validate_data":
            checks += cumulative
        if name == "_distinct_rows":
            distinct += cumulative
        if "sklearn" not in path:
            continue
        # time in scikit-learn entered from FPE's own code (not from sklearn itself)
        from_us = sum(c[3] for (caller_path, _, _), c in callers.items() if caller_path.endswith(ours))
        kind = {"wrapper": "fit", "fit": "fit", "predict": "predict", "clone": "clone"}.get(name)
        parts[kind or "other calls into scikit-learn"] += from_us
    parts["distinct states (once per FPE)"] = distinct
    parts["the rest (targets, stopping rule, copies)"] = total - sum(parts.values())
    parts["total"] = total
    parts["in fit and predict: the tree build (Cython)"] = build
    parts["in fit and predict: input checks (validate_data)"] = checks
    return {key: 1e3 * value / iterations for key, value in parts.items()}


def measure(
    world: PuddleWorld,
    label: str,
    experience: Experience,
    options: dict,
    *,
    repeat: int = 3,
    clock: str = "cpu",
    profile: bool = False,
) -> dict[str, Any]:
    """One case: seconds per iteration before and after and of the plain fits, checked bit for bit."""
    axes = [np.linspace(lo, hi, 101) for lo, hi in zip(world.space.low, world.space.high, strict=True)]
    grid = np.stack(np.meshgrid(*axes), -1).reshape(-1, world.space.dim)
    before_run = functools.partial(plain_fpe, experience, **options)
    after_run = functools.partial(fitted_policy_evaluation, experience, **options)
    targets: list[np.ndarray] = []
    before = plain_fpe(experience, **options, record=targets)
    after = after_run()
    check_same(after, before, [experience.states, experience.next_states, grid])
    plain_fits = functools.partial(
        fit_each, prepare_regressor(options["regressor"], options["random_state"]), experience, targets
    )
    # interleaved, so that a change in the machine's load hits all three alike
    runs = (before_run, after_run, plain_fits)
    times = np.array([[best_seconds(run, 1, clock)[0] for run in runs] for _ in range(repeat)])
    its = after.iterations
    b, a, fit = times.min(axis=0) / its
    row: dict[str, Any] = {
        "case": label,
        "samples": len(experience.states),
        "iterations": its,
        "stopped": after.stopped,
        "before_seconds_per_iteration": b,
        "after_seconds_per_iteration": a,
        "plain_fit_seconds": fit,
        "before_ratio": b / fit,
        "after_ratio": a / fit,
        "speed_up": b / a,
    }
    if profile:
        row["profile_before"] = breakdown(before_run, its, clock)
        row["profile_after"] = breakdown(after_run, its, clock)
    return row


def reproduction_share(
    runs: int, clock: str = "cpu", configs: tuple[tuple[int, int], ...] = ((1, 15000), (5, 3000))
) -> dict[str, float]:
    """FPE's seconds in the reproduction's RRTPI runs (``configs``: iterations x samples, seeds
    0 .. runs - 1, kinematic, one process), after and, on the same inputs, before; and the
    runs' seconds with the FPE after. Every FPE is checked bit for bit against the plain loop."""
    import rrtpi_mj.rrtpi as rrtpi_module

    now = CLOCKS[clock]
    world = PuddleWorld.preset("paper", controller="kinematic")
    spent = {"after": 0.0, "before": 0.0, "fits": 0, "failed": 0}
    plain_values: dict[int, ValueFunction] = {}  # the plain loop's V for each of ours, for warm starts

    def both(experience: Experience, *, initial: ValueFunction | None = None, **options: Any) -> Any:
        started = now()
        after = fitted_policy_evaluation(experience, initial=initial, **options)
        spent["after"] += now() - started
        started = now()
        before = plain_fpe(experience, initial=None if initial is None else plain_values[id(initial)], **options)
        spent["before"] += now() - started
        check_same(after, before, [experience.states, experience.next_states])
        plain_values[id(after.value)] = before[0]
        spent["fits"] += after.iterations
        return after

    original = rrtpi_module.fitted_policy_evaluation
    rrtpi_module.fitted_policy_evaluation = both
    try:
        started = now()
        for iterations, samples in configs:
            for seed in range(runs):
                try:
                    RRTPI(world, samples, seed=seed).run(iterations)
                except RRTPIError:  # a tree that stalls (the sweep records it as failed)
                    spent["failed"] += 1
        total = now() - started - spent["before"]
    finally:
        rrtpi_module.fitted_policy_evaluation = original
    return {"runs": len(configs) * runs, "fits": spent["fits"], "rrtpi_seconds": total, **spent}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--nodes", type=int, nargs="+", default=[3000, 15000], help="tree sizes (default 3000 15000)")
    parser.add_argument("--regressor", default="tree", help="tree (the paper's), extra-trees or knn")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs of each FPE (the least counts)")
    parser.add_argument("--profile", action="store_true", help="also print cProfile's breakdown")
    parser.add_argument(
        "--clock",
        choices=sorted(CLOCKS),
        default="cpu",
        help="cpu: this process's CPU seconds (default: FPE is single-threaded, and CPU time is what "
        "other load on a shared machine disturbs least); wall: wall seconds",
    )
    parser.add_argument(
        "--reproduction",
        type=int,
        metavar="RUNS",
        help="instead: FPE's share of the reproduction's RRTPI runs, RUNS seeds of each configuration",
    )
    args = parser.parse_args(argv)
    if args.reproduction:
        share = reproduction_share(args.reproduction, args.clock)
        print(
            f"{share['runs']} RRTPI runs (1 x 15000 and 5 x 3000, seeds 0 .. {args.reproduction - 1}), "
            f"{args.clock} seconds: the runs {share['rrtpi_seconds']:.1f}, of which FPE {share['after']:.1f} "
            f"({share['fits']} fits); the plain loop's FPE on the same inputs {share['before']:.1f} "
            f"({share['before'] / share['after']:.2f}x); {share['failed']} runs stopped on a stalled tree"
        )
        return 0
    world = PuddleWorld.preset("paper", controller="kinematic")
    regressor = make_regressor(args.regressor)
    print(f"regressor: {args.regressor}; {args.clock} times, the best of {args.repeat} interleaved runs", flush=True)
    header = f"{'case':<32} {'FPE its':>7} {'before ms/it':>12} {'after ms/it':>11} {'one fit ms':>10}"
    print(header + f" {'before/fit':>10} {'after/fit':>9} {'speed-up':>8}")
    rows = []
    for nodes in args.nodes:
        for label, experience, options in cases(world, nodes, regressor):
            row = measure(world, label, experience, options, repeat=args.repeat, clock=args.clock, profile=args.profile)
            rows.append(row)
            print(
                f"{label:<32} {row['iterations']:>7} {1e3 * row['before_seconds_per_iteration']:>12.2f} "
                f"{1e3 * row['after_seconds_per_iteration']:>11.2f} {1e3 * row['plain_fit_seconds']:>10.2f} "
                f"{row['before_ratio']:>9.2f}x {row['after_ratio']:>8.2f}x {row['speed_up']:>7.2f}x",
                flush=True,
            )
    for row in rows if args.profile else []:
        print(f"\ncProfile ({args.clock} time), {row['case']}: ms per iteration")
        print(f"  {'':<50} {'before':>8} {'after':>8}")
        for key, value in row["profile_before"].items():
            print(f"  {key:<50} {value:>8.2f} {row['profile_after'][key]:>8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
