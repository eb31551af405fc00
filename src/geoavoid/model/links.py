"""A capsule link: the segment between two points of the robot that carries a capsule of radius r0 [m]."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LinkSpec:
    """A link: a capsule of ``radius`` [m] around a segment between two points of the robot.

    The segment runs from the point ``start_offset`` [m] of frame ``frame_start``
    (in that frame's axes; default its origin) to the point ``end_offset`` of
    ``frame_end``. ``body`` names the URDF link the capsule stands for in an
    SRDF (default: the body its start frame moves with, see :meth:`Robot.body_of`).
    """

    name: str
    frame_start: str
    frame_end: str
    radius: float
    start_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    end_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    body: str | None = None
