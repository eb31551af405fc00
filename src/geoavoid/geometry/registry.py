r"""The shape registry: kind -> (config model, obstacle class, compiled pair routine, drawing).

Every shape module (:mod:`.sphere`, :mod:`.cylinder`, :mod:`.capsule`,
:mod:`.box`, :mod:`.plane`, :mod:`.mesh`, :mod:`.points`) has the same parts: an obstacle dataclass with a
``params()`` packed row (``OBSTACLE``), a config model with
``build(scale, motion)`` (``CONFIG``), ``POINT_SLOTS``, a compiled
``pair(a, b, r0, prm)``, a ``draw(ax, prm, color, data)`` (``scene.png``), a
``page_parts(prm, data)`` (``scene.html``: its parts as
:class:`~geoavoid.geometry.base.PagePart`, relative to its anchor) and a ``bounding_sphere(prm)``
(a ball holding the shape, for the broad phase of :mod:`geoavoid.collision.pairs`).
A shape of variable size (a mesh's hull, a cloud's tree) also has a
``DATA_SLOT``: its obstacle's ``data()`` is appended to the scene's one flat
*shape data* array, ``params(offset)`` writes where it starts into that slot,
and its ``pair(a, b, r0, prm, data)`` reads it there. The config schema, the
obstacle union and the figures take every module of :data:`SHAPES`. The compiled routine
is the only implementation of its distance: the numpy API
(:mod:`.distance`), the pair model (:mod:`geoavoid.collision.pairs`) and the fused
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
(``njit_inline``); the long ones (box, cylinder, mesh, points) are called, so
that each is compiled once.

**Compile tiers.** A module's ``TIER`` says which kernels compile its routine:
a scene's kernels include every kind of a tier up to the largest of its
shapes'. Tier 0 (sphere, plane: short, inlined) is in every kernel, tier 1
(the capsule: inlined, with its segment-segment routine) in those of scenes
with a capsule obstacle or self pairs, tier 2 (cylinder, box, mesh, points:
the long ones) in those of scenes with any of them. The scene's
:data:`ShapeData` carries the kinds its kernels include as the *type* of a
tuple (``0`` included, ``None`` left out), so numba compiles
:func:`pair_distance` without the branches of the kinds left out: the
kernels of the paper's sphere scene compile in about half the time (no GJK,
no ball tree, no Brent search), and without the capsule another 1-1.5 s of
CPU less. Tiers, not one variant per set of kinds, keep the number of
compiled variants of each kernel at three (each variant compiles once and
is cached).

Adding a shape: one module with those parts, one line in :data:`SHAPES`, and
one line in :func:`_dispatch` (numba cannot call through a table of
functions without an experimental feature, so the dispatch is spelled out).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

import numpy as np

from .._compiled import HAVE_NUMBA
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


#: The scene's shape data as every compiled pair routine receives it: ``(values, kinds)``, ``values`` the flat
#: array meshes and clouds point into (at least one float), ``kinds`` one entry per registered kind, ``0`` where
#: the scene's kernels include the kind's routine and ``None`` where they leave it out (its type, not its value,
#: decides what numba compiles). A plain tuple: numba types a named tuple on every call from Python, about
#: 1.8 us against 0.2 us (measured).
ShapeData = tuple[np.ndarray, tuple]


def compiled_kinds(kinds: Sequence[str]) -> tuple:
    """The kinds of a :data:`ShapeData` for a scene of ``kinds``: every kind of a tier up to the largest of theirs."""
    tier = max((shape(k).TIER for k in kinds), default=0)
    return tuple(0 if m.TIER <= tier else None for m in SHAPES)


def shape_data(obstacles: Sequence, kinds: Sequence[str] = ()) -> tuple[ShapeData, list[np.ndarray]]:
    """The scene's :data:`ShapeData` and each obstacle's packed row pointing into its values.

    A kind with a ``DATA_SLOT`` (a mesh, a cloud) appends its obstacle's
    ``data()`` and gets its start as ``params(offset)``; the array holds at
    least one float, so that its type is the same for every scene. The
    kernels include the obstacles' kinds and ``kinds`` (the pairs' other
    kinds: ``capsule`` for self pairs).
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
    used = [ob.kind for ob in obstacles] + list(kinds)
    return (np.concatenate(parts), compiled_kinds(used)), rows


@functools.cache
def _dispatch(included: tuple[bool, ...]) -> Callable[..., Any]:
    """The pair dispatch over the kinds ``included`` (one flag per registered kind).

    The flags are closure constants: numba removes the branches of the kinds
    left out before it types them, so their routines are not compiled.
    """
    sphere_in, cylinder_in, capsule_in, box_in, plane_in, mesh_in, points_in = included

    def dispatch(kind, a, b, r0, prm, data):  # noqa: ANN001, ANN202 - compiled
        if sphere_in:
            if kind == 0:
                return sphere.pair(a, b, r0, prm)
        if cylinder_in:
            if kind == 1:
                return cylinder.pair(a, b, r0, prm)
        if capsule_in:
            if kind == 2:
                return capsule.pair(a, b, r0, prm)
        if box_in:
            if kind == 3:
                return box.pair(a, b, r0, prm)
        if plane_in:
            if kind == 4:
                return plane.pair(a, b, r0, prm)
        if mesh_in:
            if kind == 5:
                return mesh.pair(a, b, r0, prm, data[0])
        if points_in:
            if kind == 6:
                return points.pair(a, b, r0, prm, data[0])
        nan = math.nan  # not reached: kinds are checked where pairs are built
        return nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan

    return dispatch


def pair_distance(kind, a, b, r0, prm, data):  # noqa: ANN001, ANN201 - compiled
    """The uniform pair tuple of capsule (a, b, r0) against the shape ``prm`` of code ``kind``.

    ``data`` is the scene's :data:`ShapeData`; a kind it leaves out gives NaN
    (pairs are built only for the scene's kinds).
    """
    return _dispatch(tuple(k is not None for k in data[1]))(kind, a, b, r0, prm, data)


if HAVE_NUMBA:
    from numba import types
    from numba.extending import overload

    @overload(pair_distance, inline="always")
    def _pair_distance_compiled(kind, a, b, r0, prm, data):  # noqa: ANN001, ANN202 - numba typing
        """In compiled code: :func:`_dispatch` for the kinds of ``data``'s type."""
        kinds = data.types[1].types
        return _dispatch(tuple(not isinstance(t, types.NoneType) for t in kinds))
