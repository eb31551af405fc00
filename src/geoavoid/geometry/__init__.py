"""Geometric primitives and exact link-obstacle distances."""

from .distance import (
    Proximity,
    capsule_cylinder,
    capsule_sphere,
    closest_segment_parameter,
    segment_segment_distance,
)
from .shapes import Capsule, Cylinder, Obstacle, Sphere

__all__ = [
    "Capsule",
    "Cylinder",
    "Obstacle",
    "Proximity",
    "Sphere",
    "capsule_cylinder",
    "capsule_sphere",
    "closest_segment_parameter",
    "segment_segment_distance",
]
