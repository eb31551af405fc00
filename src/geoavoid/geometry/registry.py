r"""The shape registry: kind -> (config model, obstacle class, compiled pair routine, drawing).

Every shape module (:mod:`.sphere`, :mod:`.cylinder`, :mod:`.capsule`,
:mod:`.box`, :mod:`.plane`, :mod:`.mesh`, :mod:`.points`) has the same parts: an obstacle dataclass with a
``params()`` packed row (``OBSTACLE``), a config model with
``build(scale, motion)`` (``CONFIG``), ``POINT_SLOTS``, a compiled
``pair(a, b, r0, prm)``, a ``draw(ax, prm, color, data)`` and a ``bounding_sphere(prm)``
(a ball holding the shape, for the broad phase of :mod:`geoavoid.collision`).
A shape of variable size (a mesh's hull, a cloud's tree) also has a
``DATA_SLOT``: its obstacle's ``data()`` is appended to the scene's one flat
*shape data* array, ``params(offset)`` writes where it starts into that slot,
and its ``pair(a, b, r0, prm, data)`` reads it there. The config schema, the
obstacle union and the figures take every module of :data:`SHAPES`. The compiled routine
is the only implementation of its distance: the numpy API
(:mod:`.distance`), the pair model (:mod:`geoavoid.collision`) and the fused
step all call it through :func:`pair_distance`.

Every ``pair`` returns the same 14 floats, the **uniform pair tuple**:

``(t, u, gap, qx, qy, qz, nx, ny, nz, centre, tc, cnx, cny, cnz)``

with t the parameter of the witness point on the capsule axis a-b, u that on
the second capsule's axis (0 for other shapes), the signed gap [m], q the
witness point on the obstacle's surface [m], n the unit normal from the
capsule to the obstacle, and the centre distance [m] with its own parameter
and normal (for the cylinder, the distance between the axis segments; for
every other shape the same t and n as the gap).

The small routines (sphere, capsule, plane) are inlined into the callers
(``njit_inline``); the long ones (box, cylinder) are called, so that each is
compiled once.

Adding a shape: one module with those parts, one line in :data:`SHAPES`, and
one line in :func:`pair_distance` (numba cannot call through a table of
functions without an experimental feature, so the dispatch is spelled out).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from types import ModuleType

import numpy as np

from .._compiled import njit_inline
from ..exceptions import ModelError
from . import box, capsule, cylinder, mesh, plane, points, sphere

#: The shape modules; a kind's code is its index here.
SHAPES: tuple[ModuleType, ...] = (sphere, cylinder, capsule, box, plane, mesh, points)
KINDS: tuple[str, ...] = tuple(m.__name__.rsplit(".", 1)[-1] for m in SHAPES)
CONFIG_MODELS = tuple(m.CONFIG for m in SHAPES)
OBSTACLE_TYPES = tuple(m.OBSTACLE for m in SHAPES)
#: The code of the capsule kind, which link-link (self-collision) pairs use too.
CAPSULE = KINDS.index("capsule")


def shape(kind: str) -> ModuleType:
    """The module of ``kind``.

    Raises:
        ModelError: For a kind that is not registered.
    """
    if kind not in KINDS:
        raise ModelError(f"unknown obstacle kind {kind!r}; known kinds: {list(KINDS)}")
    return SHAPES[KINDS.index(kind)]


def code(kind: str) -> int:
    """The integer code of ``kind`` in compiled code (see :func:`shape` for errors)."""
    shape(kind)
    return KINDS.index(kind)


def shape_data(obstacles: Sequence) -> tuple[np.ndarray, list[np.ndarray]]:
    """The scene's flat shape data and each obstacle's packed row pointing into it.

    A kind with a ``DATA_SLOT`` (a mesh, a cloud) appends its obstacle's
    ``data()`` and gets its start as ``params(offset)``; the array holds at
    least one float, so that its type is the same for every scene.
    """
    parts, rows, size = [np.zeros(1)], [], 1
    for ob in obstacles:
        if getattr(shape(ob.kind), "DATA_SLOT", None) is None:
            rows.append(ob.params())
            continue
        block = np.asarray(ob.data(), dtype=float)
        rows.append(ob.params(size))
        parts.append(block)
        size += len(block)
    return np.concatenate(parts), rows


@njit_inline
def pair_distance(kind, a, b, r0, prm, data):  # noqa: ANN001, ANN201 - compiled
    """The uniform pair tuple of capsule (a, b, r0) against the shape ``prm`` of code ``kind`` (data: ``data``)."""
    if kind == 0:
        return sphere.pair(a, b, r0, prm)
    if kind == 1:
        return cylinder.pair(a, b, r0, prm)
    if kind == 2:
        return capsule.pair(a, b, r0, prm)
    if kind == 3:
        return box.pair(a, b, r0, prm)
    if kind == 4:
        return plane.pair(a, b, r0, prm)
    if kind == 5:
        return mesh.pair(a, b, r0, prm, data)
    if kind == 6:
        return points.pair(a, b, r0, prm, data)
    nan = math.nan  # not reached: kinds are checked where pairs are built
    return nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan
