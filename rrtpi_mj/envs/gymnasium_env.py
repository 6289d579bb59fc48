"""The robots as Gymnasium environments, on the planner's own MDP (see ``rrtpi_mj.envs.episode``).

``import rrtpi_mj.envs`` registers one id per robot and preset, e.g.::

    import gymnasium as gym
    import rrtpi_mj.envs

    env = gym.make("rrtpi_mj/Reacher-easy-v0", controller="pd", mdp="control")
    observation, info = env.reset(seed=0)
    observation, reward, terminated, truncated, info = env.step(env.action_space.sample())

Keyword arguments other than the environment's own (``render_mode``, ``max_steps``,
``random_start``, ``render_size``) go to the robot's preset (``controller``, ``mdp``, ``step``,
``noise_std``, ...). ``RobotEnv(domain)`` wraps a robot built in Python, e.g. the ``domain`` of
an RRTPI run, whose ``result.policy()`` then acts in it: ``action = policy(observation)``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from rrtpi_mj.domains.base import Domain
from rrtpi_mj.domains.robot import Robot
from rrtpi_mj.envs.episode import Episode
from rrtpi_mj.envs.registry import make_robot
from rrtpi_mj.errors import ConfigurationError

__all__ = ["RENDER_FPS", "RobotEnv"]

#: frames per second of ``render_fps``: one frame per step (one extension)
RENDER_FPS = 10
#: the most trail segments a frame draws (the latest ones)
MAX_TRAIL = 2000


class RobotEnv(gymnasium.Env):
    """A robot's planning MDP as a ``gymnasium.Env``.

    Observation: the planning state, a float64 Box over the state space (wrapped joints in
    [-pi, pi)). Action: the target of one extension, a float64 Box over the same space. Reward
    and termination come from the domain's MDP, and truncation comes at ``max_steps`` steps.

    Args:
        domain: a robot (any rrtpi_mj Domain; rendering needs a Robot), or None to build one
            from ``robot`` and ``preset``.
        robot: a robot's command-line name ("puddle", "reacher", "jaco", "mjcf").
        preset: one of that robot's presets.
        render_mode: None or "rgb_array" (the robot's MuJoCo scene from its camera, the
            episode's trail drawn in, by the renderer the videos use).
        max_steps: the most steps per episode (default: the closed-loop policy's step cap).
        random_start: reset to a uniform non-terminal state instead of the robot's start.
        render_size: (width, height) of the frames.
        options: constructor arguments of the robot's preset (controller, mdp, step, ...).

    Raises:
        ConfigurationError: an unknown robot, preset, option or render mode, or both a domain
            and a robot.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(
        self,
        domain: Domain | None = None,
        *,
        robot: str | None = None,
        preset: str | None = None,
        render_mode: str | None = None,
        max_steps: int | None = None,
        random_start: bool = False,
        render_size: tuple[int, int] = (480, 480),
        **options: Any,
    ) -> None:
        if domain is None:
            if robot is None or preset is None:
                raise ConfigurationError("give a domain, or a robot and a preset (e.g. robot='puddle', preset='paper')")
            domain = make_robot(robot, preset, options)
        elif robot is not None or preset is not None or options:
            raise ConfigurationError("give either a domain or a robot, a preset and its options, not both")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigurationError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if render_mode is not None and not isinstance(domain, Robot):
            raise ConfigurationError(f"rendering needs a Robot (a MuJoCo model), got a {type(domain).__name__}")
        self.episode = Episode(domain, max_steps=max_steps, random_start=random_start)
        self.domain = domain
        self.render_mode = render_mode
        self.render_size = render_size
        low, high = self.episode.low, self.episode.high
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self.action_space = spaces.Box(low.copy(), high.copy(), dtype=np.float64)
        self._renderer: Any = None
        self._trail: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Begin an episode. ``options={"start": state}`` starts it at a given planning state."""
        super().reset(seed=seed)
        start = None if options is None else options.get("start")
        observation = self.episode.reset(self.np_random, start)
        self._trail = [observation]
        return observation, {"terminal": "NONE"}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One extension toward ``action`` (see ``rrtpi_mj.envs.episode.Episode.step``)."""
        out = self.episode.step(action, self.np_random)
        self._trail.append(out.observation)
        return out.observation, out.reward, out.terminated, out.truncated, out.info

    def render(self) -> np.ndarray | None:
        """(height, width, 3) uint8 with ``render_mode="rgb_array"``: the robot at the current
        state and the path its site (or the point mass) has drawn this episode; None otherwise."""
        robot = self.domain
        if self.render_mode is None or not isinstance(robot, Robot):
            return None
        if self.episode.state is None:
            raise ConfigurationError("call reset() before render()")
        from rrtpi_mj.viz.scene import Lines, SceneRenderer
        from rrtpi_mj.viz.video import PATH_RGBA

        if self._renderer is None:
            self._renderer = SceneRenderer(robot, self.render_size, max_lines=MAX_TRAIL)
        overlays = []
        if len(self._trail) > 1:
            points = robot.scene_points(np.asarray(self._trail[-MAX_TRAIL - 1 :]))
            points = points + np.array([0.0, 0.0, float(robot.scene_lift)])
            rgba = np.tile(PATH_RGBA, (len(points) - 1, 1))
            overlays.append((Lines(points[:-1], points[1:], rgba, 4.0), None))
        return self._renderer.frame(self.episode.state, overlays)

    def close(self) -> None:
        """Free the renderer (calling it twice is harmless)."""
        renderer, self._renderer = self._renderer, None
        if renderer is not None:
            renderer.close()
