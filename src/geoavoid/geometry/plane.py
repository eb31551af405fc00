r"""Plane obstacles: the solid half-space below a plane (a floor, a table top, a wall).

Packed row: ``[px, py, pz, nx, ny, nz]`` [m], n the unit normal pointing out of
the solid. The signed distance of a point x is :math:`n \cdot (x - p)`, affine
along a segment, so its least value on the capsule axis is at an end:

.. math:: t^* = \arg\min_{t \in \{0, 1\}} n \cdot (a + t(b - a) - p),\qquad
          d = n \cdot (p(t^*) - p) - r_0

exact, also in penetration (t* = 0 on a tie: a segment parallel to the plane).
The normal from the link to the solid is :math:`-n`; the centre distance is
the axis distance :math:`d + r_0`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import field_validator

from .._compiled import njit_inline
from ..exceptions import ModelError
from ..schema import Vec3
from .base import ObstacleConfigBase, PagePart, check_point, packed, y_to
from .motion import Motion, Static

TIER = 0  # compiled into every kernel (registry: compile tiers)
POINT_SLOTS = (0,)


@dataclass(frozen=True)
class Plane:
    """The half-space :math:`n \\cdot (x - p) \\le 0`: ``point`` p [m] on the plane, ``normal`` n out of the solid."""

    name: str
    point: np.ndarray
    normal: np.ndarray
    motion: Motion = field(default_factory=Static)
    kind: str = field(default="plane", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", check_point(self.point, f"plane {self.name!r} point"))
        n = check_point(self.normal, f"plane {self.name!r} normal")
        norm = float(np.linalg.norm(n))
        if not norm > 1e-12:
            raise ModelError(f"plane {self.name!r}: normal must not be zero; got {n.tolist()}")
        object.__setattr__(self, "normal", n / norm)

    def params(self) -> np.ndarray:
        """The packed row ``[point, unit normal]``."""
        return packed(self.point, self.normal)


class PlaneConfig(ObstacleConfigBase):
    """``{type: plane, name, point, normal}``; the normal (any length > 0) points out of the solid."""

    type: Literal["plane"]
    point: Vec3
    normal: Vec3

    @field_validator("normal")
    @classmethod
    def _nonzero(cls, normal: list[float]) -> list[float]:
        if not float(np.linalg.norm(normal)) > 1e-12:
            raise ValueError("the normal must not be zero")
        return normal

    def build(self, scale: float, motion: Motion) -> Plane:
        """The SI obstacle (``scale`` converts lengths to [m]; the normal has no unit)."""
        return Plane(self.name, np.array(self.point) * scale, np.array(self.normal, dtype=float), motion)


@njit_inline
def pair(a, b, r0, prm):  # noqa: ANN001, ANN201 - compiled
    """Capsule (a, b, r0) against the half-space ``prm``; the uniform pair tuple (see :mod:`.registry`)."""
    nx, ny, nz = prm[3], prm[4], prm[5]
    s0 = nx * (a[0] - prm[0]) + ny * (a[1] - prm[1]) + nz * (a[2] - prm[2])
    s1 = nx * (b[0] - prm[0]) + ny * (b[1] - prm[1]) + nz * (b[2] - prm[2])
    if s1 < s0:
        t, sdf, p = 1.0, s1, b
    else:
        t, sdf, p = 0.0, s0, a
    qx, qy, qz = p[0] - sdf * nx, p[1] - sdf * ny, p[2] - sdf * nz
    return t, 0.0, sdf - r0, qx, qy, qz, -nx, -ny, -nz, sdf, t, -nx, -ny, -nz


def draw(ax, prm: np.ndarray, color: str = "tab:brown", data: np.ndarray | None = None, half_size: float = 0.4) -> None:  # noqa: ANN001, ARG001, E501
    """A square patch of the plane ``prm`` (``half_size`` [m] around its point) on a 3-D axis, in [mm]."""
    p, n = prm[0:3], prm[3:6]
    e1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    s, r = np.mgrid[-1:1:2j, -1:1:2j] * half_size
    pts = (p[:, None, None] + s[None] * e1[:, None, None] + r[None] * e2[:, None, None]) * 1e3
    ax.plot_surface(pts[0], pts[1], pts[2], color=color, alpha=0.2, linewidth=0)



def page_parts(prm: np.ndarray, data: np.ndarray | None = None) -> list[PagePart]:  # noqa: ARG001
    """The plane on the 3-D page: a thin 1.6 m square through its point, faint."""
    n = np.asarray(prm[3:6], dtype=float)
    return [PagePart("", "box", (1.6, 0.002, 1.6), np.zeros(3), y_to(n / np.linalg.norm(n)), opacity=0.25)]


#: The registry reads these two names of every shape module.
OBSTACLE = Plane
CONFIG = PlaneConfig


def bounding_sphere(prm: np.ndarray) -> tuple[float, float, float, float]:
    """An infinite ball: a half-space has no bound, so the broad phase never culls a plane."""
    return float(prm[0]), float(prm[1]), float(prm[2]), math.inf
