"""Building the SI objects of a validated config: obstacles, tasks, the scenario, the controllers.

Every failure is a :class:`~geoavoid.exceptions.ConfigError` at the key it comes from.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..collision.potential import QuadraticPotential
from ..controllers.base import Controller
from ..controllers.qp import QPConfig
from ..exceptions import ConfigError, GeoavoidError, ModelError, SolverError, UnknownFrame
from ..geometry.motion import Static
from ..geometry.shapes import Obstacle
from ..model import Robot
from ..scenario import Scenario
from ..schema import LENGTH_SCALE
from ..solvers import check_settings, check_solver
from ..tasks import Task, TaskStack
from ..tasks.end_effector import EndEffectorVelocityTask
from .loader import load_config
from .models import ExperimentConfig
from .paths import resolve_urdf
from .robot import LinkConfig, build_robot, build_self_pairs, check_length, potential_weights


def build_obstacles(cfg: ExperimentConfig, path: str | Path) -> tuple[Obstacle, ...]:
    """The obstacles of a config, in SI units, each with its motion; then those of its scene URDFs."""
    scale = LENGTH_SCALE[cfg.units]
    obstacles: list[Obstacle] = []
    for i, oc in enumerate(cfg.obstacles):
        try:
            motion = Static() if oc.motion is None else oc.motion.build(scale)
            if getattr(oc, "file", None):  # a mesh's or a cloud's file, relative to the config
                oc = oc.model_copy(update={"file": str(resolve_urdf(oc.file, path))})
            obstacles.append(oc.build(scale, motion))
        except GeoavoidError as err:
            raise ConfigError(str(path), f"obstacles[{i}]", str(err)) from err
    taken = {ob.name for ob in obstacles} | {lk.name for lk in cfg.robot.links if isinstance(lk, LinkConfig)}
    for i, (scene, _) in enumerate(scene_obstacles(cfg, path)):
        for ob in scene:
            if ob.name in taken:
                raise ConfigError(str(path), f"obstacles_from[{i}].urdf", f"its element {ob.name!r} has the name of "
                                  "another obstacle or a link; names must differ")  # fmt: skip
            taken.add(ob.name)
        obstacles.extend(scene)
    return tuple(obstacles)


def scene_obstacles(cfg: ExperimentConfig, path: str | Path) -> list[tuple[list, dict[str, int]]]:
    """Each ``obstacles_from`` entry's obstacles [SI] and its skipped elements per kind (meshes)."""
    from ..geometry.scene_urdf import obstacles_from_urdf

    scale = LENGTH_SCALE[cfg.units]
    out = []
    for i, entry in enumerate(cfg.obstacles_from):
        urdf = resolve_urdf(entry.urdf, path)
        if not urdf.is_file():
            raise ConfigError(str(path), f"obstacles_from[{i}].urdf", f"file {str(urdf)!r} not found")
        try:
            motion = Static() if entry.motion is None else entry.motion.build(scale)
            R = pin.rpy.rpyToMatrix(*(float(x) for x in entry.rpy))
            out.append(obstacles_from_urdf(urdf, np.asarray(entry.position, dtype=float) * scale, R, motion))
        except GeoavoidError as err:
            raise ConfigError(str(path), f"obstacles_from[{i}]", str(err)) from err
    return out


def build_task(tc: Any, cfg: ExperimentConfig) -> Task:
    """One :class:`~geoavoid.tasks.Task` from its validated ``tasks:`` entry, in SI units (its model's ``build``)."""
    return tc.build(LENGTH_SCALE[cfg.units], cfg.robot.end_effector)


def build_stack(cfg: ExperimentConfig, path: str | Path) -> TaskStack:
    """The :class:`~geoavoid.tasks.TaskStack` of ``tasks:``."""
    assert cfg.tasks is not None
    tasks = []
    for i, tc in enumerate(cfg.tasks):
        try:
            tasks.append(build_task(tc, cfg))
        except GeoavoidError as err:
            raise ConfigError(str(path), f"tasks[{i}]", str(err)) from err
    return TaskStack(tasks)


def _check_within_limits(path: str | Path, key: str, robot: Robot, q0: np.ndarray) -> None:
    """q0 inside the robot's position limits, else a ConfigError naming the first joint outside and its limits."""
    outside = np.flatnonzero((q0 < robot.q_min - 1e-12) | (q0 > robot.q_max + 1e-12))
    if len(outside):
        i = int(outside[0])
        names = [robot.model.names[j] for j in range(1, robot.model.njoints) for _ in range(robot.model.joints[j].nq)]
        name = names[i] if i < len(names) else f"q{i + 1}"
        more = f" (and {len(outside) - 1} more joints)" if len(outside) > 1 else ""
        raise ConfigError(str(path), key, f"joint {name} (value {i + 1}) starts at {q0[i]:.6g}, outside its limits "
                          f"[{robot.q_min[i]:.6g}, {robot.q_max[i]:.6g}]{more}")  # fmt: skip


def build_scenario(cfg: ExperimentConfig, path: str | Path) -> Scenario:
    """The SI :class:`Scenario` of a validated config."""
    scale = LENGTH_SCALE[cfg.units]
    robot = build_robot(cfg.robot, cfg.units, path)
    obstacles = build_obstacles(cfg, path)
    self_pairs = build_self_pairs(cfg.robot, robot, path)
    tc = cfg.timing
    block = "task" if cfg.task is not None else "simulation"
    if tc.initial_joints is None:
        q0 = robot.home.copy()
    else:
        check_length(path, f"{block}.initial_joints", tc.initial_joints, robot.nq)
        q0 = np.array(tc.initial_joints, dtype=float)
        _check_within_limits(path, f"{block}.initial_joints", robot, q0)
    if tc.duration < tc.dt:
        raise ConfigError(str(path), f"{block}.duration", f"expected duration >= dt = {tc.dt}; got {tc.duration}")
    task = stack = None
    if cfg.task is not None:
        velocity = np.array(cfg.task.velocity, dtype=float)
        velocity[:3] *= scale  # [length/s] -> [m/s]
        osc = cfg.task.oscillation
        task = EndEffectorVelocityTask(velocity, cfg.task.feedback_gain,
                                       None if osc is None else np.array(osc.amplitude) * scale,
                                       0.0 if osc is None else osc.frequency)  # fmt: skip
    else:
        stack = build_stack(cfg, path)
    pc = cfg.potential
    link_weights, self_pair_weights = potential_weights(cfg.robot, robot, self_pairs, path)
    potential = QuadraticPotential(
        kp=pc.kp / scale**2,  # [length^-2] -> [m^-2]
        threshold=pc.threshold * scale,
        threshold_on=pc.threshold_on,
        link_weights=link_weights,
        self_pair_weights=self_pair_weights,
    )
    try:
        scenario = Scenario(
            name=cfg.name or Path(path).stem,
            robot=robot,
            obstacles=obstacles,
            q0=q0,
            task=task,
            potential=potential,
            dt=tc.dt,
            duration=tc.duration,
            self_pairs=self_pairs,
            stack=stack,
            broad_phase_margin=broad_phase_margin(cfg, path),
        )
    except UnknownFrame as err:
        keys = [f"tasks[{i}].frame" for i, t in enumerate(cfg.tasks or []) if getattr(t, "frame", None) == err.frame]
        raise ConfigError(str(path), keys[0] if keys else "tasks", str(err)) from err
    except GeoavoidError as err:
        raise ConfigError(str(path), "tasks" if stack is not None else "task", str(err)) from err
    _check_run_size(scenario, len(cfg.controllers), path, f"{block}.dt")
    return scenario


def broad_phase_margin(cfg: ExperimentConfig, path: str | Path) -> float:
    """The broad phase's margin [m] of a config (inf without ``broad_phase``).

    Raises:
        ConfigError: At ``broad_phase.margin`` when it is below the largest
            distance a step reads (lambda, every controller's influence distance).
    """
    if cfg.broad_phase is None:
        return math.inf
    scale = LENGTH_SCALE[cfg.units]
    reads = {"potential.threshold": cfg.potential.threshold * scale}
    for i, cc in enumerate(cfg.controllers):
        if isinstance(cc, QPConfig) and cc.distance_rows.form != "none":
            influence = cc.distance_rows.si(cfg.units).influence_distance
            reads[f"controllers[{i}].distance_rows.influence_distance"] = influence
    key, largest = max(reads.items(), key=lambda kv: kv[1])
    margin = cfg.broad_phase.margin
    if margin == "auto":
        return largest
    if margin * scale < largest:
        raise ConfigError(str(path), "broad_phase.margin", f"expected at least {largest / scale:g} (the largest "
                          f"distance a step reads, {key}), so that culling changes nothing a step reads; got "
                          f"{margin:g}")  # fmt: skip
    return margin * scale


#: The most samples of one run, and the most memory its time series may take [bytes], before a run is refused.
MAX_SAMPLES = 10_000_000
MAX_SERIES_BYTES = 4 * 2**30


def _check_run_size(scenario: Scenario, controllers: int, path: str | Path, key: str) -> None:
    """Refuse a run whose sample count or time-series memory is beyond the bounds, with the numbers."""
    samples = scenario.n_steps + 1
    per_sample = 8 * (scenario.robot.nq + scenario.robot.nv * 2 + 2 * scenario.pairs.n_pairs + 24)
    need = samples * per_sample * max(controllers, 1)
    if samples > MAX_SAMPLES or need > MAX_SERIES_BYTES:
        raise ConfigError(str(path), key, f"{samples:,} samples (duration {scenario.duration:g} s / dt "
                          f"{scenario.dt:g} s) would take about {need / 2**30:.1f} GiB of time series for "
                          f"{controllers} controllers; a run is at most {MAX_SAMPLES:,} samples and "
                          f"{MAX_SERIES_BYTES / 2**30:.0f} GiB")  # fmt: skip


def load_scenario(path: str | Path) -> Scenario:
    """The SI :class:`Scenario` of a config file (its controllers are not built)."""
    return build_scenario(load_config(path), path)


def build_controller(cc: Any, units: str = "m", solver: str | None = None) -> Controller:
    """A controller from its validated config block (``solver`` overrides a QP's solver)."""
    return cc.build(units, solver)


def build_controllers(cfg: ExperimentConfig, path: str | Path = "<config>", nv: int | None = None) -> list[Controller]:
    """The controllers of a config, in order.

    Raises:
        ConfigError: For an uninstalled solver or a weight vector of the wrong size.
    """
    controllers = []
    for i, cc in enumerate(cfg.controllers):
        if isinstance(cc, QPConfig):
            if isinstance(cc.weight, list) and nv is not None and len(cc.weight) != nv:
                raise ConfigError(
                    str(path), f"controllers[{i}].weight", f"expected {nv} values (one per joint); got {len(cc.weight)}"
                )
            try:
                check_solver(cc.solver)
            except SolverError as err:
                raise ConfigError(str(path), f"controllers[{i}].solver", str(err)) from None
            for name, problem in check_settings(cc.solver, dict(cc.solver_settings)):
                raise ConfigError(str(path), f"controllers[{i}].solver_settings.{name}", problem)
            try:
                cc.distance_rows.si(cfg.units)
            except ModelError:  # only with the default influence distance: a given one is checked on load
                raise ConfigError(str(path), f"controllers[{i}].distance_rows",
                                  "expected influence_distance > safe_distance; influence_distance is left out, "
                                  "and its default is 0.1 m") from None  # fmt: skip
        controllers.append(build_controller(cc, cfg.units))
    return controllers
