r"""Centre-of-mass task: the CoM of the whole model in the base frame.

.. math:: e = c_d - c(q), \qquad J = \partial c / \partial q \ (\texttt{jacobianCenterOfMass})

with :math:`c_d(t) = c_0 + v t + a \sin(2\pi f t)` or a fixed target [m].
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
import pinocchio as pin
from pydantic import Field

from ..exceptions import ModelError
from ..schema import Vec3
from .base import Task, Trajectory
from .schema import Linear, OscillationConfig, TargetConfig, TaskConfigBase, trajectory

if TYPE_CHECKING:
    from ..model import Robot


class CentreOfMassTask(Task):
    """The centre of mass [m]; rows ``x, y, z``. The model must have inertias (a total mass > 0)."""

    kind = "centre_of_mass"
    rows = ("x", "y", "z")

    def __init__(self, name: str, trajectory: Trajectory | None = None, **options) -> None:
        super().__init__(name, **options)
        self.trajectory = trajectory or Trajectory(np.zeros(3))
        self._c0 = np.zeros(3)

    def start(self, robot: Robot, q0: np.ndarray) -> None:
        """The initial CoM :math:`c_0`; refuses a model without mass."""
        mass = sum(inertia.mass for inertia in robot.model.inertias)
        if not mass > 0:
            raise ModelError(f"task {self.name!r}: the model has no inertias (total mass {mass}); no centre of mass")
        self._c0 = pin.centerOfMass(robot.model, robot.data, np.asarray(q0, dtype=float)).copy()

    def full_value(self, robot: Robot, q: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CoM error, its Jacobian (3, nv) and the desired CoM velocity."""
        J = pin.jacobianCenterOfMass(robot.model, robot.data, q)  # also sets data.com[0]
        error = self.trajectory.position(t, self._c0) - robot.data.com[0]
        return error, J.copy(), self.trajectory.linear_velocity(t)


class CentreOfMassTaskConfig(TaskConfigBase):
    """The centre of mass: ``velocity`` [length/s] or ``target.position``; needs a model with inertias."""

    kind: Literal["centre_of_mass"]
    velocity: Vec3 = [0.0] * 3
    oscillation: OscillationConfig | None = None
    target: TargetConfig | None = None
    components: Annotated[list[Linear], Field(min_length=1)] | None = None

    def build(self, scale: float, default_frame: str | None) -> CentreOfMassTask:
        """The SI centre-of-mass task."""
        return CentreOfMassTask(self.name, trajectory(self, scale), **self.options())


CONFIG = CentreOfMassTaskConfig
