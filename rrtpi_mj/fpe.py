"""Fitted Policy Evaluation (the paper's Eq. 2) with any scikit-learn regressor."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from sklearn.base import clone
from sklearn.tree import DecisionTreeRegressor

from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.validation import positive_int

__all__ = [
    "Experience",
    "FPEResult",
    "ValueFunction",
    "default_regressor",
    "fitted_policy_evaluation",
    "prepare_regressor",
]


class Experience(NamedTuple):
    """The experience set D of (s, s', r) tuples, with which s' are terminal.

    Attributes:
        states: (n, d) s, the states the transitions start from.
        next_states: (n, d) s', the states reached.
        rewards: (n,) r.
        terminal: (n,) bool, whether s' is terminal.
    """

    states: np.ndarray
    next_states: np.ndarray
    rewards: np.ndarray
    terminal: np.ndarray


def default_regressor() -> DecisionTreeRegressor:
    """A regression tree like the paper's (MATLAB classregtree, minparent 30)."""
    return DecisionTreeRegressor(min_samples_split=30)


def prepare_regressor(regressor: Any | None, random_state: int | None = None) -> Any:
    """A clone of ``regressor`` (default: ``default_regressor()``) with its unset seeds set.

    Every parameter named ``random_state`` or ``*__random_state`` (a step of a Pipeline, the
    base of an ensemble) that is None becomes ``random_state``, so the fits are reproducible
    and never draw from numpy's global RNG.

    Raises:
        ConfigurationError: if it is not a scikit-learn estimator with fit and predict.
    """
    base = default_regressor() if regressor is None else regressor
    if not (hasattr(base, "fit") and hasattr(base, "predict")):
        raise ConfigurationError(f"regressor must have fit and predict (scikit-learn API), got {base!r}")
    try:
        base = clone(base)
    except TypeError as exc:
        raise ConfigurationError(
            f"regressor {base!r} cannot be cloned: give it get_params/set_params (subclass sklearn.base.BaseEstimator)"
        ) from exc
    if random_state is not None:
        unset = {
            key: random_state
            for key, value in base.get_params(deep=True).items()
            if (key == "random_state" or key.endswith("__random_state")) and value is None
        }
        if unset:
            base.set_params(**unset)
    return base


class ValueFunction:
    """V(s): a fitted regressor's prediction, or 0 everywhere when ``estimator`` is None."""

    def __init__(self, estimator: Any | None = None) -> None:
        self.estimator = estimator

    def __call__(self, states: np.ndarray) -> np.ndarray:
        """(n,) V at (n, d) states."""
        states = np.asarray(states, dtype=float)
        states = states.reshape(-1, states.shape[-1]) if states.ndim > 1 else states.reshape(1, -1)
        if self.estimator is None:
            return np.zeros(len(states))
        return np.asarray(self.estimator.predict(states), dtype=float).reshape(-1)


@dataclass(frozen=True)
class FPEResult:
    """What Fitted Policy Evaluation returns.

    Attributes:
        value: the last V.
        iterations: the number of regressions fitted.
        stopped: why it stopped: "tolerance" (the change fell below it), "plateau" (the
            change stopped falling for ``patience`` iterations) or "cap" (max_iterations).
        deltas: (iterations,) max |V_{k+1}(s) - V_k(s)| over the samples, per iteration.
    """

    value: ValueFunction
    iterations: int
    stopped: str
    deltas: np.ndarray

    @property
    def converged(self) -> bool:
        """Whether the change in V on the samples fell below the tolerance."""
        return self.stopped == "tolerance"


def fitted_policy_evaluation(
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
) -> FPEResult:
    """Evaluate V on D by fitted iteration: V_{k+1} = Regress(s, r + gamma V_k(s')).

    Iterates until the change delta_k = max_i |V_{k+1}(s_i) - V_k(s_i)| on the samples is
    below ``tolerance``, or it has not reached a new minimum for ``patience`` iterations (a
    plateau), or ``max_iterations`` regressions were fitted.

    Why the plateau rule: with a regressor that re-chooses its partition on every fit (a
    regression tree), the iteration is not a contraction. On the paper preset the change
    falls geometrically for about 50 iterations and then chatters at a floor (sup change
    about 4, mean about 0.1) for as long as it runs; fitting further only refits that noise.
    With an averager whose partition is fixed, the change falls below any tolerance.
    ``tolerance=0, patience=None, max_iterations=500`` is the paper code's fixed count.

    Args:
        experience: D.
        gamma: the discount factor in [0, 1).
        regressor: any scikit-learn regressor (cloned before every fit); default a regression
            tree with ``min_samples_split=30`` as in the paper's code.
        tolerance: the stopping threshold on the sup change of V on the samples, >= 0.
        max_iterations: the cap on regressions, >= 1.
        patience: stop after this many iterations without a new minimum of the change;
            None never stops on a plateau.
        mask_terminal: V(s') = 0 for terminal s' (the Bellman equation). False reproduces the
            paper code's unmasked targets, which bootstrap V at terminal states too.
        initial: V_0 (a warm start), default 0.
        random_state: set as the regressor's ``random_state`` when it has one left unset.

    Raises:
        ConfigurationError: on an empty D or invalid options.
    """
    states = np.asarray(experience.states, dtype=float)
    next_states = np.asarray(experience.next_states, dtype=float)
    rewards = np.asarray(experience.rewards, dtype=float)
    terminal = np.asarray(experience.terminal, dtype=bool)
    if len(states) == 0:
        raise ConfigurationError("Fitted Policy Evaluation needs at least one experience tuple")
    if not (len(states) == len(next_states) == len(rewards) == len(terminal)):
        raise ConfigurationError("experience arrays must have the same length")
    if not 0 <= gamma < 1:
        raise ConfigurationError(f"gamma must lie in [0, 1), got {gamma!r}")
    if not (np.isfinite(tolerance) and tolerance >= 0):
        raise ConfigurationError(f"tolerance must be a finite number >= 0, got {tolerance!r}")
    if patience is not None:
        patience = positive_int(patience, "patience")
    max_iterations = positive_int(max_iterations, "max FPE iterations")

    base = prepare_regressor(regressor, random_state)

    n = len(states)
    both = np.concatenate([states, next_states])  # one predict call for V(s) and V(s')
    value = initial if initial is not None else ValueFunction(None)
    v_both = value(both)
    continuation = gamma * np.where(terminal, 0.0, 1.0) if mask_terminal else np.full(n, gamma)
    deltas: list[float] = []
    stopped = "cap"
    best_delta, since_best = np.inf, 0
    for _ in range(int(max_iterations)):
        targets = rewards + continuation * v_both[n:]
        try:
            value = ValueFunction(clone(base).fit(states, targets))
            new_both = value(both)
        except ValueError as exc:  # e.g. KNeighborsRegressor(n_neighbors=1000) on 30 tuples
            raise ConfigurationError(f"regressor {base!r} cannot fit {n} experience tuples: {exc}") from exc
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
    return FPEResult(value=value, iterations=len(deltas), stopped=stopped, deltas=np.array(deltas))
