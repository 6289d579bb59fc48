"""The robots as Gymnasium and dm_env environments, on the planner's own MDP.

``import rrtpi_mj.envs`` registers one Gymnasium id per robot and preset (``env_ids()``):
``rrtpi_mj/Puddle-paper-v0``, ``rrtpi_mj/Puddle-classic-v0``, ``rrtpi_mj/Reacher-easy-v0``,
``rrtpi_mj/Reacher-hard-v0``, ``rrtpi_mj/Jaco-shelf-v0``, ``rrtpi_mj/Jaco-under-v0`` and
``rrtpi_mj/Mjcf-three_link-v0``. ``make_dm_env(id)`` gives the same robot as a dm_env
Environment. The observation is the planning state, the action the target of one extension,
and the reward and termination come from the robot's MDP (``rrtpi_mj.envs.episode``).
"""

from __future__ import annotations

import gymnasium

from rrtpi_mj.envs.dm_environment import RobotEnvironment, make_dm_env
from rrtpi_mj.envs.episode import Episode, Step
from rrtpi_mj.envs.gymnasium_env import RobotEnv
from rrtpi_mj.envs.registry import NAMESPACE, env_id, env_ids, parse_env_id

__all__ = [
    "NAMESPACE",
    "Episode",
    "RobotEnv",
    "RobotEnvironment",
    "Step",
    "env_id",
    "env_ids",
    "make_dm_env",
    "parse_env_id",
    "register",
]


def register() -> list[str]:
    """Register every id with Gymnasium (done on import; again is harmless). Returns the ids."""
    ids = env_ids()
    for name, (robot, preset) in ids.items():
        if name not in gymnasium.registry:
            gymnasium.register(
                id=name,
                entry_point="rrtpi_mj.envs.gymnasium_env:RobotEnv",
                kwargs={"robot": robot, "preset": preset},
            )
    return list(ids)


register()
