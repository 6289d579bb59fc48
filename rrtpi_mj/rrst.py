"""ConstructRRST (the paper's Algorithm 2): a Rapidly-exploring Random Sample Tree biased by g."""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from threadpoolctl import ThreadpoolController

from rrtpi_mj.domains.base import Domain, Terminal, Transition
from rrtpi_mj.errors import ConfigurationError, RRSTStalledError
from rrtpi_mj.fpe import Experience
from rrtpi_mj.nearest import GrowingKDTree, nearest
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
        redone_extensions: extensions simulated a second time because a node added earlier
            in the same round became the sample's nearest (the cost of batching; 0 with
            batch 1). The other counters do not depend on the batch.
    """

    samples_drawn: int
    skipped_terminal: int
    already_reached: int
    failed_extensions: int
    seconds: float
    rewire: RewireStats | None = None
    diverged_extensions: int = 0
    redone_extensions: int = 0


#: batch="auto": a round extends len(tree) // AUTO_BATCH_DIVISOR nodes, at most AUTO_BATCH_MAX
AUTO_BATCH_DIVISOR = 16
AUTO_BATCH_MAX = 512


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
    batch: int | str = "auto",
    max_draws: int | None = None,
    progress: Progress | None = None,
    rewire: bool = False,
    rewire_factor: float = 1.1,
    connect_tolerance: float | None = None,
) -> tuple[Tree, RRSTStats]:
    """Grow a tree of ``samples`` new nodes from ``domain.start``, sampling targets from g.

    Algorithm 2 takes one sample at a time: it finds the sample's nearest node through a
    growing k-d tree and extends that node toward it with the domain's local controller
    (``domain.extend``, which also gives the reward); a successful extension becomes a node;
    terminal nodes are never extended. This function grows exactly that tree, whatever
    ``batch``: the same nodes, parents, rewards and terminal codes in the same order, and the
    same counters. ``batch`` only sets how many samples a round settles together: the round
    guesses every outcome against the tree as the round found it, with one ``domain.extend``
    call, and settles again (again in batches) the samples whose nearest node turns out to
    be one of the round's own new nodes (see ``_Growth.round``; ``RRSTStats.redone_extensions``
    counts the extensions simulated twice). ``batch="auto"`` (the default) grows the round
    with the tree, ``len(tree) // 16`` (1 while the tree has under 32 nodes, at most 512),
    where the re-simulated extensions stay around ten per cent (more in a young tree fed far
    samples, as a uniform g; fewer as it fills the space). The i-th sample of g, and any
    transition noise of its extension (a domain's ``noise_dim`` standard normals, drawn per
    sample from a stream seeded once from ``rng``), do not depend on the rounds. A domain
    whose ``extend`` draws randomness must therefore say how much (``noise_dim``) and take it
    as ``extend(..., noise=...)``, as ``Robot`` does; one that draws from ``rng`` itself gets
    trees that depend on ``batch``.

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
        batch: samples per round, >= 1, or "auto" (see above): speed only, never the tree.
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
    with _threadpools().limit(limits=1, user_api="openmp"):
        return _grow(domain, sampler, samples, rng, options, progress)


@functools.cache
def _threadpools() -> ThreadpoolController:
    """The process's thread pools, found once: threadpool_limits scans every loaded library
    on each call, 1 to 60 ms (measured), more than growing a small tree."""
    return ThreadpoolController()


class _Options(NamedTuple):
    terminal_nearest: str
    batch: int | str
    max_draws: int
    rewire: bool
    rewire_factor: float
    connect_tolerance: float


#: A distance within this relative margin of the threshold it is compared with (min_move, or
#: a sample's distance to its nearest node) is settled through the index, exactly as the
#: one-sample-at-a-time loop settles it, instead of by the round's own distance arithmetic.
_MARGIN = 1e-9


def _grow(
    domain: Domain,
    sampler: Sampler,
    samples: int,
    rng: np.random.Generator,
    options: _Options,
    progress: Progress | None,
) -> tuple[Tree, RRSTStats]:
    """The loop of construct_rrst, on validated arguments."""
    started = time.perf_counter()
    growth = _Growth(domain, samples, rng, options, progress)
    space, n_total, max_draws = domain.space, samples + 1, options.max_draws
    noise_dim = growth.noise_dim
    pending = np.empty((0, space.dim))
    pending_noise = np.empty((0, noise_dim))
    while growth.n < n_total:
        if growth.drawn >= max_draws:
            skip, skipped, reached = growth.skip, growth.skipped, growth.reached
            advice = (
                "use terminal_nearest='live'"
                if skip and skipped >= reached
                else "g's particles are used up where it puts its mass: use more particles"
            )
            raise RRSTStalledError(
                f"ConstructRRST drew {growth.drawn} samples but added only {growth.n - 1} of {samples} nodes "
                f"({skipped} skipped because their nearest node was terminal, {reached} already "
                f"reached by a node): g puts nearly all its mass where the tree cannot grow; {advice}"
            )
        want = min(round_size(options.batch, growth.n), n_total - growth.n, max_draws - growth.drawn)
        # Samples (and their noise) come in blocks of a fixed size, so that the i-th sample
        # is the same whatever the rounds.
        while len(pending) < want:
            pending = np.concatenate([pending, np.asarray(sampler(_SAMPLE_BLOCK, rng), dtype=float)])
            if growth.noise_rng is not None:
                block = growth.noise_rng.standard_normal((_SAMPLE_BLOCK, noise_dim))
                pending_noise = np.concatenate([pending_noise, block])
        targets, pending = pending[:want], pending[want:]
        noise = None
        if growth.noise_rng is not None:
            noise, pending_noise = pending_noise[:want], pending_noise[want:]
        growth.drawn += want
        growth.round(targets, noise)
    growth.flush()
    if progress is not None:
        progress(samples, samples)
    states, parents, rewards, terminal = growth.states, growth.parents, growth.rewards, growth.terminal
    rewirer = growth.rewirer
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
        growth.drawn,
        growth.skipped,
        growth.reached,
        growth.failed,
        time.perf_counter() - started,
        None if rewirer is None else rewirer.stats(),
        growth.diverged,
        growth.simulated - (growth.drawn - growth.reached - growth.skipped),
    )
    return tree, stats


class _Growth:
    """A tree under construction, grown in exact speculative rounds (see ``round``)."""

    def __init__(
        self, domain: Domain, samples: int, rng: np.random.Generator, options: _Options, progress: Progress | None
    ) -> None:
        space = domain.space
        self.domain, self.space, self.rng = domain, space, rng
        self.min_move = float(domain.min_move)
        self.skip = options.terminal_nearest == "skip"
        n_total = samples + 1
        self.states = np.empty((n_total, space.dim))
        self.parents = np.full(n_total, -1, dtype=np.int64)
        self.rewards = np.zeros(n_total)
        self.terminal = np.zeros(n_total, dtype=np.int8)
        self.states[0] = domain.start
        # Every node is indexed (index id == node id), so a sample a terminal node already sits
        # on counts as reached. With "live", a second index holds the live nodes only.
        self.index = GrowingKDTree(space.dim, period=space.period)
        self.index.add(self.states[:1])
        self.live_index = None if self.skip else GrowingKDTree(space.dim, period=space.period)
        self.live_node = np.zeros(0 if self.skip else n_total, dtype=np.int64)  # live index id -> node id
        if self.live_index is not None:
            self.live_index.add(self.states[:1])
        self.n = 1  # nodes in the arrays
        self.indexed = 1  # of those, the ones in the indexes (and rewired); the rest wait for flush()
        # Noise is drawn per sample, from a stream of its own, so that no extension's noise
        # depends on which others share its batch; RRST*'s connections draw from another.
        self.noise_dim = int(domain.noise_dim)
        self.noise_rng: np.random.Generator | None = None
        self.connect_rng = rng
        if self.noise_dim > 0:
            seeds = np.random.SeedSequence(int(rng.integers(2**63))).spawn(2)
            self.noise_rng, self.connect_rng = (np.random.default_rng(s) for s in seeds)
        self.rewirer = (
            Rewirer(
                domain,
                self.states,
                self.parents,
                self.rewards,
                self.terminal,
                self.index,
                factor=options.rewire_factor,
                tolerance=options.connect_tolerance,
            )
            if options.rewire
            else None
        )
        self.drawn = self.skipped = self.reached = self.failed = self.diverged = self.simulated = 0
        self.samples = samples
        self.progress = progress
        self.report_every = max(1, samples // 100)
        self.next_report = self.report_every

    # -- the tree's arrays and indexes ----------------------------------------------------------

    def _append(self, states: np.ndarray, parents: np.ndarray, rewards: np.ndarray, codes: np.ndarray) -> None:
        k = len(states)
        if k == 0:
            return
        new = slice(self.n, self.n + k)
        self.states[new], self.parents[new], self.rewards[new], self.terminal[new] = states, parents, rewards, codes
        self.n += k
        if self.progress is not None:
            while self.n - 1 >= self.next_report:  # the one-at-a-time loop's reports, in order
                self.progress(self.next_report, self.samples)
                self.next_report += self.report_every

    def flush(self) -> None:
        """Index the nodes appended since the last flush (and make RRST*'s connections, in order)."""
        lo, hi = self.indexed, self.n
        if lo == hi:
            return
        self.index.add(self.states[lo:hi])
        if self.live_index is not None:
            alive = lo + np.flatnonzero(self.terminal[lo:hi] == Terminal.NONE)
            self.live_node[len(self.live_index) : len(self.live_index) + len(alive)] = alive
            self.live_index.add(self.states[alive])
        self.indexed = hi
        if self.rewirer is not None:
            # A connection changes parents, rewards and arrivals, never a node's state or
            # terminal code, so the growth does not depend on when they are made.
            for node in range(lo, hi):
                self.rewirer.add(node, node + 1, self.connect_rng)

    def _extend(self, sources: np.ndarray, targets: np.ndarray, noise: np.ndarray | None) -> Transition:
        """``domain.extend`` from (B, d) source states, each sample with its own noise."""
        self.simulated += len(sources)
        if noise is None:
            return self.domain.extend(sources, targets, self.rng)
        return self.domain.extend(sources, targets, self.rng, noise=noise)  # type: ignore[call-arg]

    # -- one round ------------------------------------------------------------------------------

    def round(self, targets: np.ndarray, noise: np.ndarray | None) -> None:
        """Settle (R, d) samples, in order, exactly as the one-at-a-time loop settles them.

        The loop meets sample j with the tree T0 that the round started from plus the nodes
        of the round's samples before j. A round guesses every sample's outcome, first
        against T0 alone, all in one batch; then settles every sample again against T0 plus
        the nodes its predecessors' guesses add, simulating again (in one batch) the
        extensions whose node to extend changed, until no guess changes. The first sample is
        right from the first pass, and a pass in which a guess changes leaves the first
        changed one right, so the guesses end as the loop's outcomes. Distances to T0 come
        from the indexes, those to the round's nodes by brute force; where the two could
        disagree in the last bits (a distance within a relative 1e-9 of another it is
        compared with, or of min_move), that sample is settled through the index with its
        predecessors' nodes in it, as the loop settles it, and the rest of the round starts
        again from there.
        """
        while len(targets):
            if len(targets) == 1:  # nothing to guess
                self._settle(None, 0, targets[0], None if noise is None else noise[0])
                return
            rest = self._round(targets, noise)
            targets = targets[rest:]
            noise = None if noise is None else noise[rest:]

    def _round(self, targets: np.ndarray, noise: np.ndarray | None) -> int:
        """One pass of ``round``; the number of samples it settled (all of them, unless unsure)."""
        self.flush()
        r, mm, space = len(targets), self.min_move, self.space
        d0, near0 = self.index.query(targets)
        code0 = self.terminal[near0]
        # T0's nearest live node, asked of the live index only where the nearest node is terminal.
        l_dist0 = np.full(r, np.nan)
        l_node0 = np.zeros(r, dtype=np.int64)
        g = _Guess(r, space.dim)
        first = 0  # the guesses before this sample are right
        while first < r:
            rows = np.arange(first, r)
            m = len(rows)
            tq = targets[first:]
            old_ends, old_codes, old_accepted = g.ends.copy(), g.codes.copy(), g.accepted.copy()
            old_status = g.status[first:].copy()
            prior = np.flatnonzero(old_accepted)
            # The nearest node: T0's, or an accepted guess before the sample. Only samples with
            # some other accepted guess about as near as T0's node are compared one by one.
            dist, code = d0[first:].copy(), code0[first:].copy()
            which = np.full(m, -1)
            unsure = np.zeros(m, dtype=bool)
            others = np.full(m, np.inf)  # to the nearest accepted guess other than the sample's own
            if len(prior):
                d2, i2 = nearest(old_ends[prior], tq, space.period, k=2)
                own = prior[np.maximum(i2[:, 0], 0)] == rows
                others = np.where(own, d2[:, 1], d2[:, 0])
                sus = np.flatnonzero(others <= dist * (1 + 4 * _MARGIN))
                if len(sus):
                    d_round, k = self._nearest_guess(tq[sus], rows[sus], old_ends, prior)
                    unsure[sus] |= np.abs(d_round - dist[sus]) <= _MARGIN * dist[sus]
                    closer = d_round < dist[sus]
                    which[sus] = np.where(closer, prior[k], -1)
                    code[sus] = np.where(closer, old_codes[prior[k]], code[sus])
                    dist[sus] = np.where(closer, d_round, dist[sus])
            reached = dist < mm
            unsure |= np.abs(dist - mm) <= _MARGIN * mm
            dead = ~reached & (code != Terminal.NONE)
            src_row = which
            src_node = np.where(which < 0, near0[first:], 0)
            if self.skip:
                status = np.where(reached, _REACHED, np.where(dead, _SKIPPED, _EXTENDED))
            else:
                status = np.where(reached, _REACHED, _EXTENDED)
                dd = np.flatnonzero(dead)
                if len(dd):  # the nearest live node instead: T0's, or a live accepted guess
                    assert self.live_index is not None
                    need = first + dd[np.isnan(l_dist0[first + dd])]
                    if len(need):
                        l_dist0[need], hits = self.live_index.query(targets[need])
                        l_node0[need] = self.live_node[hits]
                    l_dist, l_row = l_dist0[first + dd], np.full(len(dd), -1)
                    live_prior = prior[old_codes[prior] == Terminal.NONE]
                    if len(live_prior):
                        dr, kk = self._nearest_guess(tq[dd], rows[dd], old_ends, live_prior)
                        unsure[dd] |= np.abs(dr - l_dist) <= _MARGIN * l_dist
                        l_row = np.where(dr < l_dist, live_prior[kk], -1)
                    src_row[dd] = l_row
                    src_node[dd] = np.where(l_row < 0, l_node0[first + dd], 0)
            extended = status == _EXTENDED
            src_state = np.where((src_row >= 0)[:, None], old_ends[np.maximum(src_row, 0)], self.states[src_node])
            src_state[~extended] = np.nan
            redo = extended & ((old_status != _EXTENDED) | np.any(src_state != g.src_state[first:], axis=1))
            if redo.any():
                g.simulate(self, first + np.flatnonzero(redo), src_state[redo], targets, noise, d0)
            # An extension that ends on a node (T0's, or an earlier accepted guess) adds nothing.
            ok = extended & g.valid[first:]
            accepted = ok & (g.end_dist[first:] >= mm)
            unsure |= ok & (np.abs(g.end_dist[first:] - mm) <= _MARGIN * mm)
            cand = np.flatnonzero(accepted)
            if len(prior) and len(cand):
                # A guess within min_move of the end lies within |end - target| + min_move of the target.
                reach = space.distance(g.ends[first + cand], tq[cand]) + mm * (1 + 4 * _MARGIN)
                cand = cand[others[cand] <= reach]
                if len(cand):
                    closest = self._nearest_guess(g.ends[first + cand], rows[cand], old_ends, prior)[0]
                    accepted[cand] = closest >= mm
                    unsure[cand] |= np.abs(closest - mm) <= _MARGIN * mm
            g.status[first:], g.src_row[first:], g.src_node[first:] = status, src_row, src_node
            g.src_state[first:], g.accepted[first:], g.unsure[first:] = src_state, accepted, unsure
            changed = (status != old_status) | (accepted != old_accepted[first:]) | redo
            if not changed.any():
                break
            first += int(np.argmax(changed)) + 1
        g.unsure[0] = False  # the first sample meets the tree exactly as the index holds it
        if not g.unsure.any():
            self._commit(g, r)
            return r
        u = int(np.argmax(g.unsure))
        self._commit(g, u)
        self._settle(g, u, targets[u], None if noise is None else noise[u])
        return u + 1

    def _nearest_guess(
        self, points: np.ndarray, rows: np.ndarray, ends: np.ndarray, guesses: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """From each point of round sample ``rows[a]``, the nearest end of an accepted guess
        that comes before the sample: (len(points),) distances (inf: none) and positions in
        ``guesses``. By brute force, in chunks of at most about a million pairs."""
        dist = np.full(len(points), np.inf)
        which = np.zeros(len(points), dtype=np.int64)
        at = ends[guesses][None, :, :]
        step = max(1, 2**20 // max(len(guesses), 1))
        for lo in range(0, len(points), step):
            part = slice(lo, lo + step)
            to = self.space.distance(points[part][:, None, :], at)
            to = np.where(guesses[None, :] < rows[part][:, None], to, np.inf)
            k = to.argmin(axis=1)
            dist[part], which[part] = to[np.arange(len(k)), k], k
        return dist, which

    def _commit(self, g: _Guess, hi: int) -> None:
        """The guesses of the round's first ``hi`` samples, which are right, into the tree."""
        status, accepted = g.status[:hi], g.accepted[:hi]
        self.reached += int(np.count_nonzero(status == _REACHED))
        self.skipped += int(np.count_nonzero(status == _SKIPPED))
        extended = status == _EXTENDED
        self.diverged += int(np.count_nonzero(g.diverged[:hi] & extended))
        self.failed += int(np.count_nonzero(extended & ~accepted))
        rows = np.flatnonzero(accepted)
        ids = np.full(hi, -1, dtype=np.int64)
        ids[rows] = self.n + np.arange(len(rows))
        src_row = g.src_row[rows]
        parents = np.where(src_row >= 0, ids[np.maximum(src_row, 0)], g.src_node[rows])
        self._append(g.ends[rows], parents, g.rewards[rows], g.codes[rows])

    def _settle(self, g: _Guess | None, j: int, target: np.ndarray, noise: np.ndarray | None) -> None:
        """Sample j of the round through the index, with every earlier node in it: the
        one-at-a-time loop's step (the guess's extension is used if it extended the same state)."""
        self.flush()
        mm = self.min_move
        dist, near = self.index.query(target[None])
        if dist[0] < mm:
            self.reached += 1
            return
        source = int(near[0])
        if self.terminal[source] != Terminal.NONE:
            if self.skip:
                self.skipped += 1
                return
            assert self.live_index is not None
            source = int(self.live_node[self.live_index.query(target[None])[1][0]])
        if g is not None and g.status[j] == _EXTENDED and np.array_equal(self.states[source], g.src_state[j]):
            end, valid, reward, code, diverged = g.ends[j], g.valid[j], g.rewards[j], g.codes[j], g.diverged[j]
        else:
            out = self._extend(self.states[source : source + 1], target[None], None if noise is None else noise[None])
            end = self.space.normalize(out.next_states)[0]
            valid, reward, code = bool(out.valid[0]), float(out.rewards[0]), int(out.terminal[0])
            diverged = out.diverged is not None and bool(out.diverged[0])
        self.diverged += int(diverged)
        if not valid or self.index.query(end[None])[0][0] < mm:
            self.failed += 1
            return
        self._append(end[None], np.array([source]), np.array([reward]), np.array([code], dtype=np.int8))


_REACHED, _SKIPPED, _EXTENDED = 0, 1, 2


class _Guess:
    """The guessed outcome of each sample of a round (see ``_Growth.round``); (R,) arrays."""

    def __init__(self, r: int, dim: int) -> None:
        self.status = np.full(r, -1, dtype=np.int8)  # _REACHED, _SKIPPED or _EXTENDED
        self.src_row = np.full(r, -1, dtype=np.int64)  # the round sample whose node it extends, or -1
        self.src_node = np.zeros(r, dtype=np.int64)  # else the tree node it extends
        self.src_state = np.full((r, dim), np.nan)  # the state extended (NaN: none)
        self.ends = np.zeros((r, dim))
        self.valid = np.zeros(r, dtype=bool)
        self.rewards = np.zeros(r)
        self.codes = np.zeros(r, dtype=np.int8)
        self.diverged = np.zeros(r, dtype=bool)
        self.end_dist = np.full(r, np.inf)  # from the end to the nearest node of T0
        self.accepted = np.zeros(r, dtype=bool)
        self.unsure = np.zeros(r, dtype=bool)  # needs the index (see round)

    def simulate(
        self,
        growth: _Growth,
        rows: np.ndarray,
        sources: np.ndarray,
        targets: np.ndarray,
        noise: np.ndarray | None,
        t0_dist: np.ndarray,
    ) -> None:
        """Extend ``sources`` (len(rows), d) toward the targets of ``rows``, in one batch.

        ``t0_dist`` (R,): each target's distance to the nearest node of T0. An end closer to
        its target than that by more than min_move has no node of T0 within min_move.
        """
        out = growth._extend(sources, targets[rows], None if noise is None else noise[rows])
        self.ends[rows] = growth.space.normalize(out.next_states)
        self.valid[rows] = np.asarray(out.valid, dtype=bool)
        self.rewards[rows] = out.rewards
        self.codes[rows] = out.terminal
        self.diverged[rows] = False if out.diverged is None else np.asarray(out.diverged, dtype=bool)
        self.end_dist[rows] = np.inf
        ok = rows[self.valid[rows]]
        if len(ok):
            mm = growth.min_move
            gap = growth.space.distance(self.ends[ok], targets[ok]) + mm * (1 + 4 * _MARGIN)
            ok = ok[gap >= t0_dist[ok] * (1 - 4 * _MARGIN)]
        if len(ok):
            self.end_dist[ok] = growth.index.query(self.ends[ok])[0]
