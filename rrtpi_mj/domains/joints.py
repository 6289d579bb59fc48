"""JointGroup: the joints of a MuJoCo model that a robot plans over, and its planning state space."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from rrtpi_mj.errors import ConfigurationError, ModelError
from rrtpi_mj.state_space import StateSpace

__all__ = ["JointGroup"]

_KINDS = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}


@dataclass(frozen=True, eq=False)
class JointGroup:
    """The planned joints of a model: their qpos/dof addresses and the planning state space.

    A planning state is the vector of these joints' positions, in the order given. Every
    other joint of the model is held (at a qpos the robot chooses). A hinge without limits is
    an angle that wraps on [-pi, pi); a limited joint keeps to its range; a slide without
    limits needs explicit bounds.

    Attributes:
        names: (d,) the joint names, in planning order.
        joint_ids: (d,) their MuJoCo joint ids.
        qpos_adr: (d,) their qpos addresses.
        dof_adr: (d,) their dof addresses.
        kinds: (d,) "hinge" or "slide".
        space: the planning state space (radians for hinges, metres for slides).
    """

    names: tuple[str, ...]
    joint_ids: np.ndarray
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    kinds: tuple[str, ...]
    space: StateSpace

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def unit(self) -> str:
        """The unit of a joint-space distance: "rad", "m", or "rad/m" when mixed."""
        kinds = set(self.kinds)
        return "rad" if kinds == {"hinge"} else "m" if kinds == {"slide"} else "rad/m"

    @classmethod
    def from_model(
        cls,
        model: mujoco.MjModel,
        names: Sequence[str],
        *,
        bounds: Mapping[str, Sequence[float]] | None = None,
        where: str = "the model",
    ) -> JointGroup:
        """The group of ``names`` in ``model``.

        Args:
            model: the compiled model.
            names: the joints to plan over (hinge or slide), in planning order.
            bounds: optional (low, high) per joint name, narrowing (or, for an unlimited
                slide, giving) its range; a hinge given bounds no longer wraps.
            where: the model's name in messages (e.g. its file).

        Raises:
            ModelError: naming every joint the model lacks (and the joints it has), or a joint
                that is neither a hinge nor a slide, or an unlimited slide without bounds.
            ConfigurationError: no names, a repeated name, or bad bounds.
        """
        if isinstance(names, str):
            names = [n.strip() for n in names.split(",") if n.strip()]
        names = tuple(str(n) for n in names)
        if not names:
            raise ConfigurationError("name at least one joint to plan over (joints=[...], or --joints J1,J2)")
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ConfigurationError(f"joint(s) {repeated} are named more than once; name each planned joint once")
        bounds = dict(bounds or {})
        unknown_bounds = sorted(set(bounds) - set(names))
        if unknown_bounds:
            raise ConfigurationError(f"bounds given for joint(s) {unknown_bounds} that are not planned: {names}")
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
        missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
        if missing:
            have = [model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] in _KINDS]
            raise ModelError(
                f"{where} has no joint(s) named {missing}; its hinge and slide joints are {_listing(have)}"
            )
        low, high, wrap, kinds = [], [], [], []
        for name, jid in zip(names, ids, strict=True):
            kind = _KINDS.get(int(model.jnt_type[jid]))
            if kind is None:
                what = mujoco.mjtJoint(model.jnt_type[jid]).name.removeprefix("mjJNT_").lower()
                raise ModelError(f"{where}: joint {name!r} is a {what} joint; plan over hinge or slide joints only")
            kinds.append(kind)
            limited = bool(model.jnt_limited[jid])
            lo, hi = (float(x) for x in model.jnt_range[jid]) if limited else (-math.pi, math.pi)
            wraps = kind == "hinge" and not limited
            if name in bounds:
                lo, hi = _bounds(bounds[name], name)
                if limited and (lo < float(model.jnt_range[jid, 0]) or hi > float(model.jnt_range[jid, 1])):
                    raise ConfigurationError(
                        f"bounds {lo, hi} of joint {name!r} exceed its range {tuple(model.jnt_range[jid])}"
                    )
                wraps = False
            elif kind == "slide" and not limited:
                raise ModelError(
                    f"{where}: slide joint {name!r} has no range; give it one in the model "
                    f'(limited="true" range="lo hi") or pass bounds={{{name!r}: (lo, hi)}}'
                )
            low.append(lo)
            high.append(hi)
            wrap.append(wraps)
        try:
            space = StateSpace(tuple(low), tuple(high), tuple(wrap))
        except ConfigurationError as exc:
            raise ModelError(f"{where}: the planned joints' ranges are not a valid box: {exc}") from None
        jid = np.asarray(ids, dtype=int)
        return cls(
            names=names,
            joint_ids=jid,
            qpos_adr=np.asarray(model.jnt_qposadr[jid], dtype=int),
            dof_adr=np.asarray(model.jnt_dofadr[jid], dtype=int),
            kinds=tuple(kinds),
            space=space,
        )

    def qpos(self, states: np.ndarray, hold: np.ndarray) -> np.ndarray:
        """(N, nq) full qpos vectors: ``hold`` with the planned joints set to each state.

        Args:
            states: (N, d) planning states.
            hold: (nq,) the qpos of every joint (the held ones at their held values).
        """
        states = np.asarray(states, dtype=float).reshape(-1, self.dim)
        out = np.tile(np.asarray(hold, dtype=float), (len(states), 1))
        out[:, self.qpos_adr] = states
        return out

    def config(self) -> dict[str, Any]:
        return {"names": list(self.names), "kinds": list(self.kinds), "wrap": list(self.space.wrap)}


def _bounds(value: Any, name: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ConfigurationError(f"bounds of joint {name!r} must be a pair (low, high), got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ConfigurationError(f"bounds of joint {name!r} must be finite with low < high, got {value!r}")
    return lo, hi


def _listing(names: Sequence[str], limit: int = 20) -> str:
    """Up to ``limit`` names, for messages."""
    if not names:
        return "none"
    shown = ", ".join(repr(n) for n in names[:limit])
    return shown + (f", ... ({len(names)} in all)" if len(names) > limit else "")
