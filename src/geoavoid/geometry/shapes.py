"""Geometric primitives.

The link :class:`Capsule` and the obstacles :class:`Sphere` and :class:`Cylinder`
(finite, solid, arbitrary axis). Lengths in [m].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Union

import numpy as np

from ..exceptions import ModelError


def _point(value: object, what: str) -> np.ndarray:
    p = np.asarray(value, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ModelError(f"{what} must be 3 finite numbers; got {value!r}")
    return p


def _positive(value: float, what: str) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ModelError(f"{what} must be a finite number > 0; got {value!r}")
    return v


@dataclass(frozen=True)
class Capsule:
    """Segment ``a``-``b`` swept by a ball of ``radius``: a link of the arm."""

    a: np.ndarray
    b: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _point(self.a, "capsule end a"))
        object.__setattr__(self, "b", _point(self.b, "capsule end b"))
        object.__setattr__(self, "radius", _positive(self.radius, "capsule radius"))


@dataclass(frozen=True)
class Sphere:
    """Solid ball of ``radius`` around ``center``."""

    name: str
    center: np.ndarray
    radius: float
    kind: str = field(default="sphere", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _point(self.center, f"sphere {self.name!r} center"))
        object.__setattr__(self, "radius", _positive(self.radius, f"sphere {self.name!r} radius"))


@dataclass(frozen=True)
class Cylinder:
    """Finite solid cylinder of ``radius`` whose axis runs from ``base`` to ``top``.

    The paper's column (Fig. 2) has ``base = O1`` and ``top = O2``.
    """

    name: str
    base: np.ndarray
    top: np.ndarray
    radius: float
    kind: str = field(default="cylinder", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "base", _point(self.base, f"cylinder {self.name!r} base"))
        object.__setattr__(self, "top", _point(self.top, f"cylinder {self.name!r} top"))
        object.__setattr__(self, "radius", _positive(self.radius, f"cylinder {self.name!r} radius"))
        if not np.linalg.norm(self.top - self.base) > 0:
            raise ModelError(f"cylinder {self.name!r}: base and top coincide (zero axis)")

    @property
    def length(self) -> float:
        """Axis length [m]."""
        return float(np.linalg.norm(self.top - self.base))

    @property
    def axis(self) -> np.ndarray:
        """Unit axis from base to top."""
        return (self.top - self.base) / self.length

    @property
    def center(self) -> np.ndarray:
        """Mid-point of the axis [m]."""
        return 0.5 * (self.base + self.top)


Obstacle = Union[Sphere, Cylinder]
