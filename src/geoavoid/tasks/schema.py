r"""The config schema shared by every task kind: the common keys, targets, oscillations.

Each kind's module holds its own model (``CONFIG``, derived from
:class:`TaskConfigBase`) with ``build(scale, default_frame)``, which returns
the SI task; :mod:`.registry` lists the modules and the run config's
``tasks:`` union is built from it. ``scale`` converts the file's lengths to
[m] (1 for ``units: m``, 1e-3 for ``mm``); angles are in [rad].
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import pinocchio as pin
from pydantic import model_validator

from ..schema import AngleVec3, Name, NonNegative, Positive, PositiveInt, StrictModel, Vec3
from .base import Task, Trajectory

Spatial = Literal["x", "y", "z", "rx", "ry", "rz"]
Linear = Literal["x", "y", "z"]
Angular = Literal["rx", "ry", "rz"]


class OscillationConfig(StrictModel):
    """A moving target: ``amplitude`` [length] of a sinusoid of ``frequency`` [Hz] on the position."""

    amplitude: Vec3
    frequency: Positive


class TargetConfig(StrictModel):
    """A fixed desired pose: ``position`` [length] in the base frame, ``rpy`` [rad] (roll, pitch, yaw)."""

    position: Vec3 | None = None
    rpy: AngleVec3 | None = None

    def rotation(self) -> np.ndarray | None:
        """The desired rotation (3, 3) of ``rpy``, or None."""
        return None if self.rpy is None else pin.rpy.rpyToMatrix(*self.rpy)


class TaskConfigBase(StrictModel):
    """The keys of every task: ``name``, ``priority`` (1 first), ``weight``, ``hard``, ``feedback_gain`` [1/s]."""

    name: Name
    priority: PositiveInt = 1
    weight: Positive = 1.0
    hard: bool = False
    feedback_gain: NonNegative = 0.0

    @model_validator(mode="after")
    def _target_needs_gain(self) -> TaskConfigBase:
        if getattr(self, "target", None) is not None and self.feedback_gain == 0:
            raise ValueError("a target is reached through feedback; expected feedback_gain > 0 [1/s]")
        return self

    def options(self) -> dict[str, Any]:
        """The keyword arguments every :class:`~geoavoid.tasks.base.Task` takes, with ``components`` if any."""
        out = {"priority": self.priority, "weight": self.weight, "hard": self.hard, "feedback_gain": self.feedback_gain}
        if "components" in type(self).model_fields:
            out["components"] = self.components
        return out

    def build(self, scale: float, default_frame: str | None) -> Task:
        """The SI task of this entry; ``default_frame`` (``robot.end_effector``) where it names no frame."""
        raise NotImplementedError


def trajectory(tc: Any, scale: float) -> Trajectory:
    """The SI :class:`~geoavoid.tasks.base.Trajectory` of a task entry with velocity, oscillation and target."""
    target = getattr(tc, "target", None)
    oscillation = getattr(tc, "oscillation", None)
    velocity = np.array(tc.velocity[:3], dtype=float) * scale
    return Trajectory(
        velocity,
        None if oscillation is None else np.array(oscillation.amplitude) * scale,
        0.0 if oscillation is None else oscillation.frequency,
        None if target is None or target.position is None else np.array(target.position) * scale,
    )


def frame_of(tc: Any, default_frame: str | None) -> str:
    """The frame a task entry moves: its own ``frame`` or the default (the root config checks one exists)."""
    frame = tc.frame or default_frame
    assert frame is not None  # ExperimentConfig checks that every task has a frame
    return frame
