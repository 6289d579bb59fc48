"""RRTPI's greedy policy in the Gymnasium environments, beside random actions, and the step rate.

For each case: RRTPI on the robot (``iterations`` x ``samples``, seed 0, the control MDP), then one
Gymnasium episode of ``result.policy()`` in ``gym.make(id, ...)`` (a robot built anew from the id),
checked equal to ``result.rollout()``; then ``--random`` episodes of uniformly random actions
(``env.action_space.sample()``) for comparison, and the environment's steps per second under them.
Writes a Markdown table (and the JSON rows beside it).

    python scripts/env_episodes.py --out docs/results/env_episodes.md
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from datetime import date
from pathlib import Path

import gymnasium as gym
import numpy as np

import rrtpi_mj.envs  # noqa: F401  (registers the ids)
from rrtpi_mj import RRTPI
from rrtpi_mj.envs import parse_env_id
from rrtpi_mj.envs.registry import make_robot

#: (id, robot options, iterations, samples)
CASES = (
    ("rrtpi_mj/Puddle-paper-v0", {"controller": "kinematic", "mdp": "control"}, 2, 2000),
    ("rrtpi_mj/Puddle-paper-v0", {"controller": "pd", "mdp": "control"}, 2, 3000),
    ("rrtpi_mj/Reacher-easy-v0", {"controller": "pd", "mdp": "control"}, 2, 500),
    ("rrtpi_mj/Reacher-hard-v0", {"controller": "pd", "mdp": "control"}, 3, 2000),
    ("rrtpi_mj/Jaco-shelf-v0", {"controller": "pd", "mdp": "control"}, 3, 3000),
)


def episode(env: gym.Env, act, seed: int) -> dict:
    """One episode; returns its steps, return, terminal kind, states and seconds in env.step."""
    obs, _ = env.reset(seed=seed)
    path, total, steps, stepping = [obs], 0.0, 0, 0.0
    while True:
        action = act(obs)
        began = time.perf_counter()
        obs, reward, terminated, truncated, info = env.step(action)
        stepping += time.perf_counter() - began
        path.append(obs)
        total += reward
        steps += 1
        if terminated or truncated:
            return {"steps": steps, "return": total, "terminal": info["terminal"], "path": np.asarray(path),
                    "seconds": stepping}


def run_case(env_id: str, options: dict, iterations: int, samples: int, random_episodes: int) -> dict:
    robot, preset = parse_env_id(env_id)
    started = time.perf_counter()
    result = RRTPI(make_robot(robot, preset, options), samples=samples, seed=0).run(iterations)
    train = time.perf_counter() - started
    env = gym.make(env_id, **options)
    mine = episode(env, result.policy(rng=0), seed=0)
    rollout = result.rollout(seed=0)
    same = bool(np.array_equal(mine["path"], rollout.path))
    env.action_space.seed(0)
    rand = [episode(env, lambda _obs: env.action_space.sample(), seed=s) for s in range(random_episodes)]
    steps = sum(r["steps"] for r in rand)
    return {
        "id": env_id,
        "options": options,
        "budget": f"{iterations} x {samples}",
        "train_seconds": round(train, 1),
        "policy_terminal": mine["terminal"],
        "policy_steps": mine["steps"],
        "policy_return": round(mine["return"], 3),
        "episode_equals_rollout": same,
        "random_episodes": random_episodes,
        "random_goal_rate": sum(r["terminal"] == "GOAL" for r in rand) / max(1, random_episodes),
        "random_hazard_rate": sum(r["terminal"] == "HAZARD" for r in rand) / max(1, random_episodes),
        "random_mean_return": round(float(np.mean([r["return"] for r in rand])), 3) if rand else None,
        "steps_per_second": round(steps / sum(r["seconds"] for r in rand), 1) if rand else None,
    }


def table(rows: list[dict], when: str) -> str:
    lines = [
        f"<!-- written by scripts/env_episodes.py on {when} ({platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores) -->",
        "",
        "| environment | options | RRTPI budget | policy episode | steps | return | equals `rollout()` "
        "| random actions: goal / hazard | random return | env steps/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        opts = ", ".join(f"{k}={v}" for k, v in r["options"].items())
        lines.append(
            f"| `{r['id']}` | {opts} | {r['budget']} | {r['policy_terminal']} | {r['policy_steps']} "
            f"| {r['policy_return']:g} | {'yes' if r['episode_equals_rollout'] else 'NO'} "
            f"| {r['random_goal_rate']:.0%} / {r['random_hazard_rate']:.0%} of {r['random_episodes']} "
            f"| {r['random_mean_return']:g} | {r['steps_per_second']:g} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/results/env_episodes.md"))
    parser.add_argument("--random", type=int, default=20, help="random-action episodes per case")
    parser.add_argument("--cases", type=int, nargs="*", help="indices into CASES (default all)")
    args = parser.parse_args()
    picked = [CASES[i] for i in args.cases] if args.cases else list(CASES)
    rows = []
    for env_id, options, iterations, samples in picked:
        rows.append(run_case(env_id, options, iterations, samples, args.random))
        print(json.dumps(rows[-1]), flush=True)
    when = date.today().isoformat()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(table(rows, when))
    args.out.with_suffix(".json").write_text(json.dumps({"date": when, "rows": rows}, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
