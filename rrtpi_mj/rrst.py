"""ConstructRRST (the paper's Algorithm 2): a Rapidly-exploring Random Sample Tree biased by g."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from threadpoolctl import threadpool_limits

from rrtpi_mj.domains.base import Domain, StateSpace, Terminal
from rrtpi_mj.errors import ConfigurationError, RRSTStalledError
from rrtpi_mj.fpe import Experience
from rrtpi_mj.nearest import GrowingKDTree
from rrtpi_mj.rewire import Rewirer, RewireStats, check_rewire_factor, topological_order
from rrtpi_mj.validation import finite_float, positive_int

__all__ = ["TERMINAL_NEAREST", "RRSTStats", "Tree", "construct_rrst"]

#: What to do with a sample whose nearest node is terminal: "live" (the default) extends the
#: nearest live node toward it; "skip" drops it and draws another (the paper's code, which
#: counted draws rather than nodes). Because ``samples`` counts nodes, "skip" can stall once g
#: concentrates its mass next to the goal's terminal nodes: on the paper preset (kinematic,
#: 5 x 3000) seed 5 drew 310000 samples for 2086 nodes, and seeds 2 and 3 needed 13x and 3.8x
#: the draws of the others.
TERMINAL_NEAREST = ("live", "skip")

Sampler = Callable[[int, np.random.Generator], np.ndarray]
Progress = Callable[[int, int], None]

_SAMPLE_BLOCK = 1024


@dataclass(frozen=True)
class Tree:
    """A tree of states; node 0 is the root (the start state).

    Attributes:
        states: (N, d) node states.
        parents: (N,) int64 parent of each node, -1 for the root.
        rewards: (N,) reward of the transition into each node (0 for the root).
        terminal: (N,) int8 Terminal code of each node; terminal nodes have no children.
        arrivals: (N, d) where the simulated edge into each node ended, or None when that is
            the node's state for every node. Only RRST* connections (``rewire=True``) differ:
            they are accepted when they end within a tolerance of the node.

    Parents precede children (``parents[i] < i``).
    """

    states: np.ndarray
    parents: np.ndarray
    rewards: np.ndarray
    terminal: np.ndarray
    arrivals: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.states)

    def path(self, node: int) -> np.ndarray:
        """(K,) node indices from the root to ``node``."""
        if not 0 <= node < len(self):
            raise IndexError(f"node {node} is not in a tree of {len(self)} nodes")
        chain = [int(node)]
        while self.parents[chain[-1]] >= 0:
            chain.append(int(self.parents[chain[-1]]))
        return np.array(chain[::-1], dtype=np.int64)

    def depths(self) -> np.ndarray:
        """(N,) the number of edges from the root to each node (parents precede children)."""
        depth = np.zeros(len(self), dtype=np.int64)
        for i in range(1, len(self)):
            depth[i] = depth[self.parents[i]] + 1
        return depth

    def costs(self) -> np.ndarray:
        """(N,) the cost of each node: the negative accumulated reward of its tree path."""
        cost = np.zeros(len(self))
        for i in range(1, len(self)):
            cost[i] = cost[self.parents[i]] - self.rewards[i]
        return cost

    def experience(self) -> Experience:
        """D: one (parent state, simulated end state, reward, child terminal) tuple per edge."""
        child = np.arange(1, len(self))
        ends = self.states if self.arrivals is None else self.arrivals
        return Experience(
            states=self.states[self.parents[child]],
            next_states=ends[child],
            rewards=self.rewards[child],
            terminal=self.terminal[child] != Terminal.NONE,
        )


class RRSTStats(NamedTuple):
    """Counters of one tree's construction.

    Attributes:
        samples_drawn: samples drawn from g.
        skipped_terminal: samples dropped because their nearest node was terminal ("skip").
        already_reached: samples dropped because a node (live or terminal) already lies
            within the domain's ``min_move`` of them, or because the same sample was drawn twice
            in one round (the particle set is discrete, so dense trees meet this often).
        failed_extensions: extensions not added because they did not move, diverged, or
            ended within ``min_move`` of an existing node.
        seconds: wall time.
        rewire: RRST*'s connection counters (None without ``rewire``).
        diverged_extensions: of the failed extensions, those whose simulation diverged (a
            NaN or infinite state, or MuJoCo's reset after an instability warning).
    """

    samples_drawn: int
    skipped_terminal: int
    already_reached: int
    failed_extensions: int
    seconds: float
    rewire: RewireStats | None = None
    diverged_extensions: int = 0


#: batch="auto": a round extends len(tree) // AUTO_BATCH_DIVISOR nodes, at most AUTO_BATCH_MAX
AUTO_BATCH_DIVISOR = 32
AUTO_BATCH_MAX = 256


def check_batch(batch: int | str) -> int | str:
    """A valid batch: a positive integer or "auto"."""
    if batch == "auto":
        return "auto"
    if isinstance(batch, str):
        raise ConfigurationError(f"batch must be a positive integer or 'auto', got {batch!r}")
    return positive_int(batch, "batch")


def round_size(batch: int | str, nodes: int) -> int:
    """Extensions in the next round of a tree of ``nodes`` nodes."""
    if batch == "auto":
        return max(1, min(AUTO_BATCH_MAX, nodes // AUTO_BATCH_DIVISOR))
    return int(batch)


def construct_rrst(
    domain: Domain,
    sampler: Sampler,
    samples: int,
    rng: np.random.Generator,
    *,
    terminal_nearest: str = "live",
    batch: int | str = 1,
    max_draws: int | None = None,
    progress: Progress | None = None,
    rewire: bool = False,
    rewire_factor: float = 1.1,
    connect_tolerance: float | None = None,
) -> tuple[Tree, RRSTStats]:
    """Grow a tree of ``samples`` new nodes from ``domain.start``, sampling targets from g.

    Each round draws ``batch`` samples from g, finds each one's nearest node through a
    growing k-d tree, and extends those nodes toward their samples with the domain's local
    controller (``domain.extend``, which also gives the reward). Successful extensions become
    nodes; terminal nodes are never extended. ``batch=1`` is exactly Algorithm 2; with a larger
    batch the nearest nodes of one round are found before that round's nodes are added, so the
    tree's frontier advances at most one step per round: a fixed batch B makes a young tree
    bushy (B = 64 on 3000 nodes: depth 48 instead of 165, and no path to the goal).
    ``batch="auto"`` grows the round with the tree, ``len(tree) // 32`` (1 while the tree has
    under 64 nodes, at most 256): a round then adds about 3 % of the tree.

    A sample that a node already lies on (within ``domain.min_move``) is dropped without an
    extension. A sample whose nearest node is terminal is given to the nearest live node
    (``terminal_nearest="live"``, the default) or skipped (``"skip"``, the paper's code; see
    TERMINAL_NEAREST for why it is not the default). Either way ``samples`` counts nodes
    added, so the tree ends with ``samples + 1`` nodes.

    ``rewire=True`` makes it RRST* (``rrtpi_mj.rewire``): each new node takes the cheapest
    parent within r(n) = min(rewire_factor * gamma_RRT* * (log n / n)^(1/d), step), and the
    nodes within r(n) that it reaches more cheaply are rewired through it. Every connection
    is simulated by ``domain.extend`` from the parent's state, and kept only if it ends
    within ``connect_tolerance`` of its node, in the node's terminal class; its simulated
    end is the edge's next state in D (``Tree.arrivals``). The nodes are renumbered
    breadth-first at the end so that parents still precede children.

    Args:
        domain: the generative model.
        sampler: draws (n, d) samples from g with the given generator.
        samples: nodes to add, >= 1.
        rng: the randomness of sampling and of the transitions.
        terminal_nearest: "live" or "skip".
        batch: extensions per round, >= 1, or "auto" (see above).
        max_draws: give up after this many samples (default 100 per node plus 10000).
        progress: called as progress(nodes_added, samples) now and then.
        rewire: RRST* connections (see above).
        rewire_factor: gamma_rrt as a multiple of RRT*'s bound for the space's volume, > 1.
        connect_tolerance: how close a connection must end to its node (default the
            domain's ``min_move``).

    Raises:
        ConfigurationError: on invalid options.
        RRSTStalledError: if ``max_draws`` samples are drawn before the tree is complete.
    """
    samples = positive_int(samples, "samples")
    batch = check_batch(batch)
    if terminal_nearest not in TERMINAL_NEAREST:
        raise ConfigurationError(f"terminal_nearest must be one of {TERMINAL_NEAREST}, got {terminal_nearest!r}")
    max_draws = 100 * samples + 10_000 if max_draws is None else positive_int(max_draws, "max_draws")
    if not isinstance(rewire, bool | np.bool_):
        raise ConfigurationError(f"rewire must be True or False, got {rewire!r}")
    rewire_factor = check_rewire_factor(rewire_factor)
    tolerance = domain.min_move if connect_tolerance is None else finite_float(connect_tolerance, "connect_tolerance")
    if not tolerance >= 0:
        raise ConfigurationError(f"connect_tolerance must be >= 0, got {connect_tolerance!r}")
    options = _Options(terminal_nearest, batch, max_draws, bool(rewire), rewire_factor, tolerance)
    # pykdtree parallelises every query with OpenMP. For the one-to-few-point queries of this
    # loop that costs more than it gains, and on a loaded machine the threads' barrier waits
    # made a query take 1 ms instead of 7 us (measured): query on one thread.
    with threadpool_limits(limits=1, user_api="openmp"):
        return _grow(domain, sampler, samples, rng, options, progress)


class _Options(NamedTuple):
    terminal_nearest: str
    batch: int | str
    max_draws: int
    rewire: bool
    rewire_factor: float
    connect_tolerance: float


def _first_occurrences(points: np.ndarray) -> np.ndarray:
    """(m,) bool: True at the first of each group of identical rows, in order."""
    if len(points) < 2:
        return np.ones(len(points), dtype=bool)
    _, first = np.unique(points, axis=0, return_index=True)
    keep = np.zeros(len(points), dtype=bool)
    keep[first] = True
    return keep


def _drop_round_duplicates(space: StateSpace, ends: np.ndarray, ok: np.ndarray, min_move: float) -> None:
    """Clear ``ok`` for every extension of one round that ends within ``min_move`` of an
    earlier one of the same round (the tree's nodes are checked through the index)."""
    cand = np.flatnonzero(ok)
    if len(cand) < 2:
        return
    points = ends[cand]
    close = space.distance(points[:, None, :], points[None, :, :]) < min_move
    np.fill_diagonal(close, False)
    if not close.any():
        return
    keep = np.ones(len(cand), dtype=bool)
    for a in range(len(cand)):
        if keep[a]:
            keep[a + 1 :] &= ~close[a, a + 1 :]
    ok[cand[~keep]] = False


def _grow(
    domain: Domain,
    sampler: Sampler,
    samples: int,
    rng: np.random.Generator,
    options: _Options,
    progress: Progress | None,
) -> tuple[Tree, RRSTStats]:
    """The loop of construct_rrst, on validated arguments."""
    batch, max_draws = options.batch, options.max_draws
    skip = options.terminal_nearest == "skip"
    started = time.perf_counter()

    space = domain.space
    n_total = samples + 1
    states = np.empty((n_total, space.dim))
    parents = np.full(n_total, -1, dtype=np.int64)
    rewards = np.zeros(n_total)
    terminal = np.zeros(n_total, dtype=np.int8)
    states[0] = domain.start
    # Every node is indexed (index id == node id), so a sample a terminal node already sits
    # on counts as reached. With "live", a second index holds the live nodes only.
    index = GrowingKDTree(space.dim, period=space.period)
    index.add(states[:1])
    live_index = None if skip else GrowingKDTree(space.dim, period=space.period)
    live_node = np.zeros(0 if skip else n_total, dtype=np.int64)  # live index id -> node id
    if live_index is not None:
        live_index.add(states[:1])
    rewirer = (
        Rewirer(
            domain,
            states,
            parents,
            rewards,
            terminal,
            index,
            factor=options.rewire_factor,
            tolerance=options.connect_tolerance,
        )
        if options.rewire
        else None
    )

    n = 1
    drawn = skipped = reached = failed = diverged = 0
    pending = np.empty((0, space.dim))
    report_every = max(1, samples // 100)
    next_report = report_every
    while n < n_total:
        if drawn >= max_draws:
            advice = (
                "use terminal_nearest='live'"
                if skip and skipped >= reached
                else "g's particles are used up where it puts its mass: use more particles"
            )
            raise RRSTStalledError(
                f"ConstructRRST drew {drawn} samples but added only {n - 1} of {samples} nodes "
                f"({skipped} skipped because their nearest node was terminal, {reached} already "
                f"reached by a node): g puts nearly all its mass where the tree cannot grow; {advice}"
            )
        want = min(round_size(batch, n), n_total - n, max_draws - drawn)
        if len(pending) < want:
            pending = np.concatenate([pending, sampler(max(_SAMPLE_BLOCK, want), rng)])
        targets, pending = pending[:want], pending[want:]
        drawn += want
        dist, near = index.query(targets)
        # A sample a node already sits on, or drawn twice in one round, adds nothing new.
        keep = (dist >= domain.min_move) & _first_occurrences(targets)
        reached += int(want - keep.sum())
        dead = keep & (terminal[near] != Terminal.NONE)
        if skip:
            skipped += int(dead.sum())
            keep &= ~dead
        elif dead.any():
            assert live_index is not None
            _, hits = live_index.query(targets[dead])
            near = near.copy()
            near[dead] = live_node[hits]
        if not keep.all():
            targets, near = targets[keep], near[keep]
            if len(near) == 0:
                continue
        outcome = domain.extend(states[near], targets, rng)
        reached_states = space.normalize(outcome.next_states)
        ok = np.asarray(outcome.valid, dtype=bool)
        if outcome.diverged is not None:
            diverged += int(np.count_nonzero(outcome.diverged))
        if ok.any():
            # An extension that ends on an existing node (a live node re-extended toward a
            # sample deep inside a terminal region, say) would add a copy of it.
            ok[ok] = index.query(reached_states[ok])[0] >= domain.min_move
            if batch != 1:
                _drop_round_duplicates(space, reached_states, ok, domain.min_move)
        failed += int(len(ok) - ok.sum())
        k = int(ok.sum())
        if k == 0:
            continue
        new = np.arange(n, n + k)
        states[new] = reached_states[ok]
        parents[new] = near[ok]
        rewards[new] = outcome.rewards[ok]
        terminal[new] = outcome.terminal[ok]
        if rewirer is None:
            index.add(states[new])
        else:  # one node at a time: each may connect to the ones before it
            for node in new:
                index.add(states[node : node + 1])
                rewirer.add(int(node), int(node) + 1, rng)
        if live_index is not None:
            alive = new[terminal[new] == Terminal.NONE]
            live_node[len(live_index) : len(live_index) + len(alive)] = alive
            live_index.add(states[alive])
        n += k
        if progress is not None and n - 1 >= next_report:
            progress(n - 1, samples)
            next_report = n - 1 + report_every
    if progress is not None:
        progress(samples, samples)
    arrivals = None
    if rewirer is not None:
        # Rewired nodes may hang below younger ones: renumber so parents precede children.
        order = topological_order(parents)
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        parents = np.where(parents[order] < 0, -1, rank[np.maximum(parents[order], 0)])
        states, rewards, terminal = states[order], rewards[order], terminal[order]
        if rewirer.has_arrivals:
            arrivals = rewirer.arrivals[order]
    tree = Tree(states=states, parents=parents, rewards=rewards, terminal=terminal, arrivals=arrivals)
    stats = RRSTStats(
        drawn,
        skipped,
        reached,
        failed,
        time.perf_counter() - started,
        None if rewirer is None else rewirer.stats(),
        diverged,
    )
    return tree, stats
