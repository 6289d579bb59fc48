"""Fitted Policy Evaluation (the paper's Eq. 2) with any scikit-learn regressor."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from rrtpi_mj.bit_rows import distinct_rows
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.validation import discount, positive_int

if TYPE_CHECKING:
    from rrtpi_mj.regression_tree import RegressionTree

# scikit-learn (and numba, for the default tree) are imported when FPE first needs them: a
# process that only plans, plots or reads results (a sweep's parent) never pays for them.


def clone(estimator: Any) -> Any:
    """``sklearn.base.clone``."""
    from sklearn.base import clone as sklearn_clone

    return sklearn_clone(estimator)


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


def default_regressor() -> RegressionTree:
    """A regression tree like the paper's (MATLAB classregtree, minparent 30): CART with
    ``min_samples_split=30``, scikit-learn's ``DecisionTreeRegressor(min_samples_split=30)``
    up to ties, built on presorted features (``rrtpi_mj.regression_tree``)."""
    from rrtpi_mj.regression_tree import RegressionTree  # numba, imported when a tree is made

    return RegressionTree(min_samples_split=30)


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
        deltas: (iterations,) ``max |V_{k+1}(s) - V_k(s)|`` over the samples, per iteration.
    """

    value: ValueFunction
    iterations: int
    stopped: str
    deltas: np.ndarray

    @property
    def converged(self) -> bool:
        """Whether the change in V on the samples fell below the tolerance."""
        return self.stopped == "tolerance"


def _checked(experience: Experience) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """D's arrays as (n, d) float, (n, d) float, (n,) float and (n,) bool, checked.

    Raises:
        ConfigurationError: on an empty D, arrays of different lengths or states that are not
            (n, d) arrays.
    """
    states = np.asarray(experience.states, dtype=float)
    next_states = np.asarray(experience.next_states, dtype=float)
    rewards = np.asarray(experience.rewards, dtype=float)
    terminal = np.asarray(experience.terminal, dtype=bool)
    if len(states) == 0:
        raise ConfigurationError("Fitted Policy Evaluation needs at least one experience tuple")
    if not (len(states) == len(next_states) == len(rewards) == len(terminal)):
        raise ConfigurationError("experience arrays must have the same length")
    if states.ndim != 2 or states.shape[1] == 0 or next_states.shape != states.shape:
        raise ConfigurationError(
            f"experience states and next states must both be (n, d) arrays with d >= 1, "
            f"got {states.shape} and {next_states.shape}"
        )
    if rewards.shape != (len(states),) or terminal.shape != (len(states),):
        raise ConfigurationError(
            f"experience rewards and terminal flags must be (n,) arrays, got {rewards.shape} and {terminal.shape}"
        )
    return np.ascontiguousarray(states), np.ascontiguousarray(next_states), rewards, terminal


class _Regression:
    """The regressions of FPE: a fresh regressor fitted to (s, targets), predicted at s and s'.

    This is the plain way, for any scikit-learn regressor: ``clone(base).fit(states, targets)``
    and one ``predict`` of [s; s'] (a prediction may depend on the batch it is made in: a
    brute-force k-nearest-neighbours search computes distances by matrix products). The
    subclasses give the same bits faster for scikit-learn's trees and forests, whose
    prediction at a row depends on that row alone.

    Args:
        base: the regressor, with its seeds set.
        states: (n, d) s.
        both: (2 n, d) [s; s'].
    """

    def __init__(self, base: Any, states: np.ndarray, both: np.ndarray) -> None:
        self.base = base
        self.states = states
        self.both = both

    def fit(self, targets: np.ndarray) -> Any:
        """A fresh regressor fitted to (s, targets)."""
        return clone(self.base).fit(self.states, targets)

    def predict(self, estimator: Any) -> tuple[np.ndarray, np.ndarray]:
        """(n,) V at s and (n,) V at s', float64."""
        values = ValueFunction(estimator)(self.both)
        n = len(self.states)
        return values[:n], values[n:]


class _RowwiseRegression(_Regression):
    """A regressor whose prediction at a row depends on that row alone: predicted once at the
    distinct rows of [s; s'] (a tree's nodes: each s' is the s of its children's tuples),
    cast to float32 once as sklearn casts X, then gathered."""

    def __init__(self, base: Any, states: np.ndarray, both: np.ndarray, rows32: np.ndarray, index: np.ndarray) -> None:
        super().__init__(base, states, both)
        self.rows32 = rows32
        self.at_states, self.at_next = index[: len(states)], index[len(states) :]

    def predict_rows(self, estimator: Any) -> np.ndarray:
        """(u,) V at the distinct rows, float64."""
        raise NotImplementedError

    def predict(self, estimator: Any) -> tuple[np.ndarray, np.ndarray]:
        values = self.predict_rows(estimator)
        return values[self.at_states], values[self.at_next]


#: the plain (non-estimator) parameter types a fresh tree may share with ``base``: clone()
#: would return these unchanged
_IMMUTABLE = (type(None), bool, int, float, str, np.integer, np.floating)


class _TreeRegression(_RowwiseRegression):
    """A DecisionTreeRegressor or ExtraTreeRegressor, fitted and predicted as sklearn does
    inside fit and predict, without its per-call checks.

    The first fit goes through the full ``fit`` (checking the parameters, X and y once); the
    later fits pass X already cast as sklearn casts it (float32) with ``check_input=False``
    and skip the parameter checks, which only ever raise. Targets that are not finite go the
    full way again, so that sklearn raises as it always did.
    """

    def __init__(self, base: Any, states: np.ndarray, both: np.ndarray, rows32: np.ndarray, index: np.ndarray) -> None:
        super().__init__(base, states, both, rows32, index)
        self.states32 = np.asarray(states, dtype=np.float32)  # check_array(X, dtype=np.float32)
        params = base.get_params(deep=False)
        self.params = params if all(isinstance(value, _IMMUTABLE) for value in params.values()) else None
        self.checked = False

    def fit(self, targets: np.ndarray) -> Any:
        if not self.checked or not np.all(np.isfinite(targets)):
            self.checked = True
            return super().fit(targets)
        estimator = clone(self.base) if self.params is None else type(self.base)(**self.params)
        from sklearn import config_context

        with config_context(skip_parameter_validation=True):
            return estimator.fit(self.states32, targets, check_input=False)

    def predict_rows(self, estimator: Any) -> np.ndarray:
        return np.asarray(estimator.predict(self.rows32, check_input=False), dtype=np.float64)


class _PresortedTreeRegression(_RowwiseRegression):
    """A ``RegressionTree``: s merged into distinct rows and each feature sorted once, then
    every fit grows the tree on those (``RegressionTree.fit_presorted``) and V is the value of
    the leaf each distinct row of [s; s'] falls in. The same trees and V as ``fit`` and
    ``predict`` on each iteration's (s, targets)."""

    def __init__(self, base: Any, states: np.ndarray, both: np.ndarray, rows32: np.ndarray, index: np.ndarray) -> None:
        from rrtpi_mj.regression_tree import PresortedRows

        super().__init__(base, states, both, rows32, index)
        self.data = PresortedRows(states)
        params = base.get_params(deep=False)
        self.params = params if all(isinstance(value, _IMMUTABLE) for value in params.values()) else None
        # A row of s lands in the leaf the build put it in (row_leaves_); only the other rows
        # of s' (a tree's leaves, terminal nodes) go down the tree.
        at = self.data.locate(rows32)
        self.trained = np.flatnonzero(at >= 0)
        self.trained_rows = at[self.trained]
        self.others = np.flatnonzero(at < 0)
        self.other_rows = np.ascontiguousarray(rows32[self.others])
        self.leaves = np.empty(len(rows32), np.int64)

    def fit(self, targets: np.ndarray) -> Any:
        estimator = clone(self.base) if self.params is None else type(self.base)(**self.params)
        return estimator.fit_presorted(self.data, targets)

    def predict_rows(self, estimator: Any) -> np.ndarray:
        self.leaves[self.trained] = estimator.row_leaves_[self.trained_rows]
        self.leaves[self.others] = estimator.apply_float32(self.other_rows)
        return np.asarray(estimator.tree_.value[self.leaves], dtype=np.float64)


class _ForestRegression(_RowwiseRegression):
    """A RandomForestRegressor or ExtraTreesRegressor: fitted the plain way, predicted as its
    ``predict`` does with one job (the trees' predictions summed in order, then averaged),
    without its per-call checks and thread pool."""

    def predict_rows(self, estimator: Any) -> np.ndarray:
        total = np.zeros(len(self.rows32), dtype=np.float64)
        for tree in estimator.estimators_:
            total += tree.predict(self.rows32, check_input=False)
        total /= len(estimator.estimators_)
        return total


class _EnvelopeRegression(_Regression):
    """An ``EnvelopeRegressor``: its training points are s at every iteration and its queries
    [s; s'], so the points are embedded and their neighbours searched once; an iteration only
    takes the envelope of its targets over them. The plain way's bits: the same embedding, the
    same search and the same maximum, made once instead of every iteration."""

    def __init__(self, base: Any, states: np.ndarray, both: np.ndarray) -> None:
        super().__init__(base, states, both)
        self.template = clone(base).fit(states, np.zeros(len(states)))
        self.dist, self.idx = self.template.neighbours(both)

    def fit(self, targets: np.ndarray) -> Any:
        if not np.all(np.isfinite(targets)):
            return super().fit(targets)  # raises as the plain fit does
        return self.template.with_targets(targets)

    def predict(self, estimator: Any) -> tuple[np.ndarray, np.ndarray]:
        values = estimator.envelope(self.dist, self.idx)
        n = len(self.states)
        return values[:n], values[n:]


def _regression(base: Any, states: np.ndarray, both: np.ndarray) -> _Regression:
    """The fastest way to fit and predict ``base`` that gives the plain way's bits.

    The fast ways need exactly scikit-learn's classes or ``RegressionTree`` (a subclass may override fit or
    predict) and finite float32 rows (sklearn routes NaN through its missing-value support
    and refuses infinities; the plain way keeps that behaviour).
    """
    kind = type(base)
    # A class lives in its module, imported by whoever made the regressor (not by us).
    tree = sys.modules.get("sklearn.tree")
    trees = () if tree is None else (tree.DecisionTreeRegressor, tree.ExtraTreeRegressor)
    ours = sys.modules.get("rrtpi_mj.regression_tree")  # imported by whoever made the tree
    presorted = ours is not None and kind is ours.RegressionTree
    ensemble = sys.modules.get("sklearn.ensemble")
    forests = () if ensemble is None else (ensemble.RandomForestRegressor, ensemble.ExtraTreesRegressor)
    envelope = sys.modules.get("rrtpi_mj.envelope")
    if envelope is not None and kind is envelope.EnvelopeRegressor:
        try:
            return _EnvelopeRegression(base, states, both)
        except ValueError:  # bad parameters or states: the plain way raises as it always did
            return _Regression(base, states, both)
    if not presorted and (kind not in trees + forests or (kind in trees and base.criterion == "poisson")):
        return _Regression(base, states, both)  # poisson: sklearn's y checks need check_input
    rows, index = distinct_rows(both)
    with np.errstate(over="ignore"):
        rows32 = np.asarray(rows, dtype=np.float32)  # what sklearn's check_array makes of them
    if not np.all(np.isfinite(rows32)):
        return _Regression(base, states, both)
    if presorted:
        return _PresortedTreeRegression(base, states, both, rows32, index)
    if kind in trees:
        return _TreeRegression(base, states, both, rows32, index)
    return _ForestRegression(base, states, both, rows32, index)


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

    Iterates until the change ``delta_k = max_i |V_{k+1}(s_i) - V_k(s_i)|`` on the samples is
    below ``tolerance``, or it has not reached a new minimum for ``patience`` iterations (a
    plateau), or ``max_iterations`` regressions were fitted.

    Why the plateau rule: with a regressor that re-chooses its partition on every fit (a
    regression tree), the iteration is not a contraction: the change may stop falling and
    chatter at a floor for as long as it runs, and fitting further only refits that noise.
    With an averager whose partition is fixed, the change falls below any tolerance.
    ``tolerance=0, patience=None, max_iterations=500`` is the paper code's fixed count.

    Cost: an iteration is one fit and one prediction. For scikit-learn's regression trees
    and their forests, whose prediction at a state depends on that state alone, V is
    predicted once per distinct state among s and s' (a tree's nodes: each s' is the s of its
    children's tuples) and the checks sklearn repeats on every call are made once (X is cast
    to float32 once, as sklearn casts it), so an iteration costs about one plain ``fit``.
    Other regressors predict [s; s'] in one call. Every regressor gets the bits of the plain
    loop: a fresh ``clone(regressor)`` fitted to (s, r + gamma V_k(s')) each iteration.

    Args:
        experience: D.
        gamma: the discount factor in [0, 1).
        regressor: any scikit-learn regressor (a fresh clone fitted each iteration); default a regression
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
        ConfigurationError: on an empty D, D's arrays of the wrong shapes, invalid options, or
            a regressor that cannot fit D (scikit-learn's ValueError, e.g. on targets that
            overflow to infinity).
    """
    states, next_states, rewards, terminal = _checked(experience)
    discount(gamma)  # checked only: gamma's own type (a float32, say) is what the loop uses
    if not (np.isfinite(tolerance) and tolerance >= 0):
        raise ConfigurationError(f"tolerance must be a finite number >= 0, got {tolerance!r}")
    if patience is not None:
        patience = positive_int(patience, "patience")
    max_iterations = positive_int(max_iterations, "max FPE iterations")

    base = prepare_regressor(regressor, random_state)

    n = len(states)
    both = np.concatenate([states, next_states])
    v_both = (initial if initial is not None else ValueFunction(None))(both)
    v_states, v_next = v_both[:n], v_both[n:]
    regression = _regression(base, states, both)
    continuation = gamma * np.where(terminal, 0.0, 1.0) if mask_terminal else np.full(n, gamma)
    deltas: list[float] = []
    stopped = "cap"
    best_delta, since_best = np.inf, 0
    estimator = None
    for _ in range(int(max_iterations)):
        targets = rewards + continuation * v_next
        try:
            estimator = regression.fit(targets)
            new_states, v_next = regression.predict(estimator)
        except ValueError as exc:  # e.g. KNeighborsRegressor(n_neighbors=1000) on 30 tuples
            raise ConfigurationError(f"regressor {base!r} cannot fit {n} experience tuples: {exc}") from exc
        delta = float(np.max(np.abs(new_states - v_states)))
        deltas.append(delta)
        v_states = new_states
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
    return FPEResult(value=ValueFunction(estimator), iterations=len(deltas), stopped=stopped, deltas=np.array(deltas))
