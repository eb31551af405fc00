"""The obstacle classes of every registered kind, under one name (:data:`Obstacle`)."""

from __future__ import annotations

from typing import Union

from .box import Box
from .capsule import Capsule
from .cylinder import Cylinder
from .plane import Plane
from .sphere import Sphere

Obstacle = Union[Sphere, Cylinder, Capsule, Box, Plane]

__all__ = ["Box", "Capsule", "Cylinder", "Obstacle", "Plane", "Sphere"]
