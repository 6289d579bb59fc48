"""Timed trajectories: a plan's motions time-parameterised under joint velocity and acceleration limits.

A plan (``rrtpi_mj.plan.Plan``) is a chain of controller motions: every simulated substep of
every extension (``Plan.motions``). A controller on a real robot needs positions, velocities
and accelerations over time within its joints' limits. ``time_parameterize`` turns the motions
into such a trajectory in four steps:

1. **The reference path.** The motions are joined into one polyline of states (wrapped
   coordinates continued the short way round, so an unlimited hinge never jumps by a period),
   parameterised by its arc length ``s`` in the state space.
2. **Waypoints.** The Ramer-Douglas-Peucker simplification keeps the substeps without which
   the polyline would move more than ``tolerance`` (the corners of the plan, the larger curves
   of a servo's motion; not the millimetre wiggles of a servo starting and stopping every
   extension, which a spline forced through them turns into curvature the acceleration limit
   must crawl through); a cubic spline through them, knots at their arc lengths, is the
   geometric path.
3. **Time-optimal parameterisation.** TOPP-RA (``toppra``, Pham and Pham, IEEE T-RO 2018)
   finds the fastest path velocity ``s'(t)`` along the spline under per-joint velocity and
   acceleration limits, at rest at both ends; the trajectory is evaluated as toppra's
   constant-acceleration parametrizer does (``s''`` constant between gridpoints) and sampled
   every ``dt`` seconds. Where a sample exceeds a limit between gridpoints (toppra enforces
   them at the gridpoints), the limits given to toppra are lowered by that ratio and the path
   timed again.
4. **Check and repair.** Every sample is checked by the domain's terminal detector
   (``domain.classify``: for a robot, the same rule its tree, plans and execution obey) and
   against the state space's bounds, and compared with the reference at the same path
   position (more than ``tolerance`` away: it no longer follows the motion). Where a sample
   fails, the spline cut a corner of the motion: the reference substep half way (in arc
   length) between the two waypoints around it is inserted, and the path is timed again
   (mjpl's ``generate_constrained_trajectory``, after Richter, Bry and Roy, ISRR 2013, section
   3.5; here the inserted states are the motion's own substeps, which the plan already
   checked, rather than points on straight lines). Where the two waypoints around a failing
   sample are consecutive substeps, the state half way between them is checked and inserted;
   if it is itself a hazard, the plan's motion passed through one between two substeps (its
   check was too coarse) and ``TrajectoryError`` says so. After ``max_rounds`` rounds it
   gives up with a ``TrajectoryError`` too.

This module imports numpy, scipy, toppra (lazily: it loads matplotlib) and the Domain
protocol; never mujoco.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rrtpi_mj.domains.base import Domain, Terminal
from rrtpi_mj.errors import ConfigurationError, TrajectoryError
from rrtpi_mj.validation import finite_float, positive_int

__all__ = ["DEFAULT_DT", "MAX_ROUNDS", "TOLERANCE_FRACTION", "Trajectory", "simplify", "time_parameterize"]

_HAZARD = int(Terminal.HAZARD)
#: the sample spacing when neither the caller nor the domain gives one, seconds
DEFAULT_DT = 0.01
#: the most parameterisations (rounds of checking and inserting waypoints) before giving up
MAX_ROUNDS = 30
#: the default ``tolerance``: this fraction of one extension's length (``domain.policy_radius``).
#: A tenth made the reacher's pd plans 3.7 times slower than a quarter (12.3 s against 3.35 s
#: for the same 3.3 rad plan at 1 rad/s): a servo's extensions wiggle by about 0.01 rad
TOLERANCE_FRACTION = 0.25
#: the most samples a trajectory may have (a dt far too small for its duration)
MAX_SAMPLES = 5_000_000
#: toppra's gridpoints: at most this path length between two (as a fraction of the path), and the
#: interpolation error 0.5 |q''| h^2 at most this fraction of ``tolerance``
_GRID_FRACTION = 1.0 / 200
_GRID_ERROR = 1e-2
_MAX_GRIDPOINTS = 20_000
#: the limits toppra is given are lowered until every sample is within this ratio of the true ones
_LIMIT_SLACK = 1e-3
_LIMIT_TRIES = 6


@dataclass(frozen=True)
class Trajectory:
    """A timed trajectory of the planning coordinates, at rest at both ends.

    Attributes:
        times: (T,) seconds from the start, increasing, ``dt`` apart (the last interval may
            be shorter: the last sample is at ``duration``).
        positions: (T, d) planning states (state units: radians, metres, paper units); wrapped
            coordinates are continuous (never normalised), so consecutive rows are close. The
            first row is the plan's start, the last its end (up to a whole period of a
            wrapped coordinate).
        velocities: (T, d) state units per second; zero at both ends.
        accelerations: (T, d) state units per second squared.
        max_velocity: (d,) the velocity limit of each coordinate the trajectory was timed under.
        max_acceleration: (d,) the acceleration limit of each coordinate.
        dt: the sample spacing asked for, seconds.
        waypoints: (W, d) the states the spline passes through: substeps of the plan's motions.
        inserted: waypoints inserted where a timed sample failed the check (step 4).
        rounds: time-parameterisations run (1 when the first one passed).
        deviation: the largest distance of a sample from the reference path at the same path
            position (an upper bound on its distance from the plan's motions), state units.
        path_length: the reference path's length (the motions' polyline), state units.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    dt: float
    waypoints: np.ndarray
    inserted: int = 0
    rounds: int = 1
    deviation: float = 0.0
    path_length: float = 0.0

    @property
    def duration(self) -> float:
        """Seconds from the first sample to the last."""
        return float(self.times[-1] - self.times[0]) if len(self.times) else 0.0

    @property
    def dim(self) -> int:
        """The number of planning coordinates."""
        return int(self.positions.shape[1])

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, d) positions and (N, d) velocities at ``times`` (seconds), linearly interpolated
        between samples; before the start and after the end, the end states at rest."""
        times = np.asarray(times, dtype=float).reshape(-1)
        t = self.times
        pos, vel = self._interpolate(times, self.positions), self._interpolate(times, self.velocities)
        vel[(times <= t[0]) | (times >= t[-1])] = 0.0
        return pos, vel

    def sample_accelerations(self, times: np.ndarray) -> np.ndarray:
        """(N, d) accelerations at ``times`` (seconds), linearly interpolated between samples;
        0 before the start and from the end on (at rest there)."""
        times = np.asarray(times, dtype=float).reshape(-1)
        acc = self._interpolate(times, self.accelerations)
        acc[(times < self.times[0]) | (times >= self.times[-1])] = 0.0
        return acc

    def _interpolate(self, times: np.ndarray, values: np.ndarray) -> np.ndarray:
        """(N, d) ``values`` (T, d) at ``times``, each coordinate linearly interpolated."""
        columns = [np.interp(times, self.times, values[:, j]) for j in range(self.dim)]
        return np.column_stack(columns).reshape(-1, self.dim)

    def summary(self) -> dict[str, Any]:
        """The trajectory's numbers, JSON-able (for metrics files)."""
        peak_v = np.max(np.abs(self.velocities), axis=0) if len(self.times) else np.zeros(self.dim)
        peak_a = np.max(np.abs(self.accelerations), axis=0) if len(self.times) else np.zeros(self.dim)
        return {
            "duration": self.duration,
            "samples": len(self.times),
            "dt": self.dt,
            "max_velocity": self.max_velocity.tolist(),
            "max_acceleration": self.max_acceleration.tolist(),
            "peak_velocity": peak_v.tolist(),
            "peak_acceleration": peak_a.tolist(),
            "waypoints": len(self.waypoints),
            "inserted": self.inserted,
            "rounds": self.rounds,
            "deviation": self.deviation,
            "path_length": self.path_length,
        }


def time_parameterize(
    domain: Domain,
    motions: Sequence[np.ndarray],
    *,
    max_velocity: float | Sequence[float] | np.ndarray | None = None,
    max_acceleration: float | Sequence[float] | np.ndarray | None = None,
    dt: float | None = None,
    tolerance: float | None = None,
    max_rounds: int = MAX_ROUNDS,
) -> Trajectory:
    """The time-optimal trajectory along ``motions`` that the domain's terminal detector accepts.

    See the module docstring for the method.

    Args:
        domain: the domain the motions were simulated in (its ``space``, ``classify`` and
            default limits ``max_velocity``, ``max_acceleration``, ``trajectory_dt``).
        motions: one (M_i, d) array of substeps per leg, each leg starting where the previous
            one ended (``Plan.motions``).
        max_velocity: the largest absolute velocity of each coordinate, state units per second: one
            number for all, or one per coordinate; default the domain's.
        max_acceleration: the largest absolute acceleration, state units per second squared, likewise.
        dt: seconds between samples; default the domain's ``trajectory_dt`` (a robot's physics
            timestep), else DEFAULT_DT.
        tolerance: how far (state units) the trajectory may stray from the motions: the
            waypoints keep the polyline within it, and a sample farther than it from the
            reference at the same path position gets a waypoint inserted. Default
            TOLERANCE_FRACTION of ``domain.policy_radius``, one extension's length (1e-3 of
            the state space's size without one).
        max_rounds: the most time-parameterisations before giving up, >= 1.

    Returns:
        The Trajectory.

    Raises:
        ConfigurationError: a bad argument, or no limits given and the domain has none.
        TrajectoryError: no trajectory passed the check (the message says where and why).
    """
    if not isinstance(domain, Domain):
        raise ConfigurationError(f"domain must be a rrtpi_mj Domain, got {type(domain).__name__}")
    space = domain.space
    dim = space.dim
    vmax = _limits(max_velocity, domain.max_velocity, dim, "max_velocity", "state units per second")
    amax = _limits(max_acceleration, domain.max_acceleration, dim, "max_acceleration", "state units per second^2")
    step = dt if dt is not None else (domain.trajectory_dt if domain.trajectory_dt is not None else DEFAULT_DT)
    step = finite_float(step, "dt")
    if step <= 0:
        raise ConfigurationError(f"dt must be a positive number of seconds, got {dt!r}")
    max_rounds = positive_int(max_rounds, "max_rounds", maximum=1000)
    reference = _reference(space, motions)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(reference, axis=0), axis=1))])
    total = float(arc[-1])
    if tolerance is None:
        radius = domain.policy_radius
        span = np.where(space.wrap, space.period, np.asarray(space.high) - np.asarray(space.low))
        default = TOLERANCE_FRACTION * radius if radius else 1e-3 * float(np.linalg.norm(span))
        tol = float(default)
    else:
        tol = finite_float(tolerance, "tolerance")
        if tol <= 0:
            raise ConfigurationError(f"tolerance must be a positive distance in state units, got {tolerance!r}")
    if len(reference) < 2:  # nothing to move: one sample at rest
        zero = np.zeros((1, dim))
        return Trajectory(
            np.zeros(1), reference[:1].copy(), zero, zero.copy(), vmax, amax, step, reference[:1].copy()
        )
    chosen = np.zeros(len(reference), dtype=bool)  # the reference states that are waypoints
    chosen[simplify(reference, tol)] = True
    low, high = np.asarray(space.low), np.asarray(space.high)
    bounded = ~np.asarray(space.wrap)
    inserted = 0
    for rounds in range(1, max_rounds + 1):
        keep = np.flatnonzero(chosen)
        timed = _timed(reference[keep], arc[keep], vmax, amax, step, tol)
        positions = timed.positions
        expected = np.column_stack([np.interp(timed.s, arc, reference[:, j]) for j in range(dim)])
        gap = np.linalg.norm(positions - expected, axis=1)
        codes = np.asarray(domain.classify(positions), dtype=np.int64).reshape(-1)
        outside = np.any(bounded & ((positions < low) | (positions > high)), axis=1)
        bad = (codes == _HAZARD) | outside | (gap > tol)
        if not bad.any():
            return Trajectory(
                times=timed.times,
                positions=positions,
                velocities=timed.velocities,
                accelerations=timed.accelerations,
                max_velocity=vmax,
                max_acceleration=amax,
                dt=step,
                waypoints=reference[keep],
                inserted=inserted,
                rounds=rounds,
                deviation=float(gap.max()),
                path_length=total,
            )
        # The waypoint intervals (in arc length) that hold a failing sample, each split once, the
        # last first (a state added to the reference shifts the indices after it).
        knots = arc[keep]
        intervals = np.unique(np.clip(np.searchsorted(knots, timed.s[bad], side="right") - 1, 0, len(keep) - 2))
        for j in intervals[::-1].tolist():
            a, b = int(keep[j]), int(keep[j + 1])
            middle = 0.5 * (arc[a] + arc[b])
            if b - a >= 2:  # the motion's own substep half way between them
                inner = np.arange(a + 1, b)
                chosen[inner[np.argmin(np.abs(arc[inner] - middle))]] = True
            else:  # two consecutive substeps: the state half way on the straight line between them
                state = 0.5 * (reference[a] + reference[b])
                code = int(np.asarray(domain.classify(state[None])).reshape(-1)[0])
                if code == _HAZARD or np.any(bounded & ((state < low) | (state > high))):
                    raise TrajectoryError(
                        f"the plan's motion passes through a hazard between two of its substeps ({arc[a]:.4g} and "
                        f"{arc[b]:.4g} along its {total:.4g}): the state half way between them is "
                        f"{'a hazard' if code == _HAZARD else 'outside the bounds'}; plan with a finer check "
                        "(a smaller resolution or horizon step)"
                    )
                reference = np.insert(reference, b, state, axis=0)
                arc = np.insert(arc, b, middle)
                chosen = np.insert(chosen, b, True)
            inserted += 1
    raise TrajectoryError(
        f"no timed path passed the check after {max_rounds} rounds ({inserted} waypoints inserted); "
        "raise max_rounds, lower the limits, or re-plan"
    )


def _limits(value: Any, default: Any, dim: int, name: str, unit: str) -> np.ndarray:
    """(dim,) positive finite limits from a number or a sequence, else the domain's default."""
    if value is None:
        value = default
    if value is None:
        raise ConfigurationError(
            f"give {name}= ({unit}, one number or one per coordinate): this domain has no default"
        )
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{name} must be a number or {dim} numbers ({unit}), got {value!r}") from None
    if arr.shape == (1,):
        arr = np.full(dim, float(arr[0]))
    if arr.shape != (dim,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ConfigurationError(
            f"{name} must be one positive finite number or {dim} of them ({unit}), got {value!r}"
        )
    return arr


def _reference(space: Any, motions: Sequence[np.ndarray]) -> np.ndarray:
    """(N, d) the motions joined into one polyline from the first motion's start, wrapped
    coordinates continued the short way, repeated states (no length between them) dropped."""
    pieces = []
    for i, motion in enumerate(motions):
        arr = np.asarray(motion, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != space.dim or len(arr) == 0 or not np.all(np.isfinite(arr)):
            raise ConfigurationError(
                f"motion {i} must be a non-empty (M, {space.dim}) array of finite states, got shape {arr.shape}"
            )
        pieces.append(arr)
    if not pieces:
        raise ConfigurationError("a trajectory needs at least one motion (a plan with no legs has none)")
    states = np.concatenate(pieces)
    steps = space.difference(states[:-1], states[1:])
    path = states[0] + np.concatenate([np.zeros((1, space.dim)), np.cumsum(steps, axis=0)])
    length = np.linalg.norm(steps, axis=1)
    scale = 1.0 + float(np.max(np.abs(path)))
    keep = np.concatenate([[True], length > 1e-12 * scale])
    keep[-1] = True  # the end stays exactly the plan's end
    if len(path) > 1 and not keep[1:-1].any() and length[-1] <= 1e-12 * scale:
        return path[:1]
    out = path[keep]
    if len(out) >= 2 and np.linalg.norm(out[-1] - out[-2]) <= 1e-12 * scale:  # the end repeated
        out = np.delete(out, -2, axis=0)
    return out


def simplify(points: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices (increasing, first and last included) of the points that the Ramer-Douglas-Peucker
    simplification keeps: every dropped point lies within ``tolerance`` of the segment between
    the kept points around it.

    Args:
        points: (N, d) a polyline, N >= 1.
        tolerance: the largest distance of a dropped point from the simplified polyline, >= 0.
    """
    points = np.asarray(points, dtype=float)
    n = len(points)
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, dtype=bool)
    keep[[0, n - 1]] = True
    stack = [(0, n - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        inner = points[a + 1 : b]
        chord = points[b] - points[a]
        length2 = float(chord @ chord)
        rel = inner - points[a]
        if length2 > 0:
            t = np.clip(rel @ chord / length2, 0.0, 1.0)
            dist = np.linalg.norm(rel - t[:, None] * chord, axis=1)
        else:
            dist = np.linalg.norm(rel, axis=1)
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            m = a + 1 + k
            keep[m] = True
            stack.extend([(a, m), (m, b)])
    return np.flatnonzero(keep)


@dataclass(frozen=True)
class _Timed:
    """One parameterisation, sampled: times (T,), path positions s (T,), and the joint arrays (T, d)."""

    times: np.ndarray
    s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


def _timed(
    waypoints: np.ndarray, knots: np.ndarray, vmax: np.ndarray, amax: np.ndarray, dt: float, tol: float
) -> _Timed:
    """TOPP-RA on the cubic spline through ``waypoints`` (knots at their arc lengths), sampled every dt.

    toppra enforces the limits at its gridpoints only; if a sample exceeds one between them,
    the limits toppra gets are lowered by the excess and the path is timed again.
    """
    import toppra  # imported here: it loads matplotlib, which the algorithm layer never does
    import toppra.algorithm
    import toppra.constraint

    logging.getLogger("toppra").setLevel(logging.ERROR)
    path = toppra.SplineInterpolator(knots, waypoints)
    grid = _gridpoints(path, knots, tol)
    scale_v, scale_a = np.ones_like(vmax), np.ones_like(amax)
    for _ in range(_LIMIT_TRIES):
        v_lim, a_lim = vmax * scale_v, amax * scale_a
        instance = toppra.algorithm.TOPPRA(
            [
                toppra.constraint.JointVelocityConstraint(np.column_stack([-v_lim, v_lim])),
                toppra.constraint.JointAccelerationConstraint(np.column_stack([-a_lim, a_lim])),
            ],
            path,
            gridpoints=grid,
            solver_wrapper="seidel",
        )
        _, sd, _ = instance.compute_parameterization(0.0, 0.0)
        if sd is None or not np.all(np.isfinite(sd)):
            raise TrajectoryError(
                f"TOPP-RA found no parameterisation of the path ({instance.problem_data.return_code}); "
                "the path may have a cusp: lower tolerance or re-plan"
            )
        out = _sample(path, grid, np.maximum(np.asarray(sd, dtype=float), 0.0), dt)
        over_v = np.max(np.abs(out.velocities), axis=0) / vmax
        over_a = np.max(np.abs(out.accelerations), axis=0) / amax
        if np.all(over_v <= 1 + _LIMIT_SLACK) and np.all(over_a <= 1 + _LIMIT_SLACK):
            return out
        scale_v = scale_v / np.maximum(over_v, 1.0) * np.where(over_v > 1 + _LIMIT_SLACK, 1 - _LIMIT_SLACK, 1.0)
        scale_a = scale_a / np.maximum(over_a, 1.0) * np.where(over_a > 1 + _LIMIT_SLACK, 1 - _LIMIT_SLACK, 1.0)
    return out  # within a few per mille of the limits after the tries (tests check 1 % and 5 %)


def _gridpoints(path: Any, knots: np.ndarray, tol: float) -> np.ndarray:
    """toppra's gridpoints: every knot, and points between so that no two lie more than
    _GRID_FRACTION of the path apart, nor so far that the path's curvature makes the linear
    interpolation error 0.5 |q''| h^2 exceed _GRID_ERROR of ``tol`` (toppra's own rule, vectorised)."""
    total = float(knots[-1] - knots[0])
    lengths = np.diff(knots)
    mid = knots[:-1] + 0.5 * lengths
    curvature = np.max(np.abs(np.concatenate([path(knots[:-1], 2), path(mid, 2), path(knots[1:], 2)], axis=1)), axis=1)
    h = np.minimum(total * _GRID_FRACTION, np.sqrt(2 * _GRID_ERROR * tol / np.maximum(curvature, 1e-300)))
    counts = np.maximum(1, np.ceil(lengths / h - 1e-9)).astype(np.int64)
    if counts.sum() > _MAX_GRIDPOINTS:
        counts = np.maximum(1, np.floor(counts * _MAX_GRIDPOINTS / counts.sum())).astype(np.int64)
    pieces = [knots[i] + lengths[i] * np.arange(c) / c for i, c in enumerate(counts)]
    return np.concatenate([*pieces, knots[-1:]])


def _sample(path: Any, grid: np.ndarray, sd: np.ndarray, dt: float) -> _Timed:
    """The trajectory of path velocities ``sd`` at the gridpoints, s'' constant between them
    (toppra's ParametrizeConstAccel), sampled every ``dt`` and at its end."""
    ds = np.diff(grid)
    mean = sd[:-1] + sd[1:]
    if np.any(mean <= 0):
        raise TrajectoryError("TOPP-RA stopped the path between two gridpoints (zero path velocity); re-plan")
    seg_t = 2 * ds / mean
    t_grid = np.concatenate([[0.0], np.cumsum(seg_t)])
    accel = (sd[1:] ** 2 - sd[:-1] ** 2) / (2 * ds)
    duration = float(t_grid[-1])
    count = int(math.floor(duration / dt * (1 - 1e-12)))
    if count + 2 > MAX_SAMPLES:
        raise ConfigurationError(f"dt {dt:g} s gives more than {MAX_SAMPLES} samples of a {duration:.4g} s trajectory")
    times = dt * np.arange(count + 1)
    if duration - times[-1] > 1e-9 * max(1.0, duration):
        times = np.append(times, duration)
    else:
        times[-1] = duration
    seg = np.clip(np.searchsorted(t_grid, times, side="right") - 1, 0, len(ds) - 1)
    tau = times - t_grid[seg]
    u = accel[seg]
    v = np.maximum(sd[seg] + u * tau, 0.0)
    s = np.clip(grid[seg] + sd[seg] * tau + 0.5 * u * tau**2, grid[seg], grid[seg + 1])
    s[0], s[-1], v[0], v[-1] = grid[0], grid[-1], sd[0], sd[-1]
    first, second = path(s, 1), path(s, 2)
    positions = path(s)
    positions[0], positions[-1] = path.waypoints[1][0], path.waypoints[1][-1]
    velocities = first * v[:, None]
    accelerations = second * (v**2)[:, None] + first * u[:, None]
    return _Timed(times, s, positions, velocities, accelerations)
