r"""Sphere obstacles: a solid ball of radius r around a centre c.

Packed row: ``[cx, cy, cz, r]`` [m]. Against a capsule (a, b, r0), the clamped
projection of the centre on the segment (paper eq. 1):

.. math:: t^* = \mathrm{clip}\Big(\frac{(c-a)\cdot(b-a)}{|b-a|^2}, 0, 1\Big),\qquad
          d = |c - p(t^*)| - r - r_0

The centre distance is :math:`|c - p(t^*)|` (the paper's :math:`d_1, d_2`).
When c lies on the axis the normal is any unit vector perpendicular to the
segment (the gap is then exactly :math:`-r - r_0`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .._compiled import njit_inline
from ..schema import Positive, Vec3
from .base import ObstacleConfigBase, PagePart, any_perpendicular, check_point, check_positive, packed
from .motion import Motion, Static

TIER = 0  # compiled into every kernel (registry: compile tiers)
POINT_SLOTS = (0,)


@dataclass(frozen=True)
class Sphere:
    """Solid ball of ``radius`` [m] around ``center`` [m], moving with ``motion``."""

    name: str
    center: np.ndarray
    radius: float
    motion: Motion = field(default_factory=Static)
    kind: str = field(default="sphere", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", check_point(self.center, f"sphere {self.name!r} center"))
        object.__setattr__(self, "radius", check_positive(self.radius, f"sphere {self.name!r} radius"))

    def params(self) -> np.ndarray:
        """The packed row ``[center, radius]``."""
        return packed(self.center, self.radius)


class SphereConfig(ObstacleConfigBase):
    """``{type: sphere, name, center, radius}``."""

    type: Literal["sphere"]
    center: Vec3
    radius: Positive

    def build(self, scale: float, motion: Motion) -> Sphere:
        """The SI obstacle (``scale`` converts lengths to [m])."""
        return Sphere(self.name, np.array(self.center) * scale, self.radius * scale, motion)


@njit_inline
def pair(a, b, r0, prm):  # noqa: ANN001, ANN201 - compiled
    """Capsule (a, b, r0) against the sphere ``prm``; the uniform pair tuple (see :mod:`.registry`)."""
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    uu = ux * ux + uy * uy + uz * uz
    inv = 1.0 / uu if uu > 0.0 else 0.0
    t, dx, dy, dz, dist = segment_to_point(a[0], a[1], a[2], ux, uy, uz, inv, prm[0], prm[1], prm[2])
    return ball_contact(t, dx, dy, dz, dist, ux, uy, uz, prm[0], prm[1], prm[2], prm[3], dist - prm[3] - r0)


@njit_inline
def segment_to_point(ax, ay, az, ux, uy, uz, inv, cx, cy, cz):  # noqa: ANN001, ANN201 - compiled
    """(t*, c - p(t*), |c - p(t*)|) from the point c to the segment a + t u, t in [0, 1].

    ``inv`` is 1 / |u|^2 (0: a point).

    Branch-free, so that the broad phase's loop over every obstacle's ball
    vectorizes; it bounds each obstacle by ``|c - p(t*)| - R - r0``, which for a
    sphere is the gap itself: both take it from here, so a sphere's pair has the
    same bits whether the broad phase computes it or :func:`pair` does.
    """
    wx, wy, wz = cx - ax, cy - ay, cz - az
    t = min(max((wx * ux + wy * uy + wz * uz) * inv, 0.0), 1.0)
    dx, dy, dz = wx - t * ux, wy - t * uy, wz - t * uz
    return t, dx, dy, dz, math.sqrt(dx * dx + dy * dy + dz * dz)


@njit_inline
def ball_contact(t, dx, dy, dz, dist, ux, uy, uz, cx, cy, cz, r, gap):  # noqa: ANN001, ANN201 - compiled
    """The uniform pair tuple of a capsule against the ball (c, r), from :func:`segment_to_point` and the gap."""
    if dist > 1e-15:
        inv_dist = 1.0 / dist
        nx, ny, nz = dx * inv_dist, dy * inv_dist, dz * inv_dist
    else:  # the centre on the axis: any normal of the link
        nx, ny, nz = any_perpendicular(ux, uy, uz)
    qx, qy, qz = cx - r * nx, cy - r * ny, cz - r * nz
    return t, 0.0, gap, qx, qy, qz, nx, ny, nz, dist, t, nx, ny, nz


def draw(ax, prm: np.ndarray, color: str = "tab:red", data: np.ndarray | None = None) -> None:  # noqa: ANN001, ARG001
    """The sphere ``prm`` on a 3-D matplotlib axis, in [mm]."""
    u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
    c, r = prm[:3] * 1e3, prm[3] * 1e3
    x, y, z = c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v), c[2] + r * np.cos(v)
    ax.plot_surface(x, y, z, color=color, alpha=0.25, linewidth=0)



def page_parts(prm: np.ndarray, data: np.ndarray | None = None) -> list[PagePart]:  # noqa: ARG001
    """The sphere on the 3-D page: one ball at its centre."""
    return [PagePart("", "sphere", (float(prm[3]),), np.zeros(3))]


#: The registry reads these two names of every shape module.
OBSTACLE = Sphere
CONFIG = SphereConfig


def bounding_sphere(prm: np.ndarray) -> tuple[float, float, float, float]:
    """(centre [m], radius [m]) of a ball holding the shape: the sphere itself (the broad phase's bound)."""
    return float(prm[0]), float(prm[1]), float(prm[2]), float(prm[3])
