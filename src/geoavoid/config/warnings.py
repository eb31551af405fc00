"""Plausibility warnings of a valid config (the run goes on), one line each: ``<file>: <key>: <what>``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..collision.self_pairs import srdf_disabled_pairs, static_pairs
from ..controllers.gradient_projection import GradientProjectionConfig
from ..controllers.qp import QPConfig
from ..model import Robot
from ..scenario import Scenario
from ..schema import LENGTH_SCALE
from .build import scene_obstacles
from .models import ExperimentConfig
from .paths import resolve_urdf


def arm_reach(robot: Robot, frame: str) -> tuple[np.ndarray, float] | None:
    """The first moving joint's origin [m] and the reach [m] of ``frame`` from it, or None when it cannot be bounded.

    For a chain of revolute joints the distances between consecutive joint
    origins (and from the last to the frame) do not depend on q: their sum
    bounds how far the frame can be from the first joint. A chain with any
    other joint (prismatic, planar, free-flyer) is not bounded this way.
    """
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    fid = robot.frame_id(frame)
    chain = [j for j in model.supports[model.frames[fid].parentJoint] if j > 0]
    revolute = ("JointModelR", "JointModelRevolute")
    if not chain or not all(model.joints[j].shortname().startswith(revolute) for j in chain):
        return None
    points = [data.oMi[j].translation.copy() for j in chain] + [data.oMf[fid].translation.copy()]
    return points[0], float(sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:], strict=False)))


def _reach_warnings(cfg: ExperimentConfig, robot: Robot, scale: float, path: str | Path) -> list[str]:
    """A task target (``tasks[i].target.position``) farther from the first joint than the arm reaches."""
    out = []
    for i, tc in enumerate(cfg.tasks or []):
        target = getattr(tc, "target", None)
        if target is None or target.position is None:
            continue
        frame = getattr(tc, "frame", None) or cfg.robot.end_effector
        reach = arm_reach(robot, frame) if frame else None
        if reach is None:
            continue
        origin, length = reach
        distance = float(np.linalg.norm(np.asarray(target.position) * scale - origin))
        if distance > length * (1 + 1e-9):
            out.append(f"{path}: tasks[{i}].target.position: {distance / scale:.4g} {cfg.units} from the first joint, "
                       f"beyond the reach of {frame!r} ({length / scale:.4g} {cfg.units}): "
                       "the task cannot be met")  # fmt: skip
    return out


#: Pairs named one line each by :func:`load_warnings` (in contact, inside the safe distance); the rest are counted.
PAIRS_LISTED = 10


def load_warnings(cfg: ExperimentConfig, scenario: Scenario, path: str | Path = "<config>") -> list[str]:
    """One line per plausibility warning of a valid config (the run goes on): ``<file>: <key>: <what>``.

    * gradient projection on a robot with no redundancy for its task (nv <= 6):
      its null space is empty, so it moves exactly as min-norm;
    * QP distance rows on joints without a speed limit: the box caps them at
      ``default_speed_limit``;
    * ``units: mm`` with every link shorter than 1 mm (lengths that look like metres), ``units: m``
      with a link longer than 10 m (millimetres);
    * a duration that is not a multiple of dt (the run ends at round(duration / dt) dt);
    * initial joint values beyond 2 pi;
    * an obstacle whose gap to every link exceeds twice the arm's extent at the start;
    * URDF collision geometries that are not capsules, cylinders or spheres (skipped);
    * a QP's ``task:`` key in a config with a task stack (it applies to the shorthand only);
    * every pair in contact (gap <= 0) or inside a QP's safe distance at q0, with its gap
      (at most ``PAIRS_LISTED`` lines each, then a count);
    * the static pairs, whose gap no joint can change (:func:`~geoavoid.collision.self_pairs.static_pairs`);
    * lengths that look like the wrong unit: link radii, safe and influence distances
      above 1 m in a metre file, or below 1 mm in a millimetre file;
    * a task target beyond the arm's reach (:func:`arm_reach`).
    """
    out = []
    for i, (scene, skipped) in enumerate(scene_obstacles(cfg, path) if cfg.obstacles_from else []):
        if skipped:
            listed = ", ".join(f"{n} {k}" for k, n in sorted(skipped.items()))
            out.append(f"{path}: obstacles_from[{i}].urdf: {len(scene)} obstacles read; {listed} elements skipped "
                       "(not a box, cylinder, sphere, capsule or mesh)")  # fmt: skip
    robot = scenario.robot
    unlimited_joints = bool(np.any(robot.qdot_max >= 1e6))
    task_rows = 6 if scenario.stack is None else scenario.stack.dim
    for i, cc in enumerate(cfg.controllers):
        if isinstance(cc, GradientProjectionConfig) and robot.nv <= task_rows:
            out.append(
                f"{path}: controllers[{i}]: gradient projection on a robot with {robot.nv} joints for "
                f"{task_rows} task rows has no null space while those rows are independent: it then moves exactly as "
                "min-norm"
            )
        if isinstance(cc, QPConfig) and scenario.stack is not None and "task" in cc.model_fields_set:
            out.append(
                f"{path}: controllers[{i}].task: applies to the task: shorthand only; a stack sets hard: per task "
                "(a failed level relaxes its hard rows when on_failure has relax)"
            )
        if isinstance(cc, QPConfig) and cc.distance_rows.form != "none" and unlimited_joints:
            limit = cc.default_speed_limit
            what = f"capped at {limit:g} rad/s (default_speed_limit)" if limit > 0 else "not capped (limit 0)"
            out.append(f"{path}: controllers[{i}].distance_rows: joints without a speed limit are {what}")
    kinds = robot.collision_kinds
    if robot.skipped_geometries:
        names = list(robot.skipped_geometries)
        shown = ", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
        out.append(f"{path}: robot.links: from_urdf_collision skipped {len(names)} geometries that are not capsules, "
                   f"cylinders or spheres (meshes, boxes; fit: capsule fits capsules to them): {shown}")  # fmt: skip
    if kinds.get("fitted"):
        read = ", ".join(f"{n} {k} geometries" for k, n in sorted(kinds.items()) if k != "fitted")
        out.append(
            f"{path}: robot.links: from_urdf_collision read {read}; {kinds['fitted']} capsules fitted to the "
            "meshes and boxes, every vertex inside (geoavoid links CONFIG prints them as a links: block)"
        )
    kin = robot.kinematics(scenario.q0)
    lengths = np.linalg.norm(kin.segment_end - kin.segment_start, axis=1)
    if cfg.units == "mm" and len(lengths) and lengths.max() < 1e-3:
        out.append(f"{path}: units: every link is shorter than 1 mm; are the lengths in metres?")
    if cfg.units == "m" and len(lengths) and lengths.max() > 10.0:
        out.append(f"{path}: units: a link is {lengths.max():.4g} m long; are the lengths in millimetres?")
    steps = scenario.n_steps
    if abs(steps * scenario.dt - scenario.duration) > 1e-9 * max(scenario.duration, 1.0):
        block = "task" if cfg.task is not None else "simulation"
        out.append(f"{path}: {block}.duration: {scenario.duration:g} s is not a multiple of dt = {scenario.dt:g} s: "
                   f"the run takes round(duration / dt) = {steps} steps and ends at t = "
                   f"{steps * scenario.dt:.6g} s")  # fmt: skip
    if cfg.timing.initial_joints is not None and np.any(np.abs(scenario.q0) > 2 * math.pi):
        block = "task" if cfg.task is not None else "simulation"
        biggest = np.abs(scenario.q0).max()
        out.append(f"{path}: {block}.initial_joints: values beyond 2 pi rad ({biggest:.3g}); degrees?")
    scale = LENGTH_SCALE[cfg.units]
    looks = (lambda v: v > 1.0, "above 1 m; millimetres in a metre file?") if cfg.units == "m" else (
        lambda v: v < 1e-3, "below 1 mm; metres in a millimetre file?")  # fmt: skip
    for lk in robot.links:
        if looks[0](lk.radius):
            out.append(f"{path}: robot.links: link {lk.name!r} has radius {lk.radius / scale:g} {cfg.units}, "
                       f"{looks[1]}")  # fmt: skip
    rows = [(i, cc.distance_rows) for i, cc in enumerate(cfg.controllers)
            if isinstance(cc, QPConfig) and cc.distance_rows.form != "none"]  # fmt: skip
    for i, dr in rows:
        si = dr.si(cfg.units)
        for key, value in (("safe_distance", si.safe_distance), ("influence_distance", si.influence_distance)):
            if value > 0 and looks[0](value):
                out.append(f"{path}: controllers[{i}].distance_rows.{key}: {value / scale:g} {cfg.units}, {looks[1]}")
    pairs = scenario.pairs.evaluate(kin, gradients=False)
    safe = max([dr.si(cfg.units).safe_distance for _, dr in rows], default=0.0)
    static = set(static_pairs(scenario.pairs, robot))
    order = np.argsort(pairs.gap, kind="stable")
    touching = [int(p) for p in order if pairs.gap[p] <= 0.0 and scenario.pairs.names[p] not in static]
    close = [int(p) for p in order if 0.0 < pairs.gap[p] < safe and scenario.pairs.names[p] not in static]
    inside = f"inside the safe distance ({safe:g} m) at the start"
    for chosen, what in ((touching, "in contact at the start"), (close, inside)):
        for p in chosen[:PAIRS_LISTED]:
            out.append(f"{path}: pairs: {scenario.pairs.names[p]} {what}: gap {pairs.gap[p] / scale:.4g} {cfg.units}")
        if len(chosen) > PAIRS_LISTED:
            out.append(f"{path}: pairs: {len(chosen) - PAIRS_LISTED} more pairs {what} (the time series has every gap)")
    if static:
        names = [n for n in scenario.pairs.names if n in static]
        gaps = {n: pairs.gap[scenario.pairs.names.index(n)] / scale for n in names}
        shown = ", ".join(f"{n} (gap {gaps[n]:.4g} {cfg.units})" for n in names[:PAIRS_LISTED])
        more = f" and {len(names) - PAIRS_LISTED} more" if len(names) > PAIRS_LISTED else ""
        out.append(f"{path}: pairs: {len(names)} static pairs, whose gap no joint can change (a fixed link and a fixed "
                   f"obstacle, or rigidly attached links): {shown}{more}; their rows constrain nothing else, and a "
                   "violated one is reported in every sample")  # fmt: skip
    out += _reach_warnings(cfg, robot, scale, path)
    if cfg.robot.srdf is not None:
        named = set().union(*srdf_disabled_pairs(resolve_urdf(cfg.robot.srdf, path))) - {""}
        bodies = {f.name for f in robot.model.frames if f.type == pin.FrameType.BODY}
        unknown = sorted(named - bodies)
        if unknown:
            shown = ", ".join(unknown[:8]) + (f" and {len(unknown) - 8} more" if len(unknown) > 8 else "")
            what = "none of its" if len(unknown) == len(named) else f"{len(unknown)} of its {len(named)}"
            out.append(f"{path}: robot.srdf: {what} links are links of this robot ({shown}); its "
                       "disable_collisions entries for them do nothing")  # fmt: skip
    if scenario.obstacles:
        extent = float(np.linalg.norm(kin.points - kin.points[:1], axis=1).max())
        gaps = pairs.gap
        far = []
        for o, ob in enumerate(scenario.obstacles):
            mine = gaps[scenario.pairs.obstacle_index == o]
            if len(mine) and extent > 0 and mine.min() > 2 * extent:
                far.append((o, ob.name, float(mine.min())))
        for o, name, gap in far[:PAIRS_LISTED]:
            out.append(f"{path}: obstacles[{o}]: {name!r} is {gap:.3g} m from every link, beyond twice the arm's "
                       f"extent ({extent:.3g} m); is it where you meant?")  # fmt: skip
        if len(far) > PAIRS_LISTED:
            out.append(f"{path}: obstacles: {len(far) - PAIRS_LISTED} more obstacles beyond twice the arm's extent")
    return out
