"""Checks of what every sample tree and every RRTPI result must satisfy, as lists of violations.

``tree_violations(tree, domain)`` returns one line per broken invariant (an empty list is a
sound tree); ``result_violations(result)`` runs it on every iteration's tree and checks V.
They never raise on a malformed tree: a wrong shape, an out-of-range parent or a NaN state is
itself reported, and the checks that need it are skipped.

What a tree promises (ConstructRRST, with or without RRST* rewiring):

* node 0 is the root: the (normalised) start, parent -1, reward 0, not terminal; no other
  node has parent -1, every parent index is valid, the parent links are acyclic, and
  (``ordered``) every parent precedes its children;
* no node hangs below a terminal node;
* every node state is finite and inside the state space, with wrapped coordinates
  normalised into [low, high); no two nodes lie closer than the domain's ``min_move``;
* the terminal codes are ``domain.classify(states)``, and a Robot's rewards are those of
  the codes (``reward_of``);
* every edge is one extension: it moves at least ``min_move`` and at most what the local
  controller can move in one extension (see ``edge_limit``);
* with ``arrivals`` (RRST* connections), each arrival is finite, within the connection
  tolerance of its node and in the node's terminal class;
* D (``tree.experience()``) is exactly the edges: (parent state, arrival, reward, terminal).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from rrtpi_mj.domains.base import Domain, Terminal
from rrtpi_mj.tree_arrays import describe_ids as _ids
from rrtpi_mj.tree_arrays import tree_array_problems

if TYPE_CHECKING:
    from rrtpi_mj.rrst import Tree
    from rrtpi_mj.rrtpi import Result

__all__ = ["EdgeLimit", "edge_limit", "result_violations", "tree_violations"]

#: relative slack on every distance comparison (rounding of normalisation and differences)
_REL = 1e-9
#: a PD servo's largest overshoot past its setpoint, as a fraction of the setpoint's distance.
#: The point mass's servo is monotone (no overshoot); the reacher's gains overshoot a 0.1 rad
#: step by at most 0.6 % (tests/test_reacher.py); the allowance also covers a motion that
#: has not settled yet, which is shorter.
PD_OVERSHOOT = 0.02
#: noise allowance: a Gaussian setpoint offset of this many standard deviations per
#: coordinate (the chance that a d-dimensional offset exceeds it is below 1e-20 for d <= 3)
NOISE_SIGMAS = 10.0


class EdgeLimit(NamedTuple):
    """The longest edge one extension can make, and in which coordinates it is measured.

    Attributes:
        bound: the largest distance, or None when nothing checkable is known (see ``reason``).
        metric: "state" (wrap-aware distance between planning states) or "workspace"
            (Euclidean distance between the workspace points, e.g. an arm's fingertip).
        reason: what the bound rests on, or why the check is skipped.
    """

    bound: float | None
    metric: str
    reason: str


def edge_limit(domain: Domain) -> EdgeLimit:
    """How far one extension of ``domain``'s local controller can move, from what it guarantees.

    * KinematicController: a straight step of at most ``step`` (state distance).
    * PDController: the servo starts at rest and tracks a setpoint at most ``step`` away (plus
      the setpoint noise, up to NOISE_SIGMAS standard deviations per coordinate); it
      overshoots by at most PD_OVERSHOOT of that (state distance).
    * MinkIKController (no noise): the IK aim is at most ``step`` from the fingertip and the
      IK only ever lowers the error to it, so the IK solution's fingertip is within
      2 ``step`` of where it started; the servo tracking that solution overshoots by at most
      PD_OVERSHOOT of its joint motion, which moves the fingertip by at most the arm's length
      times that (workspace distance). With noise the joint setpoint is not bounded by the
      step, and the check is skipped.
    * anything else: skipped.
    """
    controller = getattr(domain, "controller", None)
    kind = type(controller).__name__
    step = getattr(controller, "step", None)
    if controller is None or step is None or not (isinstance(step, int | float) and math.isfinite(step) and step > 0):
        return EdgeLimit(None, "state", "the domain has no local controller with a finite step")
    noise = float(getattr(controller, "noise_std", 0.0) or 0.0)
    dim = domain.space.dim
    if kind == "KinematicController":
        return EdgeLimit(step * (1 + _REL), "state", f"a kinematic step is at most step={step:g}")
    if kind == "PDController":
        reach = step + NOISE_SIGMAS * noise * math.sqrt(dim)
        why = f"the PD setpoint is at most step={step:g}" + (f" + {NOISE_SIGMAS:g} sigma of noise" if noise else "")
        return EdgeLimit(reach * (1 + PD_OVERSHOOT) + _REL * step, "state", why + f", overshoot <= {PD_OVERSHOOT:.0%}")
    if kind == "MinkIKController":
        if noise > 0:
            return EdgeLimit(
                None, "workspace", "mink with setpoint noise: the joint setpoint is not bounded by the step"
            )
        links = getattr(domain, "links", None)
        if links is None:  # an arm whose link lengths the bound below does not know
            return EdgeLimit(None, "workspace", "mink on an arm without planar links: no bound on its joint motion")
        arm = float(np.sum(np.linalg.norm(links, axis=-1)))
        joint_span = float(np.linalg.norm(np.where(domain.space.wrap, domain.space.period / 2, _span(domain))))
        bound = 2 * step + PD_OVERSHOOT * arm * joint_span + _REL
        return EdgeLimit(bound, "workspace", f"the mink IK moves the fingertip at most 2 step = {2 * step:g} m")
    return EdgeLimit(None, "state", f"no known bound for the controller {kind}")


def _span(domain: Domain) -> np.ndarray:
    return np.asarray(domain.space.high) - np.asarray(domain.space.low)


def tree_violations(
    tree: Tree,
    domain: Domain,
    *,
    ordered: bool = True,
    connect_tolerance: float | None = None,
) -> list[str]:
    """Every broken invariant of ``tree`` grown in ``domain`` (see the module docstring).

    Args:
        tree: the tree (``rrtpi_mj.rrst.Tree``, or anything with its fields).
        domain: the domain it was grown in.
        ordered: also require ``parents[i] < i`` (ConstructRRST's trees promise it; a merely
            acyclic tree satisfies the rest).
        connect_tolerance: how far an arrival may end from its node (default the domain's
            ``min_move``, RRST*'s default).

    Returns:
        One line per violation, each saying what is wrong and at which nodes; empty when the
        tree is sound.
    """
    out: list[str] = []
    space = domain.space
    d = space.dim
    try:
        states = np.asarray(tree.states, dtype=float)
        parents_raw = np.asarray(tree.parents)
        rewards = np.asarray(tree.rewards, dtype=float)
        terminal_raw = np.asarray(tree.terminal)
    except (TypeError, ValueError, AttributeError) as exc:
        return [f"the tree's arrays cannot be read: {exc}"]
    arrivals_raw = getattr(tree, "arrivals", None)
    found = tree_array_problems(
        states, parents_raw, rewards, terminal_raw, arrivals=arrivals_raw, dim=d, ordered=ordered
    )
    if found.shapes:
        return found.shapes
    n = len(states)
    parents = parents_raw.astype(np.int64)
    terminal = terminal_raw.astype(np.int64)
    arrivals = None if arrivals_raw is None else np.asarray(arrivals_raw, dtype=float)
    if found.arrivals:
        out.extend(found.arrivals)
        arrivals = None
    # -- the parent structure (a broken link skips the checks that walk the links) ----------
    out.extend(found.links)
    out.extend(found.order)
    structure_ok = not found.links
    child = np.arange(1, n)

    # -- node states -----------------------------------------------------------------------
    finite = np.all(np.isfinite(states), axis=1)
    if not finite.all():
        out.append(f"states must be finite: {_ids(~finite)}")
    inside = finite & space.contains(np.where(np.isfinite(states), states, 0.0))
    if not (inside | ~finite).all():
        out.append(f"states lie outside the state space {space.low}-{space.high}: {_ids(finite & ~inside)}")
    wrap = np.asarray(space.wrap)
    if wrap.any():
        w = states[:, wrap]
        low_w, high_w = np.asarray(space.low)[wrap], np.asarray(space.high)[wrap]
        unwrapped = finite & ~np.all((w >= low_w) & (w < high_w), axis=1)
        if unwrapped.any():
            out.append(f"wrapped coordinates must be normalised into [low, high): {_ids(unwrapped)}")
    start = space.normalize(np.asarray(domain.start, dtype=float))
    if not np.array_equal(states[0], start):
        out.append(f"the root's state {states[0].tolist()} is not the start {start.tolist()}")
    if finite.all() and inside.all():
        dup = _close_pairs(states, domain)
        if len(dup):
            a, b = dup[0]
            out.append(
                f"{len(dup)} pair(s) of nodes lie closer than min_move={domain.min_move:g} "
                f"(e.g. nodes {a} and {b}, {float(space.distance(states[a], states[b])):.3g} apart)"
            )

    # -- terminal codes and rewards --------------------------------------------------------
    known = np.isin(terminal, [int(t) for t in Terminal])
    if not known.all():
        out.append(f"terminal codes must be Terminal values {[int(t) for t in Terminal]}: {_ids(~known)}")
    if terminal[0] != Terminal.NONE:
        out.append(f"the root must not be terminal, got code {terminal[0]}")
    if rewards[0] != 0:
        out.append(f"the root's reward must be 0, got {rewards[0]}")
    if not np.all(np.isfinite(rewards)):
        out.append(f"rewards must be finite: {_ids(~np.isfinite(rewards))}")
    if finite.all():
        codes = np.asarray(domain.classify(states), dtype=np.int64)
        wrong = codes != terminal
        if wrong.any():
            i = int(np.flatnonzero(wrong)[0])
            out.append(
                f"terminal codes differ from domain.classify(states): {_ids(wrong)}; "
                f"node {i} is coded {terminal[i]}, classify says {codes[i]}"
            )
    reward_of = getattr(domain, "reward_of", None)
    if reward_of is not None and n > 1 and known.all():
        expected = np.asarray(reward_of(terminal[1:].astype(np.int8)), dtype=float)
        wrong = ~np.isclose(rewards[1:], expected, rtol=1e-12, atol=0.0)
        if wrong.any():
            out.append(f"rewards differ from the domain's reward of each node's terminal code: {_ids(child[wrong])}")

    if not structure_ok or n == 1:
        return out
    # -- edges -------------------------------------------------------------------------------
    if (terminal[parents[1:]] != Terminal.NONE).any():
        out.append(f"nodes hang below a terminal node: {_ids(child[terminal[parents[1:]] != Terminal.NONE])}")
    ends = states if arrivals is None else arrivals
    if arrivals is not None:
        out.extend(_arrival_violations(arrivals, states, terminal, domain, connect_tolerance))
    if finite.all() and np.all(np.isfinite(ends)):
        out.extend(_edge_violations(states[parents[1:]], ends[1:], child, domain))
    out.extend(_experience_violations(tree, states, ends, parents, rewards, terminal))
    return out


def _close_pairs(states: np.ndarray, domain: Domain) -> np.ndarray:
    """(P, 2) pairs of node ids closer than ``min_move`` (identical ones when it is 0)."""
    space = domain.space
    if domain.min_move <= 0:
        _, inverse, counts = np.unique(states, axis=0, return_inverse=True, return_counts=True)
        inverse = inverse.reshape(-1)
        twins = [np.flatnonzero(inverse == group)[:2] for group in np.flatnonzero(counts > 1)]
        return np.array(twins, dtype=np.int64).reshape(-1, 2)
    from scipy.spatial import cKDTree

    low = np.asarray(space.low)
    span = np.asarray(space.high) - low
    wrap = np.asarray(space.wrap)
    # A periodic box: the period on wrapped axes, three spans (never closer by wrapping) on the others.
    box = np.where(wrap, span, 3 * span + 1.0)
    data = np.clip(states - low, 0.0, None)
    data = np.where(wrap, np.mod(data, span), data)
    data = np.where(data >= box, 0.0, data)
    pairs = cKDTree(data, boxsize=box).query_pairs(domain.min_move * (1 - _REL), output_type="ndarray")
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)


def _arrival_violations(
    arrivals: np.ndarray, states: np.ndarray, terminal: np.ndarray, domain: Domain, tolerance: float | None
) -> list[str]:
    out = []
    ok = np.all(np.isfinite(arrivals), axis=1)
    if not ok.all():
        return [f"arrivals must be finite: {_ids(~ok)}"]
    if not np.array_equal(arrivals[0], states[0]):
        out.append("the root's arrival must be its state")
    tol = domain.min_move if tolerance is None else float(tolerance)
    gap = domain.space.distance(arrivals, states)
    far = gap > tol * (1 + _REL) + 1e-12
    if far.any():
        out.append(f"arrivals end farther than {tol:g} from their node: {_ids(far)} (up to {gap.max():.3g})")
    codes = np.asarray(domain.classify(arrivals), dtype=np.int64)
    wrong = codes != terminal
    if wrong.any():
        out.append(f"arrivals lie in another terminal class than their node: {_ids(wrong)}")
    return out


def _edge_violations(parent_states: np.ndarray, ends: np.ndarray, child: np.ndarray, domain: Domain) -> list[str]:
    out = []
    space = domain.space
    length = space.distance(parent_states, ends)
    short = length < domain.min_move * (1 - _REL)
    if short.any():
        out.append(f"edges move less than min_move={domain.min_move:g}: {_ids(child[short])}")
    limit = edge_limit(domain)
    if limit.bound is None:
        return out
    if limit.metric == "workspace":
        workspace = getattr(domain, "workspace", None)
        if workspace is None:
            return out
        length = np.linalg.norm(workspace(ends) - workspace(parent_states), axis=-1)
    long = length > limit.bound
    if long.any():
        out.append(
            f"edges longer than one extension ({limit.metric} distance up to {length.max():.6g} > "
            f"{limit.bound:.6g}: {limit.reason}): {_ids(child[long])}"
        )
    return out


def _experience_violations(
    tree: Any, states: np.ndarray, ends: np.ndarray, parents: np.ndarray, rewards: np.ndarray, terminal: np.ndarray
) -> list[str]:
    experience = getattr(tree, "experience", None)
    if experience is None:
        return []
    try:
        d = experience()
    except Exception as exc:  # a corrupt tree may break experience(): that is the violation
        return [f"tree.experience() raised {type(exc).__name__}: {exc}"]
    child = np.arange(1, len(states))
    want: Sequence[tuple[str, Any, np.ndarray]] = (
        ("states", d.states, states[parents[child]]),
        ("next_states", d.next_states, ends[child]),
        ("rewards", d.rewards, rewards[child]),
        ("terminal", d.terminal, terminal[child] != Terminal.NONE),
    )
    out = []
    for name, got, expected in want:
        got = np.asarray(got)
        if got.shape != expected.shape or not np.array_equal(got, expected):
            out.append(f"D's {name} do not match the edges (parent state, arrival, reward, terminal)")
    return out


def result_violations(result: Result) -> list[str]:
    """Every broken invariant of an RRTPI result: each iteration's tree, V, the records.

    Checks ``tree_violations`` on every tree (with the result's domain), that V is finite at
    every node of its tree, that each tree has ``samples + 1`` nodes, and that the per
    iteration lists agree in length and the recorded path lengths are finite.
    """
    out: list[str] = []
    n = len(result.trees)
    if not (len(result.values) == len(result.history) == len(result.stats) == n):
        out.append(
            f"the result holds {n} trees, {len(result.values)} value functions, "
            f"{len(result.history)} records and {len(result.stats)} stats: one of each per iteration"
        )
    samples = result.config.get("samples")
    for i, tree in enumerate(result.trees):
        tag = f"iteration {i + 1}: "
        out.extend(tag + v for v in tree_violations(tree, result.domain))
        if isinstance(samples, int) and len(tree) != samples + 1:
            out.append(f"{tag}the tree has {len(tree)} nodes, not samples + 1 = {samples + 1}")
        if i < len(result.values):
            try:
                v = np.asarray(result.values[i](np.asarray(tree.states, dtype=float)), dtype=float)
            except Exception as exc:  # noqa: BLE001 - a broken V is the violation
                out.append(f"{tag}V cannot be evaluated at the tree's states: {type(exc).__name__}: {exc}")
            else:
                if v.shape != (len(tree),) or not np.all(np.isfinite(v)):
                    out.append(
                        f"{tag}V must be finite at every node, got {np.count_nonzero(~np.isfinite(v))} non-finite"
                    )
        if i < len(result.history):
            record = result.history[i]
            if record.tree_size != len(tree):
                out.append(f"{tag}the record's tree_size {record.tree_size} is not the tree's {len(tree)} nodes")
            if not math.isfinite(record.best_path_length) or record.best_path_length < 0:
                out.append(f"{tag}the best path length must be finite and >= 0, got {record.best_path_length}")
    return out
