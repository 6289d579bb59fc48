"""Plans: the best tree path shortened and smoothed by the robot's own local controller.

A tree path is a chain of single extensions toward random samples, so it zigzags (1.2 to 1.4
times the optimum on the puddle presets). ``plan_path`` shortens it in the style of OMPL's
PathSimplifier (shortcutPath and reduceVertices: connect two states of the path directly;
findBetterGoal: end the final approach at a nearer goal state) and mjpl's ``shortcut``
(random pairs of waypoints), with one difference that matters on a robot: no candidate is
accepted by interpolating states. Every accepted candidate is a real motion of the domain's
local controller, simulated with ``domain.extend_motions`` (``extend`` and its substeps).

A *leg* from a state toward an *aim* is repeated extensions toward the aim, each starting
where the last one ended, until the robot is within ``tolerance`` of the aim, enters a
terminal region (``extend`` checks every substep), stops moving (an invalid extension, or
``stall`` extensions without getting nearer), or has travelled more than the candidate could
save. A leg toward a goal state runs until it enters the goal. A plan is a chain of legs from
the start: its ``path`` is the start and every extension's end, each extension simulated from
the previous one's end, so the plan is exactly what the controller does.

The first plan executes the tree path (one leg toward each tree node; a leg that stops short
of its node hands over to the next). Then, round after round, candidates are drawn with the
plan's generator:

- shortcuts (shortcutPath): from one state of the plan to a later one, pairs drawn
  uniformly among the plan's states; the rest of the plan is executed again from where the
  shortcut arrived (a leg of the plan that stopped short of its aim may stop short again);
- goal moves (findBetterGoal; with ``goal_states``, e.g. the tree's goal nodes): from a
  state of the plan toward one of the goal states nearest it, ending the plan where it
  enters the goal.

A candidate steers through aims about one extension apart on the straight line (in the state
space) between its ends, so a controller that does not move straight in the state space (mink
steers the reacher's fingertip straight, which bends its joint-space path) still follows the
line closely; each aim is a leg of its own, and the candidate must arrive at each in turn (it
may end in the goal only while it steers toward an aim in the goal). A candidate that enters
a hazard, does not arrive, or does not lower the cost is rejected. The cost is the plan's
length in the state space (``space.path_length``), and a plan that reaches the goal always
beats one that does not. The best few candidates of a round (``EXECUTED``) are executed on to
the end of the plan, and the first whose execution is valid and cheaper is accepted.
Shortcut rounds come first, until ``patience`` rounds in a row accept nothing; then rounds
with goal moves too, until ``patience`` rounds accept nothing (so that a goal move cannot
replace a path that shortcuts would have tightened by a longer straight leg another way round).

What makes it fast, none of it changing what is accepted (only simulations whose outcome is
already certain are skipped; nothing is ever accepted unsimulated):

- candidates the domain can show to fail are rejected unsimulated: ``domain.blocked_legs``
  (e.g. a point mass that moves on the straight line through a puddle) and
  ``domain.inside_hazard`` (an aim every state within ``tolerance`` of which is a hazard: no
  leg can arrive there);
- a candidate stops as soon as it cannot be better within its budget (the distance to its end
  or ``domain.leg_bound``, e.g. ``goal_distance``, is a lower bound on the rest of its way),
  and one that cannot even start so is not simulated;
- best first: a round simulates first the candidates with the lowest lower bounds on their
  estimated cost (``FIRST_WAVE`` of them), then only those of the others that could still be
  among the best ``EXECUTED``;
- a candidate's own simulation is kept: executing it again means simulating only the rest of
  the plan from where it arrived (nothing at all when it arrived exactly at the plan's state,
  with deterministic transitions, or ended in the goal);
- each extension's substeps come back from the same ``extend_motions`` call (``Plan.motions``
  is recorded while planning, not simulated again), and its noise is drawn per extension
  (``noise=``, as ConstructRRST does), from the plan's own generator;
- ``plan_tree``'s starts are planned together: each plan is a generator of simulation jobs,
  all jobs in flight share one batched ``extend`` per extension (``_Simulator``'s pool), a
  plan whose job ends goes on at once, and each keeps its own generators, so its plan does not
  depend on the others (``plan_tree`` returns what ``plan_path`` makes from the best start).

Shortcuts keep a path's way around the hazards, so ``plan_tree`` (what ``Result.plan`` calls)
plans from several tree paths, to the best node and to goal nodes spread over the goal, and
keeps the best plan.

This module uses only the Domain protocol (``extend_motions``, ``blocked_legs``,
``inside_hazard``, ``leg_bound``, ``classify``, ``space``, ``min_move``, ``noise_dim``,
``policy_radius``).
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from rrtpi_mj.domains.base import Domain, Terminal
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.rrst import Tree
from rrtpi_mj.validation import finite_float, generator, positive_int

__all__ = ["Plan", "PlanProgress", "plan_path", "plan_tree"]

_GOAL, _HAZARD = int(Terminal.GOAL), int(Terminal.HAZARD)
#: the default least gain of a candidate, as a fraction of the tree path's length
GAIN_FRACTION = 1e-3
#: the best candidates of a round executed on to the end of the plan, in order, until one is accepted
EXECUTED = 3
#: candidates of a round simulated first (the best by their lower bounds); the others only if
#: they could still be among the best EXECUTED
FIRST_WAVE = 4
#: ``_Simulator.job`` bounds: a row may succeed by arriving at its last aim, or by entering the goal
_ARRIVE, _GOAL_BOUND = 1, 2


@dataclass(frozen=True)
class Plan:
    """A path executed by the domain's local controller, from the start.

    Attributes:
        path: (K, d) the start, then the end of every extension (wrapped coordinates
            normalised), each extension simulated from the previous one's end.
        length: the path's length, ``space.path_length(path)`` (wrapped coordinates the
            short way round).
        terminal: the Terminal code of the last state (0: it ends in no region).
        waypoints: (L + 1, d) the start and where each leg ended (the plan's corners).
        aims: (L, d) the state each leg steered toward.
        leg_ends: (L,) index into ``path`` of each leg's last state.
        motions: one (M_i, d) array per leg: every simulated substep of the leg, first its
            start, wrapped coordinates continuous within the leg (for a domain without
            substeps, the ends of its extensions).
        substep_seconds: simulated seconds between two substeps of a motion (None: a
            physics-free controller).
        tree_path: (N, d) the path the plan started from: a tree path, or (``source``
            "policy") the greedy policy's rollout.
        tree_length: its length.
        tree_terminal: the Terminal code of its last state.
        shortcuts_tried, shortcuts_accepted: shortcut candidates simulated and accepted.
        goal_moves_tried, goal_moves_accepted: goal-move candidates simulated and accepted.
        rounds: candidate rounds run.
        extensions: extensions simulated while planning, every candidate included (and, from
            ``plan_tree``, every start's: the cost of the plan, not of the start it kept).
        seconds: wall time of planning.
        tree_node: the tree node whose tree path it started from (-1: another path).
        starts: the paths ``plan_tree`` planned from (this one kept).
    """

    path: np.ndarray
    length: float
    terminal: int
    waypoints: np.ndarray
    aims: np.ndarray
    leg_ends: np.ndarray
    motions: tuple[np.ndarray, ...]
    substep_seconds: float | None
    tree_path: np.ndarray
    tree_length: float
    tree_terminal: int
    shortcuts_tried: int = 0
    shortcuts_accepted: int = 0
    goal_moves_tried: int = 0
    goal_moves_accepted: int = 0
    rounds: int = 0
    extensions: int = 0
    seconds: float = 0.0
    tree_node: int = -1
    starts: int = 1
    #: what the plan was made from: "tree" (the tree path to ``tree_node``), "policy" (the greedy
    #: policy's rollout, from ``Result.plan``) or "path i" (``plan_tree``'s ``paths[i]``)
    source: str = "tree"
    #: the RRTPI iteration whose tree the plan came from (``Result.plan`` sets it; -1: not known)
    tree_iteration: int = -1
    #: the domain the plan was made in (``plan_path`` sets it): ``trajectory`` checks its samples with it
    domain: Domain | None = field(default=None, repr=False, compare=False)

    def trajectory(
        self,
        *,
        max_velocity: Any = None,
        max_acceleration: Any = None,
        dt: float | None = None,
        **options: Any,
    ) -> Any:
        """The time-optimal trajectory along the plan's motions that the domain's terminal detector
        accepts (``rrtpi_mj.trajectory.time_parameterize``; limits default to the domain's).

        Returns:
            A ``rrtpi_mj.trajectory.Trajectory``.

        Raises:
            ConfigurationError: the plan has no domain (built by hand), or a bad option.
            TrajectoryError: no timed path passed the check.
        """
        from rrtpi_mj.trajectory import time_parameterize  # imports toppra only when asked

        if self.domain is None:
            raise ConfigurationError("this Plan has no domain (plan_path sets it); use rrtpi_mj.trajectory directly")
        return time_parameterize(
            self.domain,
            self.motions or (self.path[:1],),  # a plan of the start alone: one sample at rest
            max_velocity=max_velocity,
            max_acceleration=max_acceleration,
            dt=dt,
            **options,
        )

    @property
    def reached_goal(self) -> bool:
        """Whether the plan ends in the goal."""
        return self.terminal == _GOAL

    @property
    def tree_reached_goal(self) -> bool:
        """Whether the tree path it came from ends in the goal."""
        return self.tree_terminal == _GOAL

    def summary(self) -> dict[str, Any]:
        """The plan's numbers, JSON-able (for metrics files)."""
        return {
            "length": self.length,
            "reached_goal": self.reached_goal,
            "terminal": self.terminal,
            "states": len(self.path),
            "legs": len(self.aims),
            "tree_length": self.tree_length,
            "tree_reached_goal": self.tree_reached_goal,
            "shortcuts_tried": self.shortcuts_tried,
            "shortcuts_accepted": self.shortcuts_accepted,
            "goal_moves_tried": self.goal_moves_tried,
            "goal_moves_accepted": self.goal_moves_accepted,
            "rounds": self.rounds,
            "extensions": self.extensions,
            "seconds": self.seconds,
            "tree_node": self.tree_node,
            "tree_iteration": self.tree_iteration,
            "starts": self.starts,
            "source": self.source,
        }


@dataclass
class _Leg:
    """One executed leg: its aim, the states it visited and each extension's motion."""

    aim: np.ndarray
    states: np.ndarray  # (n + 1, d): its start, then every extension's end
    motions: list[np.ndarray]  # n arrays (K_j, d): extension j's substeps, first its start
    code: int  # Terminal code of its last state
    arrived: bool = True  # False: it stopped short of its aim (a first execution lets it go on)


@dataclass
class _Runs:
    """What ``_Simulator.run`` did to each of its rows.

    Attributes:
        states: per row, (n + 1, d): its start, then every extension's end.
        motions: per row, n arrays: each extension's substeps (``extend_motions``).
        spans: per row, one (aim index, first, last, arrived) per leg it ran, indices into its
            states.
        lengths: (B,) the length each row travelled.
        codes: (B,) the Terminal code of each row's last state.
        arrived: (B,) whether each row's last leg arrived at its aim.
        goal_aim: (B,) whether each row's last aim lies in the goal.
    """

    states: list[np.ndarray]
    motions: list[list[np.ndarray]]
    spans: list[list[tuple[int, int, int, bool]]]
    lengths: np.ndarray
    codes: np.ndarray
    arrived: np.ndarray
    goal_aim: np.ndarray

    def legs(self, row: int, route: np.ndarray) -> list[_Leg]:
        """The row's legs that made at least one extension (the last one carries the row's code)."""
        out = []
        spans = self.spans[row]
        states, motions = self.states[row], self.motions[row]
        for n, (k, first, last, arrived) in enumerate(spans):
            if last > first:
                code = int(self.codes[row]) if n == len(spans) - 1 else 0
                aim = np.asarray(route[k], dtype=float)
                out.append(_Leg(aim, states[first : last + 1], motions[first:last], code, arrived or code != 0))
        return out


class _Simulator:
    """Simulates jobs (rows of legs) through ``domain.extend_motions``: the active rows of every
    job in flight are extended together, one batched call per extension.

    The rows of all jobs live in one pool of arrays (a job holds the indices of its rows), so
    one step costs the same few array operations however many jobs are in flight.
    """

    def __init__(
        self, domain: Domain, tolerance: float, stall: int, rngs: list[np.random.Generator], approach: float = 0.0
    ) -> None:
        self.domain = domain
        self.space = domain.space
        self.tolerance = tolerance
        self.stall = stall
        #: each problem's motion generator: the noise of its extensions
        self.rngs = rngs
        self.noise_dim = int(domain.noise_dim)
        #: extensions simulated for each problem
        self.extensions = np.zeros(len(rngs), dtype=np.int64)
        #: an approach counts as new only when it is nearer by at least this (the domain's
        #: min_move): a controller whose extensions creep toward an aim by ever smaller moves
        #: (mink near an arm's singular, stretched pose) would otherwise never stall
        self.approach = approach
        dim = self.space.dim
        self._rows = 0  # rows in use (the live jobs' rows, and finished rows not yet dropped)
        self._aims = 0  # route aims in use
        self._jobs: list[_Job] = []
        self.flat = np.zeros((0, dim))  # every live row's route, laid end to end
        self.flat_goal = np.zeros(0, dtype=bool)  # whether each route aim lies in the goal
        self.flat_lenient = np.zeros(0, dtype=bool)  # whether a leg toward it may stop short
        self._grow(64, 1024)

    # -- the pool ----------------------------------------------------------------------------

    #: per row: (R, d) state, current aim and last aim; (R,) the rest (see ``job``)
    state: np.ndarray
    aim: np.ndarray
    end: np.ndarray
    owner: np.ndarray
    budget: np.ndarray
    bound: np.ndarray
    base: np.ndarray
    count: np.ndarray
    k: np.ndarray
    aim_goal: np.ndarray
    length: np.ndarray
    leg_length: np.ndarray
    leg_cap: np.ndarray
    code: np.ndarray
    arrived: np.ndarray
    active: np.ndarray
    best: np.ndarray
    since: np.ndarray
    steps: np.ndarray
    first: np.ndarray
    local: np.ndarray

    _FIELDS = (
        ("state", float, True),
        ("aim", float, True),
        ("end", float, True),
        ("owner", np.int64, False),
        ("budget", float, False),
        ("bound", np.int64, False),
        ("base", np.int64, False),
        ("count", np.int64, False),
        ("k", np.int64, False),
        ("aim_goal", bool, False),
        ("length", float, False),
        ("leg_length", float, False),
        ("leg_cap", float, False),
        ("code", np.int64, False),
        ("arrived", bool, False),
        ("active", bool, False),
        ("best", float, False),
        ("since", np.int64, False),
        ("steps", np.int64, False),
        ("first", np.int64, False),
        ("local", np.int64, False),
    )

    def _grow(self, rows: int, aims: int) -> None:
        """Room for ``rows`` more rows and ``aims`` more route aims (live rows kept, finished
        jobs' rows dropped)."""
        dim = self.space.dim
        live = [job for job in self._jobs if not job.released]
        keep = np.concatenate([job.rows for job in live]) if live else np.zeros(0, dtype=np.int64)
        spans = [(job.flat_at, job.flat_n) for job in live]
        size = max(2 * (len(keep) + rows), 64)
        for name, kind, wide in self._FIELDS:
            fresh = np.zeros((size, dim) if wide else size, dtype=kind)
            old = getattr(self, name, None)
            if old is not None and len(keep):
                fresh[: len(keep)] = old[keep]
            setattr(self, name, fresh)
        flat_keep = np.concatenate([np.arange(at, at + n) for at, n in spans]) if spans else np.zeros(0, dtype=np.int64)
        flat_size = max(2 * (len(flat_keep) + aims), 1024)
        flat, flat_goal = np.zeros((flat_size, dim)), np.zeros(flat_size, dtype=bool)
        lenient = np.zeros(flat_size, dtype=bool)
        flat[: len(flat_keep)], flat_goal[: len(flat_keep)] = self.flat[flat_keep], self.flat_goal[flat_keep]
        lenient[: len(flat_keep)] = self.flat_lenient[flat_keep]
        self.flat, self.flat_goal, self.flat_lenient = flat, flat_goal, lenient
        at = row_at = 0
        for job in live:  # renumber the live jobs' rows and aims
            shift = at - job.flat_at
            job.rows = np.arange(row_at, row_at + len(job.rows))
            self.base[job.rows] += shift
            job.flat_at = at
            at += job.flat_n
            row_at += len(job.rows)
        self._jobs = live
        self._rows, self._aims = len(keep), len(flat_keep)

    def job(
        self,
        starts: np.ndarray,
        routes: list[np.ndarray],
        budgets: np.ndarray,
        owners: np.ndarray,
        *,
        lenient: bool | np.ndarray = False,
        aim_codes: np.ndarray | None = None,
        bounds: np.ndarray | None = None,
    ) -> _Job:
        """Rows of legs from each start through its route of aims, simulated together.

        A row steers toward the first aim of its route; on arriving (within ``tolerance``;
        never for an aim in the goal, which it must enter) it steers toward the next. It stops
        when it has arrived at its last aim or enters a terminal region; a leg fails when it
        makes an invalid extension, goes ``stall`` extensions without a new nearest approach to
        its aim, or the row travels more than its budget, and the row stops there.

        Args:
            starts: (B, d) non-terminal states.
            routes: B arrays (m_i >= 1, d): the states to steer toward, in order.
            budgets: (B,) the longest each row may travel.
            owners: (B,) the problem of each row (whose generator draws its noise).
            lenient: for every aim (True: all of them, the first execution of a tree path),
                laid end to end: whether a leg toward it may stop short. Such a leg may
                travel at most twice the distance from where it starts to its aim (plus 10
                tolerances); if it fails it hands over to the next aim instead of stopping the
                row (the first plan keeps a tree path's legs that do not arrive, and executing
                the plan again lets them stop short again).
            aim_codes: the Terminal codes of the routes' aims, laid end to end, if known.
            bounds: (B,) how a row may still succeed, for stopping it as soon as it cannot
                within its budget: _ARRIVE (only by arriving at its last aim: the rest of its
                way is at least the distance to it, less the tolerance), _GOAL_BOUND (only by
                entering the goal: at least ``domain.leg_bound(..., goal_only=True)`` toward
                its last aim), both (either), 0 (none).
        """
        dim = self.space.dim
        n = len(routes)
        pieces = [np.asarray(r, dtype=float).reshape(-1, dim) for r in routes]
        count = np.array([len(r) for r in pieces], dtype=np.int64)
        flat = np.concatenate(pieces) if n else np.zeros((0, dim))
        if aim_codes is None:
            aim_codes = np.asarray(self.domain.classify(flat)) if len(flat) else np.zeros(0, dtype=np.int64)
        if self._rows + n > len(self.state) or self._aims + len(flat) > len(self.flat):
            self._grow(n, len(flat))
        rows = np.arange(self._rows, self._rows + n)
        at = self._aims
        self._rows += n
        self._aims += len(flat)
        self.flat[at : at + len(flat)] = flat
        self.flat_goal[at : at + len(flat)] = np.asarray(aim_codes) == _GOAL
        self.flat_lenient[at : at + len(flat)] = lenient
        base = at + np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
        for name, value in (
            ("state", np.asarray(starts, dtype=float).reshape(n, dim)),
            ("owner", np.asarray(owners, dtype=np.int64).reshape(n)),
            ("budget", np.asarray(budgets, dtype=float).reshape(n)),
            ("bound", 0 if bounds is None else np.asarray(bounds, dtype=np.int64).reshape(n)),
            ("base", base),
            ("count", count),
            ("k", 0),
            ("length", 0.0),
            ("code", 0),
            ("arrived", count == 0),
            ("active", count > 0),
            ("steps", 0),
            ("local", np.arange(n)),
            ("leg_cap", np.inf),
        ):
            getattr(self, name)[rows] = value
        self.end[rows] = self.flat[base + np.maximum(count - 1, 0)]
        job = _Job(self, rows, at, len(flat))
        if n:
            self._jobs.append(job)
        live = rows[count > 0]
        self._begin(live)
        self._advance(live)
        return job

    # -- the legs ----------------------------------------------------------------------------

    def _begin(self, rows: np.ndarray) -> None:
        """Start each row's leg toward its current aim."""
        if not len(rows):
            return
        self.aim[rows] = self.flat[self.base[rows] + self.k[rows]]
        self.aim_goal[rows] = self.flat_goal[self.base[rows] + self.k[rows]]
        self.first[rows], self.best[rows], self.since[rows], self.leg_length[rows] = self.steps[rows], np.inf, 0, 0.0
        first = rows[self.flat_lenient[self.base[rows] + self.k[rows]]]
        if len(first):
            gap = self.space.distance(self.state[first], self.aim[first])
            self.leg_cap[first] = 2 * gap + 10 * self.tolerance

    def _spans(self, rows: np.ndarray, ok: bool) -> None:
        """Record each row's current leg as run (``ok``: it arrived)."""
        if not len(rows):
            return
        jobs = self._jobs_of(rows)
        locals_, ks = self.local[rows].tolist(), self.k[rows].tolist()
        firsts, steps_ = self.first[rows].tolist(), self.steps[rows].tolist()
        for job, local, k, first, steps in zip(jobs, locals_, ks, firsts, steps_, strict=True):
            job.spans[local].append((k, first, steps, ok))

    def _close(self, rows: np.ndarray, ok: bool) -> np.ndarray:
        """End each row's current leg (arrived if ``ok``); the rows that go on to their next aim."""
        if not len(rows):
            return rows
        self._spans(rows, ok)
        lenient = self.flat_lenient[self.base[rows] + self.k[rows]]
        if not ok:  # a failed leg stops its row, unless it may stop short
            self.active[rows[~lenient]] = False
            rows, lenient = rows[lenient], lenient[lenient]
        last = self.k[rows] + 1 >= self.count[rows]
        done, going = rows[last], rows[~last]
        self.arrived[done], self.active[done] = ok | lenient[last], False
        self.k[going] += 1
        self._begin(going)
        return going

    def _advance(self, rows: np.ndarray, gap: np.ndarray | None = None) -> None:
        """Move each row on to its next aim while it is within tolerance of its current one
        (``gap``: the rows' distances to their current aims, if known)."""
        while len(rows):
            if gap is None:
                gap = self.space.distance(self.state[rows], self.aim[rows])
            there = (gap <= self.tolerance) & ~self.aim_goal[rows]
            stay = rows[~there]
            self.best[stay] = np.minimum(self.best[stay], gap[~there])
            rows, gap = self._close(rows[there], True), None

    def _beyond(self, rows: np.ndarray) -> np.ndarray:
        """(len(rows),) which rows cannot succeed within their budget any more (``bound``)."""
        kind = self.bound[rows]
        out = np.zeros(len(rows), dtype=bool)
        check = np.flatnonzero(kind)
        if not len(check):
            return out
        rows, kind = rows[check], kind[check]
        rest = np.full(len(rows), np.inf)
        arrive = (kind & _ARRIVE) != 0
        if arrive.any():
            there = rows[arrive]
            rest[arrive] = self.space.distance(self.state[there], self.end[there]) - self.tolerance
        goal = (kind & _GOAL_BOUND) != 0
        if goal.any():
            into = rows[goal]
            near = self.domain.leg_bound(self.state[into], self.end[into], self.tolerance, goal_only=True)
            rest[goal] = np.minimum(rest[goal], np.asarray(near, dtype=float))
        # (a hair of slack: a row is stopped only when it surely ends beyond its budget)
        budget = self.budget[rows]
        out[check] = self.length[rows] + np.maximum(rest, 0.0) > budget + 1e-12 * (1.0 + np.abs(budget))
        return out

    def _jobs_of(self, rows: np.ndarray) -> list[_Job]:
        """The job of each row (the jobs hold consecutive rows, in pool order)."""
        firsts = np.array([int(job.rows[0]) for job in self._jobs])
        lasts = np.array([int(job.rows[-1]) for job in self._jobs])
        at = np.searchsorted(firsts, rows, side="right") - 1
        if np.any(at < 0) or np.any(rows > lasts[at]):  # pragma: no cover - the pool's invariant
            raise AssertionError(f"rows {rows[(at < 0) | (rows > lasts[at])]} belong to no job")
        return [self._jobs[i] for i in at.tolist()]

    def _noise(self, owners: np.ndarray) -> np.ndarray | None:
        """(B, noise_dim) standard normals, each row's from its problem's generator (None: none)."""
        if not self.noise_dim:
            return None
        out = np.empty((len(owners), self.noise_dim))
        for owner in np.unique(owners):
            rows = owners == owner
            out[rows] = self.rngs[int(owner)].standard_normal((int(rows.sum()), self.noise_dim))
        return out

    def step(self) -> None:
        """One extension of every active row, in one ``extend_motions`` call."""
        rows = np.flatnonzero(self.active[: self._rows])
        if not len(rows):
            return
        owners = self.owner[rows]
        aims = self.aim[rows]
        out, moves = self.domain.extend_motions(self.state[rows], aims, self.rngs[int(owners[0])], self._noise(owners))
        self.extensions += np.bincount(owners, minlength=len(self.extensions))
        valid = np.asarray(out.valid, dtype=bool)
        moved = rows[valid]
        ends = np.asarray(out.next_states, dtype=float)[valid]
        travelled = self.space.distance(self.state[moved], ends)
        self.length[moved] += travelled
        self.leg_length[moved] += travelled
        self.state[moved] = ends
        self.code[moved] = np.asarray(out.terminal)[valid]
        self.steps[moved] += 1
        for i, (j, job, local) in enumerate(
            zip(np.flatnonzero(valid).tolist(), self._jobs_of(moved), self.local[moved].tolist(), strict=True)
        ):
            job.trace[local].append(ends[i])
            job.motions[local].append(moves[j])
        gap = self.space.distance(ends, aims[valid])
        closer = gap < self.best[moved] - self.approach
        self.best[moved] = np.where(closer, gap, self.best[moved])
        self.since[moved] = np.where(closer, 0, self.since[moved] + 1)
        terminal = self.code[moved] != 0
        ended = moved[terminal]
        self._spans(ended, True)
        self.active[ended] = False
        going = moved[~terminal]
        fail = self.since[going] >= self.stall
        fail |= (self.length[going] > self.budget[going]) | (self.leg_length[going] > self.leg_cap[going])
        fail |= self._beyond(going)
        self._advance(going[~fail], gap[~terminal][~fail])
        self._advance(self._close(np.concatenate([rows[~valid], going[fail]]), False))


class _Job:
    """A batch of rows in the simulator's pool (``_Simulator.job``)."""

    def __init__(self, sim: _Simulator, rows: np.ndarray, flat_at: int, flat_n: int) -> None:
        self.sim = sim
        self.rows = rows
        self.flat_at, self.flat_n = flat_at, flat_n
        self.released = False
        self.trace: list[list[np.ndarray]] = [[s.copy()] for s in sim.state[rows]]
        self.motions: list[list[np.ndarray]] = [[] for _ in range(len(rows))]
        self.spans: list[list[tuple[int, int, int, bool]]] = [[] for _ in range(len(rows))]

    @property
    def done(self) -> bool:
        return not self.sim.active[self.rows].any()

    def result(self) -> _Runs:
        """What the job did to each row; its rows are then released."""
        sim, rows = self.sim, self.rows
        last_aim = sim.flat_goal[sim.base[rows] + np.minimum(sim.k[rows], np.maximum(sim.count[rows] - 1, 0))]
        out = _Runs(
            [np.array(t) for t in self.trace],
            self.motions,
            self.spans,
            sim.length[rows].copy(),
            sim.code[rows].copy(),
            sim.arrived[rows].copy(),
            last_aim & (sim.count[rows] > 0),
        )
        self.released = True
        return out


def _as_states(value: Any, dim: int, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{what} must be an (n, {dim}) array of numbers") from None
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, dim)
    if arr.ndim != 2 or arr.shape[1] != dim or not np.all(np.isfinite(arr)):
        raise ConfigurationError(f"{what} must be an (n, {dim}) array of finite numbers, got shape {arr.shape}")
    return arr


class _Chain:
    """The current plan: its legs, and its states and lengths laid end to end."""

    def __init__(self, space: Any, start: np.ndarray, legs: list[_Leg]) -> None:
        self.space = space
        self.legs = legs
        parts = [start[None]] + [leg.states[1:] for leg in legs]
        self.states = np.concatenate(parts)
        steps = space.distance(self.states[:-1], self.states[1:]) if len(self.states) > 1 else np.zeros(0)
        self.cum = np.concatenate([[0.0], np.cumsum(steps)])
        counts = np.array([len(leg.states) - 1 for leg in legs], dtype=np.int64)
        self.ends = np.cumsum(counts)  # index of each leg's last state
        self.code = legs[-1].code if legs else 0
        self._distances: dict[int, np.ndarray] = {}
        self._near: dict[int, np.ndarray] = {}

    @property
    def length(self) -> float:
        return float(self.cum[-1])

    @property
    def last(self) -> int:
        return len(self.states) - 1

    def distances(self, index: int) -> np.ndarray:
        """(K,) the distance from state ``index`` to every state of the plan (kept)."""
        row = self._distances.get(index)
        if row is None:
            row = self._distances[index] = self.space.distance(self.states[index], self.states)
        return row

    def near_goals(self, index: int, goals: np.ndarray, count: int) -> np.ndarray:
        """Indices of the ``count`` goal states nearest state ``index`` (kept)."""
        near = self._near.get(index)
        if near is None:
            near = self._near[index] = np.argsort(self.space.distance(goals, self.states[index]), kind="stable")[:count]
        return near

    def leg_of(self, index: int) -> int:
        """The leg whose extensions include state ``index`` >= 1."""
        return int(np.searchsorted(self.ends, index))

    def _first(self, k: int) -> int:
        return 0 if k == 0 else int(self.ends[k - 1])

    def prefix(self, index: int) -> list[_Leg]:
        """The legs that take the plan to state ``index``; a leg cut there aims at that state."""
        if index == 0:
            return []
        k = self.leg_of(index)
        legs = list(self.legs[:k])
        leg = self.legs[k]
        m = index - self._first(k)
        if m == len(leg.states) - 1:
            legs.append(leg)
        else:
            legs.append(_Leg(self.states[index].copy(), leg.states[: m + 1], leg.motions[:m], 0))
        return legs

    def suffix(self, index: int) -> list[_Leg]:
        """The legs that take the plan on from state ``index`` to its end; a leg cut there
        starts at that state (what ``tail(index)`` executes again from exactly that state)."""
        if index >= self.last:
            return []
        if index == 0:
            return list(self.legs)
        k = self.leg_of(index)
        if index == int(self.ends[k]):
            return list(self.legs[k + 1 :])
        leg = self.legs[k]
        m = index - self._first(k)
        return [_Leg(leg.aim, leg.states[m:], leg.motions[m:], leg.code, leg.arrived), *self.legs[k + 1 :]]

    def tail(self, index: int) -> list[_Leg]:
        """The legs whose aims take the plan on from (near) state ``index`` to its end."""
        if index >= self.last:
            return []
        if index == 0:
            return list(self.legs)
        k = self.leg_of(index)
        start = k + 1 if index == int(self.ends[k]) else k
        return list(self.legs[start:])

    def vertices(self) -> np.ndarray:
        """Indices of the start and of every leg's last state."""
        return np.concatenate([[0], self.ends]).astype(np.int64)


def _better(reached: bool, length: float, cur_reached: bool, cur_length: float, min_gain: float) -> bool:
    if reached != cur_reached:
        return reached
    return length < cur_length - min_gain


@dataclass
class _Candidate:
    """A shortcut (``target`` >= 0, the state it aims at) or a goal move (``target`` -1)."""

    start: int  # the plan's state it starts from
    aim: np.ndarray
    route: np.ndarray  # (m, d) its aims
    target: int
    budget: float
    # filled in by the round's simulation:
    runs: _Runs | None = None  # the simulation it was part of (None: rejected unsimulated)
    row: int = -1  # its row there
    code: int = _HAZARD
    length: float = 0.0
    arrived: bool = False
    on_goal_aim: bool = False  # it ended steering toward an aim in the goal


@dataclass
class _Problem:
    """One plan in progress (``plan_tree`` plans several together): its chain, its own
    generators and its counters."""

    index: int
    path: np.ndarray  # the tree path
    choose_rng: np.random.Generator
    gain: float
    phases: tuple[int, ...]  # goal moves per round of each phase
    chain: Any = None
    spacing: float = 0.0
    phase: int = 0
    idle: int = 0
    rounds: int = 0
    counts: dict[str, int] = field(
        default_factory=lambda: {
            "shortcuts_tried": 0,
            "shortcuts_accepted": 0,
            "goal_moves_tried": 0,
            "goal_moves_accepted": 0,
        }
    )

    def live(self, max_rounds: int, patience: int) -> bool:
        """Whether it runs another round (moving on to its next phase when this one is over)."""
        while self.phase < len(self.phases):
            if self.rounds < max_rounds and self.idle < patience and self.chain.last >= 1:
                return True
            self.phase, self.idle = self.phase + 1, 0
        return False


@dataclass(frozen=True)
class PlanProgress:
    """A plan's progress event (the ``progress`` option of ``plan_path`` and ``plan_tree``).

    Attributes:
        rounds: the rounds done so far, over every start.
        extensions: the extensions simulated so far, over every start.
        length: the best plan so far (one that reaches the goal first, then the shortest).
        reached: whether that plan reaches the goal.
        phase: always "plan" (RRTPI's own events, ``rrtpi_mj.rrtpi.Progress``, say "rrst" or "fpe").
    """

    rounds: int
    extensions: int
    length: float
    reached: bool
    phase: str = "plan"


#: seconds between two progress events of a plan (the last one comes when it is done)
PROGRESS_INTERVAL = 0.1


def plan_path(
    domain: Domain,
    tree_path: np.ndarray,
    rng: np.random.Generator | int = 0,
    *,
    goal_states: np.ndarray | None = None,
    tolerance: float | None = None,
    min_gain: float | None = None,
    candidates: int = 32,
    goal_fraction: float = 0.25,
    goal_neighbours: int = 8,
    patience: int = 10,
    max_rounds: int = 400,
    stall: int = 10,
    spacing: float | None = None,
    progress: Callable[[PlanProgress], None] | None = None,
) -> Plan:
    """Shorten a tree path with real motions of the domain's local controller (see the module).

    Args:
        domain: the generative model (its ``extend`` is the only way a state moves).
        tree_path: (N, d) the tree path from the start, e.g. ``result.best_path()``.
        rng: a numpy Generator or a seed: the random candidates and any transition noise.
        goal_states: (G, d) states known to lie in the goal (e.g. the tree's goal nodes), the
            aims of goal moves; None or empty: no goal moves.
        tolerance: how near its aim a leg must end to have arrived (state-space units;
            default 10 times the domain's ``min_move``, or 1e-6 of the state space's size).
        min_gain: the least decrease of the length that counts (default GAIN_FRACTION of
            the tree path's length, at least the domain's ``min_move``). A shortcut that could
            not save this much even as a straight leg is not simulated.
        candidates: candidates simulated per round, >= 1.
        goal_fraction: the share of goal moves among a round's candidates, in [0, 1].
        goal_neighbours: a goal move aims at one of this many goal states nearest its start.
        patience: stop after this many rounds in a row without an accepted candidate.
        max_rounds: the cap on rounds.
        stall: a leg stops after this many extensions without a new nearest approach to its aim.
        spacing: a candidate steers through aims this far apart on the straight line (in the
            state space) from its first state to its last (default: the median length of an
            extension of the executed tree path, so that each aim is about one extension
            away; at least a quarter of ``domain.policy_radius``). A controller that does not
            move straight in the state space (e.g. one that steers an arm's fingertip) then
            follows the straight line closely.
        progress: called with a ``PlanProgress`` every PROGRESS_INTERVAL seconds or so while
            the plan is made, and once when it is done (e.g. to drive a progress bar).

    Returns:
        The Plan. Its length is never more than the tree path's executed length when both
        reach the goal (a plan that reaches the goal is preferred to a shorter one that does
        not).

    Raises:
        ConfigurationError: on invalid arguments.
    """
    options = {name: value for name, value in locals().items() if name in _plan_options()}
    return _plan(domain, [tree_path], [generator(rng)], **options)[0]


def _plan(
    domain: Domain,
    tree_paths: list[np.ndarray],
    rngs: list[np.random.Generator],
    *,
    goal_states: np.ndarray | None,
    tolerance: float | None,
    min_gain: float | None,
    candidates: int,
    goal_fraction: float,
    goal_neighbours: int,
    patience: int,
    max_rounds: int,
    stall: int,
    spacing: float | None,
    progress: Callable[[PlanProgress], None] | None,
) -> list[Plan]:
    """``plan_path`` of each tree path with its generator, all planned together (one batched
    ``extend`` per extension for the rows of every plan)."""
    started = time.perf_counter()
    if not isinstance(domain, Domain):
        raise ConfigurationError(f"domain must be a rrtpi_mj Domain, got {type(domain).__name__}")
    space = domain.space
    dim = space.dim
    paths = []
    for tree_path in tree_paths:
        path = _as_states(tree_path, dim, "tree_path")
        if len(path) == 0:
            raise ConfigurationError("tree_path must hold at least the start state")
        paths.append(space.normalize(path))
    goals = np.zeros((0, dim)) if goal_states is None else space.normalize(_as_states(goal_states, dim, "goal_states"))
    span = np.where(space.wrap, space.period, np.asarray(space.high) - np.asarray(space.low))
    size = float(np.linalg.norm(span))
    min_move = float(domain.min_move)
    tol = _positive_option(tolerance, 10 * min_move if min_move > 0 else 1e-6 * size, "tolerance")
    gains = [
        _positive_option(min_gain, max(min_move, GAIN_FRACTION * space.path_length(p)), "min_gain", allow_zero=True)
        for p in paths
    ]
    candidates = positive_int(candidates, "candidates", maximum=4096)
    goal_fraction = finite_float(goal_fraction, "goal_fraction")
    if not 0 <= goal_fraction <= 1:
        raise ConfigurationError(f"goal_fraction must lie in [0, 1], got {goal_fraction!r}")
    goal_neighbours = positive_int(goal_neighbours, "goal_neighbours")
    patience = positive_int(patience, "patience")
    max_rounds = positive_int(max_rounds, "max_rounds", minimum=0)
    stall = positive_int(stall, "stall")
    fixed_spacing = None if spacing is None else _positive_option(spacing, 0.0, "spacing")
    if progress is not None and not callable(progress):
        raise ConfigurationError(f"progress must be a callable taking a PlanProgress, or None; got {progress!r}")

    n_goal = int(round(candidates * goal_fraction)) if len(goals) else 0
    # Shortcuts first, so that the plan is tightened in the tree path's own way around the
    # hazards before a goal move may replace it by a straight leg another way round.
    phases = (0, n_goal) if n_goal else (0,)
    problems, motion_rngs = [], []
    for i, (path, rng) in enumerate(zip(paths, rngs, strict=True)):
        choose_rng, motion_rng = rng.spawn(2)
        problems.append(_Problem(i, path, choose_rng, gains[i], phases))
        motion_rngs.append(motion_rng)
    sim = _Simulator(domain, tol, stall, motion_rngs, approach=min_move)
    tree_terminals = np.asarray(domain.classify(np.stack([p[-1] for p in paths]))).astype(int)

    radius = domain.policy_radius
    floor = 0.25 * float(radius) if radius is not None and np.isfinite(radius) and radius > 0 else 0.0
    settings = _Settings(goals, candidates, goal_neighbours, patience, max_rounds, fixed_spacing, floor, size)
    report = None if progress is None else _reporter(progress, problems, sim)
    _drive(sim, {p.index: _planner(sim, p, settings) for p in problems}, report)
    if report is not None:
        report(final=True)

    dt = getattr(getattr(domain, "controller", None), "substep_seconds", None)
    seconds = time.perf_counter() - started
    plans = []
    for p, tree_terminal in zip(problems, tree_terminals, strict=True):
        chain = p.chain
        plans.append(
            Plan(
                path=chain.states,
                length=space.path_length(chain.states),
                terminal=int(chain.code),
                waypoints=chain.states[chain.vertices()],
                aims=np.array([leg.aim for leg in chain.legs]).reshape(-1, dim),
                leg_ends=chain.ends.copy(),
                motions=_motions(space, chain),
                substep_seconds=None if dt is None else float(dt),
                tree_path=p.path,
                tree_length=space.path_length(p.path),
                tree_terminal=int(tree_terminal),
                rounds=p.rounds,
                extensions=int(sim.extensions[p.index]),
                seconds=seconds,
                domain=domain,
                shortcuts_tried=p.counts["shortcuts_tried"],
                shortcuts_accepted=p.counts["shortcuts_accepted"],
                goal_moves_tried=p.counts["goal_moves_tried"],
                goal_moves_accepted=p.counts["goal_moves_accepted"],
            )
        )
    return plans


def _positive_option(value: Any, default: float, name: str, *, allow_zero: bool = False) -> float:
    number = default if value is None else finite_float(value, name)
    if number < 0 or (number == 0 and not allow_zero):
        raise ConfigurationError(f"{name} must be a positive number, got {value!r}")
    return float(number)


def _draw(p: _Problem, goals: np.ndarray, n_short: int, n_goal: int, neighbours: int) -> list[_Candidate]:
    """A round's candidates for one plan, drawn with its generator."""
    chain, rng, space, gain = p.chain, p.choose_rng, p.chain.space, p.gain
    last = chain.last
    cur_reached, cur_length = chain.code == _GOAL, chain.length
    starts: list[int] = []
    aims: list[np.ndarray] = []
    targets: list[int] = []
    budgets: list[float] = []
    seen: set[tuple[int, int]] = set()
    if last >= 2:
        for _ in range(n_short):
            a, b = sorted(rng.choice(last + 1, size=2, replace=False).tolist())
            if b - a < 2 or (a, b) in seen:
                continue
            seen.add((a, b))
            saved = chain.cum[b] - chain.cum[a]
            if saved - float(chain.distances(a)[b]) <= gain:
                continue  # even a straight leg would not be shorter
            starts.append(a)
            aims.append(chain.states[b])
            targets.append(b)
            budgets.append(saved - gain)
    n_near = min(neighbours, len(goals))
    for _ in range(n_goal):
        a = int(rng.integers(0, last + (0 if cur_reached else 1)))
        aim = goals[int(chain.near_goals(a, goals, neighbours)[rng.integers(n_near)])]
        if cur_reached:
            budget = chain.cum[last] - chain.cum[a] - gain
        else:
            budget = 2 * (cur_length + float(space.distance(chain.states[a], aim)))
        starts.append(a)
        aims.append(aim)
        targets.append(-1)
        budgets.append(budget)
    if not starts:
        return []
    routes = _interpolate(space, chain.states[starts], np.stack(aims), p.spacing)
    return [
        _Candidate(a, aim, route, b, budget)
        for a, aim, route, b, budget in zip(starts, aims, routes, targets, budgets, strict=True)
    ]


@dataclass(frozen=True)
class _Settings:
    """The options every plan of a ``_plan`` call shares."""

    goals: np.ndarray
    candidates: int
    neighbours: int
    patience: int
    max_rounds: int
    spacing: float | None  # None: each plan's own (see plan_path)
    spacing_floor: float
    size: float


#: what a planner yields (a job to simulate) and is sent back (what the job did)
_Planner = Generator[_Job, _Runs, None]


def _reporter(
    progress: Callable[[PlanProgress], None], problems: list[_Problem], sim: _Simulator
) -> Callable[..., None]:
    """A function that sends ``progress`` the plans' state, at most every PROGRESS_INTERVAL
    seconds (and whenever it is called with ``final=True``)."""
    last = [-np.inf]

    def report(final: bool = False) -> None:
        now = time.perf_counter()
        if not final and now - last[0] < PROGRESS_INTERVAL:
            return
        last[0] = now
        chains = [p.chain for p in problems if p.chain is not None]
        if chains:
            best = max(chains, key=lambda c: (c.code == _GOAL, -c.length))
            length, reached = float(best.length), bool(best.code == _GOAL)
        else:
            length, reached = float("nan"), False
        rounds = sum(p.rounds for p in problems)
        progress(PlanProgress(rounds, int(sim.extensions.sum()), length, reached))

    return report


def _drive(sim: _Simulator, planners: dict[int, _Planner], report: Callable[..., None] | None = None) -> None:
    """Run the planners together: every extension of the jobs they have in flight in one batched
    ``extend``; a planner whose job is done gets its outcome and goes on to its next job at once,
    while the others' jobs run on. ``report`` (if any) is called after every step."""
    live: dict[int, _Job] = {}

    def resume(index: int, outcome: _Runs | None) -> None:
        planner = planners[index]
        try:
            job = planner.send(outcome) if outcome is not None else next(planner)
            while job.done:  # nothing to simulate (every row arrived already)
                job = planner.send(job.result())
        except StopIteration:
            live.pop(index, None)
            return
        live[index] = job

    for index in planners:
        resume(index, None)
    while live:
        sim.step()
        for index, job in list(live.items()):
            if job.done:
                resume(index, job.result())
        if report is not None:
            report()


def _planner(sim: _Simulator, p: _Problem, settings: _Settings) -> _Planner:
    """One plan (``plan_path``), as a generator of the jobs it needs simulated."""
    space = sim.space
    # The first plan: the tree path executed node by node (each leg may travel twice its distance).
    legs: list[_Leg] = []
    if len(p.path) > 1:
        runs = yield sim.job(p.path[:1], [p.path[1:]], np.array([np.inf]), np.array([p.index]), lenient=True)
        legs = runs.legs(0, p.path[1:])
    chain = _Chain(space, p.path[0], legs)
    if chain.code == _HAZARD:  # the tree path's execution entered a hazard: keep what came before
        chain = _Chain(space, p.path[0], chain.legs[:-1])
    p.chain = chain
    if settings.spacing is None:
        moves = np.diff(chain.cum)
        # ...but never below a quarter of the policy's radius: a controller that steers an arm's
        # fingertip makes many tiny joint-space moves near a singular pose, and aims a hair
        # apart would cost a leg thousands of extensions (mink on the reacher: 0.0015 rad).
        p.spacing = max(float(np.median(moves)) if len(moves) else settings.size, settings.spacing_floor)
    else:
        p.spacing = settings.spacing
    while p.live(settings.max_rounds, settings.patience):
        yield from _round(sim, p, settings)


def _round(sim: _Simulator, p: _Problem, settings: _Settings) -> Generator[_Job, _Runs, None]:
    """One round of candidates of one plan, simulated together; the plan accepts its best valid
    candidate, if any."""
    domain, tol = sim.domain, sim.tolerance
    p.rounds += 1
    n_goal = p.phases[p.phase]
    cands = _draw(p, settings.goals, settings.candidates - n_goal, n_goal, settings.neighbours)
    n_tried_goal = sum(1 for c in cands if c.target < 0)
    p.counts["goal_moves_tried"] += n_tried_goal
    p.counts["shortcuts_tried"] += len(cands) - n_tried_goal
    if not cands:
        p.idle += 1
        return
    chain, gain = p.chain, p.gain
    starts = chain.states[[c.start for c in cands]]
    routes = [c.route for c in cands]
    route_codes = np.split(
        np.asarray(domain.classify(np.concatenate(routes))), np.cumsum([len(r) for r in routes])[:-1]
    )
    # A leg the domain shows to fail would be rejected after its simulation: reject it now.
    blocked = np.asarray(domain.blocked_legs(starts, np.stack([c.aim for c in cands]), tol), dtype=bool)
    blocked |= _unreachable(domain, routes, route_codes, tol, blocked)
    # How each candidate may still succeed, to stop it as soon as it cannot be better (its
    # budget is what it may travel and still be better; ``_Job``'s bounds).
    bounds = np.array([_bound(p, c, kinds) for c, kinds in zip(cands, route_codes, strict=True)], dtype=np.int64)
    goal_only = np.flatnonzero(~blocked & (bounds == _GOAL_BOUND))
    if len(goal_only):  # even a straight way into the goal is too long: not better
        ends = np.stack([cands[i].aim for i in goal_only])
        near = np.asarray(domain.leg_bound(starts[goal_only], ends, tol, goal_only=True), dtype=float)
        budget = np.array([cands[i].budget for i in goal_only])
        blocked[goal_only[near > budget + 1e-12 * (1.0 + np.abs(budget))]] = True
    kept = np.flatnonzero(~blocked)
    if not len(kept):
        p.idle += 1
        return
    last, cur_reached, cur_length = chain.last, chain.code == _GOAL, chain.length
    # Best first: the candidates whose lower bound on their estimated cost is lowest are
    # simulated first; then only those of the others that could still be among the best few
    # (their bound no worse than the third best estimate so far). What is accepted is the same.
    low = _lower_bounds(sim, p, [cands[i] for i in kept], [route_codes[i] for i in kept], starts[kept])
    order = [int(kept[i]) for i in sorted(range(len(kept)), key=lambda i: low[i])]
    bound_of = {int(kept[i]): low[i] for i in range(len(kept))}
    scored: list[tuple[int, float, int]] = []
    for wave in range(2):
        if wave == 0:
            todo = order[:FIRST_WAVE]
        else:
            todo = order[FIRST_WAVE:]
            if len(scored) >= EXECUTED:
                third = sorted(scored)[EXECUTED - 1][:2]
                todo = [i for i in todo if bound_of[i] <= third]
        if not todo:
            break
        runs = yield sim.job(
            starts[todo],
            [routes[i] for i in todo],
            np.array([cands[i].budget for i in todo]),
            np.full(len(todo), p.index),
            aim_codes=np.concatenate([route_codes[i] for i in todo]),
            bounds=bounds[todo],
        )
        for row, i in enumerate(todo):
            c = cands[i]
            c.runs, c.row, c.code = runs, row, int(runs.codes[row])
            c.length, c.arrived = float(runs.lengths[row]), bool(runs.arrived[row])
            c.on_goal_aim = bool(runs.goal_aim[row])
            # The estimated cost; the rest of a shortcut's plan is taken as it was.
            if c.code == _HAZARD:
                continue
            length = chain.cum[c.start] + c.length
            if c.code == _GOAL and c.on_goal_aim:
                reached = True  # (one that enters the goal steering toward an aim outside it does not count)
            elif c.target >= 0 and c.arrived:
                reached = cur_reached
                length += chain.cum[last] - chain.cum[c.target]
            else:
                continue
            if _better(reached, length, cur_reached, cur_length, gain):
                scored.append((0 if reached else 1, length, i))
    scored.sort()
    choices = [cands[j] for _, _, j in scored[:EXECUTED]]
    # Execute the best candidate on to the end of the plan; if it is not accepted, the next
    # ones (together).
    for tries in (choices[:1], choices[1:]):
        if not tries:
            continue
        new_chains = yield from _execute(sim, p, tries)
        for c, new in zip(tries, new_chains, strict=True):
            if (
                new is not None
                and new.code != _HAZARD
                and _better(new.code == _GOAL, new.length, cur_reached, cur_length, gain)
            ):
                p.counts["goal_moves_accepted" if c.target < 0 else "shortcuts_accepted"] += 1
                p.chain, p.idle = new, 0
                return
    p.idle += 1


def _lower_bounds(
    sim: _Simulator, p: _Problem, cands: list[_Candidate], codes: list[np.ndarray], starts: np.ndarray
) -> list[tuple[int, float]]:
    """For each candidate, a lower bound on its score (0 if it would reach the goal else 1, the
    plan's estimated length), in the order the scores are ranked.

    A shortcut whose aims are all outside the goal can only arrive at its end: its way there is
    at least the distance less the tolerance, and it keeps the plan's goal and the rest of the
    plan. Any other candidate can only succeed in the goal, at least
    ``domain.leg_bound(..., goal_only=True)`` away.
    """
    chain, tol = p.chain, sim.tolerance
    klass = 0 if chain.code == _GOAL else 1
    aims = np.stack([c.aim for c in cands])
    near = np.asarray(sim.domain.leg_bound(starts, aims, tol, goal_only=True), dtype=float)
    out = []
    for c, kinds, goal in zip(cands, codes, near, strict=True):
        if c.target >= 0 and not np.any(kinds == _GOAL):
            rest = max(0.0, float(chain.distances(c.start)[c.target]) - tol)
            out.append((klass, chain.cum[c.start] + rest + chain.cum[chain.last] - chain.cum[c.target]))
        else:
            out.append((0, chain.cum[c.start] + max(0.0, float(goal))))
    return out


def _bound(p: _Problem, c: _Candidate, kinds: np.ndarray) -> int:
    """How candidate ``c`` may still succeed, where its budget is also the most it may travel
    and be better (``_Simulator.run``'s bounds; 0: no bound).

    A shortcut whose aims are all outside the goal succeeds only by arriving at its end (one
    that ends in the goal steering toward an aim outside it does not count). When the plan
    reaches the goal, a goal move, or a shortcut to the plan's last state, succeeds only by
    entering the goal, and its budget is the plan's length less the gain, less the plan's
    length to its start: longer, it is not better even if it gets there.
    """
    reached = p.chain.code == _GOAL
    if c.target >= 0 and not np.any(kinds == _GOAL):
        return _ARRIVE
    if reached and (c.target < 0 or c.target == p.chain.last):
        return _GOAL_BOUND
    return 0


def _unreachable(
    domain: Domain, routes: list[np.ndarray], codes: list[np.ndarray], tolerance: float, skip: np.ndarray
) -> np.ndarray:
    """(B,) which routes have an aim no leg can arrive at: one in a hazard ball of radius
    ``tolerance`` (``domain.inside_hazard``) with no aim in the goal before it.

    A candidate must arrive within tolerance of each of its aims in turn, or end in the goal
    while it steers toward an aim there, and the state it arrives in is an extension's end,
    which the detector tests. The middle aim of each route's first run of hazard aims is tried
    first (the likeliest to be deep), then the first and last of the others of the routes
    still open (each test costs a signed-distance query).
    """
    out = np.zeros(len(routes), dtype=bool)
    order: list[tuple[int, list[int]]] = []
    for i, kinds in enumerate(codes):
        if skip[i]:
            continue
        before = kinds[: int(np.argmax(kinds == _GOAL))] if np.any(kinds == _GOAL) else kinds
        hazards = np.flatnonzero(before == _HAZARD).tolist()
        if hazards:
            run_end = next((n for n in range(1, len(hazards)) if hazards[n] != hazards[n - 1] + 1), len(hazards))
            middle = hazards[(run_end - 1) // 2]
            rest = [k for k in hazards if k != middle]
            order.append((i, [middle, *sorted({rest[0], rest[-1]})] if rest else [middle]))
    for tries in (slice(0, 1), slice(1, None)):
        probe = [(i, k) for i, ks in order if not out[i] for k in ks[tries]]
        if not probe:
            continue
        deep = np.asarray(domain.inside_hazard(np.stack([routes[i][k] for i, k in probe]), tolerance), dtype=bool)
        out[[i for (i, _), d in zip(probe, deep, strict=True) if d]] = True
    return out


def _execute(sim: _Simulator, p: _Problem, cands: list[_Candidate]) -> Generator[_Job, _Runs, list[_Chain | None]]:
    """The plan each candidate makes, executed from its first state to the end (None: the
    execution is invalid): its own simulated legs, then the rest of the plan (the rests of all
    ``cands`` simulated together)."""
    space, chain = sim.space, p.chain
    out: list[_Chain | None] = [None] * len(cands)
    tails: list[tuple[int, list[_Leg], np.ndarray, list[_Leg], float]] = []
    for n, c in enumerate(cands):
        assert c.runs is not None
        head = chain.prefix(c.start) + c.runs.legs(c.row, c.route)
        end = c.runs.states[c.row][-1]
        rest = [] if c.target < 0 or c.code == _GOAL else chain.tail(c.target)
        if not rest:
            out[n] = _Chain(space, chain.states[0], head)
        elif not sim.noise_dim and np.array_equal(end, chain.states[c.target]):
            # Arrived exactly where the plan was: its deterministic rest is the plan's own.
            out[n] = _Chain(space, chain.states[0], head + chain.suffix(c.target))
        else:
            if chain.code == _GOAL:
                budget = chain.length - p.gain - chain.cum[c.start]
            else:
                budget = 2 * (chain.length + float(space.distance(chain.states[c.start], c.aim)))
            tails.append((n, head, end, rest, budget - c.length))
    if tails:
        more = yield sim.job(
            np.stack([end for _, _, end, _, _ in tails]),
            [np.stack([leg.aim for leg in rest]) for _, _, _, rest, _ in tails],
            np.array([budget for *_, budget in tails]),
            np.full(len(tails), p.index),
            # a leg of the plan that stopped short of its aim may stop short again
            lenient=np.array([not leg.arrived for _, _, _, rest, _ in tails for leg in rest]),
        )
        for row, (n, head, _, rest, _) in enumerate(tails):
            code = int(more.codes[row])
            if code == _GOAL or (code != _HAZARD and more.arrived[row]):
                out[n] = _Chain(space, chain.states[0], head + more.legs(row, np.stack([leg.aim for leg in rest])))
    return out


def _interpolate(space: Any, starts: np.ndarray, ends: np.ndarray, spacing: float) -> list[np.ndarray]:
    """For each start and end, (m, d) aims at most ``spacing`` apart on the straight (wrapped)
    line from the start to the end, ending at the end."""
    diff = space.difference(starts, ends)
    m = np.maximum(1, np.ceil(np.linalg.norm(diff, axis=1) / spacing - 1e-9).astype(np.int64))
    row = np.repeat(np.arange(len(m)), m)
    step = np.arange(len(row)) - np.repeat(np.cumsum(m) - m, m) + 1
    aims = space.normalize(starts[row] + diff[row] * (step / m[row])[:, None])
    routes = np.split(aims, np.cumsum(m)[:-1])
    for route, end in zip(routes, ends, strict=True):
        route[-1] = end
    return routes


def _motions(space: Any, chain: _Chain) -> tuple[np.ndarray, ...]:
    """Every leg's substeps, as its extensions simulated them (``extend_motions``), each
    motion's wrapped coordinates continued from the previous substep (the short way round)."""
    motions = []
    for leg in chain.legs:
        pieces = [leg.states[:1]]
        for j, motion in enumerate(leg.motions):
            sub = motion[1:] if len(motion) >= 2 else leg.states[j + 1 : j + 2]
            steps = space.difference(np.concatenate([pieces[-1][-1:], sub[:-1]]), sub)
            pieces.append(pieces[-1][-1] + np.cumsum(steps, axis=0))
        motions.append(np.concatenate(pieces))
    return tuple(motions)


def plan_tree(
    domain: Domain,
    tree: Tree,
    node: int,
    rng: np.random.Generator | int = 0,
    *,
    starts: int = 4,
    paths: Sequence[np.ndarray] = (),
    **options: Any,
) -> Plan:
    """The best of plans from several tree paths: to ``node``, and to other goal nodes.

    Shortcutting keeps a path's way around the hazards (its homotopy class), and a tree path
    may go the long way round (on the reacher, through the far inverse-kinematics solution).
    So besides the tree path to ``node`` (e.g. ``result.best_node()``), up to ``starts - 1``
    tree paths to goal nodes spread over the goal are planned from: each next one the goal
    node farthest (in the state space) from those chosen so far; and each of ``paths``, other
    paths from the tree's root made by the controller (``Result.plan`` adds the greedy
    policy's rollout, which follows V the short way round). The plan that reaches the goal,
    then the shortest, is returned; every plan aims its goal moves at all the tree's goal
    nodes. The plans are made together (their extensions share each batched ``extend``), each
    with its own stream of ``rng`` (the tree paths' first, then the given paths'), so each is
    the plan ``plan_path`` makes from its path with that stream.

    Args:
        domain: the tree's domain.
        tree: the tree.
        node: the node whose tree path is planned from first.
        rng: a numpy Generator or a seed; each start gets its own stream.
        starts: the most tree paths planned from, >= 1.
        paths: more (K, d) paths to plan from, each from the tree's root state. A plan made
            from one has ``tree_node`` -1 and ``source`` "path i" (its position).
        options: for ``plan_path``.

    Raises:
        ConfigurationError: on invalid arguments.
    """
    started = time.perf_counter()
    if not isinstance(tree, Tree):
        raise ConfigurationError(f"tree must be a rrtpi_mj Tree, got {type(tree).__name__}")
    if isinstance(node, bool) or not isinstance(node, (int, np.integer)) or not 0 <= node < len(tree):
        raise ConfigurationError(f"node must be an index into the tree's {len(tree)} nodes, got {node!r}")
    starts = positive_int(starts, "starts")
    rng = generator(rng)
    space = domain.space
    extra = [_as_states(path, space.dim, f"paths[{i}]") for i, path in enumerate(paths)]
    root = tree.states[0]
    for i, path in enumerate(extra):
        if len(path) < 2 or float(space.distance(path[:1], root)[0]) > 1e-9 * max(1.0, float(np.abs(root).max())):
            raise ConfigurationError(
                f"paths[{i}] must start at the tree's root state {np.round(root, 6).tolist()} and have at "
                f"least two states; it has {len(path)}, from {np.round(path[0], 6).tolist() if len(path) else None}"
            )
    goal_nodes = np.flatnonzero(tree.terminal == _GOAL)
    goal_states = tree.states[goal_nodes]
    options.setdefault("goal_states", goal_states)
    defaults = _plan_options()
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise ConfigurationError(f"unknown plan option(s) {unknown}; the options are {sorted(defaults)}")
    chosen = [int(node)]
    if len(goal_nodes):
        far = space.distance(goal_states, tree.states[node])
        while len(chosen) < starts and far.max() > 0:
            pick = int(np.argmax(far))
            chosen.append(int(goal_nodes[pick]))
            far = np.minimum(far, space.distance(goal_states, goal_states[pick]))
    sources = [(n, "tree") for n in chosen] + [(-1, f"path {i}") for i in range(len(extra))]
    plans = _plan(
        domain,
        [tree.states[tree.path(n)] for n in chosen] + extra,
        list(rng.spawn(len(sources))),  # (the tree paths' streams do not depend on ``paths``)
        **{**defaults, **options},
    )
    best: Plan | None = None
    for (start_node, source), plan in zip(sources, plans, strict=True):
        plan = replace(plan, tree_node=start_node, source=source)
        if best is None or (plan.reached_goal, -plan.length) > (best.reached_goal, -best.length):
            best = plan
    assert best is not None
    total = sum(plan.extensions for plan in plans)  # every start's candidates were simulated
    return replace(best, starts=len(sources), extensions=total, seconds=time.perf_counter() - started)


def _plan_options() -> dict[str, Any]:
    """plan_path's keyword options and their defaults."""
    parameters = inspect.signature(plan_path).parameters.values()
    return {p.name: p.default for p in parameters if p.kind is inspect.Parameter.KEYWORD_ONLY}
