r"""Joint limits and the joint box: position, speed and acceleration limits, read-only, and where they apply.

Positions [rad or m] are per configuration coordinate (nq), speeds [rad/s]
and accelerations [rad/s^2] per velocity coordinate (nv). The box the
controllers send works in the velocity space: a one-dof joint (nq = nv = 1)
has its position limits there; a planar or free-flyer base (and any other
multi-dof joint) has speed limits only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from ..exceptions import ModelError

#: What "no limit" is clamped to in the limits the controllers read (Pinocchio uses the largest double).
UNLIMITED = 1e10


@dataclass(frozen=True)
class JointLimits:
    """``q_min``, ``q_max`` (nq,), ``qdot_max``, ``qddot_max`` (nv,); read-only, :data:`UNLIMITED` for none.

    A robot's limits change only through :meth:`replaced` (a scenario's robot is shared).
    """

    q_min: np.ndarray
    q_max: np.ndarray
    qdot_max: np.ndarray
    qddot_max: np.ndarray

    def __post_init__(self) -> None:
        for limits in (self.q_min, self.q_max, self.qdot_max, self.qddot_max):
            limits.setflags(write=False)

    @classmethod
    def of_model(cls, model: pin.Model) -> JointLimits:
        """The limits of a Pinocchio model (a URDF has no acceleration limits: none)."""
        return cls(
            np.asarray(model.lowerPositionLimit, dtype=float).copy(),
            np.asarray(model.upperPositionLimit, dtype=float).copy(),
            np.minimum(np.asarray(model.velocityLimit, dtype=float), UNLIMITED),
            np.full(model.nv, UNLIMITED),
        )

    def replaced(
        self,
        lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None,
        velocity: Sequence[float] | None = None,
        acceleration: Sequence[float] | None = None,
    ) -> JointLimits:
        """These limits with some replaced (None keeps one as it is).

        Raises:
            ModelError: For a list of the wrong length, a non-positive speed or
                acceleration limit, or a lower limit above its upper one.
        """
        given = {"lower": (lower, "q_min"), "upper": (upper, "q_max"), "velocity": (velocity, "qdot_max"),
                 "acceleration": (acceleration, "qddot_max")}  # fmt: skip
        changes = {}
        for name, (values, attr) in given.items():
            if values is None:
                continue
            n = len(getattr(self, attr))
            array = np.asarray(values, dtype=float)
            if array.shape != (n,):
                raise ModelError(f"joint limits {name}: expected {n} values, one per joint; got {array.size}")
            if name in ("velocity", "acceleration"):
                if not np.all(array > 0):
                    raise ModelError(f"joint limits {name}: expected values > 0; got {array.tolist()}")
                array = np.minimum(array, UNLIMITED)
            changes[attr] = array.copy()
        out = replace(self, **{attr: getattr(self, attr).copy() for attr in ("q_min", "q_max", "qdot_max",
                                                                              "qddot_max")} | changes)  # fmt: skip
        bad = np.flatnonzero(out.q_min > out.q_max)
        if len(bad):
            i = int(bad[0])
            raise ModelError(f"joint limits: joint {i + 1} has lower {out.q_min[i]:g} above upper {out.q_max[i]:g}")
        return out


@dataclass(frozen=True)
class JointBox:
    """The box's coordinates: for each velocity coordinate (nv,), the configuration index of its one-dof joint.

    ``config_index`` is -1 for the coordinates of multi-dof joints (no position
    box); ``identity`` when q and v coordinates coincide (every joint one-dof).
    """

    config_index: np.ndarray
    identity: bool

    @classmethod
    def of_model(cls, model: pin.Model) -> JointBox:
        """The box of a Pinocchio model's joints."""
        index = np.full(model.nv, -1, dtype=int)
        for joint in model.joints[1:]:
            if joint.nq == 1 and joint.nv == 1:
                index[joint.idx_v] = joint.idx_q
        index.setflags(write=False)
        return cls(index, bool(model.nq == model.nv and np.all(index == np.arange(model.nv))))

    def lower(self, q_min: np.ndarray) -> np.ndarray:
        """Lower position limits in the box's coordinates (nv,); unlimited for multi-dof joints."""
        if self.identity:
            return np.maximum(q_min, -UNLIMITED)
        i = self.config_index
        return np.where(i >= 0, np.maximum(q_min[np.maximum(i, 0)], -UNLIMITED), -UNLIMITED)

    def upper(self, q_max: np.ndarray) -> np.ndarray:
        """Upper position limits in the box's coordinates (nv,); unlimited for multi-dof joints."""
        if self.identity:
            return np.minimum(q_max, UNLIMITED)
        i = self.config_index
        return np.where(i >= 0, np.minimum(q_max[np.maximum(i, 0)], UNLIMITED), UNLIMITED)

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """A configuration in the box's coordinates (nv,): ``q`` of one-dof joints, 0 elsewhere."""
        if self.identity:
            return q
        i = self.config_index
        return np.where(i >= 0, np.asarray(q)[np.maximum(i, 0)], 0.0)
