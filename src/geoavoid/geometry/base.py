"""What every obstacle shape shares: validation helpers, the packed parameter row, the config base.

An obstacle is packed into one row of :data:`PARAM_WIDTH` floats (its kind's
layout, lengths in [m]); the compiled pair routines read that row, and moving
obstacles are refreshed by translating the row's points (``POINT_SLOTS``).
Lengths in [m].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._compiled import njit_inline
from ..exceptions import ModelError
from ..schema import Name, StrictModel
from .motion import MotionConfig

#: Floats per packed obstacle row.
PARAM_WIDTH = 16


def perpendicular_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (x, y) with (x, y, axis) a right-handed orthonormal frame; ``axis`` must be a unit vector.

    x is ``axis`` crossed with the world's x axis (its y axis where those are parallel), normalised.
    """
    x = np.cross(axis, [1.0, 0.0, 0.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(axis, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return x, np.cross(axis, x)


def check_point(value: object, what: str) -> np.ndarray:
    """``value`` as 3 finite floats, or :class:`ModelError` naming ``what``."""
    p = np.asarray(value, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ModelError(f"{what} must be 3 finite numbers; got {value!r}")
    return p


def check_positive(value: float, what: str) -> float:
    """``value`` as a finite float > 0, or :class:`ModelError` naming ``what``."""
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ModelError(f"{what} must be a finite number > 0; got {value!r}")
    return v


def packed(*parts: object) -> np.ndarray:
    """The parts (floats and arrays) one after the other in a zero row of :data:`PARAM_WIDTH`."""
    flat = np.concatenate([np.ravel(np.asarray(p, dtype=float)) for p in parts])
    row = np.zeros(PARAM_WIDTH)
    row[: len(flat)] = flat
    return row


class ObstacleConfigBase(StrictModel):
    """Keys every obstacle kind has: ``name`` and an optional ``motion``."""

    name: Name
    motion: MotionConfig | None = None


@njit_inline
def any_perpendicular(ux: float, uy: float, uz: float) -> tuple[float, float, float]:
    """A unit vector perpendicular to (ux, uy, uz); (0, 0, 1) for the zero vector."""
    tx, ty = (1.0, 0.0) if abs(ux) < 0.9 else (0.0, 1.0)
    px, py, pz = -uz * ty, uz * tx, ux * ty - uy * tx  # u x (tx, ty, 0)
    norm = math.sqrt(px * px + py * py + pz * pz)
    if norm > 1e-12:
        return px / norm, py / norm, pz / norm
    return 0.0, 0.0, 1.0


def draw_tube(ax, base: np.ndarray, top: np.ndarray, radius: float, color: str = "tab:red") -> None:  # noqa: ANN001
    """The lateral surface of a cylinder [m] on a 3-D matplotlib axis, in [mm]."""
    axis = (top - base) / np.linalg.norm(top - base)
    e1 = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    theta, s = np.mgrid[0 : 2 * np.pi : 24j, 0:1:2j]
    pts = (
        base[:, None, None]
        + s[None] * (top - base)[:, None, None]
        + radius * (np.cos(theta)[None] * e1[:, None, None] + np.sin(theta)[None] * e2[:, None, None])
    ) * 1e3
    ax.plot_surface(pts[0], pts[1], pts[2], color=color, alpha=0.25, linewidth=0)


def draw_capsule_surface(ax, start: np.ndarray, end: np.ndarray, radius: float, color: str = "tab:red",
                         around: int = 16, per_cap: int = 5) -> None:  # noqa: ANN001  # fmt: skip
    """The surface of a capsule [m] (two half balls and the tube between) as one 3-D surface, in [mm].

    One surface of ``around`` x (2 ``per_cap`` - 1) quads: a capsule drawn as a
    tube and two whole balls was three surfaces and about 3.7 times the quads,
    which made ``scene.png`` the slowest figure of a many-link robot.
    """
    length = float(np.linalg.norm(end - start))
    axis = (end - start) / length if length > 0 else np.array([0.0, 0.0, 1.0])
    e1 = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    half = np.linspace(0.0, np.pi / 2, per_cap)  # polar angles from a pole to the equator
    polar = np.concatenate([half, np.pi - half[::-1]])  # the pole behind start ... the pole beyond end
    centre = np.repeat([0.0, length], per_cap)  # the first cap's rings on start, the second's on end: the tube between
    along = centre - radius * np.cos(polar)  # [m] along the axis from start
    ring = radius * np.sin(polar)
    theta = np.linspace(0.0, 2 * np.pi, around + 1)
    pts = (start[:, None, None] + along[None, :, None] * axis[:, None, None]
           + ring[None, :, None] * (np.cos(theta)[None, None] * e1[:, None, None]
                                    + np.sin(theta)[None, None] * e2[:, None, None])) * 1e3  # fmt: skip
    ax.plot_surface(pts[0], pts[1], pts[2], color=color, alpha=0.25, linewidth=0)


class PagePart(NamedTuple):
    """One drawable part of a shape on the 3-D page (``scene.html``), placed relative to the shape's anchor.

    The anchor is the first point of the shape's packed params (a sphere's
    centre, a cylinder's or capsule's first end, a box's centre, a plane's
    point, a mesh's or cloud's position); a moving obstacle moves its anchor.

    Attributes:
        name: The part's name under the shape ("" for a shape of one part).
        kind: ``"sphere"`` (size: radius), ``"cylinder"`` (size: length, radius;
            along its local y axis), ``"box"`` (size: the three side lengths),
            ``"mesh"`` (size: vertices (V, 3) relative to the anchor, faces (F, 3)),
            ``"points"`` (size: points (N, 3) relative to the anchor, point size [m]).
        size: As ``kind`` says [m].
        position: Where the part sits relative to the anchor [m], (3,).
        quaternion: Its rotation (x, y, z, w), or None.
        opacity: 0 to 1.
    """

    name: str
    kind: str
    size: tuple
    position: np.ndarray
    quaternion: tuple[float, float, float, float] | None = None
    opacity: float = 0.45


def y_to(u: np.ndarray) -> tuple[float, float, float, float]:
    """The (x, y, z, w) quaternion of the shortest rotation taking the y axis to the unit vector ``u``.

    ``q = (y x u, 1 + y . u) / |.| = (u_z, 0, -u_x, 1 + u_y) / |.|``; half a turn about x where u = -y.
    """
    ux, uy, uz = float(u[0]), float(u[1]), float(u[2])
    w = 1.0 + uy
    if w < 1e-12:
        return (1.0, 0.0, 0.0, 0.0)
    norm = math.sqrt(uz * uz + ux * ux + w * w)
    return (uz / norm, 0.0, -ux / norm, w / norm)


def rotation_quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """The (x, y, z, w) quaternion of a rotation matrix (Pinocchio's)."""
    import pinocchio as pin

    q = pin.Quaternion(np.asarray(R, dtype=float))
    return (float(q.x), float(q.y), float(q.z), float(q.w))
