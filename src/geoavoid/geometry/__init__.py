"""Obstacle shapes, their motion, and exact capsule-shape distances (one compiled routine per shape)."""

from .box import Box
from .capsule import Capsule
from .cylinder import Cylinder
from .distance import (
    Proximity,
    capsule_box,
    capsule_capsule,
    capsule_cylinder,
    capsule_obstacle,
    capsule_plane,
    capsule_sphere,
    closest_segment_parameter,
    segment_segment_distance,
)
from .mesh import Mesh
from .motion import ConstantVelocity, Motion, Oscillation, Static, Waypoints
from .plane import Plane
from .points import Points
from .registry import KINDS
from .shapes import Obstacle
from .sphere import Sphere

__all__ = [
    "KINDS",
    "Box",
    "Capsule",
    "ConstantVelocity",
    "Cylinder",
    "Mesh",
    "Motion",
    "Obstacle",
    "Oscillation",
    "Plane",
    "Points",
    "Proximity",
    "Sphere",
    "Static",
    "Waypoints",
    "capsule_box",
    "capsule_capsule",
    "capsule_cylinder",
    "capsule_obstacle",
    "capsule_plane",
    "capsule_sphere",
    "closest_segment_parameter",
    "segment_segment_distance",
]
