r"""Posture task: joints held at (or driven to) target values.

.. math:: e = (q^* \ominus q)_S, \qquad J = I_S, \qquad \dot x_c = K e

with :math:`q^* \ominus q` Pinocchio's ``difference`` (in the tangent space,
[rad] or [m] per joint) and S the selected joints' velocity indices. The rows
of prismatic joints (and of a base's translations) are the task's linear rows
[m], the others its angular rows [rad]: the run reports the two norms apart.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
import pinocchio as pin
from pydantic import Field

from ..exceptions import ModelError
from ..schema import Angle, Name, NonNegative
from .base import Task
from .schema import TaskConfigBase

if TYPE_CHECKING:
    from ..model import Robot


def translations(joint) -> list[bool]:  # noqa: ANN001 - a pinocchio JointModel
    """Which of the joint's velocity coordinates are translations [m]; the others are rotations [rad].

    Prismatic joints (``PX``, ``PY``, ``PZ``, unaligned) and ``Translation``
    are all translation; a free flyer's velocity is (v, omega), a planar
    joint's (vx, vy, omega_z); every other joint turns.
    """
    name = joint.shortname()
    if name.startswith("JointModelP") and name != "JointModelPlanar" or name == "JointModelTranslation":
        return [True] * joint.nv
    if name == "JointModelFreeFlyer":
        return [True] * 3 + [False] * 3
    if name == "JointModelPlanar":
        return [True, True, False]
    return [False] * joint.nv


class PostureTask(Task):
    """Joints ``joints`` (default: all) towards ``target`` (default: the initial configuration).

    Args:
        joints: Joint names of the model; None for every joint.
        target: Target value per named joint [rad or m] (one-dof joints), or None for their initial values.
        (others): see :class:`~geoavoid.tasks.base.Task`; ``components`` is not used (``joints`` selects).
    """

    kind = "posture"

    def __init__(
        self,
        name: str,
        joints: Sequence[str] | None = None,
        target: Mapping[str, float] | None = None,
        **options,
    ) -> None:
        options.setdefault("feedback_gain", 1.0)
        super().__init__(name, **options)
        self.joints = None if joints is None else tuple(joints)
        self.target = dict(target or {})
        self._rows = np.zeros(0, dtype=int)
        self._q_ref = np.zeros(0)

    @property
    def velocity_rows(self) -> np.ndarray:
        """The velocity coordinates the task holds (known after :meth:`start`)."""
        return self._rows

    @property
    def q_reference(self) -> np.ndarray:
        """The target configuration :math:`q^*` [rad], shape (nq,) (known after :meth:`start`)."""
        return self._q_ref

    @property
    def dim(self) -> int:
        """Number of selected velocity coordinates (known after :meth:`start`)."""
        return len(self._rows)

    def start(self, robot: Robot, q0: np.ndarray) -> None:
        """Resolve the joints and the target configuration :math:`q^*` (``q0`` where no target is given)."""
        model = robot.model
        names = [model.names[j] for j in range(1, model.njoints)] if self.joints is None else list(self.joints)
        rows: list[int] = []
        linear: list[bool] = []
        q_ref = np.array(q0, dtype=float)
        for name in names:
            if not model.existJointName(name):
                known = [model.names[j] for j in range(1, model.njoints)]
                raise ModelError(f"task {self.name!r}: joint {name!r} is not in the model; known joints: {known}")
            joint = model.joints[model.getJointId(name)]
            rows.extend(range(joint.idx_v, joint.idx_v + joint.nv))
            linear.extend(translations(joint))
            if name in self.target:
                if joint.nq != 1:
                    raise ModelError(
                        f"task {self.name!r}: a target needs a one-dof joint; {name!r} has nq = {joint.nq}"
                    )
                q_ref[joint.idx_q] = self.target[name]
        unknown = sorted(set(self.target) - set(names))
        if unknown:
            raise ModelError(f"task {self.name!r}: targets for joints not in its list: {unknown}")
        self._rows = np.array(rows, dtype=int)
        self._q_ref = q_ref
        self.mask = np.arange(len(rows))
        self._linear = np.array(linear, dtype=bool)  # prismatic joints and a base's translations: [m]
        self.components = tuple(str(r) for r in rows)

    def full_value(self, robot: Robot, q: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint error, selection Jacobian and zero feed-forward."""
        if not len(self._rows):
            raise ModelError(f"task {self.name!r} was not started (Task.start) before its first value")
        error = pin.difference(robot.model, q, self._q_ref)[self._rows]
        J = np.zeros((len(self._rows), robot.nv))
        J[np.arange(len(self._rows)), self._rows] = 1.0
        return error, J, np.zeros(len(self._rows))


class PostureTaskConfig(TaskConfigBase):
    """Joints (default all) held at their initial values or driven to ``target`` {joint: value [rad]}."""

    kind: Literal["posture"]
    joints: Annotated[list[Name], Field(min_length=1)] | None = None
    target: dict[str, Angle] | None = None
    feedback_gain: NonNegative = 1.0

    def build(self, scale: float, default_frame: str | None) -> PostureTask:
        """The posture task (joint values need no scale)."""
        return PostureTask(self.name, self.joints, self.target, **self.options())


CONFIG = PostureTaskConfig
