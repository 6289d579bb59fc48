"""A conservative, compiled first pass of a detection twin's collision check: oriented bounding boxes.

``GeomTerminals`` finds a state's hazards with MuJoCo's collision detection on its detection
twin, where every contact is a checked pair closer than its margin. Most states of a tree lie
far from every obstacle; for them that full check (mesh geoms' convex collision, about 15 us a
state on the Jaco) only confirms what much cheaper geometry already proves. This module is that
proof, in the style of VAMP's and cuRobo's bounding-volume checks, but exact in its answer:

* ``forward_kinematics``: the bodies' and geoms' frames for a qpos, as ``mj_kinematics``
  computes them (hinge and slide joints; the tests compare it with MuJoCo);
* each geom is bounded by its oriented box ``geom_aabb`` (MuJoCo's own local box: exact for
  primitives, the vertices' box for a mesh, whose convex hull MuJoCo collides; grown at
  build time where a float32 vertex lies outside it), a plane by its half-space;
* a pair is *certainly apart* when a lower bound on its distance exceeds its margin (plus
  ``TOLERANCE``): the bounding spheres' gap, else the world-aligned boxes', else a
  separating-axis gap of the two boxes (a gap along any unit direction is a lower bound on the
  distance). That is enough where MuJoCo's collision function computes the distance (convex
  GJK, spheres, capsules, planes: rule EXACT); a box-box or capsule-box pair (rule FILTER) is
  proved apart only by MuJoCo's own bounding-sphere filter, since ``mjc_BoxBox`` was measured
  reporting a contact at 9.7 mm for a pair 10.9 mm apart under a 10 mm margin;
* ``certify_rows`` gives each state NONE or GOAL where every pair the twin can report is
  certainly apart and the site is clearly inside or outside the goal ball (by more than
  ``GOAL_BAND``), and UNCERTAIN otherwise: only those states need MuJoCo's check.

So a certified code is the code MuJoCo's check gives, never a guess: a state within
``TOLERANCE`` of a margin, or near the goal's sphere, goes to MuJoCo. The pairs are those the
twin's collision can produce (``twin_pairs``): its explicit ``<pair>`` elements and every pair
its bitmasks, MuJoCo's weld and parent filters and its excludes let through.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np

from rrtpi_mj.compiled import inline, jit

__all__ = [
    "BoundsModel",
    "UNCERTAIN",
    "UNSCANNED",
    "bounds_model",
    "certify_ahead",
    "certify_rows",
    "filters_body_pair",
    "forward_kinematics",
    "twin_pairs",
]

#: the code of a state whose terminal only MuJoCo's check can tell
UNCERTAIN = -1
#: the code of a motion's substep ``certify_ahead`` has not reached yet
UNSCANNED = -2
#: metres: a pair is certainly apart only when its distance bound exceeds its margin by this
#: (far above MuJoCo's convex-collision tolerance, 1e-6 by default)
TOLERANCE = 1e-5
#: square metres: a site whose squared distance to the goal's centre is within this of the
#: radius squared is left to MuJoCo
GOAL_BAND = 1e-9

#: the bounding volume of a geom: its oriented box, a plane's half-space, or none (never certified)
BOX, PLANE, NONE = 0, 1, 2
#: how a pair is proved apart (see ``BoundsModel.rule``)
EXACT, FILTER, NEVER = 0, 1, 2
#: the geom types whose MuJoCo collision function may report a contact of a separated pair at
#: less than its true distance, so that a pair the boxes prove apart can still be a contact:
#: box-box (mjc_BoxBox, measured) and capsule-box (mjc_CapsuleBox, its face-and-edge
#: construction treated alike, unmeasured); for these only MuJoCo's bounding-sphere filter counts
_APPROXIMATE = {
    frozenset((int(mujoco.mjtGeom.mjGEOM_BOX),)),
    frozenset((int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_BOX))),
}
_HINGE, _SLIDE = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)


class BoundsModel(NamedTuple):
    """A model's kinematic tree, geoms' boxes, checked pairs and goal, as arrays.

    Attributes:
        qpos: (nq,) the qpos every state starts from (the held joints' values).
        qpos_adr: (d,) where a planning state goes in qpos.
        qpos0: (nq,) the model's reference qpos (MuJoCo turns a hinge by qpos - qpos0).
        body_parent: (nbody,) each body's parent.
        body_pos, body_rot: (nbody, 3), (nbody, 3, 3) each body's frame in its parent's (a mocap
            body's from the twin's data).
        jnt_first, jnt_count: (nbody,) each body's joints.
        jnt_type, jnt_qadr: (njnt,) each joint's type (hinge or slide) and qpos address.
        jnt_pos, jnt_axis: (njnt, 3) its anchor and (unit) axis in its body's frame.
        geom_body: (G,) the body of each bounded geom; geom_pos, geom_rot: its frame in the body's.
        box_center, box_half: (G, 3) its box in its own frame; kind: (G,) BOX, PLANE or NONE.
        first, second: (P,) indices into the bounded geoms of each pair the twin can report;
            margin: (P,) its margin plus TOLERANCE; rule: (P,) how it is proved apart (EXACT:
            the boxes, for a pair whose collision function computes the distance; FILTER:
            MuJoCo's own bounding-sphere filter only, for box-box and capsule-box, whose
            contacts may be reported at a distance below the true one; NEVER).
        reach2: (P,) the squared centre distance beyond which a pair is apart at once: its
            bounding spheres' radii plus its margin, squared (MuJoCo's ``geom_rbound`` for a
            FILTER pair, the boxes' for an EXACT one; infinite for a plane or a NEVER pair).
        site_body: the goal site's body; site_pos: (3,) its position in that body's frame.
        target: (3,) the goal ball's centre; goal: (2,) its radius squared and GOAL_BAND.
    """

    qpos: np.ndarray
    qpos_adr: np.ndarray
    qpos0: np.ndarray
    body_parent: np.ndarray
    body_pos: np.ndarray
    body_rot: np.ndarray
    jnt_first: np.ndarray
    jnt_count: np.ndarray
    jnt_type: np.ndarray
    jnt_qadr: np.ndarray
    jnt_pos: np.ndarray
    jnt_axis: np.ndarray
    geom_body: np.ndarray
    geom_pos: np.ndarray
    geom_rot: np.ndarray
    box_center: np.ndarray
    box_half: np.ndarray
    kind: np.ndarray
    margin: np.ndarray
    rule: np.ndarray
    first: np.ndarray
    second: np.ndarray
    reach2: np.ndarray
    site_body: int
    site_pos: np.ndarray
    target: np.ndarray
    goal: np.ndarray


def filters_body_pair(model: mujoco.MjModel, b1: int, b2: int, *, filter_parent: bool = True) -> bool:
    """Whether MuJoCo's broad phase never collides bodies ``b1`` and ``b2``: one weld body, or
    (with its parent filter on) parent and child weld bodies, the world excepted."""
    weld = model.body_weldid
    w1, w2 = int(weld[b1]), int(weld[b2])
    if w1 == w2:
        return True
    parent1, parent2 = int(weld[model.body_parentid[w1]]), int(weld[model.body_parentid[w2]])
    return filter_parent and w1 != 0 and w2 != 0 and (w1 == parent2 or w2 == parent1)


def twin_pairs(model: mujoco.MjModel) -> list[tuple[int, int, float]]:
    """Every geom pair (ids) that ``mj_collision`` on ``model`` can report, with its margin.

    Explicit ``<pair>`` elements (their own margin), then the pairs MuJoCo's broad phase can
    produce: compatible contype / conaffinity bitmasks, bodies its filters let through
    (``filters_body_pair``), no ``<exclude>`` of their bodies (margin: the larger geom margin).
    A pair is never left out that MuJoCo could check; one it would not check only costs
    certifications.
    """
    out = [
        (int(model.pair_geom1[i]), int(model.pair_geom2[i]), float(model.pair_margin[i])) for i in range(model.npair)
    ]
    filter_parent = not (model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT))
    excluded = {int(s) for s in model.exclude_signature}
    contype, conaffinity = model.geom_contype, model.geom_conaffinity
    for g1 in range(model.ngeom):
        for g2 in range(g1 + 1, model.ngeom):
            if not (contype[g1] & conaffinity[g2] or contype[g2] & conaffinity[g1]):
                continue
            b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
            if filters_body_pair(model, b1, b2, filter_parent=filter_parent):
                continue
            low, high = min(b1, b2), max(b1, b2)
            if ((low << 16) + high) in excluded:
                continue
            out.append((g1, g2, max(float(model.geom_margin[g1]), float(model.geom_margin[g2]))))
    return out


def _rotation(quat: np.ndarray) -> np.ndarray:
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float) / np.linalg.norm(quat))
    return out.reshape(3, 3)


def _mesh_half(model: mujoco.MjModel, geom: int) -> np.ndarray | None:
    """A mesh geom's box half-sizes about its ``geom_aabb`` centre, grown where a vertex lies
    outside MuJoCo's box (its vertices are float32: by 1e-9 m); None: no mesh data."""
    mesh = int(model.geom_dataid[geom])
    if mesh < 0 or model.mesh_vertnum[mesh] == 0:
        return None
    first, count = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
    vertices = np.asarray(model.mesh_vert[first : first + count], dtype=float)
    center, half = model.geom_aabb[geom, :3], model.geom_aabb[geom, 3:]
    return np.maximum(half, np.abs(vertices - center).max(axis=0))


def _rule(model: mujoco.MjModel, g1: int, g2: int, kind1: int, kind2: int) -> int:
    """How the pair (g1, g2) is proved apart (EXACT, FILTER or NEVER)."""
    if kind1 == NONE or kind2 == NONE or (kind1 == PLANE and kind2 == PLANE):
        return NEVER
    types = frozenset((int(model.geom_type[g1]), int(model.geom_type[g2])))
    return FILTER if types in _APPROXIMATE else EXACT


def bounds_model(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    qpos: np.ndarray,
    qpos_adr: np.ndarray,
    site: int,
    target: np.ndarray,
    radius: float,
) -> BoundsModel | None:
    """The ``BoundsModel`` of a detection twin (``model``, its ``data`` for mocap bodies), or None
    where the kinematic tree has a joint other than hinges and slides (no compiled kinematics)."""
    if np.any((model.jnt_type != _HINGE) & (model.jnt_type != _SLIDE)):
        return None
    pairs = twin_pairs(model)
    used = sorted({g for a, b, _ in pairs for g in (a, b)})
    index = {g: i for i, g in enumerate(used)}
    nbody = model.nbody
    body_pos = np.array(model.body_pos, dtype=float)
    body_rot = np.stack([_rotation(q) for q in model.body_quat]) if nbody else np.zeros((0, 3, 3))
    for body in range(nbody):
        mocap = int(model.body_mocapid[body])
        if mocap >= 0:
            body_pos[body] = data.mocap_pos[mocap]
            body_rot[body] = _rotation(data.mocap_quat[mocap])
    kind = np.full(len(used), BOX, dtype=np.int64)
    half = np.array([model.geom_aabb[g, 3:] for g in used], dtype=float).reshape(-1, 3)
    for i, g in enumerate(used):
        gtype = int(model.geom_type[g])
        if gtype == mujoco.mjtGeom.mjGEOM_PLANE:
            kind[i] = PLANE
        elif gtype == mujoco.mjtGeom.mjGEOM_MESH:
            mesh_half = _mesh_half(model, g)
            if mesh_half is None:
                kind[i] = NONE
            else:
                half[i] = mesh_half
        elif gtype not in (
            mujoco.mjtGeom.mjGEOM_SPHERE,
            mujoco.mjtGeom.mjGEOM_CAPSULE,
            mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            mujoco.mjtGeom.mjGEOM_CYLINDER,
            mujoco.mjtGeom.mjGEOM_BOX,
        ):
            kind[i] = NONE  # height fields, SDFs: left to MuJoCo
    kind[~np.all(np.isfinite(half), axis=1)] = NONE
    half = np.where(np.isfinite(half), half, 0.0)
    pair_index = np.array([(index[a], index[b]) for a, b, _ in pairs], dtype=np.int64).reshape(-1, 2)
    margin = np.array([m + TOLERANCE for _, _, m in pairs], dtype=float)
    rule = np.array([_rule(model, a, b, kind[index[a]], kind[index[b]]) for a, b, _ in pairs], dtype=np.int64)
    box_radius = np.linalg.norm(half, axis=1)
    box_center = np.array([model.geom_aabb[g, :3] for g in used], dtype=float).reshape(-1, 3)
    rbound = np.array([model.geom_rbound[g] for g in used], dtype=float)
    reach = np.full(len(pairs), np.inf)
    for p, (i, j) in enumerate(pair_index):
        if rule[p] == FILTER and np.any(box_center[[i, j]] != 0.0):
            rule[p] = NEVER  # the kernel's sphere test uses the box centres: MuJoCo's are the origins
        if rule[p] == FILTER:  # primitives (box, capsule): the box's centre is the geom's origin
            reach[p] = rbound[i] + rbound[j] + margin[p]
        elif rule[p] == EXACT and kind[i] == BOX and kind[j] == BOX:
            reach[p] = box_radius[i] + box_radius[j] + margin[p]
    reach2 = reach * reach
    axis = np.array(model.jnt_axis, dtype=float).reshape(-1, 3)
    norms = np.linalg.norm(axis, axis=1)
    axis = axis / np.where(norms > 0, norms, 1.0)[:, None]
    site_body = int(model.site_bodyid[site])
    return BoundsModel(
        qpos=np.array(qpos, dtype=float),
        qpos_adr=np.asarray(qpos_adr, dtype=np.int64),
        qpos0=np.array(model.qpos0, dtype=float),
        body_parent=np.asarray(model.body_parentid, dtype=np.int64),
        body_pos=np.ascontiguousarray(body_pos),
        body_rot=np.ascontiguousarray(body_rot),
        jnt_first=np.asarray(model.body_jntadr, dtype=np.int64),
        jnt_count=np.asarray(model.body_jntnum, dtype=np.int64),
        jnt_type=np.asarray(model.jnt_type, dtype=np.int64),
        jnt_qadr=np.asarray(model.jnt_qposadr, dtype=np.int64),
        jnt_pos=np.array(model.jnt_pos, dtype=float).reshape(-1, 3),
        jnt_axis=np.ascontiguousarray(axis),
        geom_body=np.array([model.geom_bodyid[g] for g in used], dtype=np.int64),
        geom_pos=np.array([model.geom_pos[g] for g in used], dtype=float).reshape(-1, 3),
        geom_rot=np.array([_rotation(model.geom_quat[g]) for g in used], dtype=float).reshape(-1, 3, 3),
        box_center=box_center,
        box_half=half,
        kind=kind,
        margin=margin,
        rule=rule,
        first=np.ascontiguousarray(pair_index[:, 0]),
        second=np.ascontiguousarray(pair_index[:, 1]),
        reach2=reach2,
        site_body=site_body,
        site_pos=np.array(model.site_pos[site], dtype=float),
        target=np.array(target, dtype=float),
        goal=np.array([float(radius) ** 2, GOAL_BAND]),
    )


@jit
def forward_kinematics(bm, qpos, xpos, xmat):  # pragma: no cover - compiled
    """Every body's frame (``xpos`` (nbody, 3), ``xmat`` (nbody, 3, 3)) at ``qpos``, as
    ``mj_kinematics``: a body's frame is its parent's times its own offset, then each of its
    joints turns it about the joint's anchor (hinge, by qpos - qpos0) or moves it along the
    axis (slide)."""
    nbody = bm.body_parent.shape[0]
    for k in range(3):
        xpos[0, k] = 0.0
        for c in range(3):
            xmat[0, k, c] = 1.0 if k == c else 0.0
    for b in range(1, nbody):
        p = bm.body_parent[b]
        for r in range(3):
            acc = xpos[p, r]
            for c in range(3):
                acc += xmat[p, r, c] * bm.body_pos[b, c]
            xpos[b, r] = acc
            for c in range(3):
                s = 0.0
                for k in range(3):
                    s += xmat[p, r, k] * bm.body_rot[b, k, c]
                xmat[b, r, c] = s
        for j in range(bm.jnt_first[b], bm.jnt_first[b] + bm.jnt_count[b]):
            value = qpos[bm.jnt_qadr[j]] - bm.qpos0[bm.jnt_qadr[j]]
            if bm.jnt_type[j] == 2:  # slide: along the axis in the world
                for r in range(3):
                    w = 0.0
                    for c in range(3):
                        w += xmat[b, r, c] * bm.jnt_axis[j, c]
                    xpos[b, r] += w * value
                continue
            # hinge: the anchor stays, the frame turns about the axis (Rodrigues)
            ax, ay, az = bm.jnt_axis[j, 0], bm.jnt_axis[j, 1], bm.jnt_axis[j, 2]
            cs, sn = math.cos(value), math.sin(value)
            t = 1.0 - cs
            r00, r01, r02 = cs + t * ax * ax, t * ax * ay - sn * az, t * ax * az + sn * ay
            r10, r11, r12 = t * ay * ax + sn * az, cs + t * ay * ay, t * ay * az - sn * ax
            r20, r21, r22 = t * az * ax - sn * ay, t * az * ay + sn * ax, cs + t * az * az
            p0, p1, p2 = bm.jnt_pos[j, 0], bm.jnt_pos[j, 1], bm.jnt_pos[j, 2]
            for r in range(3):
                m0, m1, m2 = xmat[b, r, 0], xmat[b, r, 1], xmat[b, r, 2]
                anchor = xpos[b, r] + m0 * p0 + m1 * p1 + m2 * p2
                t0 = m0 * r00 + m1 * r10 + m2 * r20
                t1 = m0 * r01 + m1 * r11 + m2 * r21
                t2 = m0 * r02 + m1 * r12 + m2 * r22
                xmat[b, r, 0], xmat[b, r, 1], xmat[b, r, 2] = t0, t1, t2
                xpos[b, r] = anchor - t0 * p0 - t1 * p1 - t2 * p2


@jit
def geom_boxes(bm, xpos, xmat, center, axes, extent):  # pragma: no cover - compiled
    """Each bounded geom's box in the world: ``center`` (G, 3), ``axes`` (G, 3, 3), whose columns
    are the box's axes (a plane's third column is its normal, its centre a point on it), and
    ``extent`` (G, 3), the half-sizes of the world-axis-aligned box around it."""
    for g in range(bm.geom_body.shape[0]):
        b = bm.geom_body[g]
        for r in range(3):
            for c in range(3):
                s = 0.0
                for k in range(3):
                    s += xmat[b, r, k] * bm.geom_rot[g, k, c]
                axes[g, r, c] = s
        for r in range(3):
            v = xpos[b, r]
            for c in range(3):
                v += xmat[b, r, c] * bm.geom_pos[g, c]
            if bm.kind[g] == 0:  # BOX: the box's centre is offset in the geom's frame
                for c in range(3):
                    v += axes[g, r, c] * bm.box_center[g, c]
            center[g, r] = v
            e = 0.0
            for c in range(3):
                e += abs(axes[g, r, c]) * bm.box_half[g, c]
            extent[g, r] = e


@inline
def _axis_gap(half, axes, g1, g2, d0, d1, d2, u0, u1, u2):  # pragma: no cover - compiled
    """The two boxes' gap along the unit direction u: a lower bound on their distance."""
    reach = 0.0
    for k in range(3):
        reach += half[g1, k] * abs(axes[g1, 0, k] * u0 + axes[g1, 1, k] * u1 + axes[g1, 2, k] * u2)
        reach += half[g2, k] * abs(axes[g2, 0, k] * u0 + axes[g2, 1, k] * u1 + axes[g2, 2, k] * u2)
    return abs(d0 * u0 + d1 * u1 + d2 * u2) - reach


@inline
def _axes_apart(half, axes, g1, g2, d0, d1, d2, margin):  # pragma: no cover - compiled
    """Whether a separating axis of the two geoms' boxes (d: centre 1 to centre 2) shows them
    more than ``margin`` apart: the 6 face axes, then the 9 edge-edge axes, stopping at the first
    that proves it (a gap along any unit direction bounds the distance from below)."""
    for i in range(3):
        if _axis_gap(half, axes, g1, g2, d0, d1, d2, axes[g1, 0, i], axes[g1, 1, i], axes[g1, 2, i]) > margin:
            return True
        if _axis_gap(half, axes, g1, g2, d0, d1, d2, axes[g2, 0, i], axes[g2, 1, i], axes[g2, 2, i]) > margin:
            return True
    for i in range(3):
        a0, a1, a2 = axes[g1, 0, i], axes[g1, 1, i], axes[g1, 2, i]
        for j in range(3):
            b0, b1, b2 = axes[g2, 0, j], axes[g2, 1, j], axes[g2, 2, j]
            u0, u1, u2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
            norm = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
            if norm < 1e-6:  # (nearly) parallel edges: the face axes cover them
                continue
            if _axis_gap(half, axes, g1, g2, d0, d1, d2, u0 / norm, u1 / norm, u2 / norm) > margin:
                return True
    return False


@inline
def _plane_gap(half, center, axes, box, plane):  # pragma: no cover - compiled
    """A lower bound on the signed distance of a box above a plane (its half-space below)."""
    n0, n1, n2 = axes[plane, 0, 2], axes[plane, 1, 2], axes[plane, 2, 2]
    height = (center[box, 0] - center[plane, 0]) * n0
    height += (center[box, 1] - center[plane, 1]) * n1
    height += (center[box, 2] - center[plane, 2]) * n2
    reach = 0.0
    for k in range(3):
        reach += half[box, k] * abs(axes[box, 0, k] * n0 + axes[box, 1, k] * n1 + axes[box, 2, k] * n2)
    return height - reach


@inline
def _certify_state(bm, qpos, xpos, xmat, center, axes, extent, last):  # pragma: no cover - compiled
    """The code of the state already written into ``qpos``: 0 (NONE) or 1 (GOAL) where the boxes
    prove it, UNCERTAIN (-1) where MuJoCo must tell; and the pair to try first on the next state
    (the one that stopped this proof, else ``last``)."""
    half, kind, margin, rule = bm.box_half, bm.kind, bm.margin, bm.rule
    first, second, reach2 = bm.first, bm.second, bm.reach2
    npairs = first.shape[0]
    forward_kinematics(bm, qpos, xpos, xmat)
    geom_boxes(bm, xpos, xmat, center, axes, extent)
    for q in range(npairs):
        # the pair that stopped the last state's proof first (neighbouring states of a
        # motion fail on the same pair), then the others in order
        p = last if q == 0 else (q - 1 if q <= last else q)
        g1, g2 = first[p], second[p]
        d0 = center[g2, 0] - center[g1, 0]
        d1 = center[g2, 1] - center[g1, 1]
        d2 = center[g2, 2] - center[g1, 2]
        if d0 * d0 + d1 * d1 + d2 * d2 > reach2[p]:  # the bounding spheres: most pairs
            continue
        k1, k2 = kind[g1], kind[g2]
        m = margin[p]
        if rule[p] != 0:  # FILTER (its sphere test was all) or NEVER
            apart = False
        elif k1 == 1:
            apart = _plane_gap(half, center, axes, g2, g1) > m
        elif k2 == 1:
            apart = _plane_gap(half, center, axes, g1, g2) > m
        else:  # the world-aligned boxes, then the 15 axes
            apart = (
                abs(d0) - extent[g1, 0] - extent[g2, 0] > m
                or abs(d1) - extent[g1, 1] - extent[g2, 1] > m
                or abs(d2) - extent[g1, 2] - extent[g2, 2] > m
                or _axes_apart(half, axes, g1, g2, d0, d1, d2, m)
            )
        if not apart:
            return UNCERTAIN, p
    b = bm.site_body
    dist2 = 0.0
    for r in range(3):
        v = xpos[b, r] - bm.target[r]
        for c in range(3):
            v += xmat[b, r, c] * bm.site_pos[c]
        dist2 += v * v
    if abs(dist2 - bm.goal[0]) <= bm.goal[1]:
        return UNCERTAIN, last
    return (1 if dist2 < bm.goal[0] else 0), last


@inline
def _scratch(bm):  # pragma: no cover - compiled
    """The work arrays of ``_certify_state``: a qpos (the held joints' values), the bodies'
    frames and the geoms' boxes."""
    nbody = bm.body_parent.shape[0]
    ngeom = bm.geom_body.shape[0]
    xpos, xmat = np.empty((nbody, 3)), np.empty((nbody, 3, 3))
    center, axes, extent = np.empty((ngeom, 3)), np.empty((ngeom, 3, 3)), np.empty((ngeom, 3))
    return bm.qpos.copy(), xpos, xmat, center, axes, extent


@jit
def certify_rows(bm, states, codes):  # pragma: no cover - compiled
    """``codes`` (n,) int8 of ``states`` (n, d): 0 (NONE) or 1 (GOAL) where the boxes prove it,
    UNCERTAIN (-1) where MuJoCo must tell (see the module docstring)."""
    qpos, xpos, xmat, center, axes, extent = _scratch(bm)
    last = 0
    for n in range(states.shape[0]):
        for k in range(bm.qpos_adr.shape[0]):
            qpos[bm.qpos_adr[k]] = states[n, k]
        codes[n], last = _certify_state(bm, qpos, xpos, xmat, center, axes, extent, last)


@jit
def certify_ahead(bm, paths, rows, scanned, codes, picks):  # pragma: no cover - compiled
    """Certify each motion's substeps in order, only as far as its next uncertain ones.

    For each row ``r`` of ``rows``, the substeps ``paths[r, j]`` from ``j = scanned[r]`` on whose
    ``codes[r, j]`` is ``UNSCANNED`` get their certified code (as ``certify_rows``); the scan
    stops after the ``picks.shape[1]``-th UNCERTAIN substep met (each one, scanned now or before,
    is written into that row's line of ``picks``, -1 pads), at a proved terminal (GOAL), or at
    the motion's end. ``scanned[r]`` becomes the first substep not scanned. So a motion's
    substeps after the point where MuJoCo's answers may end it are never certified.
    """
    qpos, xpos, xmat, center, axes, extent = _scratch(bm)
    last = 0
    k = paths.shape[1]
    chunk = picks.shape[1]
    for i in range(rows.shape[0]):
        r = rows[i]
        for c in range(chunk):
            picks[i, c] = -1
        found = 0
        j = scanned[r]
        while j < k and found < chunk:
            if codes[r, j] == UNSCANNED:
                for a in range(bm.qpos_adr.shape[0]):
                    qpos[bm.qpos_adr[a]] = paths[r, j, a]
                codes[r, j], last = _certify_state(bm, qpos, xpos, xmat, center, axes, extent, last)
            code = codes[r, j]
            j += 1
            if code == UNCERTAIN:
                picks[i, found] = j - 1
                found += 1
            elif code > 0:
                break
        scanned[r] = j
