"""What every obstacle shape shares: validation helpers, the packed parameter row, the config base.

An obstacle is packed into one row of :data:`PARAM_WIDTH` floats (its kind's
layout, lengths in [m]); the compiled pair routines read that row, and moving
obstacles are refreshed by translating the row's points (``POINT_SLOTS``).
Lengths in [m].
"""

from __future__ import annotations

import math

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
