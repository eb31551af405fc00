r"""The task interface: an error, a Jacobian and a commanded velocity at q.

A task of dimension m gives, at the configuration the robot's kinematics were
last computed for (:meth:`geoavoid.model.Robot.kinematics`):

* its error :math:`e = x_d(t) - x(q)` (m,), in [m] and [rad];
* its Jacobian :math:`J` (m, nv) with :math:`\dot x = J \dot q`;
* its commanded velocity :math:`\dot x_c = \dot x_d(t) + K e` (m,), with the
  feedback gain :math:`K` [1/s].

A ``components`` mask keeps some rows only (``[x, y, z]`` of a frame task is
its position). ``priority`` (1 is the highest) puts the task in a level of the
stack; ``weight`` weighs it against the other tasks of its level; ``hard``
makes it an equality of the QP (the gradient-projection stack meets every
level as well as it can, hard or not).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, NamedTuple

import numpy as np

from ..exceptions import ModelError

if TYPE_CHECKING:
    from ..model import Robot

#: Names of the rows of a 6-D task, linear first (base frame axes).
SPATIAL = ("x", "y", "z", "rx", "ry", "rz")


class TaskValue(NamedTuple):
    """One task at one step, its rows already masked.

    Attributes:
        error: :math:`e = x_d - x`, shape (m,) [m, rad].
        jacobian: :math:`J`, shape (m, nv).
        command: :math:`\\dot x_d + K e`, shape (m,) [m/s, rad/s].
        linear_error: Norm of the linear rows of ``error`` (a posture's prismatic joints) [m] (NaN when none).
        angular_error: Norm of the angular rows of ``error`` (a posture's turning joints) [rad] (NaN when none).
    """

    error: np.ndarray
    jacobian: np.ndarray
    command: np.ndarray
    linear_error: float
    angular_error: float


@dataclass(frozen=True)
class Trajectory:
    r"""How a desired point moves: :math:`x_d(t) = x_0 + v t + a \sin(2\pi f t)`, or a fixed target.

    Attributes:
        velocity: :math:`v` [m/s] (and [rad/s] for the angular rows of a frame).
        amplitude: :math:`a` [m] of the oscillation of the position, or None.
        frequency: :math:`f` [Hz].
        target: A fixed desired position [m] instead of :math:`x_0 + v t`, or None.
    """

    velocity: np.ndarray
    amplitude: np.ndarray | None = None
    frequency: float = 0.0
    target: np.ndarray | None = None

    def position(self, t: float, start: np.ndarray) -> np.ndarray:
        """Desired position [m] at ``t`` [s] from the start position ``start`` [m]."""
        p = (start if self.target is None else self.target) + self.velocity[:3] * t
        if self.amplitude is not None:
            p = p + self.amplitude * np.sin(2.0 * np.pi * self.frequency * t)
        return p

    def linear_velocity(self, t: float) -> np.ndarray:
        """Feed-forward :math:`\\dot x_d` [m/s] of the position."""
        if self.amplitude is None:
            return self.velocity[:3]
        omega = 2.0 * np.pi * self.frequency
        return self.velocity[:3] + self.amplitude * omega * np.cos(omega * t)


class Task(ABC):
    """A task of the stack; subclasses set ``kind``, ``rows`` and implement :meth:`value`.

    Args:
        name: Name of the task in a config and in the results.
        priority: Level of the stack, 1 the highest.
        weight: Weight against the other tasks of its level (> 0).
        hard: An equality of the QP instead of a cost.
        feedback_gain: :math:`K` [1/s], >= 0.
        components: Rows kept, by name (see ``rows``); None keeps all.
    """

    kind: ClassVar[str]
    #: The names of the task's rows before masking.
    rows: ClassVar[tuple[str, ...]] = SPATIAL
    #: Which of ``rows`` are linear [m]; the others are angular [rad].
    linear_rows: ClassVar[tuple[str, ...]] = ("x", "y", "z")

    def __init__(
        self,
        name: str,
        priority: int = 1,
        weight: float = 1.0,
        hard: bool = False,
        feedback_gain: float = 0.0,
        components: Sequence[str] | None = None,
    ) -> None:
        if not (isinstance(priority, int) and priority >= 1):
            raise ModelError(f"task {name!r}: priority must be an integer >= 1; got {priority!r}")
        if not (np.isfinite(weight) and weight > 0):
            raise ModelError(f"task {name!r}: weight must be a finite number > 0; got {weight!r}")
        if not (np.isfinite(feedback_gain) and feedback_gain >= 0):
            raise ModelError(f"task {name!r}: feedback_gain must be a finite number >= 0 [1/s]; got {feedback_gain!r}")
        self.name = name
        self.priority = priority
        self.weight = float(weight)
        self.hard = bool(hard)
        self.feedback_gain = float(feedback_gain)
        self.components = tuple(self.rows if components is None else components)
        unknown = [c for c in self.components if c not in self.rows]
        if unknown or not self.components or len(set(self.components)) != len(self.components):
            raise ModelError(
                f"task {name!r}: components must be distinct names among {list(self.rows)}; got {list(self.components)}"
            )
        self.mask = np.array([self.rows.index(c) for c in self.components], dtype=int)
        self._linear = np.array([c in self.linear_rows for c in self.components], dtype=bool)

    @property
    def dim(self) -> int:
        """Number of rows after the mask."""
        return len(self.mask)

    def start(self, robot: Robot, q0: np.ndarray) -> None:  # noqa: B027 - optional hook
        """Remember what the task needs of the initial configuration (its start pose); called before a run."""

    @abstractmethod
    def full_value(self, robot: Robot, q: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(error, jacobian, feed-forward velocity)`` of every row, at the robot's current kinematics."""

    def fill(
        self, robot: Robot, q: np.ndarray, t: float, J: np.ndarray, command: np.ndarray, error: np.ndarray
    ) -> None:
        """Write the masked Jacobian (m, nv), command (m,) and error (m,) at ``q``, time ``t`` [s] into the arrays."""
        e, Jf, feedforward = self.full_value(robot, q, t)
        if len(self.mask) == len(e):  # no mask
            error[:], J[:], command[:] = e, Jf, feedforward
        else:
            error[:], J[:], command[:] = e[self.mask], Jf[self.mask], feedforward[self.mask]
        if self.feedback_gain:
            command += self.feedback_gain * error

    @property
    def linear_mask(self) -> np.ndarray:
        """Which of the task's (masked) rows are linear [m], shape (m,)."""
        return self._linear

    def value(self, robot: Robot, q: np.ndarray, t: float) -> TaskValue:
        """The masked :class:`TaskValue` at ``q`` (the robot's kinematics computed there), time ``t`` [s]."""
        J, command, error = np.empty((self.dim, robot.nv)), np.empty(self.dim), np.empty(self.dim)
        self.fill(robot, q, t, J, command, error)
        linear = float(np.linalg.norm(error[self._linear])) if self._linear.any() else float("nan")
        angular = float(np.linalg.norm(error[~self._linear])) if (~self._linear).any() else float("nan")
        return TaskValue(error, J, command, linear, angular)

    def describe(self) -> str:
        """One line: kind, name, level, weight, hard."""
        kind = "hard" if self.hard else f"weight {self.weight:g}"
        return f"{self.kind} task {self.name!r} (priority {self.priority}, {kind}, rows {list(self.components)})"
