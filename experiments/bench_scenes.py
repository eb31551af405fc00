"""The benchmark's scenes: many spheres, boxes and a floor, self pairs, Talos, the geometry cases; and the modes run on them."""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from geoavoid import (
    DistanceRows,
    GradientProjection,
    MinimumNorm,
    QPController,
    QPSettings,
    load_scenario,
)
from geoavoid.collision.self_pairs import self_collision_pairs
from geoavoid.exceptions import ModelError
from geoavoid.geometry import Box, Plane, Sphere
from geoavoid.model import LinkSpec, Robot
from geoavoid.scenario import Scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))


ROOT = Path(__file__).resolve().parents[1]
ROWS = DistanceRows("damper", safe_distance=0.01, influence_distance=0.1, xi=0.05)
# The Panda scene is tighter: the rows of configs/panda_obstacles.yaml keep its QPs feasible.
PANDA_ROWS = DistanceRows("damper", safe_distance=0.01, influence_distance=0.06, xi=0.1)


def geometry_cases(root: Path) -> dict[str, Scenario] | None:
    """The Panda and task of ``configs/panda_obstacles.yaml`` with one obstacle where its lamp is, as four kinds.

    A 10,000-point cloud on the lamp's sphere (points of radius 3 mm, 3 mm
    inside its surface) against that sphere alone, and the 500-vertex rock
    mesh against the box of the rock's extents, both at the lamp: each pair of
    scenes gives the controllers nearly the same distances, so that their
    ratio is the cost of the geometry. None without the ``robots`` extra.
    """
    from geoavoid.geometry.mesh import Mesh, read_mesh_vertices
    from geoavoid.geometry.points import Points

    try:
        base = load_scenario(root / "configs" / "panda_obstacles.yaml")
    except Exception:  # noqa: BLE001 - the robots extra is optional
        return None
    lamp = next(ob for ob in base.obstacles if ob.name == "lamp")
    k = np.arange(10_000) + 0.5  # the Fibonacci lattice on the sphere
    z = 1.0 - 2.0 * k / len(k)
    phi = np.pi * (1.0 + 5**0.5) * k
    ring = np.sqrt(1.0 - z * z)
    shell = lamp.center + (lamp.radius - 0.003) * np.column_stack([ring * np.cos(phi), ring * np.sin(phi), z])
    rock = Mesh("rock", read_mesh_vertices(root / "configs" / "scenes" / "meshes" / "rock.stl"), lamp.center)
    hull = rock.hull_vertices
    box = Box("box", 0.5 * (hull.min(axis=0) + hull.max(axis=0)), np.eye(3), 0.5 * (hull.max(axis=0) - hull.min(axis=0)))
    one = replace(base.potential, weights=np.ones(len(base.robot.links)))
    scenes = {"points_10000": Points("cloud", shell, 0.003), "sphere_1": lamp, "mesh_500": rock, "box_1": box}
    return {name: replace(base, name=name, obstacles=(ob,), potential=one) for name, ob in scenes.items()}


def fit_seconds(repeat: int = 5) -> list[float] | None:
    """Wall time [s] of building the xArm7 with one capsule fitted per link from its collision meshes."""
    try:
        from geoavoid.model import example_robot_data_dir

        urdf = example_robot_data_dir() / "xarm_description" / "urdf" / "xarm7.urdf"
    except ModelError:
        return None
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        Robot.from_urdf(urdf, [], "link_eef", collision_capsules=True, fit=1)
        times.append(time.perf_counter() - t0)
    return times


def with_many_spheres(
    scenario: Scenario, n: int, rng: np.random.Generator, margin: float, clear: float = ROWS.influence_distance
) -> Scenario:
    """As :func:`with_spheres`, the candidates checked in one batch (10,000 spheres in seconds), broad phase on.

    Each added sphere is more than ``clear`` [m] from the links at the start:
    the rows' influence distance by default (some are within lambda, where the
    potential reads them), or the margin for a scene of far spheres only.
    """
    kin = scenario.robot.kinematics(scenario.q0)
    spheres = [scenario.obstacles[0]]
    links = len(scenario.robot.links)
    while len(spheres) < n:
        direction = rng.normal(size=(n, 3))
        direction /= np.linalg.norm(direction, axis=1)[:, None]
        centres, radii = direction * rng.uniform(0.3, 1.5, (n, 1)), rng.uniform(0.02, 0.1, n)
        batch = tuple(Sphere(f"c{i}", c, r) for i, (c, r) in enumerate(zip(centres, radii, strict=True)))
        trial = Scenario("trial", scenario.robot, batch, scenario.q0, scenario.task,
                         replace(scenario.potential, weights=np.ones(links * n)), scenario.dt, 1.0)  # fmt: skip
        far = trial.pairs.evaluate(kin).gap.reshape(links, n).min(axis=0) > clear
        for c, r in zip(centres[far], radii[far], strict=True):
            if len(spheres) < n:
                spheres.append(Sphere(f"s{len(spheres)}", c, float(r)))
    return Scenario(f"{n}_spheres_broad_phase", scenario.robot, tuple(spheres), scenario.q0, scenario.task,
                    replace(scenario.potential, weights=np.ones(links * n)), scenario.dt, scenario.duration,
                    broad_phase_margin=margin)  # fmt: skip


def with_spheres(scenario: Scenario, n: int, rng: np.random.Generator) -> Scenario:
    """The scenario with ``n`` spheres: the paper's, plus n - 1 spread 0.3-1.5 m around.

    Each is more than the rows' influence distance away from the links at the start.
    """
    spheres = [scenario.obstacles[0]]
    kin = scenario.robot.kinematics(scenario.q0)
    while len(spheres) < n:
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        sphere = Sphere(f"s{len(spheres)}", direction * rng.uniform(0.3, 1.5), rng.uniform(0.02, 0.1))
        trial = Scenario(
            "trial",
            scenario.robot,
            (sphere,),
            scenario.q0,
            scenario.task,
            replace(scenario.potential, weights=np.ones(len(scenario.robot.links))),
            scenario.dt,
            1.0,
        )
        if trial.pairs.evaluate(kin).gap.min() > ROWS.influence_distance:
            spheres.append(sphere)
    weights = np.ones(len(scenario.robot.links) * n)
    return Scenario(
        f"{n}_spheres",
        scenario.robot,
        tuple(spheres),
        scenario.q0,
        scenario.task,
        replace(scenario.potential, weights=weights),
        scenario.dt,
        scenario.duration,
    )


def with_boxes_and_floor(scenario: Scenario, n: int, rng: np.random.Generator) -> Scenario:
    """The paper's sphere, ``n`` random oriented boxes 0.3-1.2 m around and a floor 0.35 m below the base."""
    obstacles: list = [scenario.obstacles[0], Plane("floor", [0.0, 0.0, -0.35], [0.0, 0.0, 1.0])]
    kin = scenario.robot.kinematics(scenario.q0)
    while len(obstacles) < n + 2:
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        R = pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3))
        box = Box(f"box{len(obstacles)}", direction * rng.uniform(0.3, 1.2), R, rng.uniform(0.02, 0.1, 3))
        if Scenario("trial", scenario.robot, (box,), scenario.q0, scenario.task,
                    replace(scenario.potential, weights=np.ones(len(scenario.robot.links))), scenario.dt,
                    1.0).pairs.evaluate(kin).gap.min() > ROWS.influence_distance:  # fmt: skip
            obstacles.append(box)
    weights = np.ones(len(scenario.robot.links) * len(obstacles))
    return replace(scenario, name=f"{n}_boxes_floor", obstacles=tuple(obstacles),
                   potential=replace(scenario.potential, weights=weights))  # fmt: skip


def self_collision_scenario(base: Scenario) -> Scenario | None:
    """The Panda with six capsules, no obstacle, its task, and the self pairs sharing no frame that are clear at q0."""
    try:
        panda = load_scenario(ROOT / "configs" / "panda_obstacles.yaml")
    except Exception:  # noqa: BLE001 - the robots extra is optional
        return None
    links = [
        LinkSpec("shoulder", "panda_link0", "panda_link2", 0.08),
        LinkSpec("upper_arm", "panda_link2", "panda_link4", 0.07),
        LinkSpec("elbow", "panda_link4", "panda_link5", 0.06),
        LinkSpec("forearm", "panda_link5", "panda_link6", 0.06),
        LinkSpec("wrist", "panda_link6", "panda_link7", 0.05),
        LinkSpec("hand", "panda_link7", "panda_hand", 0.05),
    ]
    robot = Robot(panda.robot.model, links, "panda_hand")

    def scene(pairs):
        weights = np.ones(len(pairs))
        return Scenario("panda_self", robot, (), panda.q0, panda.task,
                        replace(panda.potential, weights=weights), panda.dt, panda.duration, self_pairs=pairs)  # fmt: skip

    # Leave out the pairs whose capsules overlap at the start (what an SRDF's "adjacent" / "never" pairs do).
    everything = scene(self_collision_pairs(robot, "auto"))
    gap = everything.pairs.evaluate(robot.kinematics(panda.q0)).gap[-len(everything.self_pairs) :]
    return scene(tuple(p for p, g in zip(everything.self_pairs, gap, strict=True) if g > 0.01))


def talos_scenario(base: Scenario) -> Scenario | None:
    """The 32-DOF Talos (fixed base), capsules on the left arm, one sphere near it."""
    from geoavoid.model import example_robot_data_dir

    try:
        path = example_robot_data_dir() / "talos_data" / "robots" / "talos_reduced.urdf"
    except ModelError:
        return None
    links = [
        LinkSpec("upper_arm", "arm_left_2_link", "arm_left_4_link", 0.06),
        LinkSpec("forearm", "arm_left_4_link", "arm_left_7_link", 0.05),
    ]
    robot = Robot.from_urdf(path, links, "gripper_left_base_link")
    q0 = pin.neutral(robot.model)
    kin = robot.kinematics(q0)
    centre = 0.5 * (kin.segment_start[1] + kin.segment_end[1]) + np.array([0.0, 0.25, 0.0])
    return Scenario(
        "talos",
        robot,
        (Sphere("sphere", centre, 0.08),),
        q0,
        replace(base.task, velocity=np.array([0.02, 0.0, -0.02, 0, 0, 0])),
        replace(base.potential, weights=np.ones(2)),
        base.dt,
        base.duration,
    )


def modes(solvers: list[str], rows: DistanceRows = ROWS, fused: bool = True) -> list:
    """Every controller the benchmark times; those named ``.../fused`` through the fused kernel."""
    out = [
        MinimumNorm("minimum_norm"),
        GradientProjection("gradient_projection", 1.0),
        QPController("qp_daqp", QPSettings(solver="daqp", k=1.0)),
    ]
    out += [QPController(f"qp_rows_{s}", QPSettings(solver=s, k=1.0, rows=rows)) for s in solvers]
    if fused:
        out += [
            MinimumNorm("minimum_norm/fused"),
            GradientProjection("gradient_projection/fused", 1.0),
            QPController("qp_daqp/fused", QPSettings(solver="daqp", k=1.0)),
            QPController("qp_rows_daqp/fused", QPSettings(solver="daqp", k=1.0, rows=rows)),
        ]
    return out
