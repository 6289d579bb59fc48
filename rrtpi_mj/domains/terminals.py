"""Terminal detectors: where a simulated motion first becomes terminal (a goal or a hazard), and how.

A robot owns one ``TerminalDetector``. ``stop(path)`` reads the physics substeps of a batch of
motions (planning states) and says where each first becomes terminal; ``classify(states)``
gives the terminal kind of single states. Two implementations:

* ``RegionTerminals``: analytic regions (Box, Capsule, Disc) tested on a point that the
  planning state maps to (the identity for the point mass). Exact on the straight chord
  between two substeps' points; the entry is interpolated between them.
* ``GeomTerminals``: the model's own geometry, and the one place that decides what an arm
  may not do. A state is a HAZARD when a robot geom comes closer than the clearance to a
  hazard geom, or two robot geoms that may not touch penetrate (self-collision, minus an
  allowed-collision matrix), as MuJoCo's collision detection finds it (``mj_collision`` on a
  detection twin of the model, see below), and a GOAL when a site of the robot lies inside the
  goal ball. Every substep is tested; a motion stops at the first substep that is terminal.
  ``contacts(state)`` and ``explain(state)`` say which pair touched.
"""

from __future__ import annotations

import abc
import fnmatch
import functools
import os
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from rrtpi_mj.compiled import geom_bounds
from rrtpi_mj.domains.base import Terminal, first_region_entry, padded_bounds
from rrtpi_mj.domains.joints import JointGroup
from rrtpi_mj.errors import ConfigurationError, ModelError
from rrtpi_mj.regions import Region
from rrtpi_mj.validation import finite_float, vector3

__all__ = [
    "ALLOWED_REASONS",
    "CLEARANCE",
    "SELF_CLEARANCE",
    "CheckedPair",
    "Contact",
    "GeomTerminals",
    "RegionTerminals",
    "Stop",
    "TerminalDetector",
    "add_safety_options",
    "checked_clearance",
    "match_geoms",
    "parse_allow",
    "safety_overrides",
]

_GOAL, _HAZARD = int(Terminal.GOAL), int(Terminal.HAZARD)


class Stop(NamedTuple):
    """Where a batch of motions ends.

    Attributes:
        next_states: (B, d) the first terminal state of each motion, or its last state.
        codes: (B,) int8 Terminal codes of the next states.
        segment: (B,) the substep segment path[j] -> path[j+1] on which the motion became
            terminal (its end, path[j+1], for a detector that tests substeps), -1 where the
            motion stayed free.
    """

    next_states: np.ndarray
    codes: np.ndarray
    segment: np.ndarray


class TerminalDetector(abc.ABC):
    """Says where simulated motions first become terminal, and the terminal kind of states."""

    @abc.abstractmethod
    def stop(self, path: np.ndarray) -> Stop:
        """Where each motion ends: its first terminal state, or its last state.

        Args:
            path: (B, K, d) planning states along each motion (K >= 2), first the start.
        """

    @abc.abstractmethod
    def classify(self, states: np.ndarray) -> np.ndarray:
        """(N,) int8 Terminal codes of (N, d) planning states."""

    def explain(self, state: ArrayLike) -> str:
        """What makes one state (d,) a hazard, for messages (e.g. which geoms touch); "" when
        the detector cannot say or the state is no hazard."""
        return ""

    def config(self) -> dict[str, object]:
        return {"type": type(self).__name__}


# -- analytic regions --------------------------------------------------------------------------


class RegionTerminals(TerminalDetector):
    """Analytic goal and hazard regions, tested on the point each planning state maps to.

    Args:
        goal: the goal region.
        hazards: the hazard regions.
        point: maps planning states (..., d) to the points (..., 2) the regions are drawn in;
            None for the identity (a planar point robot).

    The goal wins ties in ``classify`` (a state in both is a goal). ``stop`` is exact on the
    straight chord between every two substeps' points; where ``point`` is not the identity its
    image of the chord is slightly curved, so an entry whose interpolated state falls outside
    the region (the chord only grazes it) is no entry and the search goes on.
    """

    def __init__(
        self,
        goal: Region,
        hazards: Sequence[Region],
        point: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self.goal = goal
        self.hazards = tuple(hazards)
        self._point = point

    @property
    def regions(self) -> list[tuple[Region, Terminal]]:
        """Every terminal region with its kind, the goal first."""
        return [(self.goal, Terminal.GOAL), *((h, Terminal.HAZARD) for h in self.hazards)]

    def points(self, states: np.ndarray) -> np.ndarray:
        """(..., 2) the points where the regions are tested."""
        states = np.asarray(states, dtype=float)
        return states if self._point is None else np.asarray(self._point(states), dtype=float)

    def classify_points(self, points: np.ndarray) -> np.ndarray:
        """(N,) int8 Terminal codes of points (N, 2); the goal wins ties."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        codes = np.zeros(len(points), dtype=np.int8)
        for region, code in reversed(self.regions):
            codes[region.contains(points)] = code
        return codes

    def classify(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=float)
        return self.classify_points(self.points(states.reshape(-1, states.shape[-1])))

    def stop(self, path: np.ndarray) -> Stop:
        """See ``TerminalDetector.stop``. A terminal next state is interpolated between the two
        substeps whose chord enters the region, and always classifies as that region."""
        path = np.asarray(path, dtype=float)
        next_states, codes, segments, grazed = self._first_entry(path)
        for row in np.flatnonzero(grazed >= 0):  # rare: search the rest of that motion
            offset = 0
            segment = int(grazed[row])
            while segment >= 0 and path.shape[1] - (offset + segment + 1) >= 2:
                offset += segment + 1
                state, code, seg, graze = self._first_entry(path[row : row + 1, offset:])
                next_states[row], codes[row], segment = state[0], code[0], int(graze[0])
                segments[row] = offset + seg[0] if seg[0] >= 0 else -1
        return Stop(next_states, codes, segments)

    @functools.cached_property
    def _region_boxes(self) -> np.ndarray:
        """(R, 2, 2) every region's bounding box (lo, hi), in ``regions`` order."""
        return np.array([padded_bounds(region) for region, _ in self.regions]).reshape(-1, 2, 2)

    def _first_entry(self, path: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One pass of ``stop``: next states, codes, entry segments, grazed segments."""
        points = self.points(path)
        # Most motions are far from every region: find those whose bounding box meets one, in
        # one vectorised test, and run the exact tests on them alone.
        boxes = self._region_boxes
        lo, hi = np.fmin.reduce(points, axis=1), np.fmax.reduce(points, axis=1)  # NaN-tolerant
        near = np.all((hi[:, None, :] > boxes[None, :, 0, :]) & (lo[:, None, :] < boxes[None, :, 1, :]), axis=2)
        near_rows = np.flatnonzero(near.any(axis=1))
        n = len(path)
        next_states = path[:, -1].copy()
        codes = np.zeros(n, dtype=np.int8)
        segments = np.full(n, -1)
        grazed = np.full(n, -1)
        if len(near_rows):
            sub = self._exact_entry(path[near_rows], points[near_rows])
            next_states[near_rows], codes[near_rows], segments[near_rows], grazed[near_rows] = sub
        return next_states, codes, segments, grazed

    def _exact_entry(
        self, path: np.ndarray, points: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        regions = self.regions
        # Region i is coded i + 1, so that the check below tests the very region entered.
        entry = first_region_entry(points, [r for r, _ in regions], list(range(1, len(regions) + 1)))
        kinds = np.array([0, *(int(c) for _, c in regions)], dtype=np.int8)
        rows = np.arange(len(path))
        seg = np.maximum(entry.segment, 0)
        p0, p1 = path[rows, seg], path[rows, seg + 1]
        stop = p0 + entry.t[:, None] * (p1 - p0)
        hit = entry.segment >= 0
        ok = hit.copy()
        if self._point is not None and hit.any():  # a bent map: check the state itself
            stop_points = self.points(stop)
            for i, (region, _) in enumerate(regions):
                mine = hit & (entry.code == i + 1)
                ok[mine] = region.contains(stop_points[mine])
        next_states = np.where(ok[:, None], stop, path[:, -1])
        codes = np.where(ok, kinds[entry.code], 0).astype(np.int8)
        grazed = np.where(hit & ~ok, entry.segment, -1)
        return next_states, codes, np.where(ok, entry.segment, -1), grazed

    def config(self) -> dict[str, object]:
        return {
            "type": type(self).__name__,
            "goal": self.goal.to_dict(),
            "hazards": [h.to_dict() for h in self.hazards],
        }


# -- MuJoCo geometry ---------------------------------------------------------------------------


def match_geoms(spec_or_model: mujoco.MjSpec | mujoco.MjModel, patterns: Sequence[str], what: str) -> tuple[str, ...]:
    """The geom names matching each pattern: an exact name, else a prefix, else a glob (``shelf_*``).

    Raises:
        ModelError: naming every pattern that matches no geom, with the geoms there are.
    """
    names = _geom_names(spec_or_model)
    out: list[str] = []
    missing = []
    for pattern in patterns:
        pattern = str(pattern)
        if pattern in names:
            found = [pattern]
        else:
            found = [n for n in names if n.startswith(pattern)] or fnmatch.filter(names, pattern)
        if not found:
            missing.append(pattern)
        out.extend(n for n in found if n not in out)
    if missing:
        shown = ", ".join(repr(n) for n in names[:30]) + (f", ... ({len(names)} in all)" if len(names) > 30 else "")
        raise ModelError(f"no geom matches {what} {missing} (a name, a prefix or a glob); the named geoms are {shown}")
    return tuple(out)


def _geom_names(spec_or_model: mujoco.MjSpec | mujoco.MjModel) -> list[str]:
    if isinstance(spec_or_model, mujoco.MjSpec):
        return [g.name for g in spec_or_model.geoms if g.name]
    return [spec_or_model.geom(i).name for i in range(spec_or_model.ngeom) if spec_or_model.geom(i).name]


#: the default clearance of the arms (metres): a state closer than this to a hazard geom is a
#: HAZARD. See docs/adding-a-robot.md ("Self-collision and clearance") for why 5 mm.
CLEARANCE = 0.005
#: the self-collision threshold (metres): two robot geoms of a checked pair closer than this
#: (signed distance) are a HAZARD; 0: they may touch but not penetrate
SELF_CLEARANCE = 0.0
#: the largest clearance accepted, metres: beyond it every state of a table-top arm is a hazard
MAX_CLEARANCE = 10.0

#: why a pair of geoms is not checked (``GeomTerminals.allowed``)
ALLOWED_REASONS = {
    "adjacent": "parent and child bodies",
    "exclude": "the model's <exclude>",
    "reference": "in contact at the reference pose (the start)",
    "user": "allowed by the user",
}


class CheckedPair(NamedTuple):
    """A pair of geoms the detector checks.

    Attributes:
        geom1, geom2: the geoms' names (the robot geom first in a hazard pair).
        kind: "hazard" (a robot geom and a hazard geom) or "self" (two robot geoms).
        required: metres: the pair is a HAZARD when its signed distance is below this
            (the clearance, or the self-collision threshold, or a larger MJCF margin of either geom).
    """

    geom1: str
    geom2: str
    kind: str
    required: float


class Contact(NamedTuple):
    """A checked pair closer than it must be, at one state (``GeomTerminals.contacts``).

    Attributes:
        geom1, geom2: the geoms' names.
        kind: "hazard" or "self".
        distance: their signed distance, metres (negative: they penetrate), as MuJoCo's
            collision detection gives it.
        required: the distance they must keep, metres.
    """

    geom1: str
    geom2: str
    kind: str
    distance: float
    required: float

    def describe(self) -> str:
        """``"link1 x link3 at -2.1 mm"``, with the required distance when it is not 0."""
        text = f"{self.geom1} x {self.geom2} at {1e3 * self.distance:.1f} mm"
        if self.required > 0:
            what = "clearance" if self.kind == "hazard" else "required distance"
            text += f" (the {what} is {1e3 * self.required:.1f} mm)"
        return text


def parse_allow(value: object, what: str = "allow") -> tuple[tuple[str, str], ...]:
    """Allowed pairs from ``[("a", "b"), ...]`` or a string ``"a:b, c:d"`` (the command line's).

    Raises:
        ConfigurationError: an item that is not a pair of non-empty names.
    """
    if value is None:
        return ()
    if isinstance(value, str):
        items: list[object] = [part.strip() for part in value.split(",") if part.strip()]
    else:
        try:
            items = list(value)  # type: ignore[call-overload]
        except TypeError:
            raise ConfigurationError(f"{what} takes pairs of geom names, e.g. [('a', 'b')]; got {value!r}") from None
    out: list[tuple[str, str]] = []
    for item in items:
        if isinstance(item, str):
            parts = [p.strip() for p in item.split(":")]
        else:
            try:
                parts = [str(p).strip() if isinstance(p, str) else p for p in item]  # type: ignore[attr-defined]
            except TypeError:
                parts = []
        if len(parts) != 2 or not all(isinstance(p, str) and p for p in parts):
            example = "--allow link1:link3" if what.startswith("--") else "[('link1', 'link3')]"
            raise ConfigurationError(
                f"{what} takes pairs of geom names (names, prefixes or globs), e.g. {example}; got {item!r}"
            )
        out.append((parts[0], parts[1]))
    return tuple(out)


def checked_clearance(value: object, what: str = "clearance") -> float:
    """A clearance in metres: finite, >= 0 and at most MAX_CLEARANCE.

    Raises:
        ConfigurationError: saying what is wrong.
    """
    number = finite_float(value, what)
    if not 0 <= number <= MAX_CLEARANCE:
        raise ConfigurationError(f"{what} must be a distance in metres in [0, {MAX_CLEARANCE:g}], got {value!r}")
    return number


def add_safety_options(group: Any) -> None:
    """Add ``--clearance``, ``--no-self-collision`` and ``--allow`` to an arm's command-line group
    (their constructor arguments come back from ``safety_overrides``)."""
    group.add_argument(
        "--clearance",
        type=float,
        default=None,
        metavar="METRES",
        help=f"the distance every link keeps from every hazard geom, metres (default {CLEARANCE:g}; a larger "
        "MJCF margin on a geom counts instead; 0: links may touch hazards)",
    )
    group.add_argument(
        "--no-self-collision",
        action="store_true",
        help="do not check the robot's links against each other (default: checked, except parent and child "
        "bodies, the model's <exclude>s, pairs already touching at the start and --allow)",
    )
    group.add_argument(
        "--allow",
        action="append",
        default=None,
        metavar="GEOM:GEOM[,...]",
        help="a pair of geoms never checked (names, prefixes or globs), e.g. --allow link1:link3; may be repeated",
    )


def safety_overrides(args: Any) -> dict[str, Any]:
    """The constructor arguments that ``add_safety_options``' options give (none when unset).

    Raises:
        ConfigurationError: a bad --clearance or --allow, in the command line's words.
    """
    out: dict[str, Any] = {}
    if getattr(args, "clearance", None) is not None:
        out["clearance"] = checked_clearance(args.clearance, "--clearance")
    if getattr(args, "no_self_collision", False):
        out["self_collision"] = False
    texts = getattr(args, "allow", None)
    if texts:
        out["allow"] = [list(pair) for text in texts for pair in parse_allow(text, "--allow")]
    return out


class GeomTerminals(TerminalDetector):
    """Terminals from the model's geometry, found by MuJoCo's collision detection.

    A planning state is set into the model (the planned joints at the state, every other
    joint at ``hold``), its kinematics computed (``mj_kinematics``) and its contacts found
    (``mj_collision``). It is a HAZARD when a checked pair of geoms is closer than it must be
    (signed distance, as MuJoCo computes it), else a GOAL when ``site`` lies strictly within
    ``target_radius`` of ``target``. A hazard wins over the goal: a link in an obstacle is a
    collision whatever the site does. The checked pairs (``pairs``):

    * **robot x hazard**: every robot geom with every hazard geom, at least ``clearance``
      metres apart (or the larger MJCF ``margin`` of either geom, which is so honoured);
    * **robot x robot** (``self_collision``): two robot geoms on bodies that move relative to
      each other, at least ``self_clearance`` apart (0: they may touch, not penetrate), except
      the allowed pairs, built the way MoveIt builds its allowed-collision matrix
      (``allowed``, with the reason): geoms on parent and child bodies (``"adjacent"``, as
      MuJoCo's own parent filter: bodies welded together count as one), the model's own
      ``<exclude>`` body pairs (``"exclude"``), pairs already closer than their threshold at
      the ``reference`` pose, the start (``"reference"``), and the pairs the user names
      (``allow``, which also lifts robot x hazard pairs: ``"user"``).

    Geoms that no planned joint moves relative to each other are never checked (their
    distance never changes): two static geoms, or two geoms that only held joints separate
    (the Jaco's fingers among themselves). The robot's geoms include those of its static base
    (the bodies between the world and the first moving body), checked against the moving links.

    Detection runs on a twin of the model, compiled from a copy of its spec, so the model's
    dynamics are never changed (dm_control's reacher, which disables contacts, keeps them
    disabled in physics and is still checked against every link): contacts are enabled (with
    MuJoCo's native convex collision, which models such as dm_control's Jaco switch off), the
    model's ``<pair>`` and ``<exclude>`` elements are replaced, and only the checked pairs can
    produce a contact, each with its required distance as its margin, so that MuJoCo reports a
    contact exactly when a checked pair is too close. Robot x hazard pairs go through MuJoCo's
    broad and mid phase (robot geoms contype 1 / conaffinity 0, hazard geoms 0 / 1, each hazard
    geom's margin its required distance); the others are explicit ``<pair>`` elements with that
    margin (and a body pair with some allowed robot x hazard pairs gets an ``<exclude>`` and
    explicit pairs for the rest).

    Before MuJoCo, a compiled first pass (``bounds``, ``rrtpi_mj.compiled.geom_bounds``) proves
    most states free with the geoms' oriented bounding boxes, and only the others go to MuJoCo;
    it never changes a code (a proved code is the one MuJoCo gives; ``classify_each`` is MuJoCo
    alone, the reference). Setting ``bounds`` to None leaves every state to MuJoCo.

    Args:
        spec: the robot's MjSpec (as compiled into its physics model; not modified).
        joints: the planned joints (in the compiled model, whose ids the twin shares).
        hazards: hazard geoms: names, prefixes or globs (see ``match_geoms``).
        site: the site that must reach the goal.
        target: (3,) the goal ball's centre, metres.
        target_radius: its radius, metres, > 0.
        hold: (nq,) the qpos of the joints that are not planned (default: the model's qpos0).
        robot_geoms: the robot's geoms (names, prefixes or globs); default: every geom with
            a non-zero contype or conaffinity on a body that a planned joint moves, and on the
            static bodies between the world and those. A hazard pattern may not match one of
            these (say what you mean: drop it from the hazards, since self-collision already
            keeps the links apart; or give ``robot_geoms`` yourself: a geom in both lists is a
            robot geom and an obstacle for the other robot geoms, one left out of
            ``robot_geoms`` an obstacle only).
        where: the model's name in messages.
        self_collision: check robot x robot pairs (default True).
        clearance: metres a robot geom must keep from every hazard geom (default 0).
        allow: pairs of geoms never checked: (name, name) pairs, each a name, prefix or glob.
        reference: the planning state whose contacts are allowed (default: qpos0's).
        self_clearance: metres two robot geoms of a checked pair must keep (default
            SELF_CLEARANCE, 0).

    Raises:
        ModelError: a hazard pattern, an allowed pair or the site matches nothing, or no robot
            geom is found.
        ConfigurationError: a bad target, radius, clearance or allowed pair, or a moving geom
            named a hazard without ``robot_geoms``.
    """

    def __init__(
        self,
        spec: mujoco.MjSpec,
        joints: JointGroup,
        *,
        hazards: Sequence[str],
        site: str,
        target: ArrayLike,
        target_radius: float,
        hold: np.ndarray | None = None,
        robot_geoms: Sequence[str] | None = None,
        where: str = "the model",
        self_collision: bool = True,
        clearance: float = 0.0,
        allow: Sequence[Sequence[str]] | str = (),
        reference: ArrayLike | None = None,
        self_clearance: float = SELF_CLEARANCE,
    ) -> None:
        base = spec.copy()
        _name_bodies(base)
        model = base.compile()
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site) < 0:
            sites = [model.site(i).name for i in range(model.nsite) if model.site(i).name]
            raise ModelError(f"{where} has no site named {site!r}; its sites are {sites or 'none'}")
        self.target = vector3(target, "target")
        radius = float(target_radius)
        if not np.isfinite(radius) or radius <= 0:
            raise ConfigurationError(f"target_radius must be a positive number of metres, got {target_radius!r}")
        self.target_radius = radius
        self.site = site
        self.joints = joints
        self.self_collision = bool(self_collision)
        self.clearance = checked_clearance(clearance)
        self.self_clearance = checked_clearance(self_clearance, "self_clearance")
        hold_qpos = model.qpos0.copy() if hold is None else np.asarray(hold, dtype=float).reshape(model.nq)
        self._hold = hold_qpos

        hazard_names = match_geoms(model, list(hazards), "hazard(s)") if len(hazards) else ()
        moves = _moving_bodies(model, joints)
        robot_names = self._robot_geoms(model, moves, robot_geoms, hazard_names, where)
        self.hazard_geoms = hazard_names
        self.robot_geoms = robot_names
        user = self._user_pairs(model, parse_allow(allow), set(robot_names) | set(hazard_names))
        ref = hold_qpos.copy()
        if reference is not None:
            state = np.asarray(reference, dtype=float).reshape(-1)
            if state.shape == (joints.dim,) and np.all(np.isfinite(state)):
                ref[joints.qpos_adr] = state
        pairs, allowed = self._pairs(base, model, moves, user, ref)
        self.pairs = tuple(pairs)
        #: the pairs of robot geoms (and user-named pairs) that are not checked: pair -> reason
        #: (a key of ALLOWED_REASONS)
        self.allowed = allowed
        twin = self._twin(base, model, pairs)
        # One twin serves both paths: the Python loop only runs mj_kinematics and mj_collision
        # on it, which its sensors and solver settings do not touch.
        self._model = _sensor_twin(twin, site)
        self._data = mujoco.MjData(self._model)
        self._site_id = self._model.site(site).id
        self._pair_kind = {frozenset((p.geom1, p.geom2)): p for p in pairs}
        self._batch_datas: list[mujoco.MjData] | None = None
        #: the compiled first pass of ``classify`` and ``stop`` (None: this model's joints have no
        #: compiled kinematics; every state goes to MuJoCo)
        self.bounds = geom_bounds.bounds_model(
            self._model, self._data, hold_qpos, joints.qpos_adr, self._site_id, self.target, radius
        )

    # -- which geoms and pairs ---------------------------------------------------------------------

    @staticmethod
    def _robot_geoms(
        model: mujoco.MjModel,
        moves: np.ndarray,
        patterns: Sequence[str] | None,
        hazards: Sequence[str],
        where: str,
    ) -> tuple[str, ...]:
        if patterns is not None:
            return match_geoms(model, list(patterns), "robot geom(s)")
        # the static bodies between the world and the moving ones: the arm's base
        base = np.zeros(model.nbody, bool)
        for body in np.flatnonzero(moves):
            parent = int(model.body_parentid[body])
            while parent > 0 and not moves[parent]:
                base[parent] = True
                parent = int(model.body_parentid[parent])
        found: list[str] = []
        unnamed = 0
        for g in range(model.ngeom):
            collides = model.geom_contype[g] != 0 or model.geom_conaffinity[g] != 0
            geom_body = int(model.geom_bodyid[g])
            if not collides or not (moves[geom_body] or base[geom_body]):
                continue
            name = model.geom(g).name
            if name:
                found.append(name)
            elif moves[geom_body]:
                unnamed += 1
        if unnamed or not any(moves[model.geom(n).bodyid[0]] for n in found):
            why = f"{unnamed} of them have no name" if unnamed else "none has a non-zero contype or conaffinity"
            raise ModelError(
                f"{where}: cannot take the robot's collision geoms from the bodies the planned joints move ({why}); "
                "name the geoms and pass robot_geoms=[...]"
            )
        moving_hazards = [h for h in hazards if moves[model.geom(h).bodyid[0]] and h in found]
        if moving_hazards:
            what = (
                f"hazard geom(s) {moving_hazards} move with the planned joints: they are the robot's own geoms, which "
                "self-collision already keeps apart"
            )
            raise ConfigurationError(
                f"{what} (self_collision=True). Drop them from the hazards, or name the robot's geoms yourself "
                "(robot_geoms=[...]): a geom in both lists is a robot geom and an obstacle for the others, one left "
                "out of robot_geoms an obstacle only",
                cli=f"{what}. Drop them from --hazards (--allow GEOM:GEOM lifts a pair of links that may touch)",
            )
        hazard_set = set(hazards)
        return tuple(n for n in found if n not in hazard_set)  # a static base geom named a hazard is a hazard

    @staticmethod
    def _user_pairs(
        model: mujoco.MjModel, patterns: Sequence[tuple[str, str]], checked: set[str]
    ) -> set[frozenset[str]]:
        out: set[frozenset[str]] = set()
        for a, b in patterns:
            try:
                first, second = match_geoms(model, [a], "allow"), match_geoms(model, [b], "allow")
            except ModelError as exc:
                raise ModelError(str(exc), cli=str(exc).replace("allow", "--allow", 1)) from None
            pairs = {frozenset((x, y)) for x in first for y in second if x != y and (x in checked or y in checked)}
            if not pairs:
                why = (
                    f"({a!r}, {b!r}), which matches no pair of a robot geom with a robot or hazard geom; "
                    f"the robot and hazard geoms are {sorted(checked)}"
                )
                raise ConfigurationError(f"allow names {why}", cli=f"--allow names {why}")
            out |= pairs
        return out

    def _pairs(
        self,
        spec: mujoco.MjSpec,
        model: mujoco.MjModel,
        moves: np.ndarray,
        user: set[frozenset[str]],
        reference: np.ndarray,
    ) -> tuple[list[CheckedPair], dict[tuple[str, str], str]]:
        """The checked pairs, and the allowed ones with their reason (the allowed-collision matrix)."""
        robot, hazard = self.robot_geoms, self.hazard_geoms
        hazard_set, robot_set = set(hazard), set(robot)
        group = _rigid_groups(model, self.joints)
        weld = model.body_weldid
        weld_parent = weld[model.body_parentid[weld]]
        excluded = {frozenset(divmod(int(s), 1 << 16)) for s in model.exclude_signature}
        geom_id = {n: model.geom(n).id for n in (*robot, *hazard)}
        body = {n: int(model.geom_bodyid[g]) for n, g in geom_id.items()}
        margin = {n: float(model.geom_margin[g]) for n, g in geom_id.items()}

        allowed: dict[tuple[str, str], str] = {}
        checked: list[CheckedPair] = []
        candidates: list[tuple[str, str, str]] = []
        seen: set[frozenset[str]] = set()
        for r in robot:
            for other, kind in [*((h, "hazard") for h in hazard), *((q, "self") for q in robot)]:
                key = frozenset((r, other))
                if r == other or key in seen:
                    continue
                if kind == "self" and (other in hazard_set or r in hazard_set):
                    kind = "hazard"  # a robot geom that is also an obstacle keeps the clearance
                if kind == "self" and not self.self_collision:
                    continue
                seen.add(key)
                b1, b2 = body[r], body[other]
                if weld[b1] == weld[b2] or (kind == "self" and group[b1] == group[b2]):
                    # welded together (MuJoCo never collides them), or two robot geoms that no
                    # planned joint moves apart: their distance never changes
                    continue
                if key in user:
                    allowed[(r, other)] = "user"
                    continue
                if r in robot_set and other in robot_set:
                    if weld[b1] == weld_parent[b2] or weld[b2] == weld_parent[b1]:
                        allowed[(r, other)] = "adjacent"
                        continue
                    if frozenset((b1, b2)) in excluded:
                        allowed[(r, other)] = "exclude"
                        continue
                candidates.append((r, other, kind))
        required = {
            (a, b): max(self.clearance if kind == "hazard" else self.self_clearance, margin[a], margin[b])
            for a, b, kind in candidates
        }
        touching = self._touching(spec, [(a, b, required[(a, b)]) for a, b, k in candidates if k == "self"], reference)
        for a, b, kind in candidates:
            if kind == "self" and frozenset((a, b)) in touching:
                allowed[(a, b)] = "reference"
                continue
            checked.append(CheckedPair(a, b, kind, required[(a, b)]))
        return checked, allowed

    @staticmethod
    def _touching(
        spec: mujoco.MjSpec, pairs: Sequence[tuple[str, str, float]], qpos: np.ndarray
    ) -> set[frozenset[str]]:
        """The pairs already closer than their required distance at ``qpos``, found by the same
        collision code as the detector's (a twin with these pairs alone)."""
        if not pairs:
            return set()
        probe = spec.copy()
        _detection_options(probe)
        for geom in probe.geoms:
            geom.contype = 0
            geom.conaffinity = 0
        for a, b, required in pairs:
            _add_pair(probe, a, b, required)
        model = probe.compile()
        data = mujoco.MjData(model)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        return {frozenset((model.geom(int(c.geom[0])).name, model.geom(int(c.geom[1])).name)) for c in data.contact}

    def _twin(self, spec: mujoco.MjSpec, model: mujoco.MjModel, pairs: Sequence[CheckedPair]) -> mujoco.MjSpec:
        """The detection twin: only ``pairs`` can produce a contact, each with its required distance
        as its margin (see the class docstring)."""
        twin = spec.copy()
        _detection_options(twin)
        robot_only = set(self.robot_geoms) - set(self.hazard_geoms)
        obstacles = set(self.hazard_geoms) - set(self.robot_geoms)
        own_margin = {g.name: float(g.margin) for g in twin.geoms}
        for geom in twin.geoms:
            geom.contype = 1 if geom.name in robot_only else 0
            geom.conaffinity = 1 if geom.name in obstacles else 0
            geom.condim = 1
            geom.margin = own_margin[geom.name] if geom.name in robot_only else 0.0
            if geom.conaffinity:
                geom.margin = max(self.clearance, own_margin[geom.name])
        # The robot x hazard pairs that MuJoCo's broad phase (bitmasks, the parent filter) would
        # produce in the twin, by body pair.
        ids = {n: model.geom(n).id for n in (*self.robot_geoms, *self.hazard_geoms)}

        def body_of(name: str) -> int:
            return int(model.geom_bodyid[ids[name]])

        dynamic: dict[tuple[int, int], set[frozenset[str]]] = {}
        for r in robot_only:
            for h in obstacles:
                b1, b2 = body_of(r), body_of(h)
                if not geom_bounds.filters_body_pair(model, b1, b2):
                    dynamic.setdefault((min(b1, b2), max(b1, b2)), set()).add(frozenset((r, h)))
        wanted = {frozenset((p.geom1, p.geom2)) for p in pairs}
        broad: set[frozenset[str]] = set()
        for (b1, b2), found in dynamic.items():
            if found <= wanted:
                broad |= found
            else:  # some of this body pair's pairs are allowed: check the rest explicitly
                exclude = twin.add_exclude()
                exclude.bodyname1 = model.body(b1).name
                exclude.bodyname2 = model.body(b2).name
        for pair in pairs:
            if frozenset((pair.geom1, pair.geom2)) not in broad:
                _add_pair(twin, pair.geom1, pair.geom2, pair.required)
        return twin

    # -- classification ------------------------------------------------------------------------------

    @property
    def hold(self) -> np.ndarray:
        """(nq,) the qpos of the joints that are not planned."""
        return self._hold.copy()

    def _set(self, state: np.ndarray) -> None:
        data = self._data
        data.qpos[:] = self._hold
        data.qpos[self.joints.qpos_adr] = state
        mujoco.mj_kinematics(self._model, data)

    def _code(self) -> int:
        """The Terminal code of the state set in the twin's data: in the twin every contact is a
        checked pair closer than it must be."""
        data = self._data
        mujoco.mj_collision(self._model, data)
        if data.ncon:
            return _HAZARD
        offset = data.site_xpos[self._site_id] - self.target
        return _GOAL if float(offset @ offset) < self.target_radius**2 else 0

    #: from this many states on, ``classify`` runs in C (``mujoco.rollout`` of the sensor twin,
    #: over every core) instead of a Python loop of mj_kinematics + mj_collision
    BATCH = 32
    #: from this many states on, the batch is spread over every core
    THREADED = 512
    #: ``stop``: unsettled substeps of a motion MuJoCo checks per round
    STOP_CHUNK = 4

    def classify(self, states: np.ndarray) -> np.ndarray:
        """See ``TerminalDetector.classify``: the oriented-box first pass (``bounds``) settles the
        states it can prove free (``rrtpi_mj.compiled.geom_bounds``), MuJoCo's collision detection
        the rest; the codes are MuJoCo's either way (``classify_each`` is the reference)."""
        states = np.asarray(states, dtype=float).reshape(-1, self.joints.dim)
        if self.bounds is None:
            return self._exact(states)
        codes = self._certified(states)
        unsure = np.flatnonzero(codes < 0)
        if len(unsure):
            codes[unsure] = self._exact(states[unsure])
        return codes

    def _certified(self, states: np.ndarray) -> np.ndarray:
        """(N,) int8: 0 or GOAL where the boxes prove it, ``geom_bounds.UNCERTAIN`` elsewhere."""
        codes = np.empty(len(states), dtype=np.int8)
        geom_bounds.certify_rows(self.bounds, np.ascontiguousarray(states, dtype=float), codes)
        return codes

    def _exact(self, states: np.ndarray) -> np.ndarray:
        """MuJoCo's codes: in C over a batch (``_batch_codes``), or one state at a time."""
        if len(states) >= self.BATCH:
            return self._batch_codes(states)
        return self.classify_each(states)

    def classify_each(self, states: np.ndarray) -> np.ndarray:
        """``classify`` one state at a time (mj_kinematics and mj_collision in a Python loop): the
        reference the batched path is tested against."""
        states = np.asarray(states, dtype=float).reshape(-1, self.joints.dim)
        codes = np.zeros(len(states), dtype=np.int8)
        for i, state in enumerate(states):
            self._set(state)
            codes[i] = self._code()
        return codes

    def _batch_codes(self, states: np.ndarray) -> np.ndarray:
        """Terminal codes of many states in C: one ``mujoco.rollout`` step of the sensor twin from
        each state, whose sensors (computed at the step's start state) say whether any contact
        was found (every contact in the twin is a checked pair too close) and where the site is."""
        from mujoco import rollout

        model = self._model
        if self._batch_datas is None:
            cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
            self._batch_datas = [mujoco.MjData(model) for _ in range(max(1, cores or 1))]
            data = mujoco.MjData(model)
            data.qpos[:] = self._hold
            self._template = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
            mujoco.mj_getState(model, data, self._template, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        offset = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
        init = np.tile(self._template, (len(states), 1))
        init[:, offset + self.joints.qpos_adr] = states
        # Threads pay off from a few hundred states on; a smaller batch runs on one MjData.
        threaded = len(states) >= self.THREADED and len(self._batch_datas) > 1
        datas = self._batch_datas if threaded else self._batch_datas[0]
        controls = np.zeros((len(states), 1, model.nu))
        _, sensors = rollout.rollout(model, datas, init, controls, nstep=1, persistent_pool=threaded)
        found, site = sensors[:, 0, 0], sensors[:, 0, 2:5]
        goal = np.sum((site - self.target) ** 2, axis=1) < self.target_radius**2
        return np.where(found > 0, _HAZARD, np.where(goal, _GOAL, 0)).astype(np.int8)

    def stop(self, path: np.ndarray) -> Stop:
        """See ``TerminalDetector.stop``: the substeps after the start are tested in order and the
        motion stops at the first terminal one (``segment`` is the step that reached it).

        In rounds, the oriented-box first pass (``geom_bounds.certify_ahead``) settles each
        motion's substeps in order up to its next ``STOP_CHUNK`` it cannot prove (or a proved
        terminal one), and MuJoCo checks those, so the substeps after a motion's first hazard
        are rarely certified and more rarely checked. The result is that of classifying every
        substep with MuJoCo.
        """
        path = np.asarray(path, dtype=float)
        n, k = path.shape[:2]
        next_states = path[:, -1].copy()
        codes = np.zeros(n, dtype=np.int8)
        segments = np.full(n, -1)
        if n == 0 or k < 2:
            return Stop(next_states, codes, segments)
        if self.bounds is None:
            substeps = self._exact(path[:, 1:].reshape(-1, path.shape[2])).reshape(n, k - 1)
        else:
            moves = np.ascontiguousarray(path[:, 1:], dtype=float)
            substeps = np.full((n, k - 1), geom_bounds.UNSCANNED, dtype=np.int8)
            scanned = np.zeros(n, dtype=np.int64)
            picks = np.empty((n, self.STOP_CHUNK), dtype=np.int64)
            rows = np.arange(n)
            while len(rows):
                # certify each motion up to its next STOP_CHUNK uncertain substeps (or a proved
                # terminal), then let MuJoCo tell those
                geom_bounds.certify_ahead(self.bounds, moves, rows, scanned, substeps, picks[: len(rows)])
                take = picks[: len(rows)] >= 0
                r, c = np.broadcast_to(rows[:, None], take.shape)[take], picks[: len(rows)][take]
                if len(r):
                    substeps[r, c] = self._exact(moves[r, c])
                # a motion is settled at its first terminal substep or at its end
                rows = rows[(scanned[rows] < k - 1) & ~(substeps[rows] > 0).any(axis=1)]
        hit = substeps > 0  # (an unscanned substep lies after the first terminal one)
        rows = np.flatnonzero(hit.any(axis=1))
        first = hit[rows].argmax(axis=1)
        next_states[rows] = path[rows, first + 1]
        codes[rows] = substeps[rows, first]
        segments[rows] = first
        return Stop(next_states, codes, segments)

    # -- what touched, and how far --------------------------------------------------------------------

    def contacts(self, state: ArrayLike) -> list[Contact]:
        """The checked pairs closer than they must be at one planning state (d,), the most
        violated first (smallest distance minus required distance): empty where it is no hazard."""
        self._set(np.asarray(state, dtype=float).reshape(self.joints.dim))
        data = self._data
        mujoco.mj_collision(self._model, data)
        closest: dict[frozenset[str], float] = {}
        for k in range(data.ncon):
            contact = data.contact[k]
            names = frozenset(self._model.geom(int(g)).name for g in contact.geom[:2])
            closest[names] = min(closest.get(names, np.inf), float(contact.dist))
        out = []
        for names, distance in closest.items():
            pair = self._pair_kind[names]
            out.append(Contact(pair.geom1, pair.geom2, pair.kind, distance, pair.required))
        return sorted(out, key=lambda c: c.distance - c.required)

    def explain(self, state: ArrayLike) -> str:
        """Which checked pair is too close at ``state``, e.g. ``"link1 x link3 at -2.1 mm"`` (and
        how many more), or "" where none is."""
        found = self.contacts(state)
        if not found:
            return ""
        more = f" and {len(found) - 1} more pair{'s' if len(found) > 2 else ''}" if len(found) > 1 else ""
        return found[0].describe() + more

    def distances(self, states: np.ndarray, distmax: float = 1.0, kind: str = "hazard") -> np.ndarray:
        """(N,) the smallest signed distance over the checked pairs of ``kind`` ("hazard": robot x
        hazard, "self": robot x robot, "all") at each state (``mj_geomDistance``, native convex
        collision), capped at ``distmax``; negative where two geoms penetrate. An independent
        measure: the classification never calls it."""
        if kind not in ("hazard", "self", "all"):
            raise ConfigurationError(f"kind must be 'hazard', 'self' or 'all', got {kind!r}")
        states = np.asarray(states, dtype=float).reshape(-1, self.joints.dim)
        out = np.full(len(states), float(distmax))
        ids = [
            (self._model.geom(p.geom1).id, self._model.geom(p.geom2).id)
            for p in self.pairs
            if kind == "all" or p.kind == kind
        ]
        for i, state in enumerate(states):
            self._set(state)
            for a, b in ids:
                out[i] = min(out[i], mujoco.mj_geomDistance(self._model, self._data, a, b, distmax, None))
        return out

    def site_positions(self, states: np.ndarray) -> np.ndarray:
        """(N, 3) the goal site's world position at each planning state (MuJoCo's kinematics)."""
        states = np.asarray(states, dtype=float).reshape(-1, self.joints.dim)
        out = np.empty((len(states), 3))
        for i, state in enumerate(states):
            self._set(state)
            out[i] = self._data.site_xpos[self._site_id]
        return out

    def __getstate__(self) -> dict[str, object]:
        state = dict(self.__dict__)
        state["_data"] = None
        state["_batch_datas"] = None
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._data = mujoco.MjData(self._model)

    def config(self) -> dict[str, object]:
        chosen = {"user", "reference"}
        return {
            "type": type(self).__name__,
            "hazard_geoms": list(self.hazard_geoms),
            "robot_geoms": list(self.robot_geoms),
            "site": self.site,
            "target": self.target.tolist(),
            "target_radius": self.target_radius,
            "self_collision": self.self_collision,
            "clearance": self.clearance,
            "self_clearance": self.self_clearance,
            "checked_pairs": {kind: sum(p.kind == kind for p in self.pairs) for kind in ("hazard", "self")},
            "allowed": [[a, b, why] for (a, b), why in self.allowed.items() if why in chosen],
        }


def _name_bodies(spec: mujoco.MjSpec) -> None:
    """Give every unnamed body of ``spec`` a unique name (an ``<exclude>`` names its bodies)."""
    taken = {b.name for b in spec.bodies if b.name}
    for k, body in enumerate(spec.bodies):
        if not body.name and body is not spec.worldbody:
            name = f"rrtpi_body_{k}"
            while name in taken:
                name += "_"
            body.name = name
            taken.add(name)


def _moving_bodies(model: mujoco.MjModel, joints: JointGroup) -> np.ndarray:
    """(nbody,) whether a planned joint moves each body."""
    moving = {int(model.jnt_bodyid[j]) for j in joints.joint_ids}
    out = np.zeros(model.nbody, bool)
    for body in range(1, model.nbody):  # parents come before children in MuJoCo's order
        out[body] = body in moving or out[model.body_parentid[body]]
    return out


def _rigid_groups(model: mujoco.MjModel, joints: JointGroup) -> np.ndarray:
    """(nbody,) the nearest body at or above each body that a planned joint turns (0: none): two
    bodies of one group never move relative to each other (only held joints part them)."""
    planned = {int(model.jnt_bodyid[j]) for j in joints.joint_ids}
    out = np.zeros(model.nbody, dtype=np.int64)
    for body in range(1, model.nbody):  # parents come before children in MuJoCo's order
        out[body] = body if body in planned else out[model.body_parentid[body]]
    return out


def _detection_options(spec: mujoco.MjSpec) -> None:
    """Contacts on (native convex collision, MuJoCo's parent filter, no global override), the
    model's own pairs and excludes removed, gaps 0: the settings of every detection twin."""
    disable = mujoco.mjtDisableBit
    spec.option.disableflags &= ~int(
        disable.mjDSBL_CONTACT | disable.mjDSBL_CONSTRAINT | disable.mjDSBL_NATIVECCD | disable.mjDSBL_FILTERPARENT
    )
    spec.option.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_OVERRIDE)
    for element in [*spec.pairs, *spec.excludes]:
        spec.delete(element)
    for geom in spec.geoms:
        geom.gap = 0.0


def _add_pair(spec: mujoco.MjSpec, geom1: str, geom2: str, margin: float) -> None:
    pair = spec.add_pair()
    pair.geomname1 = geom1
    pair.geomname2 = geom2
    pair.margin = float(margin)
    pair.gap = 0.0
    pair.condim = 1


def _sensor_twin(twin: mujoco.MjSpec, site: str) -> mujoco.MjModel:
    """The detection twin made to classify states in ``mujoco.rollout``: its own sensors replaced
    by a contact sensor (contacts found and the smallest distance over all contacts, which in
    the twin are the checked pairs that are too close) and the site's position; the constraint
    solver given no iterations (the contacts are only counted, never solved), and actuation,
    gravity, joint limits, equalities, friction loss, springs and dampers off (each would only
    add work to the step)."""
    spec = twin.copy()
    for sensor in list(spec.sensors):
        spec.delete(sensor)
    spec.option.iterations = 0
    spec.option.ls_iterations = 0
    disable = mujoco.mjtDisableBit
    spec.option.disableflags |= int(
        disable.mjDSBL_ACTUATION
        | disable.mjDSBL_GRAVITY
        | disable.mjDSBL_WARMSTART
        | disable.mjDSBL_LIMIT
        | disable.mjDSBL_EQUALITY
        | disable.mjDSBL_FRICTIONLOSS
        | disable.mjDSBL_SPRING
        | disable.mjDSBL_DAMPER
        | disable.mjDSBL_CLAMPCTRL
    )
    hits = spec.add_sensor()
    hits.type = mujoco.mjtSensor.mjSENS_CONTACT
    hits.name = "rrtpi_contacts"
    hits.intprm[0] = 1 | 8  # data: found, dist
    hits.intprm[1] = 1  # reduce: the contact of smallest distance
    hits.intprm[2] = 1  # one contact reported
    where = spec.add_sensor()
    where.type = mujoco.mjtSensor.mjSENS_FRAMEPOS
    where.name = "rrtpi_site"
    where.objtype = mujoco.mjtObj.mjOBJ_SITE
    where.objname = site
    model = spec.compile()
    if list(model.sensor_dim) != [2, 3]:  # pragma: no cover - a MuJoCo whose contact sensor differs
        raise ModelError(f"the contact sensor gives {list(model.sensor_dim)} numbers, expected [2, 3]")
    return model
