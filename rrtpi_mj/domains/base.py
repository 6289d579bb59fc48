"""The Domain protocol: a state space, a start state and a generative model ``extend``."""

from __future__ import annotations

import abc
import enum
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.mdp import MDP, PAPER
from rrtpi_mj.regions import Region

__all__ = [
    "Domain",
    "RegionEntry",
    "StateSpace",
    "Terminal",
    "Transition",
    "first_region_entry",
    "padded_bounds",
]


class Terminal(enum.IntEnum):
    """What kind of state an extension ended in. Any non-zero kind stops its branch."""

    NONE = 0
    GOAL = 1
    HAZARD = 2  # a puddle or an obstacle


@dataclass(frozen=True)
class StateSpace:
    """An axis-aligned box of planning states; coordinates with ``wrap`` are angles on a circle.

    Args:
        low: (d,) lower bounds.
        high: (d,) upper bounds. A wrapped coordinate has period ``high - low``.
        wrap: (d,) which coordinates wrap around; default none.
    """

    low: tuple[float, ...]
    high: tuple[float, ...]
    wrap: tuple[bool, ...] = ()

    def __post_init__(self) -> None:
        low = np.asarray(self.low, dtype=float).reshape(-1)
        high = np.asarray(self.high, dtype=float).reshape(-1)
        wrap = np.zeros(len(low), bool) if len(self.wrap) == 0 else np.asarray(self.wrap, bool)
        if low.shape != high.shape or wrap.shape != low.shape or len(low) == 0:
            raise ConfigurationError(
                f"StateSpace low, high and wrap need the same length >= 1, got {self.low}, {self.high}, {self.wrap}"
            )
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(low < high)):
            raise ConfigurationError(f"StateSpace bounds must be finite with low < high, got {self.low}, {self.high}")
        object.__setattr__(self, "low", tuple(low.tolist()))
        object.__setattr__(self, "high", tuple(high.tolist()))
        object.__setattr__(self, "wrap", tuple(bool(w) for w in wrap))

    @property
    def dim(self) -> int:
        return len(self.low)

    @property
    def period(self) -> np.ndarray:
        """(d,) the period of each wrapped coordinate, inf for the others."""
        span = np.asarray(self.high) - np.asarray(self.low)
        return np.where(self.wrap, span, np.inf)

    @property
    def volume(self) -> float:
        return float(np.prod(np.asarray(self.high) - np.asarray(self.low)))

    def sample_uniform(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, d) states drawn uniformly from the box."""
        return rng.uniform(self.low, self.high, size=(n, self.dim))

    def difference(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """b - a, with wrapped coordinates taken the short way round, in [-period/2, period/2)."""
        diff = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
        if any(self.wrap):
            period = np.where(self.wrap, self.period, 1.0)  # finite everywhere: no inf * 0
            wrapped = diff - period * np.floor(diff / period + 0.5)
            diff = np.where(self.wrap, wrapped, diff)
        return diff

    def distance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Euclidean distance with wrap-around, over the last axis."""
        return np.linalg.norm(self.difference(a, b), axis=-1)

    def normalize(self, states: np.ndarray) -> np.ndarray:
        """Wrapped coordinates mapped back into [low, high); the others are left as they are."""
        states = np.asarray(states, dtype=float)
        if not any(self.wrap):
            return states
        low, high = np.asarray(self.low), np.asarray(self.high)
        wrapped = low + np.mod(states - low, np.where(self.wrap, self.period, 1.0))
        # np.mod of a value just below 0 can round up to a whole period: that is low again.
        wrapped = np.where(wrapped >= high, low, wrapped)
        return np.where(self.wrap, wrapped, states)

    def contains(self, states: np.ndarray) -> np.ndarray:
        """(N,) whether each state lies in the closed box (wrapped coordinates always do)."""
        s = np.asarray(states, dtype=float).reshape(-1, self.dim)
        inside = (s >= np.asarray(self.low)) & (s <= np.asarray(self.high))
        return np.all(inside | np.asarray(self.wrap), axis=1)

    def path_length(self, path: np.ndarray) -> float:
        """Length of a polyline of states (K, d): the sum of its wrapped segment lengths."""
        path = np.asarray(path, dtype=float)
        if len(path) < 2:
            return 0.0
        return float(self.distance(path[:-1], path[1:]).sum())


class Transition(NamedTuple):
    """The outcome of a batch of extensions.

    Attributes:
        next_states: (B, d) the states reached (for a terminal one, where it entered).
        rewards: (B,) the reward of each transition.
        terminal: (B,) int8 Terminal codes.
        valid: (B,) False where the extension failed (did not move, or diverged); such
            rows must not enter the tree.
        diverged: (B,) True where the simulation diverged (a NaN or infinite state, or
            MuJoCo's reset after an instability warning); None where a domain cannot tell.
            Diverged rows are also invalid.
    """

    next_states: np.ndarray
    rewards: np.ndarray
    terminal: np.ndarray
    valid: np.ndarray
    diverged: np.ndarray | None = None


class Domain(abc.ABC):
    """A robot task: a state space, a start, a discount and a generative model.

    Subclasses set ``space``, ``start`` and ``gamma`` and implement ``extend`` (the local
    controller moving the robot from each state toward each target, with the rewards) and
    ``classify`` (the terminal kind of given states). Nothing in the algorithm modules knows
    more about a robot than this.

    ``min_move`` is the smallest move that counts as a successful extension: ``extend``
    marks shorter ones invalid, and ConstructRRST does not even try to extend a node that
    lies within ``min_move`` of its sample (the sample is already reached).
    """

    space: StateSpace
    start: np.ndarray
    gamma: float
    min_move: float = 0.0
    #: the reward of a transition that ends in no terminal state
    step_reward: float = -1.0
    #: the reward model and the RRTPI settings it recommends (rrtpi_mj.mdp)
    mdp: MDP = PAPER
    #: the unit of the planning states (and path lengths), for what a person reads
    state_unit: str = ""
    #: names of the planning coordinates, for files and plots
    state_names: tuple[str, ...] = ()
    #: the fraction of tree samples RRTPI draws from ``goal_states()`` by default (goal
    #: biasing; 0 = the paper's sampling from g alone)
    goal_bias: float = 0.0

    @property
    def policy_radius(self) -> float | None:
        """The length of one extension in state units: how far the closed-loop policy's candidate
        targets lie, the RRST* connection cap and the control MDP's step scale. None: the domain
        has none, and the policy and environments need an explicit radius and max_steps."""
        return None

    @property
    def noise_dim(self) -> int:
        """Standard normal numbers one extension draws (0 when the transitions are deterministic)."""
        return 0

    def goal_states(self) -> np.ndarray | None:
        """(G, d) states in the goal for goal-biased sampling, a fixed set (the same on every
        call, so that runs stay reproducible); None when the domain has none."""
        return None

    @abc.abstractmethod
    def extend(self, states: np.ndarray, targets: np.ndarray, rng: np.random.Generator) -> Transition:
        """ExtendTowards for a batch.

        Args:
            states: (B, d) non-terminal planning states to move from.
            targets: (B, d) the random samples to move toward.
            rng: the source of any transition noise.
        """

    @abc.abstractmethod
    def classify(self, states: np.ndarray) -> np.ndarray:
        """(N,) int8 Terminal codes of the given (N, d) states."""

    def motion(
        self, state: np.ndarray, target: np.ndarray, rng: np.random.Generator, noise: np.ndarray | None = None
    ) -> np.ndarray:
        """(K, d) the states one extension from ``state`` toward ``target`` passes through, ending
        where it stops (its first terminal state, or its end), for replaying and drawing it.

        The default is the extension's two ends; a simulated robot returns every physics substep.
        """
        state = np.asarray(state, dtype=float)
        extra = {} if noise is None else {"noise": np.asarray(noise, dtype=float).reshape(1, -1)}
        out = self.extend(state[None], np.asarray(target, dtype=float)[None], rng, **extra)
        return np.stack([state, out.next_states[0]])

    def config(self) -> dict[str, Any]:
        """A JSON-able description of the domain, for metrics files."""
        return {"type": type(self).__name__}


class RegionEntry(NamedTuple):
    """Where a batch of piecewise-linear motions first enters one of a set of regions.

    Attributes:
        segment: (B,) index j of the first segment path[j] -> path[j+1] that enters a
            region, or -1 where the motion enters none.
        t: (B,) the parameter on that segment of the state to stop at: 1 when the segment's
            end is inside the region, else the middle of the chord the segment cuts through
            it (inside, since the regions are convex). Undefined where segment is -1.
        code: (B,) the code of the region entered, 0 where none.
    """

    segment: np.ndarray
    t: np.ndarray
    code: np.ndarray


def padded_bounds(region: Region) -> tuple[np.ndarray, np.ndarray]:
    """The region's bounding box, widened by a few ulps: ``contains`` works in floating point
    and can accept a point that lies exactly on the computed box's edge."""
    lo, hi = (np.asarray(b, dtype=float) for b in region.bounds())
    pad = 1e-9 * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))
    return lo - pad, hi + pad


def first_region_entry(path: np.ndarray, regions: Sequence[Region], codes: Sequence[int]) -> RegionEntry:
    """The first entry of each motion into any of ``regions``, tested on every segment.

    Args:
        path: (B, K, 2) planar positions along each motion (K >= 2 samples).
        regions: the regions to test.
        codes: one non-zero int code per region.
    """
    path = np.asarray(path, dtype=float)
    n_batch, n_points = path.shape[:2]
    n_seg = n_points - 1
    p0_all = path[:, :-1].reshape(-1, 2)
    p1_all = path[:, 1:].reshape(-1, 2)
    best_t0 = np.full(len(p0_all), np.inf)
    best_t = np.zeros(len(p0_all))
    best_code = np.zeros(len(p0_all), dtype=np.int8)
    # Only motions whose bounding box meets a region's can enter it: the exact segment test
    # runs on those motions' segments alone (most motions are far from every region).
    # fmin/fmax ignore NaN, so the finite segments before a NaN are still tested.
    low, high = np.fmin.reduce(path, axis=1), np.fmax.reduce(path, axis=1)
    for region, code in zip(regions, codes, strict=True):
        r_lo, r_hi = padded_bounds(region)
        near = np.flatnonzero(np.all((high > r_lo) & (low < r_hi), axis=1))
        if not len(near):
            continue
        seg = (near[:, None] * n_seg + np.arange(n_seg)[None, :]).ravel()
        p0, p1 = p0_all[seg], p1_all[seg]
        t0, t1 = region.segment_interval(p0, p1)
        hit = (t0 < t1) & (t0 < best_t0[seg])
        if not hit.any():
            continue
        chord_mid = 0.5 * (np.where(hit, t0, 0.0) + np.where(hit, t1, 0.0))
        stop = np.where(region.contains(p1), 1.0, chord_mid)
        # The stop point must be strictly inside: a chord so short that its middle rounds
        # onto the boundary only grazes the region, and does not enter it.
        hit &= region.contains(p0 + stop[:, None] * (p1 - p0))
        idx = seg[hit]
        best_t0[idx] = t0[hit]
        best_t[idx] = stop[hit]
        best_code[idx] = np.int8(code)
    hit = (best_code != 0).reshape(n_batch, n_seg)
    any_hit = hit.any(axis=1)
    segment = np.where(any_hit, hit.argmax(axis=1), -1)
    flat = np.arange(n_batch) * n_seg + np.maximum(segment, 0)
    return RegionEntry(
        segment=segment,
        t=np.where(any_hit, best_t[flat], 1.0),
        code=np.where(any_hit, best_code[flat], 0).astype(np.int8),
    )
