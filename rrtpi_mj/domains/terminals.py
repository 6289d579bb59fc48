"""Terminal detectors: where a simulated motion first becomes terminal (a goal or a hazard), and how.

A robot owns one ``TerminalDetector``. ``stop(path)`` reads the physics substeps of a batch of
motions (planning states) and says where each first becomes terminal; ``classify(states)``
gives the terminal kind of single states. Two implementations:

* ``RegionTerminals``: analytic regions (Box, Capsule, Disc) tested on a point that the
  planning state maps to (the identity for the point mass). Exact on the straight chord
  between two substeps' points; the entry is interpolated between them.
* ``GeomTerminals``: the model's own geometry. A state is a HAZARD when any of the robot's
  geoms touches a hazard geom, as MuJoCo's collision detection finds it (``mj_collision`` on a
  detection twin of the model, see below), and a GOAL when a site of the robot lies inside the
  goal ball. Every substep is tested; a motion stops at the first substep that is terminal.
"""

from __future__ import annotations

import abc
import fnmatch
import functools
import os
from collections.abc import Callable, Sequence
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from rrtpi_mj.domains.base import Terminal, first_region_entry, padded_bounds
from rrtpi_mj.domains.joints import JointGroup
from rrtpi_mj.errors import ConfigurationError, ModelError
from rrtpi_mj.regions import Region
from rrtpi_mj.validation import vector3

__all__ = ["GeomTerminals", "RegionTerminals", "Stop", "TerminalDetector", "match_geoms"]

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


class GeomTerminals(TerminalDetector):
    """Terminals from the model's geometry, found by MuJoCo's collision detection.

    A planning state is set into the model (the planned joints at the state, every other
    joint at ``hold``), its kinematics computed (``mj_kinematics``) and its contacts found
    (``mj_collision``). It is a HAZARD when any robot geom penetrates a hazard geom (signed
    distance < 0: touching is allowed, as regions are open sets everywhere in the project),
    else a GOAL when ``site`` lies strictly within ``target_radius`` of ``target``. A hazard
    wins over the goal: a link in an obstacle is a collision whatever the site does.

    Detection runs on a twin of the model, compiled from a copy of its spec, in which
    contacts are enabled (with MuJoCo's native convex collision, which models such as
    dm_control's Jaco switch off), only robot-geom x hazard-geom pairs can collide (robot geoms get
    contype 1 / conaffinity 0, hazard geoms contype 0 / conaffinity 1, every other geom 0 / 0),
    margins and gaps are 0, and explicit ``<pair>`` and ``<exclude>`` elements are removed. So the
    model's dynamics are never changed: dm_control's reacher, which disables contacts, keeps
    them disabled in physics and is still checked against every link.

    Args:
        spec: the robot's MjSpec (as compiled into its physics model; not modified).
        joints: the planned joints (in the compiled model, whose ids the twin shares).
        hazards: hazard geoms: names, prefixes or globs (see ``match_geoms``).
        site: the site that must reach the goal.
        target: (3,) the goal ball's centre, metres.
        target_radius: its radius, metres, > 0.
        hold: (nq,) the qpos of the joints that are not planned (default: the model's qpos0).
        robot_geoms: the robot's geoms (names, prefixes or globs); default: every geom with
            a non-zero contype or conaffinity on a body that a planned joint moves.
        where: the model's name in messages.

    Raises:
        ModelError: a hazard pattern or the site matches nothing, or no robot geom is found.
        ConfigurationError: a bad target or radius.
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
    ) -> None:
        twin = spec.copy()
        model = twin.compile()
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site) < 0:
            sites = [model.site(i).name for i in range(model.nsite) if model.site(i).name]
            raise ModelError(f"{where} has no site named {site!r}; its sites are {sites or 'none'}")
        hazard_names = match_geoms(model, list(hazards), "hazard(s)") if len(hazards) else ()
        robot_names = self._robot_geoms(model, joints, robot_geoms, set(hazard_names), where)
        self.target = vector3(target, "target")
        radius = float(target_radius)
        if not np.isfinite(radius) or radius <= 0:
            raise ConfigurationError(f"target_radius must be a positive number of metres, got {target_radius!r}")
        self.target_radius = radius
        self.site = site
        self.hazard_geoms = hazard_names
        self.robot_geoms = robot_names
        self.joints = joints

        twin.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_NATIVECCD)
        twin.option.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_OVERRIDE)
        robot_set, hazard_set = set(robot_names), set(hazard_names)
        for geom in twin.geoms:
            geom.contype = 1 if geom.name in robot_set else 0
            geom.conaffinity = 1 if geom.name in hazard_set else 0
            geom.margin = 0.0
            geom.gap = 0.0
        for element in [*twin.pairs, *twin.excludes]:
            twin.delete(element)
        # One twin serves both paths: the Python loop only runs mj_kinematics and mj_collision
        # on it, which its sensors and solver settings do not touch.
        self._model = _sensor_twin(twin, site)
        self._data = mujoco.MjData(self._model)
        self._site_id = self._model.site(site).id
        self._robot_ids = frozenset(self._model.geom(n).id for n in robot_names)
        self._hazard_ids = frozenset(self._model.geom(n).id for n in hazard_names)
        self._hold = self._model.qpos0.copy() if hold is None else np.asarray(hold, dtype=float).reshape(self._model.nq)
        self._batch_datas: list[mujoco.MjData] | None = None

    @staticmethod
    def _robot_geoms(
        model: mujoco.MjModel,
        joints: JointGroup,
        patterns: Sequence[str] | None,
        hazards: set[str],
        where: str,
    ) -> tuple[str, ...]:
        if patterns is not None:
            names = match_geoms(model, list(patterns), "robot geom(s)")
            clash = sorted(set(names) & hazards)
            if clash:
                raise ConfigurationError(f"geom(s) {clash} are named both robot geoms and hazards")
            return names
        moving = {int(model.jnt_bodyid[j]) for j in joints.joint_ids}
        body_moves = np.zeros(model.nbody, bool)
        for body in range(1, model.nbody):  # parents come before children in MuJoCo's order
            body_moves[body] = body in moving or body_moves[model.body_parentid[body]]
        found: list[str] = []
        for g in range(model.ngeom):
            collides = model.geom_contype[g] != 0 or model.geom_conaffinity[g] != 0
            if body_moves[model.geom_bodyid[g]] and collides:
                found.append(model.geom(g).name or "")
        if not found or any(n == "" for n in found):
            unnamed = sum(n == "" for n in found)
            why = f"{unnamed} of them have no name" if found else "none has a non-zero contype or conaffinity"
            raise ModelError(
                f"{where}: cannot take the robot's collision geoms from the bodies the planned joints move ({why}); "
                "name the geoms and pass robot_geoms=[...]"
            )
        return tuple(n for n in found if n not in hazards)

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
        """The Terminal code of the state set in the twin's data."""
        data = self._data
        mujoco.mj_collision(self._model, data)
        for k in range(data.ncon):
            contact = data.contact[k]
            if contact.dist < 0:
                g1, g2 = int(contact.geom[0]), int(contact.geom[1])
                if (g1 in self._robot_ids and g2 in self._hazard_ids) or (
                    g2 in self._robot_ids and g1 in self._hazard_ids
                ):
                    return _HAZARD
        offset = data.site_xpos[self._site_id] - self.target
        return _GOAL if float(offset @ offset) < self.target_radius**2 else 0

    #: from this many states on, ``classify`` runs in C (``mujoco.rollout`` of the sensor twin,
    #: over every core) instead of a Python loop of mj_kinematics + mj_collision
    BATCH = 32
    #: from this many states on, the batch is spread over every core
    THREADED = 512

    def classify(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=float).reshape(-1, self.joints.dim)
        if len(states) >= self.BATCH:
            return self._batch_codes(states)
        return self.classify_each(states)

    def classify_each(self, states: np.ndarray) -> np.ndarray:
        """``classify`` one state at a time (mj_kinematics, mj_collision, the contacts read in
        Python): the reference the batched path is tested against."""
        states = np.asarray(states, dtype=float).reshape(-1, self.joints.dim)
        codes = np.zeros(len(states), dtype=np.int8)
        for i, state in enumerate(states):
            self._set(state)
            codes[i] = self._code()
        return codes

    def _batch_codes(self, states: np.ndarray) -> np.ndarray:
        """Terminal codes of many states in C: one ``mujoco.rollout`` step of the sensor twin from
        each state, whose sensors (computed at the step's start state) report the deepest
        robot x hazard contact and the site's position."""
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
        found, depth, site = sensors[:, 0, 0], sensors[:, 0, 1], sensors[:, 0, 2:5]
        hazard = (found > 0) & (depth < 0)
        goal = np.sum((site - self.target) ** 2, axis=1) < self.target_radius**2
        return np.where(hazard, _HAZARD, np.where(goal, _GOAL, 0)).astype(np.int8)

    def stop(self, path: np.ndarray) -> Stop:
        """See ``TerminalDetector.stop``: every substep after the start is tested and the motion
        stops at the first terminal one (``segment`` is the step that reached it)."""
        path = np.asarray(path, dtype=float)
        n, k = path.shape[:2]
        next_states = path[:, -1].copy()
        codes = np.zeros(n, dtype=np.int8)
        segments = np.full(n, -1)
        if n == 0 or k < 2:
            return Stop(next_states, codes, segments)
        substeps = self.classify(path[:, 1:].reshape(-1, path.shape[2])).reshape(n, k - 1)
        hit = substeps != 0
        rows = np.flatnonzero(hit.any(axis=1))
        first = hit[rows].argmax(axis=1)
        next_states[rows] = path[rows, first + 1]
        codes[rows] = substeps[rows, first]
        segments[rows] = first
        return Stop(next_states, codes, segments)

    def site_positions(self, states: np.ndarray) -> np.ndarray:
        """(N, 3) the goal site's world position at each planning state (MuJoCo's kinematics)."""
        states = np.asarray(states, dtype=float).reshape(-1, self.joints.dim)
        out = np.empty((len(states), 3))
        for i, state in enumerate(states):
            self._set(state)
            out[i] = self._data.site_xpos[self._site_id]
        return out

    def clearance(self, states: np.ndarray, distmax: float = 1.0) -> np.ndarray:
        """(N,) the smallest signed distance between a robot geom and a hazard geom
        (``mj_geomDistance``), capped at ``distmax``; negative where they penetrate."""
        states = np.asarray(states, dtype=float).reshape(-1, self.joints.dim)
        out = np.full(len(states), float(distmax))
        pairs = [(r, h) for r in sorted(self._robot_ids) for h in sorted(self._hazard_ids)]
        for i, state in enumerate(states):
            self._set(state)
            for r, h in pairs:
                out[i] = min(out[i], mujoco.mj_geomDistance(self._model, self._data, r, h, distmax, None))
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
        return {
            "type": type(self).__name__,
            "hazard_geoms": list(self.hazard_geoms),
            "robot_geoms": list(self.robot_geoms),
            "site": self.site,
            "target": self.target.tolist(),
            "target_radius": self.target_radius,
        }


def _sensor_twin(twin: mujoco.MjSpec, site: str) -> mujoco.MjModel:
    """The detection twin made to classify states in ``mujoco.rollout``: its own sensors replaced
    by a contact sensor (contacts found and the smallest distance over all contacts, which in
    the twin are robot x hazard pairs only) and the site's position; the constraint solver
    given no iterations (the contacts are only counted, never solved), and actuation and
    gravity off."""
    spec = twin.copy()
    for sensor in list(spec.sensors):
        spec.delete(sensor)
    spec.option.iterations = 0
    spec.option.ls_iterations = 0
    spec.option.disableflags |= int(
        mujoco.mjtDisableBit.mjDSBL_ACTUATION
        | mujoco.mjtDisableBit.mjDSBL_GRAVITY
        | mujoco.mjtDisableBit.mjDSBL_WARMSTART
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
