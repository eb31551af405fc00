"""The obstacle classes of every registered kind, under one name (:data:`Obstacle`)."""

from __future__ import annotations

from typing import Union

from .box import Box
from .capsule import Capsule
from .cylinder import Cylinder
from .mesh import Mesh
from .plane import Plane
from .points import Points
from .registry import OBSTACLE_TYPES
from .sphere import Sphere

#: Any registered obstacle (the union of the registry's obstacle classes).
Obstacle = Union[OBSTACLE_TYPES]  # type: ignore[valid-type]

__all__ = ["Box", "Capsule", "Cylinder", "Mesh", "Obstacle", "Plane", "Points", "Sphere"]
