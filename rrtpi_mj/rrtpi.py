"""RRTPI (the paper's Algorithm 3): g from V, ConstructRRST, Fitted Policy Evaluation, repeat."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from rrtpi_mj.compiled import trees
from rrtpi_mj.domains.base import Domain, Terminal
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.fpe import Experience, ValueFunction, default_regressor, fitted_policy_evaluation, prepare_regressor
from rrtpi_mj.particles import PDF_KINDS, GoalBiased, ParticlePdf
from rrtpi_mj.plan import Plan, plan_tree
from rrtpi_mj.policy import GreedyPolicy, Rollout, noisy_domain
from rrtpi_mj.rewire import check_rewire_factor
from rrtpi_mj.rrst import TERMINAL_NEAREST, RRSTStats, Tree, check_batch, construct_rrst
from rrtpi_mj.state_space import StateSpace
from rrtpi_mj.validation import discount, finite_float, positive_int

__all__ = [
    "BEST_LEAF_RULES",
    "DEFAULT_BEST",
    "POLICY_TREE_STARTS",
    "RRTPI",
    "TREE_STARTS",
    "IterationRecord",
    "Progress",
    "Result",
    "best_leaf",
]

#: How the "best" node of a tree is chosen:
#: "value": the node with the highest V (the paper's metric; it need not lie in the goal);
#: "goal-value": the goal node whose parent has the highest V (the default: it uses the
#: learned V and ends in the goal whenever the tree has a goal node);
#: "goal-shortest": the goal node with the shortest tree path.
#: The goal rules fall back to "value" on a tree with no goal node.
BEST_LEAF_RULES = ("value", "goal-value", "goal-shortest")
#: the default best-leaf rule, for every robot, in the API and on the command line
DEFAULT_BEST = "goal-value"
#: the largest tree and particle set accepted (a 1e8-node tree takes about 9 GB)
MAX_SAMPLES = 10**8
#: tree paths ``Result.plan`` plans from beside a policy rollout that reaches the goal (the tree
#: path to the best node), and without one (that and goal nodes spread over the goal). Measured
#: on the reacher (pd, 5 x 3000, seeds 0-7): 1 tree path and the rollout plan within 0.015 x of
#: 4 and the rollout, at a third of the extensions; seeds 0-14 in docs/results/plans.md
POLICY_TREE_STARTS, TREE_STARTS = 1, 4


@dataclass(frozen=True)
class Progress:
    """A progress event: ``phase`` is "rrst" (done/total nodes) or "fpe" (iteration done)."""

    iteration: int
    iterations: int
    phase: str
    done: int
    total: int


@dataclass(frozen=True)
class IterationRecord:
    """One RRTPI iteration.

    Attributes:
        iteration: 1-based index.
        tree_size: nodes in the tree, the root included.
        samples_drawn, skipped_terminal, already_reached, failed_extensions: ConstructRRST's
            counters (see RRSTStats).
        goal_nodes: terminal goal nodes in the tree.
        fpe_iterations: regressions Fitted Policy Evaluation used.
        fpe_stopped: why FPE stopped: "tolerance", "plateau" or "cap".
        rrst_seconds, fpe_seconds, seconds: wall times (seconds = the whole iteration).
        best_path_length: the length of the tree path to the best node under the run's rule.
        reached_goal: whether that node is in the goal.
        rewired, better_parents, connections_tried: RRST*'s counters (0 without rewiring;
            see ``rrtpi_mj.rewire.RewireStats``).
        diverged_extensions: extensions refused because their simulation diverged.
    """

    iteration: int
    tree_size: int
    samples_drawn: int
    skipped_terminal: int
    already_reached: int
    failed_extensions: int
    goal_nodes: int
    fpe_iterations: int
    fpe_stopped: str
    rrst_seconds: float
    fpe_seconds: float
    seconds: float
    best_path_length: float
    reached_goal: bool
    rewired: int = 0
    better_parents: int = 0
    connections_tried: int = 0
    diverged_extensions: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def best_leaf(tree: Tree, values: np.ndarray, rule: str, space: StateSpace) -> int:
    """The index of the best node of ``tree`` under ``rule`` (see BEST_LEAF_RULES).

    Args:
        tree: the tree.
        values: (N,) V at the tree's nodes.
        rule: one of BEST_LEAF_RULES.
        space: the StateSpace, for path lengths (needed by "goal-shortest").

    Raises:
        ConfigurationError: on an unknown rule.
    """
    if rule not in BEST_LEAF_RULES:
        raise ConfigurationError(f"unknown best-leaf rule {rule!r}; choose one of {BEST_LEAF_RULES}")
    goals = np.flatnonzero(tree.terminal == Terminal.GOAL)
    if rule == "value" or len(goals) == 0:
        return int(np.argmax(values))
    if rule == "goal-value":
        return int(goals[np.argmax(values[tree.parents[goals]])])
    # goal-shortest: cumulative edge length from the root (compiled: parents precede children).
    step = np.zeros(len(tree))
    step[1:] = space.distance(tree.states[tree.parents[1:]], tree.states[1:])
    cost = np.zeros(len(tree))
    trees.accumulate(np.ascontiguousarray(tree.parents, dtype=np.int64), step, cost)
    return int(goals[np.argmin(cost[goals])])


@dataclass
class Result:
    """What an RRTPI run returns: one tree, V and record per iteration.

    Attributes:
        domain: the domain it ran on.
        trees: the tree of every iteration.
        values: V after every iteration (V fitted on that iteration's tree).
        history: one IterationRecord per iteration.
        stats: ConstructRRST's counters per iteration.
        rule: the best-leaf rule used by best_path() by default.
        config: the run's settings.
    """

    domain: Domain
    trees: list[Tree] = field(default_factory=list)
    values: list[ValueFunction] = field(default_factory=list)
    history: list[IterationRecord] = field(default_factory=list)
    stats: list[RRSTStats] = field(default_factory=list)
    rule: str = DEFAULT_BEST
    config: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        """A few lines a person reads: domain, iterations, tree sizes, the best path (never arrays)."""
        lines = [f"Result of {len(self.trees)} RRTPI iteration(s) on {self.domain!r}"]
        if self.trees:
            sizes = [len(tree) for tree in self.trees]
            shown = ", ".join(map(str, sizes)) if len(sizes) <= 8 else f"{sizes[0]}, ..., {sizes[-1]}"
            unit = self.domain.state_unit
            reach = "reaches" if self.reached_goal else "does not reach"
            lines += [
                f"  tree sizes (nodes): {shown}",
                f"  best path ({self.rule}): {len(self.best_path())} nodes, length {self.path_length():#.4g} {unit}, "
                f"{reach} the goal",
            ]
        return "\n".join(lines)

    def _iteration(self, iteration: int) -> int:
        """``iteration`` as a list index, checked (negative counts from the end)."""
        n = len(self.trees)
        if n == 0:
            raise ConfigurationError("this Result holds no iteration yet")
        if isinstance(iteration, bool) or not isinstance(iteration, (int, np.integer)) or not -n <= iteration < n:
            raise ConfigurationError(f"iteration must be an integer in [-{n}, {n - 1}], got {iteration!r}")
        return int(iteration)

    def value(self, states: np.ndarray, iteration: int = -1) -> np.ndarray:
        """(n,) V at (n, d) finite states, after the given iteration (default the last).

        Raises:
            ConfigurationError: on states of the wrong shape or not finite.
        """
        values = self.values[self._iteration(iteration)]
        dim = self.domain.space.dim
        try:
            arr = np.asarray(states, dtype=float)
        except (TypeError, ValueError):
            raise ConfigurationError(f"states must be an (n, {dim}) array of numbers") from None
        if arr.ndim == 1 and arr.shape == (dim,):
            arr = arr[None]
        if arr.ndim != 2 or arr.shape[1] != dim:
            raise ConfigurationError(f"states must have shape (n, {dim}), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ConfigurationError("states must be finite (no NaN or infinity)")
        return values(arr)

    def best_node(self, rule: str | None = None, iteration: int = -1) -> int:
        """The index of the best node of one iteration's tree (default the last)."""
        i = self._iteration(iteration)
        tree = self.trees[i]
        return best_leaf(tree, self.values[i](tree.states), rule or self.rule, self.domain.space)

    def policy(self, iteration: int = -1, **options: Any) -> GreedyPolicy:
        """The closed-loop greedy policy on V of an iteration (default the last).

        ``options`` go to ``rrtpi_mj.policy.GreedyPolicy`` (candidates, radius, max_steps, ...);
        its candidates include steering toward the 8 nodes nearest the state of that
        iteration's tree (with ``accumulate``, of every tree so far; ``nodes``,
        ``node_candidates``).
        """
        i = self._iteration(iteration)
        options.setdefault("gamma", self.config.get("gamma", self.domain.gamma))
        options.setdefault("mask_terminal", self.config.get("mask_terminal", True))
        trees = self.trees[: i % len(self.trees) + 1] if self.config.get("accumulate") else [self.trees[i]]
        options.setdefault("nodes", np.concatenate([t.states for t in trees]))
        return GreedyPolicy(self.domain, self.values[i], **options)

    def rollout(
        self, start: np.ndarray | None = None, noise_std: float = 0.0, seed: int = 0, **options: Any
    ) -> Rollout:
        """Run ``policy()`` from ``start`` (default the domain's) in the generative model.

        Args:
            start: the first state.
            noise_std: actuator noise of the rollout's transitions (a Robot's controller
                noise, e.g. the pd servo's setpoint noise); 0 is the run's own model.
            seed: the rollout's randomness (noise and tie-breaks).
            options: for ``policy()``.
        """
        policy = self.policy(**options)
        policy.domain = noisy_domain(self.domain, noise_std)
        return policy.rollout(start, np.random.default_rng(seed))

    def plan(
        self,
        rule: str | None = None,
        iteration: int | None = None,
        *,
        seed: int = 0,
        policy: bool | Rollout = True,
        **options: Any,
    ) -> Plan:
        """The best tree path shortened by real motions of the domain's controller (a ``Plan``).

        Planned from the tree path to ``best_node(rule, iteration)``, from the greedy policy's
        rollout from the start where it reaches the goal, and, without such a rollout, from
        tree paths to other goal nodes too; the best kept (see ``rrtpi_mj.plan.plan_tree`` and
        ``plan_path``). Shortcuts keep a path's way around the hazards, and the policy follows
        V, which knows the short way round where the tree's paths may not (the reacher's:
        15 of 15 seeds within 1.04 x its optimum with it, 1 of 15 within 1.15 x without;
        docs/results/plans.md).

        Args:
            rule: the best-node rule (as for ``best_path``).
            iteration: the tree to plan in; default (None) ``plan_iteration()``, the last tree
                that holds a goal node (every tree is grown from the start by the real
                controller, so an earlier tree's path to the goal is as executable as the
                last's; a last tree that missed the goal does not make the plan miss it).
                The plan's ``tree_iteration`` says which tree it came from.
            seed: the plan's randomness (candidates and any transition noise) and the rollout's
                (``rollout(seed=seed)``).
            policy: plan from the greedy policy's rollout (on that iteration's V) as well; a
                ``Rollout`` from the start is used as it is (e.g. the one a run made already);
                False: tree paths only. A rollout that does not reach the goal is not used.
            options: for ``plan_tree`` (``starts``: the tree paths planned from, default
                POLICY_TREE_STARTS beside a rollout that reaches the goal, else
                TREE_STARTS) and ``plan_path`` (tolerance, patience, ...).
        """
        i = self.plan_iteration() if iteration is None else self._iteration(iteration)
        seed = positive_int(seed, "seed", minimum=0)
        paths = []
        if isinstance(policy, Rollout):
            rollout: Rollout | None = policy
        elif policy is True:
            rollout = self.policy(i).rollout(None, np.random.default_rng(seed))
        elif policy is False:
            rollout = None
        else:
            raise ConfigurationError(f"policy must be True, False or a Rollout, got {policy!r}")
        if rollout is not None and rollout.reached_goal:
            paths.append(rollout.path)
        options.setdefault("starts", POLICY_TREE_STARTS if paths else TREE_STARTS)
        plan = plan_tree(self.domain, self.trees[i], self.best_node(rule, i), seed, paths=paths, **options)
        source = "policy" if plan.source == "path 0" else plan.source
        return replace(plan, source=source, tree_iteration=i % len(self.trees))

    def plan_iteration(self) -> int:
        """The iteration ``plan()`` plans in by default: the last whose tree holds a goal node,
        else the last."""
        n = len(self.trees)
        self._iteration(-1)  # no tree yet: the usual error
        for i in range(n - 1, -1, -1):
            if np.any(self.trees[i].terminal == Terminal.GOAL):
                return i
        return n - 1

    def best_path(self, rule: str | None = None, iteration: int = -1) -> np.ndarray:
        """(K, d) the tree path from the root (the start) to the best node: the paper's trajectory."""
        node = self.best_node(rule, iteration)
        tree = self.trees[self._iteration(iteration)]
        return tree.states[tree.path(node)]

    def path_length(self, rule: str | None = None, iteration: int = -1) -> float:
        """The length of best_path() (Euclidean, with wrap-around), the paper's metric."""
        return self.domain.space.path_length(self.best_path(rule, iteration))

    def path_reaches_goal(self, rule: str | None = None, iteration: int = -1) -> bool:
        """Whether best_path() ends in the goal."""
        end = self.best_path(rule, iteration)[-1]
        return bool(self.domain.classify(end[None])[0] == Terminal.GOAL)

    @property
    def reached_goal(self) -> bool:
        """True if best_path() ends in the goal."""
        return self.path_reaches_goal()


def accumulated_experience(trees: Sequence[Tree]) -> Experience:
    """The experience tuples of all ``trees``, in order (one tree: its own D)."""
    parts = [tree.experience() for tree in trees]
    if len(parts) == 1:
        return parts[0]
    return Experience(*(np.concatenate([getattr(p, name) for p in parts]) for name in Experience._fields))


class RRTPI:
    """Policy iteration with RRST samples (Algorithm 3).

    V starts at 0. Each iteration builds g proportional to V from a resampled particle set,
    grows a new RRST of ``samples`` nodes from the start biased by g, and evaluates V on its
    experience by Fitted Policy Evaluation.

    Args:
        domain: the robot task (e.g. ``PuddleWorld.preset("paper")``).
        samples: nodes added to each tree, >= 1.
        seed: the seed of every random choice (same seed, same result, bit for bit).
        particles: M, the size of the particle set for g.
        regressor: any scikit-learn regressor for V (default the domain's MDP's: on the
            paper's MDP a regression tree, ``min_samples_split=30``, as in the paper's code;
            on the control MDP an ``EnvelopeRegressor``; see ``rrtpi_mj.mdp``).
        gamma: the discount; default the domain's.
        tolerance: FPE stops when V changes by less than this on the samples (sup norm).
        max_fpe_iterations: FPE's cap on regressions per iteration (default the domain's
            MDP's: 500 on the paper's, 1000 on the control MDP).
        fpe_patience: FPE also stops after this many iterations without a new minimum of
            the change (None: never); see ``fitted_policy_evaluation``.
        mask_terminal: V(s') = 0 at terminal s' (False: the paper code's unmasked targets).
        warm_start: start each FPE from the previous iteration's V (the first from 0).
        accumulate: evaluate V on the experience of every tree so far (D_1 + ... + D_i)
            instead of the latest tree's alone (the paper's); default the domain's MDP's
            (False on the paper's, True on the control MDP: the first, uniform tree covers
            the whole world, so V stays defined everywhere). The loop is unchanged: each
            iteration still grows a new tree from g ~ V.
        terminal_nearest: "live" (default) or "skip" (the paper's code); see ``construct_rrst``.
        batch: extensions per ConstructRRST round, or "auto" (the default: a round of
            len(tree) // 16); a speed knob only, every batch grows the tree of Algorithm 2
            (batch 1; see ``construct_rrst``).
        best: the default best-leaf rule of the Result (see BEST_LEAF_RULES; default
            "goal-value", a path into the goal whenever the tree reaches it; "value" is the
            paper's highest-V node).
        pdf: how g is sampled (see ``rrtpi_mj.particles.PDF_KINDS``): "regularized" (the
            default: each sample a resampled particle plus a Gaussian kernel offset, so that
            the tree never runs out of distinct targets) or "paper" (the particles
            themselves, as in the paper's code; dense trees can stall).
        bias: grow each tree from g ~ V (True, RRTPI) or from the uniform g every
            iteration (False: a baseline that asks whether the V bias is what helps).
        rewire: grow RRST* trees: each new node takes the cheapest parent within the RRT*
            radius and rewires its neighbours through itself, every connection simulated by
            the local controller (see ``construct_rrst`` and ``rrtpi_mj.rewire``).
        rewire_factor: RRST*'s gamma_rrt as a multiple of the RRT* bound, > 1.
        goal_bias: the fraction of each tree's samples drawn from the domain's goal states
            (``domain.goal_states()``) instead of g: goal biasing, as arm planners do when the
            goal is a thin set (default the domain's ``goal_bias``: 0 for the puddle world and
            the reacher, as in the paper; 0.05 for MJCF arms). See ``particles.GoalBiased``.

    Raises:
        ConfigurationError: on invalid arguments.
    """

    def __init__(
        self,
        domain: Domain,
        samples: int = 3000,
        *,
        seed: int = 0,
        particles: int = 20000,
        regressor: Any | None = None,
        gamma: float | None = None,
        tolerance: float = 1e-3,
        max_fpe_iterations: int | None = None,
        fpe_patience: int | None = 20,
        mask_terminal: bool = True,
        warm_start: bool = True,
        accumulate: bool | None = None,
        terminal_nearest: str = "live",
        batch: int | str = "auto",
        best: str = DEFAULT_BEST,
        bias: bool = True,
        rewire: bool = False,
        rewire_factor: float = 1.1,
        pdf: str = "regularized",
        goal_bias: float | None = None,
    ) -> None:
        if not isinstance(domain, Domain):
            raise ConfigurationError(f"domain must be a rrtpi_mj Domain, got {type(domain).__name__}")
        samples = positive_int(samples, "samples", maximum=MAX_SAMPLES)
        particles = positive_int(particles, "particles", maximum=MAX_SAMPLES)
        batch = check_batch(batch)
        mdp = domain.mdp
        if max_fpe_iterations is None:
            max_fpe_iterations = mdp.max_fpe_iterations
        max_fpe_iterations = positive_int(max_fpe_iterations, "max_fpe_iterations")
        seed = positive_int(seed, "seed", minimum=0)
        if fpe_patience is not None:
            fpe_patience = positive_int(fpe_patience, "fpe_patience")
        gamma = discount(domain.gamma if gamma is None else gamma)
        tolerance = finite_float(tolerance, "tolerance")
        if tolerance < 0:
            raise ConfigurationError(f"tolerance must be a finite number >= 0, got {tolerance!r}")
        if terminal_nearest not in TERMINAL_NEAREST:
            raise ConfigurationError(f"terminal_nearest must be one of {TERMINAL_NEAREST}, got {terminal_nearest!r}")
        if best not in BEST_LEAF_RULES:
            raise ConfigurationError(f"best must be one of {BEST_LEAF_RULES}, got {best!r}")
        if regressor is None and mdp.regressor != "tree":
            regressor = mdp.make_regressor(domain)
        if regressor is not None:
            prepare_regressor(regressor)  # refuse a non-estimator now, not after the first tree
        for name, flag in (("mask_terminal", mask_terminal), ("warm_start", warm_start)):
            if not isinstance(flag, (bool, np.bool_)):
                raise ConfigurationError(f"{name} must be True or False, got {flag!r}")
        self.domain = domain
        self.samples = int(samples)
        self.seed = int(seed)
        self.particles = int(particles)
        self.regressor = regressor
        self.gamma = float(gamma)
        self.tolerance = float(tolerance)
        self.max_fpe_iterations = int(max_fpe_iterations)
        self.fpe_patience = None if fpe_patience is None else int(fpe_patience)
        self.mask_terminal = bool(mask_terminal)
        self.warm_start = bool(warm_start)
        accumulate = mdp.accumulate if accumulate is None else accumulate
        if not isinstance(accumulate, (bool, np.bool_)):
            raise ConfigurationError(f"accumulate must be True or False, got {accumulate!r}")
        self.accumulate = bool(accumulate)
        self.terminal_nearest = terminal_nearest
        self.batch = batch
        self.best = best
        if not isinstance(bias, bool | np.bool_):
            raise ConfigurationError(f"bias must be True or False, got {bias!r}")
        self.bias = bool(bias)
        if not isinstance(rewire, bool | np.bool_):
            raise ConfigurationError(f"rewire must be True or False, got {rewire!r}")
        self.rewire = bool(rewire)
        self.rewire_factor = check_rewire_factor(rewire_factor)
        if pdf not in PDF_KINDS:
            raise ConfigurationError(f"pdf must be one of {PDF_KINDS}, got {pdf!r}")
        self.pdf = pdf
        bias_value = domain.goal_bias if goal_bias is None else goal_bias
        self.goal_bias = finite_float(bias_value, "goal_bias")
        if not 0 <= self.goal_bias < 1:
            raise ConfigurationError(f"goal_bias must lie in [0, 1), got {bias_value!r}")
        self._goals = domain.goal_states() if self.goal_bias > 0 else None
        if self.goal_bias > 0 and (self._goals is None or len(self._goals) == 0):
            why = f"{self.goal_bias:g} needs goal states, and {type(domain).__name__} has none"
            raise ConfigurationError(f"goal_bias {why}; use goal_bias=0", cli=f"--goal-bias {why}; use --goal-bias 0")

    def config(self) -> dict[str, Any]:
        """The run's settings, JSON-able."""
        return {
            "samples": self.samples,
            "seed": self.seed,
            "particles": self.particles,
            "regressor": repr(default_regressor() if self.regressor is None else self.regressor),
            "gamma": self.gamma,
            "tolerance": self.tolerance,
            "max_fpe_iterations": self.max_fpe_iterations,
            "fpe_patience": self.fpe_patience,
            "mask_terminal": self.mask_terminal,
            "warm_start": self.warm_start,
            "accumulate": self.accumulate,
            "terminal_nearest": self.terminal_nearest,
            "batch": self.batch,
            "best": self.best,
            "bias": self.bias,
            "rewire": self.rewire,
            "rewire_factor": self.rewire_factor,
            "pdf": self.pdf,
            "goal_bias": self.goal_bias,
            "domain": self.domain.config(),
        }

    def _streams(self, iteration: int) -> list[np.random.SeedSequence]:
        """The independent seed streams of one iteration: g's particles, the tree, FPE."""
        return np.random.SeedSequence(self.seed, spawn_key=(iteration,)).spawn(3)

    def _evaluate(self, trees: Sequence[Tree], iteration: int, previous: ValueFunction | None) -> Any:
        """Fitted Policy Evaluation after one iteration, on its tree's D (with ``accumulate``,
        on the D of ``trees``, every tree so far); deterministic given its inputs."""
        fpe_seq = self._streams(iteration)[2]
        return fitted_policy_evaluation(
            accumulated_experience(trees if self.accumulate else trees[-1:]),
            gamma=self.gamma,
            regressor=self.regressor,
            tolerance=self.tolerance,
            max_iterations=self.max_fpe_iterations,
            patience=self.fpe_patience,
            mask_terminal=self.mask_terminal,
            initial=previous if self.warm_start else None,
            random_state=int(fpe_seq.generate_state(1)[0] >> 1),
        )

    def restore(
        self, trees: Sequence[Tree], history: Sequence[IterationRecord], stats: Sequence[RRSTStats], iterations: int
    ) -> Result:
        """The Result of a run's first finished iterations, from their saved trees.

        V is not saved: each iteration's V is fitted again from its tree's D, exactly as the
        run fitted it (the same data, warm start and random_state give the same regression
        trees), so restoring executes nothing but scikit-learn fits.

        Args:
            trees, history, stats: the finished iterations, in order.
            iterations: the number of iterations the whole run asks for.

        Raises:
            ConfigurationError: on mismatched lengths, or more iterations than ``iterations``.
        """
        iterations = positive_int(iterations, "iterations")
        if not len(trees) == len(history) == len(stats) or len(trees) > iterations:
            raise ConfigurationError(
                f"restore needs as many trees, records and stats (got {len(trees)}, {len(history)}, {len(stats)}), "
                f"at most iterations={iterations}"
            )
        result = Result(domain=self.domain, rule=self.best, config={**self.config(), "iterations": iterations})
        value: ValueFunction | None = None
        for it, tree in enumerate(trees, start=1):
            value = self._evaluate(trees[:it], it, value).value
            result.trees.append(tree)
            result.values.append(value)
        result.history.extend(history)
        result.stats.extend(stats)
        return result

    def run(
        self,
        iterations: int = 5,
        *,
        callback: Callable[[Progress], None] | None = None,
        resume: Result | None = None,
        on_iteration: Callable[[Result], None] | None = None,
    ) -> Result:
        """Run ``iterations`` rounds of RRTPI from V = 0, or continue ``resume``.

        Args:
            iterations: >= 1, the run's total (finished ones in ``resume`` included).
            callback: receives Progress events (for progress bars).
            resume: a Result of this run's first iterations (see ``restore``); the run goes
                on from the next one and gives what an uninterrupted run gives.
            on_iteration: called with the Result after each finished iteration (to save it).

        Raises:
            ConfigurationError: if iterations < 1, or ``resume`` has more iterations or was
                made with other settings.
        """
        iterations = positive_int(iterations, "iterations")
        config = {**self.config(), "iterations": iterations}
        result = Result(domain=self.domain, rule=self.best, config=config)
        value: ValueFunction | None = None
        first = 1
        if resume is not None:
            # batch is a speed knob (every batch grows the same trees): a run may go on with another.
            if {k: v for k, v in resume.config.items() if k != "batch"} != {
                k: v for k, v in config.items() if k != "batch"
            }:
                raise ConfigurationError("resume holds a run with other settings than this RRTPI's")
            if len(resume.trees) > iterations:
                raise ConfigurationError(f"resume already holds {len(resume.trees)} > {iterations} iterations")
            result.trees, result.values = list(resume.trees), list(resume.values)
            result.history, result.stats = list(resume.history), list(resume.stats)
            value = result.values[-1] if result.values else None
            first = len(result.trees) + 1
        for it in range(first, iterations + 1):
            started = time.perf_counter()
            # Independent streams per iteration and purpose, fixed by (seed, iteration).
            pdf_seq, tree_seq, _ = self._streams(it)
            pdf = ParticlePdf.from_value(
                self.domain.space,
                value if self.bias else None,
                self.particles,
                np.random.default_rng(pdf_seq),
                kind=self.pdf,
            )

            def report(done: int, total: int, it: int = it) -> None:
                if callback is not None:
                    callback(Progress(it, iterations, "rrst", done, total))

            sample = pdf.sample if self._goals is None else GoalBiased(pdf.sample, self._goals, self.goal_bias).sample
            tree, stats = construct_rrst(
                self.domain,
                sample,
                self.samples,
                np.random.default_rng(tree_seq),
                terminal_nearest=self.terminal_nearest,
                batch=self.batch,
                progress=report,
                rewire=self.rewire,
                rewire_factor=self.rewire_factor,
            )
            fpe_started = time.perf_counter()
            fpe = self._evaluate([*result.trees, tree], it, value)
            value = fpe.value
            if callback is not None:
                callback(Progress(it, iterations, "fpe", fpe.iterations, self.max_fpe_iterations))
            result.trees.append(tree)
            result.values.append(value)
            result.stats.append(stats)
            length, reached = result.path_length(), result.reached_goal
            now = time.perf_counter()
            result.history.append(
                IterationRecord(
                    iteration=it,
                    tree_size=len(tree),
                    samples_drawn=stats.samples_drawn,
                    skipped_terminal=stats.skipped_terminal,
                    already_reached=stats.already_reached,
                    failed_extensions=stats.failed_extensions,
                    goal_nodes=int(np.sum(tree.terminal == Terminal.GOAL)),
                    fpe_iterations=fpe.iterations,
                    fpe_stopped=fpe.stopped,
                    rrst_seconds=stats.seconds,
                    fpe_seconds=now - fpe_started,
                    seconds=now - started,
                    best_path_length=length,
                    reached_goal=reached,
                    rewired=0 if stats.rewire is None else stats.rewire.rewired,
                    better_parents=0 if stats.rewire is None else stats.rewire.better_parents,
                    connections_tried=0 if stats.rewire is None else stats.rewire.connections_tried,
                    diverged_extensions=stats.diverged_extensions,
                )
            )
            if on_iteration is not None:
                on_iteration(result)
        return result
