r"""Independent verification of a run: its joint trajectory replayed through Pinocchio, every pair measured by coal.

``geoavoid verify RESULTS_DIR`` (and ``geoavoid run --verify``) reads the
recorded configurations :math:`q_k` of each controller, and

* measures every pair with coal (``coal.distance`` on coal's own capsule,
  sphere, box, cylinder and half-space shapes, at the obstacles' poses of
  :math:`t_k`; a self pair by coal's GJK on the two segments,
  :func:`segments_gap`), which shares no distance code with geoavoid, at every sample
  and between samples: each interval is cut into
  :math:`n = \lceil \delta / (r_{min}/10) \rceil` sub-steps, with :math:`\delta`
  the largest motion of a link point or an obstacle over the interval, so that
  no link point moves by more than a tenth of the smallest radius between two
  checks (the configurations between samples on the geodesic
  :math:`q_k \oplus s\, \dot q_k \Delta t`, ``pinocchio.interpolate``);
* compares coal's gaps at the samples with the recorded ones (the largest
  disagreement, separated samples apart from penetrating ones, whose depth
  coal computes with EPA; with a broad phase, a recorded gap above its margin
  is a lower bound, and counts as a disagreement only by how much it exceeds
  coal's);
* recovers the joint velocities from the trajectory,
  :math:`\dot q_k = (q_{k+1} \ominus q_k) / \Delta t`, and their changes, and
  sets the per-joint peaks against the robot's speed and acceleration limits.

It writes ``verify.json`` beside the run's files.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..files import write_json
from ..geometry.base import perpendicular_basis

#: Sub-steps are chosen so that no link point moves more than this fraction of the smallest radius between checks.
MOTION_FRACTION = 0.1
#: The most sub-steps of one interval (a jump this large is reported, not hidden: ``substeps_capped``).
MAX_SUBSTEPS = 1000


def _frame_along(p0: np.ndarray, p1: np.ndarray) -> tuple[Any, float]:
    """A coal transform whose z axis runs from p0 to p1, at their mid-point, and the length."""
    import coal

    u = p1 - p0
    length = float(np.linalg.norm(u))
    z = u / length if length > 0 else np.array([0.0, 0.0, 1.0])
    x, y = perpendicular_basis(z)
    return coal.Transform3s(np.column_stack([x, y, z]), 0.5 * (p0 + p1)), length


def capsule(p0: np.ndarray, p1: np.ndarray, radius: float) -> tuple[Any, Any]:
    """Coal's capsule (a sphere for a zero-length segment) from p0 to p1 [m]: ``(shape, transform)``."""
    import coal

    tf, length = _frame_along(p0, p1)
    return (coal.Capsule(radius, length) if length > 0 else coal.Sphere(radius)), tf


def obstacle_shape(ob: Any, t: float) -> tuple[Any, Any]:
    """Coal's shape and transform of obstacle ``ob`` at time ``t`` [s] (its pose moved by ``motion.offset(t)``).

    Raises:
        ValueError: For an obstacle kind coal is not given here.
    """
    import coal

    o = ob.motion.offset(t)
    if ob.kind == "sphere":
        return coal.Sphere(ob.radius), coal.Transform3s(np.eye(3), ob.center + o)
    if ob.kind == "box":
        return coal.Box(*(2.0 * ob.half_extents)), coal.Transform3s(ob.rotation, ob.center + o)
    if ob.kind == "plane":
        n = ob.normal / np.linalg.norm(ob.normal)
        return coal.Halfspace(n, float(n @ (ob.point + o))), coal.Transform3s()
    if ob.kind == "cylinder":
        tf, length = _frame_along(ob.base + o, ob.top + o)
        return coal.Cylinder(ob.radius, length), tf
    if ob.kind == "capsule":
        return capsule(ob.start + o, ob.end + o, ob.radius)
    if ob.kind == "mesh":
        return _convex(ob), coal.Transform3s(np.eye(3), o)
    raise ValueError(f"obstacle {ob.name!r}: kind {ob.kind!r} has no coal shape in geoavoid.studies.verify")


_CONVEX: dict[int, tuple[Any, Any]] = {}


def _convex(ob: Any) -> Any:
    """Coal's ``Convex`` hull of a mesh obstacle's hull vertices at its start pose (built once per obstacle)."""
    import coal

    kept = _CONVEX.get(id(ob))
    if kept is not None and kept[0] is ob:
        return kept[1]
    vertices = coal.StdVec_Vec3s()
    for v in ob.hull_vertices:
        vertices.append(np.asarray(v, dtype=float))
    shape = coal.Convex.convexHull(vertices, False, "")
    _CONVEX[id(ob)] = (ob, shape)
    return shape


def cloud_gap(p0: np.ndarray, p1: np.ndarray, radius: float, ob: Any, t: float) -> float:
    """The gap [m] of capsule p0-p1 to a point cloud at time ``t`` [s], by brute force over every point (numpy)."""
    pts = ob.points + ob.motion.offset(t)
    u = p1 - p0
    uu = float(u @ u)
    s = np.clip(((pts - p0) @ u) / uu, 0.0, 1.0) if uu > 0 else np.zeros(len(pts))
    return float(np.min(np.linalg.norm(pts - (p0 + s[:, None] * u), axis=1))) - radius - ob.radius


def coal_gap(shape1: Any, tf1: Any, shape2: Any, tf2: Any) -> float:
    """Coal's signed distance [m]: the gap when separated, minus the penetration depth (EPA) otherwise."""
    import coal

    request = coal.DistanceRequest()
    request.gjk_tolerance = 1e-12
    request.gjk_max_iterations = 1000
    request.epa_tolerance = 1e-12
    return float(coal.distance(shape1, tf1, shape2, tf2, request, coal.DistanceResult()))


def segments_gap(link1: tuple[Any, Any], radius1: float, link2: tuple[Any, Any], radius2: float) -> float:
    """The gap of two link capsules [m]: coal's GJK distance between their segments, minus both radii.

    A capsule's signed distance is exactly that, separated or not. Coal's own
    capsule-capsule routine (``coal.distance`` on two ``Capsule``) can be off
    by about 1e-6 m when the segments are nearly parallel (a Panda self
    pair of ``panda_moving_obstacles.yaml``: 1.05e-6 m, where GJK on the
    segments and a dense search agree with geoavoid to 1e-10 m); GJK on the
    segments' Minkowski difference (no swept spheres) converges in a few
    iterations on the four vertices. Segments that cross give -(r1 + r2).
    """
    import coal

    (shape1, tf1), (shape2, tf2) = link1, link2
    minkowski = coal.MinkowskiDiff()
    minkowski.set(shape1, shape2, tf1, tf2, False)  # the inner shapes: the segments (a point for a sphere)
    gjk = coal.GJK(1000, 1e-14)
    status = gjk.evaluate(minkowski, np.array([1.0, 0.0, 0.0]), np.zeros(2, dtype=np.int32))
    if status == coal.GJKStatus.Collision:  # the segments cross
        return -(radius1 + radius2)
    if status not in (coal.GJKStatus.NoCollision, coal.GJKStatus.CollisionWithPenetrationInformation):
        return coal_gap(shape1, tf1, shape2, tf2)  # did not converge (not seen): coal's capsule routine instead
    return float(np.linalg.norm(gjk.ray)) - radius1 - radius2  # the segments' distance (the capsules may overlap)


def pair_gaps(scenario: Any, q: np.ndarray, t: float) -> np.ndarray:
    """Coal's gap of every pair of ``scenario`` at ``q``, time ``t`` [s], in the order of ``scenario.pairs.names``.

    A point cloud has no coal shape here: its gap is the brute-force minimum over its points (:func:`cloud_gap`).
    """
    robot, pairs = scenario.robot, scenario.pairs
    kin = robot.kinematics(q)
    links = [capsule(kin.segment_start[n], kin.segment_end[n], robot.link_radii[n]) for n in range(len(robot.links))]
    bodies = [None if ob.kind == "points" else obstacle_shape(ob, t) for ob in scenario.obstacles]
    out = np.empty(pairs.n_pairs)
    for p in range(pairs.n_pairs):
        a, b, o = int(pairs.link_index[p]), int(pairs.other_link[p]), int(pairs.obstacle_index[p])
        if o >= 0 and bodies[o] is None:  # a cloud: no coal shape, brute force instead
            out[p] = cloud_gap(kin.segment_start[a], kin.segment_end[a], robot.link_radii[a], scenario.obstacles[o], t)
            continue
        if o < 0:  # a self pair: two capsules
            out[p] = segments_gap(links[a], robot.link_radii[a], links[b], robot.link_radii[b])
            continue
        out[p] = coal_gap(*links[a], *bodies[o])
    return out


def _substeps(scenario: Any, q0: np.ndarray, q1: np.ndarray, t0: float, t1: float, r_min: float) -> int:
    """Sub-steps of one interval: its largest link-point or obstacle motion over a tenth of the smallest radius."""
    robot = scenario.robot
    motion = float(np.max(np.linalg.norm(robot.kinematics(q1).points - robot.kinematics(q0).points, axis=1)))
    for ob in scenario.obstacles:
        motion += 0.0 if not ob.motion.moving else float(np.linalg.norm(ob.motion.offset(t1) - ob.motion.offset(t0)))
    return max(1, math.ceil(motion / (MOTION_FRACTION * r_min)))


def joint_peaks(t: np.ndarray, q: np.ndarray, model: pin.Model, qdot_max: np.ndarray, qddot_max: np.ndarray,
                names: tuple[str, ...]) -> dict[str, Any]:  # fmt: skip
    """Per-joint speed and acceleration peaks of the trajectory, from its configurations, against the limits."""
    if len(t) < 2:
        return {"speed": None, "acceleration": None}
    dt = float(t[1] - t[0])
    qdot = np.array([pin.difference(model, q[k], q[k + 1]) / dt for k in range(len(t) - 1)])
    qddot = np.diff(qdot, axis=0, prepend=np.zeros((1, qdot.shape[1]))) / dt  # from rest
    out: dict[str, Any] = {}
    for what, values, limits in (("speed", np.abs(qdot), qdot_max), ("acceleration", np.abs(qddot), qddot_max)):
        k, i = np.unravel_index(int(np.argmax(values)), values.shape)
        limited = limits < 1e6
        ratio = np.where(limited, values / np.where(limited, limits, 1.0), 0.0)
        kr, ir = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        out[what] = {
            "max": float(values[k, i]), "joint": names[i], "t": float(t[k]),
            "max_ratio": float(ratio[kr, ir]) if limited.any() else None,
            "max_ratio_joint": names[ir] if limited.any() else None,
            "joints_over_limit": [names[j] for j in np.flatnonzero((ratio > 1.0 + 1e-6).any(axis=0))],
        }  # fmt: skip
    return out


def verify_trajectory(scenario: Any, t: np.ndarray, q: np.ndarray, recorded: np.ndarray | None) -> dict[str, Any]:
    """The verification of one trajectory (module docstring); ``recorded`` is its gaps (N, P) or None."""
    names = scenario.pairs.names
    r_min = float(scenario.robot.link_radii.min())
    at_samples = np.array([pair_gaps(scenario, q[k], float(t[k])) for k in range(len(t))]).reshape(len(t), len(names))
    best = at_samples.min(axis=0) if len(t) else np.full(len(names), np.inf)
    best_t = t[np.argmin(at_samples, axis=0)] if len(t) else np.zeros(len(names))
    checks, capped = len(t), 0
    for k in range(len(t) - 1):
        n = _substeps(scenario, q[k], q[k + 1], float(t[k]), float(t[k + 1]), r_min)
        if n > MAX_SUBSTEPS:
            n, capped = MAX_SUBSTEPS, capped + 1
        for j in range(1, n):
            s = j / n
            tj = float(t[k] + s * (t[k + 1] - t[k]))
            gaps = pair_gaps(scenario, pin.interpolate(scenario.robot.model, q[k], q[k + 1], s), tj)
            checks += 1
            lower = gaps < best
            best, best_t = np.where(lower, gaps, best), np.where(lower, tj, best_t)
    pairs: dict[str, Any] = {}
    for p, name in enumerate(names):
        entry: dict[str, Any] = {"min_gap_m": float(best[p]), "t_min": float(best_t[p]),
                                 "min_gap_at_samples_m": float(at_samples[:, p].min()) if len(t) else None}  # fmt: skip
        if recorded is not None:
            # Above the broad phase's margin a recorded gap is a lower bound (a culled pair): it must not exceed coal's.
            bound = recorded[:, p] > scenario.pairs.margin
            diff = np.abs(at_samples[:, p] - recorded[:, p])
            diff[bound] = np.maximum(recorded[bound, p] - at_samples[bound, p], 0.0)
            separated = at_samples[:, p] > 0
            entry["max_disagreement_separated_m"] = float(diff[separated].max()) if separated.any() else None
            entry["max_disagreement_penetrating_m"] = float(diff[~separated].max()) if (~separated).any() else None
            if np.isfinite(scenario.pairs.margin):
                entry["lower_bound_samples"] = int(bound.sum())
        pairs[name] = entry
    worst = int(np.argmin(best)) if len(names) else -1
    out: dict[str, Any] = {
        "samples": len(t),
        "checks": checks,
        "substeps_capped": capped,
        "min_gap_m": float(best[worst]) if worst >= 0 else None,
        "min_gap_pair": names[worst] if worst >= 0 else None,
        "min_gap_t": float(best_t[worst]) if worst >= 0 else None,
        "penetrates": bool(worst >= 0 and best[worst] < 0),
    }
    if recorded is not None:
        sep = [v["max_disagreement_separated_m"] for v in pairs.values()
               if v["max_disagreement_separated_m"] is not None]  # fmt: skip
        pen = [v["max_disagreement_penetrating_m"] for v in pairs.values()
               if v["max_disagreement_penetrating_m"] is not None]  # fmt: skip
        out["max_disagreement_separated_m"] = max(sep) if sep else None
        out["max_disagreement_penetrating_m"] = max(pen) if pen else None
    robot = scenario.robot
    out["joints"] = joint_peaks(t, q, robot.model, robot.qdot_max, robot.qddot_max, robot.velocity_names)
    out["pairs"] = pairs
    return out


def verify_run(out_dir: str | Path) -> dict[str, Any]:
    """Verify every controller of a ``geoavoid run`` folder and write its ``verify.json``; return its content.

    Raises:
        ConfigError: If the folder, its summary, its config or a time series cannot be read.
    """
    from ..exceptions import ConfigError
    from ..reports.view import load_run
    from ..timeseries import read_timeseries

    folder = Path(out_dir)
    scenario, runs, warnings = load_run(folder)
    report: dict[str, Any] = {"method": "coal.distance on coal's shapes (self pairs: coal's GJK on the segments), "
                              "Pinocchio kinematics; sub-steps of at most "
                              f"{MOTION_FRACTION:g} x the smallest link radius of motion", "warnings": warnings,
                              "controllers": {}}  # fmt: skip
    for run in runs:
        path = folder / f"timeseries_{run.controller}.csv"
        names = [f"gap_{name}" for name in scenario.pairs.names]
        try:
            series = read_timeseries(path, names)
        except (OSError, KeyError, ValueError) as err:
            raise ConfigError(str(path), "gap_*", f"cannot read the recorded gaps ({err})") from err
        recorded = np.column_stack([series[n] for n in names]) if names else np.zeros((len(run.t), 0))
        report["controllers"][run.controller] = verify_trajectory(scenario, run.t, run.q, recorded)
    write_json(folder / "verify.json", report)
    from ..folders import add_to_manifest

    add_to_manifest(folder, "verify.json")
    return report


def verify_table(report: dict[str, Any]) -> str:
    """What ``geoavoid verify`` prints: per controller, coal's smallest gap (between samples too) and the agreement."""
    lines = [f"{'controller':<22} {'checks':>7} {'min gap (coal)':>15} {'pair':<28} {'at t':>8} "
             f"{'max |coal - recorded|':>22}"]
    lines.append("-" * len(lines[0]))
    for name, v in report["controllers"].items():
        gap, at, disagreement = v["min_gap_m"], v["min_gap_t"], v.get("max_disagreement_separated_m")
        gap_text = "-" if gap is None else f"{gap * 1e3:.3f} mm"
        at_text = "-" if at is None else f"{at:.3f} s"
        agree = "-" if disagreement is None else f"{disagreement:.2e} m"
        pair = v["min_gap_pair"] or "-"
        lines.append(f"{name:<22} {v['checks']:>7} {gap_text:>15} {pair:<28} {at_text:>8} {agree:>22}")
    lines.append("(coal's gaps at the samples and between them; the agreement over the separated samples)")
    return "\n".join(lines)
