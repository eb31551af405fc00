r"""Frame task: the 6-D pose of any frame, linear rows first, in the base frame.

.. math::

    p_d(t) = p_0 + v t + a \sin(2\pi f t) \ (\text{or a target } p^*),

    R_d(t) = \exp(\hat\omega t) R_0\ (\text{or } R^*)

    e = [p_d - p;\ \log(R_d R^T)], \qquad J = {}^{0}J_{frame} \ (\text{LOCAL\_WORLD\_ALIGNED})

The angular error is :math:`\log(R_d R^T)` [rad], whose rate is
:math:`\omega_d - \omega` at zero error; the linear rows are exact everywhere.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
import pinocchio as pin
from pydantic import Field

from ..exceptions import ModelError
from ..schema import Name, Vec6
from .base import Task, Trajectory
from .schema import OscillationConfig, Spatial, TargetConfig, TaskConfigBase, frame_of, trajectory

if TYPE_CHECKING:
    from ..model import Robot


class FrameTask(Task):
    """Pose of ``frame``: a moving reference (``trajectory``, ``angular_velocity``) or a target pose.

    Args:
        frame: Frame name of the robot's model.
        trajectory: How the desired position moves (its ``velocity`` is linear [m/s]).
        angular_velocity: :math:`\\omega` [rad/s] of the desired rotation, shape (3,).
        target_rotation: A fixed desired rotation (3, 3) instead of :math:`\\exp(\\hat\\omega t) R_0`.
        (others): see :class:`~geoavoid.tasks.base.Task`.
    """

    kind = "frame"

    def __init__(
        self,
        name: str,
        frame: str,
        trajectory: Trajectory | None = None,
        angular_velocity: Sequence[float] = (0.0, 0.0, 0.0),
        target_rotation: np.ndarray | None = None,
        **options,
    ) -> None:
        super().__init__(name, **options)
        self.frame = frame
        self.trajectory = trajectory or Trajectory(np.zeros(3))
        self.angular_velocity = np.asarray(angular_velocity, dtype=float)
        self.target_rotation = None if target_rotation is None else np.asarray(target_rotation, dtype=float)
        if self.angular_velocity.shape != (3,):
            raise ModelError(f"task {name!r}: angular velocity must have 3 values; got {self.angular_velocity.shape}")
        self._rotating = bool(self.angular_velocity.any())
        self._frame_id: int | None = None
        self._p0 = np.zeros(3)
        self._R0 = np.eye(3)

    def start(self, robot: Robot, q0: np.ndarray) -> None:
        """The start pose :math:`(p_0, R_0)` of the frame at ``q0``."""
        self._frame_id = robot.frame_id(self.frame)
        robot.kinematics(q0)
        placement = robot.data.oMf[self._frame_id]
        self._p0 = placement.translation.copy()
        self._R0 = placement.rotation.copy()

    @property
    def start_position(self) -> np.ndarray:
        """:math:`p_0` [m]: the frame's position at the start (after :meth:`start`)."""
        return self._p0

    @property
    def start_rotation(self) -> np.ndarray:
        """:math:`R_0`: the frame's rotation at the start (after :meth:`start`)."""
        return self._R0

    @property
    def rotating(self) -> bool:
        """Whether the desired rotation turns (a nonzero ``angular_velocity``)."""
        return self._rotating

    def desired_pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired position [m] and rotation at ``t`` [s]."""
        return self.trajectory.position(t, self._p0), self._desired_rotation(t)

    def _placement(self, robot: Robot):  # noqa: ANN202 - a pinocchio SE3 (a reference into data.oMf)
        if self._frame_id is None:
            raise ModelError(f"task {self.name!r} was not started (Task.start) before its first value")
        return robot.data.oMf[self._frame_id]

    def _jacobian(self, robot: Robot) -> np.ndarray:
        return pin.getFrameJacobian(robot.model, robot.data, self._frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)

    def _desired_rotation(self, t: float) -> np.ndarray:
        if self.target_rotation is not None:
            return self.target_rotation
        if not self._rotating:
            return self._R0
        return pin.exp3(self.angular_velocity * t) @ self._R0

    def full_value(self, robot: Robot, q: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose error, LOCAL_WORLD_ALIGNED Jacobian and desired twist (6 rows each)."""
        placement = self._placement(robot)
        error = np.empty(6)
        error[:3] = self.trajectory.position(t, self._p0) - placement.translation
        error[3:] = pin.log3(self._desired_rotation(t) @ placement.rotation.T)
        feedforward = np.empty(6)
        feedforward[:3] = self.trajectory.linear_velocity(t)
        feedforward[3:] = 0.0 if self.target_rotation is not None else self.angular_velocity
        return error, self._jacobian(robot), feedforward


class FrameTaskConfig(TaskConfigBase):
    """6-D pose of ``frame`` (default ``robot.end_effector``): ``velocity`` [length/s, rad/s] or a target."""

    kind: Literal["frame"]
    frame: Name | None = None
    velocity: Vec6 = [0.0] * 6
    oscillation: OscillationConfig | None = None
    target: TargetConfig | None = None
    components: Annotated[list[Spatial], Field(min_length=1)] | None = None

    def build(self, scale: float, default_frame: str | None) -> FrameTask:
        """The SI frame task (the angular part of ``velocity`` is [rad/s] whatever the units)."""
        rotation = None if self.target is None else self.target.rotation()
        frame = frame_of(self, default_frame)
        return FrameTask(self.name, frame, trajectory(self, scale), self.velocity[3:], rotation, **self.options())


CONFIG = FrameTaskConfig
