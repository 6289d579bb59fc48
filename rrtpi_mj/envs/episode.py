"""One episode of a robot's planning MDP: the transition rule the Gymnasium and dm_env environments share.

The MDP is the planner's own. The state (the observation) is the planning state, e.g. the
point mass's (x, y) or an arm's joint angles, with wrapped joints in [-pi, pi). The action is
the target of one extension, the point ExtendTowards steers to. One step is one
``domain.extend`` (the robot's local controller in MuJoCo, every substep checked by its terminal
detector), and its reward and terminal kind come from the domain's MDP (``mdp="paper"`` or
``"control"``). A terminal state (goal, puddle, obstacle) ends the episode (termination), and
``max_steps`` steps end it too (truncation).

An extension the planner would refuse (it diverged, left the state space's bounds, or moved less
than ``domain.min_move``) leaves the state where it was. It still costs the step reward, and it
shows as ``valid=False`` in the step's info.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rrtpi_mj.domains.base import Domain, Terminal
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.policy import default_max_steps, random_starts
from rrtpi_mj.validation import positive_int

__all__ = ["Episode", "Step"]


@dataclass(frozen=True)
class Step:
    """The outcome of one action.

    Attributes:
        observation: (d,) the state reached, a fresh array.
        reward: the transition's reward.
        terminated: the state reached is terminal (the goal or a hazard).
        truncated: ``max_steps`` was reached in a non-terminal state.
        info: ``terminal`` (the Terminal name: "NONE", "GOAL", "HAZARD"), ``valid`` (whether the
            planner would accept the extension), ``diverged`` (whether its simulation diverged)
            and ``steps`` (transitions so far).
    """

    observation: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    info: dict[str, Any] = field(default_factory=dict)


class Episode:
    """The state of one episode of ``domain``'s MDP, advanced one extension per action.

    Args:
        domain: the generative model (any rrtpi_mj Domain).
        max_steps: the most transitions per episode, after which it is truncated. The default is the
            closed-loop policy's cap: 4 times the state space's diagonal over its candidate radius.
        random_start: reset to a state drawn uniformly outside the terminal regions instead of
            the domain's start.

    Raises:
        ConfigurationError: a bad domain, max_steps or random_start.
    """

    def __init__(self, domain: Domain, *, max_steps: int | None = None, random_start: bool = False) -> None:
        if not isinstance(domain, Domain):
            raise ConfigurationError(f"domain must be a rrtpi_mj Domain, got {type(domain).__name__}")
        if not isinstance(random_start, bool | np.bool_):
            raise ConfigurationError(f"random_start must be True or False, got {random_start!r}")
        self.domain = domain
        if max_steps is None:
            if not domain.policy_radius:
                raise ConfigurationError(f"{type(domain).__name__} has no policy_radius: give max_steps")
            max_steps = default_max_steps(domain.space, domain.policy_radius)
        self.max_steps = positive_int(max_steps, "max_steps")
        self.random_start = bool(random_start)
        space = domain.space
        #: the box every observation lies in (wrapped coordinates in [low, high))
        self.low = np.asarray(space.low, dtype=np.float64)
        self.high = np.asarray(space.high, dtype=np.float64)
        self.state: np.ndarray | None = None
        self.steps = 0
        self.done = True

    @property
    def dim(self) -> int:
        return self.domain.space.dim

    def reset(self, rng: np.random.Generator, start: Any = None) -> np.ndarray:
        """Begin an episode at ``start`` (default the domain's, or a random one with ``random_start``).

        Args:
            rng: the source of a random start.
            start: (d,) a non-terminal planning state, or None.

        Returns:
            (d,) the first observation, a fresh array.

        Raises:
            ConfigurationError: a start that is not d finite numbers inside the state space, or
                that is terminal.
        """
        space = self.domain.space
        if start is None:
            state = random_starts(self.domain, 1, rng)[0] if self.random_start else np.asarray(self.domain.start)
        else:
            try:
                state = np.asarray(start, dtype=float)
            except (TypeError, ValueError):
                raise ConfigurationError(f"start must be {space.dim} finite numbers, got {start!r}") from None
            if state.shape != (space.dim,) or not np.all(np.isfinite(state)) or not space.contains(state)[0]:
                raise ConfigurationError(
                    f"start must be {space.dim} finite numbers inside the state space {space}, got {start!r}"
                )
        state = space.normalize(np.asarray(state, dtype=np.float64))
        code = int(self.domain.classify(state[None])[0])
        if code != Terminal.NONE:
            raise ConfigurationError(f"start {state.tolist()} is terminal ({Terminal(code).name}); choose another")
        self.state, self.steps, self.done = state, 0, False
        return state.copy()

    def step(self, action: Any, rng: np.random.Generator) -> Step:
        """One extension from the current state toward ``action``.

        Args:
            action: (d,) the target to steer to (any finite point: the controller takes wrapped
                coordinates the short way round and keeps its setpoints in the bounds).
            rng: the source of any transition noise (the controller's).

        Raises:
            ConfigurationError: a bad action, or a step before ``reset`` or after the episode ended.
        """
        if self.state is None or self.done:
            raise ConfigurationError("the episode has ended (or never began): call reset() first")
        try:
            target = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ConfigurationError(f"action must be {self.dim} finite numbers, got {action!r}") from None
        if target.shape != (self.dim,) or not np.all(np.isfinite(target)):
            raise ConfigurationError(f"action must be {self.dim} finite numbers (a target state), got {action!r}")
        out = self.domain.extend(self.state[None], target[None], rng)
        valid = bool(out.valid[0])
        diverged = bool(out.diverged[0]) if out.diverged is not None else False
        if valid:
            self.state = np.asarray(out.next_states[0], dtype=np.float64)
            code, reward = int(out.terminal[0]), float(out.rewards[0])
        else:
            code = int(Terminal.NONE)
            reward = float(self.domain.step_reward)
        self.steps += 1
        terminated = code != Terminal.NONE
        truncated = not terminated and self.steps >= self.max_steps
        self.done = terminated or truncated
        info = {"terminal": Terminal(code).name, "valid": valid, "diverged": diverged, "steps": self.steps}
        return Step(self.state.copy(), reward, terminated, truncated, info)
