r"""A robot's model from a URDF: the Pinocchio model (root joint, locked joints) and its collision capsules.

Lengths in [m]; meshes are read only for the collision capsules.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np
import pinocchio as pin

from ..exceptions import ModelError
from ..files import c_stderr_captured
from .links import LinkSpec

logger = logging.getLogger(__name__)

RootJoint = Literal["fixed", "planar", "free_flyer"]


class UrdfModel(NamedTuple):
    """A URDF read: the (reduced) model, the capsules of its collision model, the geometries skipped, counts by kind."""

    model: pin.Model
    capsules: list[LinkSpec]
    skipped: list[str]
    kinds: dict[str, int]


def read_urdf(
    path: str | Path,
    locked_joints: Sequence[str] = (),
    locked_values: Sequence[float] | None = None,
    root_joint: RootJoint = "fixed",
    collision_capsules: bool = False,
    package_dirs: Sequence[str | Path] | None = None,
    fit: int = 0,
) -> UrdfModel:
    """Read a URDF: the model and, with ``collision_capsules``, its capsules; meshes are read only then.

    Args:
        path: URDF file.
        locked_joints: Joints removed from the model (e.g. gripper fingers),
            held at ``locked_values`` (default: their neutral value).
        locked_values: Values [rad or m] of the locked joints.
        root_joint: ``"fixed"`` (the URDF's root is the world), ``"planar"``
            (x, y, yaw: a mobile base) or ``"free_flyer"`` (a floating base).
        collision_capsules: Also turn the URDF's capsule, cylinder and sphere
            collision geometries into links (:func:`urdf_collision_links`).
        package_dirs: Where ``package://`` mesh paths are looked up; default
            the URDF's folder and every folder above it (as a config does).
        fit: With ``collision_capsules``, fit this many capsules to the
            collision meshes (and boxes) of each URDF link
            (:mod:`geoavoid.geometry.fit`: every vertex inside); 0 skips them.

    Raises:
        ModelError: If the file cannot be parsed or a joint is unknown.
    """
    roots = {"fixed": None, "planar": pin.JointModelPlanar, "free_flyer": pin.JointModelFreeFlyer}
    if root_joint not in roots:
        raise ModelError(f"unknown root joint {root_joint!r}; expected one of {list(roots)}")
    try:
        with c_stderr_captured() as printed:
            make_root = roots[root_joint]
            if make_root is None:
                full = pin.buildModelFromUrdf(str(path))
            else:
                full = pin.buildModelFromUrdf(str(path), make_root())
            geometry = None
            if collision_capsules:
                above = [Path(path).resolve().parent, *Path(path).resolve().parents]
                dirs = [str(d) for d in (above if package_dirs is None else package_dirs)]
                geometry = pin.buildGeomFromUrdf(full, str(path), pin.COLLISION, package_dirs=dirs)
    except (ValueError, RuntimeError) as err:
        parser = " ".join(printed[0].split()) if printed and printed[0].strip() else ""
        detail = " ".join(str(err).split()) + (f" (the URDF parser: {parser[:200]})" if parser else "")
        raise ModelError(f"cannot read URDF {str(path)!r}: {detail}") from err
    if printed and printed[0].strip():  # a URDF read with complaints: said once, on one line
        logger.warning("URDF %s: %s", path, " ".join(printed[0].split())[:300])
    model = full
    if locked_joints:
        ids = []
        for name in locked_joints:
            if not full.existJointName(name):
                raise ModelError(f"joint {name!r} is not in {str(path)!r}")
            ids.append(full.getJointId(name))
        q_ref = pin.neutral(full)
        if locked_values is not None:
            for name, value in zip(locked_joints, locked_values, strict=True):
                q_ref[full.joints[full.getJointId(name)].idx_q] = value
        if geometry is None:
            model = pin.buildReducedModel(full, ids, q_ref)
        else:
            model, geometry = pin.buildReducedModel(full, geometry, ids, q_ref)
    capsules: list[LinkSpec] = []
    skipped: list[str] = []
    kinds: dict[str, int] = {}
    if geometry is not None:
        capsules, skipped, kinds = urdf_collision_links(model, geometry, fit)
    made = ("capsule", "cylinder", "sphere", "fitted")
    if geometry is not None and skipped and not any(k in kinds for k in made):
        logger.warning("%s: the collision model has no capsule, cylinder or sphere; %d geometries skipped "
                       "(meshes, boxes): pass fit=1 to fit capsules to them", path, len(skipped))  # fmt: skip
    return UrdfModel(model, capsules, skipped, kinds)


def urdf_collision_links(
    model: pin.Model, geometry: pin.GeometryModel, fit: int = 0
) -> tuple[list[LinkSpec], list[str], dict[str, int]]:
    r"""Capsule links from a collision :class:`pinocchio.GeometryModel`, the geometries skipped, and a count per kind.

    * a capsule gives the same capsule;
    * a cylinder of radius r and length 2h gives the capsule of the same axis,
      length and radius, which contains it (it adds two half-spheres of radius r);
    * a sphere gives a capsule of zero length;
    * meshes (and boxes) are skipped (returned by name), or with ``fit`` >= 1,
      all of one URDF link's are fitted with ``fit`` capsules containing every
      vertex (:func:`geoavoid.geometry.fit.fit_capsules`), named after that
      link (``<link>_fit``, ``<link>_fit1``, ...);
    * other shapes are skipped.

    Each capsule runs between two new points of its geometry's parent joint
    (its placement times :math:`(0, 0, \pm h)`), stands for the URDF link of
    its parent frame in an SRDF, and is named after the geometry. The counts
    are of ``capsule``, ``cylinder``, ``sphere``, ``mesh``, ``box`` and ``other``
    geometries, and of ``fitted`` capsules.
    """
    import coal

    from ..geometry.fit import fit_capsules

    links: list[LinkSpec] = []
    skipped: list[str] = []
    kinds: dict[str, int] = {}
    hulls: dict[str, tuple[str, list[np.ndarray]]] = {}  # body -> (joint frame, vertices in the joint frame)

    def joint_frame_of(obj) -> str:  # noqa: ANN001 - a GeometryObject
        joint_frame = 0  # the universe's frame for a geometry on the world
        if obj.parentJoint:
            joint_frame = next(i for i, f in enumerate(model.frames)
                               if f.type == pin.FrameType.JOINT and f.parentJoint == obj.parentJoint)  # fmt: skip
        return model.frames[joint_frame].name

    for obj in geometry.geometryObjects:
        shape = obj.geometry
        if isinstance(shape, (coal.Capsule, coal.Cylinder)):
            half = float(shape.halfLength)
            kind = "capsule" if isinstance(shape, coal.Capsule) else "cylinder"
        elif isinstance(shape, coal.Sphere):
            half, kind = 0.0, "sphere"
        else:
            kind = "box" if isinstance(shape, coal.Box) else ("mesh" if hasattr(shape, "vertices") else "other")
            kinds[kind] = kinds.get(kind, 0) + 1
            if fit >= 1 and kind in ("mesh", "box"):
                if kind == "box":
                    h = np.asarray(shape.halfSide, dtype=float)
                    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
                    vertices = corners
                else:
                    vertices = np.asarray(shape.vertices(), dtype=float).reshape(-1, 3)
                placed = vertices @ obj.placement.rotation.T + obj.placement.translation
                body = model.frames[obj.parentFrame].name
                hulls.setdefault(body, (joint_frame_of(obj), []))[1].append(placed)
            else:
                skipped.append(obj.name)
            continue
        kinds[kind] = kinds.get(kind, 0) + 1
        start = obj.placement.act(np.array([0.0, 0.0, -half]))
        end = obj.placement.act(np.array([0.0, 0.0, half]))
        name = joint_frame_of(obj)
        links.append(LinkSpec(obj.name.replace("-", "_"), name, name, float(shape.radius),
                              tuple(start), tuple(end), body=model.frames[obj.parentFrame].name))  # fmt: skip
    for body, (frame, parts) in hulls.items():
        try:
            capsules = fit_capsules(np.vstack(parts), fit)
        except ValueError as err:
            raise ModelError(f"link {body!r}: cannot fit capsules to its collision meshes ({err})") from None
        for i, cap in enumerate(capsules):
            name = f"{body}_fit" + (str(i + 1) if len(capsules) > 1 else "")
            links.append(LinkSpec(name.replace("-", "_"), frame, frame, float(cap.radius), tuple(cap.start),
                                  tuple(cap.end), body=body))  # fmt: skip
            kinds["fitted"] = kinds.get("fitted", 0) + 1
    return links, skipped, kinds
