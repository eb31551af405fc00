"""Per-step cost of every controller, side by side with its floor and a peer, in one run.

    python experiments/benchmark.py [--quick] [--out DIR]

writes ``DIR/benchmark.json`` (every figure, and a ``ratios`` object) and
``DIR/benchmark.md``. Times are per step, in microseconds: median, p95 and p99
over ``--steps`` closed-loop steps after a warm-up (2,000; 1,000 with
``--quick``). The machine is shared and noisy: compare ratios within one run,
not absolute times across runs.

Measured:

* every mode (min-norm, gradient projection, QP without rows, QP with damper
  rows for each installed solver), through the architecture path and through
  the fused kernel, on the paper robot and sphere, and on the Franka Panda
  with capsule links, two spheres and a column (``robots`` extra), in
  interleaved rounds so that load bursts hit every mode alike;
* a breakdown of one step: kinematics, distances, potential and gradient, QP
  assembly, solve (architecture path); the kernel, daqp's C call and the rest
  (Pinocchio calls, task, integration) of the fused step;
* the floor: the Pinocchio calls one step needs (joint Jacobians, frame
  placements, the Jacobians of the end effector and of the link end points),
  plus one 6 x 6 linear solve (gradient projection) or the native daqp call on
  the same QP (the QP mode);
* the peer: Pink (``bench`` extra) on the same robot with an end-effector
  frame task and the same sphere as a ``BodySphericalBarrier``, solver daqp;
* the overhead of the generic path: ``geoavoid.solvers.solve`` against
  ``qpsolvers.solve_problem`` alone, per solver, on the same QP;
* scaling with the number of sphere obstacles (1, 10, 100, 1000) and with DOF
  (the 7-DOF Panda and the 32-DOF Talos);
* other shapes and self-collision: 10 oriented boxes and a floor plane,
  ``configs/all_shapes.yaml`` (every kind, a moving ball, a self pair), and the
  Panda with six capsules and the self pairs that share no frame and are
  clear at the start;
* geometry (``robots`` extra): the Panda against a 10,000-point cloud and
  against one sphere, against a 500-vertex mesh and against one box of its
  size (``points_10000_over_sphere_1``, ``mesh_500_over_box_1``), and the time
  to fit the xArm7's capsules to its meshes (``--only geometry`` runs this alone);
* the wall time of the paper's Section III run in each mode.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from dataclasses import replace
from importlib import metadata
from pathlib import Path

import numpy as np
import pinocchio as pin
import qpsolvers

from geoavoid import (
    DistanceRows,
    GradientProjection,
    MinimumNorm,
    QPController,
    QPSettings,
    build_qp,
    daqp_c,
    evaluate,
    load_scenario,
    simulate,
)
from geoavoid.comparison_report import machine
from geoavoid.exceptions import ModelError
from geoavoid.fused import FusedStep
from geoavoid.geometry import Box, Plane, Sphere
from geoavoid.model import LinkSpec, Robot
from geoavoid.progress import Progress
from geoavoid.scenario import Scenario
from geoavoid.self_collision import self_collision_pairs
from geoavoid.solvers import installed_solvers, solve

sys.path.insert(0, str(Path(__file__).resolve().parent))
import wholebody  # noqa: E402 - experiments/wholebody.py, beside this file

ROOT = Path(__file__).resolve().parents[1]
ROWS = DistanceRows("damper", safe_distance=0.01, influence_distance=0.1, xi=0.05)
# The Panda scene is tighter: the rows of configs/panda_obstacles.yaml keep its QPs feasible.
PANDA_ROWS = DistanceRows("damper", safe_distance=0.01, influence_distance=0.06, xi=0.1)


def stats(samples: list[float] | np.ndarray) -> dict[str, float]:
    """Median, p95, p99 [us] of per-call times in [s]."""
    x = np.asarray(samples) * 1e6
    return {
        "median_us": float(np.median(x)),
        "p95_us": float(np.percentile(x, 95)),
        "p99_us": float(np.percentile(x, 99)),
        "n": int(len(x)),
    }


def closed_loop(scenario: Scenario, controller, steps: int, warmup: int, breakdown: bool = False, raw: bool = False):
    """Time ``steps`` closed-loop steps after ``warmup``.

    A step is what :func:`geoavoid.simulate` does per step: the fused kernel
    where it applies (a controller whose name ends in ``/fused``), else
    evaluate + controller + integrate.
    """
    robot = scenario.robot
    q = scenario.q0.copy()
    kin0 = robot.kinematics(q)
    p0, R0 = kin0.ee_position, kin0.ee_rotation
    n_scenario = scenario.n_steps
    times = []
    statuses: dict[str, int] = {}
    parts: dict[str, list[float]] = {}
    controller.reset()
    fused = FusedStep(scenario, controller, p0, R0) if controller.name.endswith("/fused") else None
    k = 0
    for i in range(warmup + steps):
        if k == n_scenario:  # start the scenario again
            q, k = scenario.q0.copy(), 0
            controller.reset()
        t0 = time.perf_counter()
        step = fused.step(q, k * scenario.dt) if fused is not None else None
        if step is not None:
            q = pin.integrate(robot.model, q, step.qdot * scenario.dt)
            result = step  # as in simulate: the fused result is recorded as it is
            ctx = None
        else:
            ctx, _ = evaluate(scenario, q, k * scenario.dt, k, p0, R0)
            result = controller.step(ctx)
            q = pin.integrate(robot.model, q, result.qdot * scenario.dt)
        elapsed = time.perf_counter() - t0
        if i >= warmup:
            times.append(elapsed)
            statuses[result.status] = statuses.get(result.status, 0) + 1
            if breakdown and ctx is None:  # the fused step: its kernel, daqp's C call (QP), the rest
                qp = isinstance(controller, QPController)
                parts.setdefault("kernel", []).append(result.build_time if qp else result.solve_time)
                if qp:
                    parts.setdefault("daqp C call", []).append(result.solve_time)
                parts.setdefault("rest", []).append(elapsed - result.build_time - result.solve_time)
            elif breakdown:
                a = time.perf_counter()
                kin = robot.kinematics(ctx.q)
                b = time.perf_counter()
                pairs = scenario.pairs.evaluate(kin)
                c = time.perf_counter()
                scenario.potential.evaluate(pairs, scenario.pair_weights)
                d = time.perf_counter()
                for part, value in (("kinematics", b - a), ("distances", c - b), ("potential", d - c)):
                    parts.setdefault(part, []).append(value)
                parts.setdefault("assembly", []).append(result.build_time)
                parts.setdefault("solve", []).append(result.solve_time)
        k += 1
    if raw:
        return {"times": times, "parts": parts if breakdown else {}, "status": statuses}
    out = {"step": stats(times), "status": statuses}
    if breakdown:
        out["breakdown"] = {name: stats(v) for name, v in parts.items()}
    return out


def interleaved(scenario: Scenario, controllers: list, steps: int, warmup: int, rounds: int = 8, breakdown=()) -> dict:
    """:func:`closed_loop` for every controller, in ``rounds`` interleaved rounds.

    Each round gives every controller ``steps / rounds`` timed steps in turn, so
    that a burst of load on the shared machine falls on all of them alike; the
    figures pool the rounds.
    """
    per_round = max(steps // rounds, 1)
    pooled: dict[str, dict] = {c.name: {"times": [], "parts": {}, "status": {}} for c in controllers}
    for _ in range(rounds):
        for c in controllers:
            out = closed_loop(scenario, c, per_round, warmup, breakdown=c.name in breakdown, raw=True)
            pooled[c.name]["times"] += out["times"]
            for status, count in out["status"].items():
                pooled[c.name]["status"][status] = pooled[c.name]["status"].get(status, 0) + count
            for part, values in out.get("parts", {}).items():
                pooled[c.name]["parts"].setdefault(part, []).extend(values)
    result = {}
    for name, data in pooled.items():
        result[name] = {"step": stats(data["times"]), "status": data["status"]}
        if data["parts"]:
            result[name]["breakdown"] = {part: stats(v) for part, v in data["parts"].items()}
    return result


def scaling_rounds(cases: dict[str, Scenario], steps: int, warmup: int, rounds: int = 8) -> dict:
    """Fused gradient projection and QP with rows on each scenario, in interleaved rounds."""
    per_round = max(steps // rounds, 1)
    pooled: dict[str, dict[str, list[float]]] = {
        name: {"gradient_projection": [], "qp_rows_daqp": []} for name in cases
    }
    for _ in range(rounds):
        for name, scenario in cases.items():
            for label, controller in (
                ("gradient_projection", GradientProjection("gp/fused", 1.0)),
                ("qp_rows_daqp", QPController("qp/fused", QPSettings(solver="daqp", k=1.0, rows=ROWS))),
            ):
                pooled[name][label] += closed_loop(scenario, controller, per_round, warmup // 4, raw=True)["times"]
    return {name: {label: stats(times) for label, times in by.items()} for name, by in pooled.items()}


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


def run_geometry(steps: int, warmup: int) -> dict | None:
    """The geometry rows: cloud over sphere and mesh over box (interleaved rounds, fused GP and QP), fit time."""
    cases = geometry_cases(ROOT)
    if cases is None:
        return None
    scaled = scaling_rounds(cases, steps, warmup)
    fit = fit_seconds()
    out = {"cases": {name: {"pairs": cases[name].pairs.n_pairs, **scaled[name]} for name in cases},
           "xarm7_fit_s": stats(fit) if fit else None}  # fmt: skip
    ratios = {}
    for top, bottom in (("points_10000", "sphere_1"), ("mesh_500", "box_1")):
        for short, label in (("gp", "gradient_projection"), ("qp", "qp_rows_daqp")):
            ratios[f"{top}_over_{bottom}_{short}"] = scaled[top][label]["median_us"] / scaled[bottom][label]["median_us"]
    out["ratios"] = ratios
    return out


def geometry_markdown(g: dict | None) -> list[str]:
    """The geometry tables."""
    if not g:
        return []
    lines = ["## Geometry: a 10,000-point cloud, a 500-vertex mesh (Panda, fused steps)", "",
             "| scene | pairs | gradient projection median | QP rows daqp median |", "|---|---:|---:|---:|"]  # fmt: skip
    lines += [f"| {n} | {v['pairs']} | {v['gradient_projection']['median_us']:.1f} | {v['qp_rows_daqp']['median_us']:.1f} |"
              for n, v in g["cases"].items()]  # fmt: skip
    if g["xarm7_fit_s"]:
        lines += ["", f"Fitting the xArm7's capsules to its collision meshes (building the robot): median "
                      f"{g['xarm7_fit_s']['median_us'] / 1e6:.2f} s over 5 builds."]  # fmt: skip
    return [*lines, ""]


def pinocchio_floor(scenario: Scenario, steps: int, read_outputs: bool = True) -> list[float]:
    """The Pinocchio calls one step needs, alone, at the states of a min-norm run.

    Joint Jacobians (with the forward kinematics), frame placements and the
    Jacobian of each frame used; with ``read_outputs`` also the position of
    each frame and the end-effector rotation (the step needs them, and reading
    them out of Pinocchio costs about as much as the calls).
    """
    robot = scenario.robot
    frames = list(robot.point_frame_ids) + [robot.ee_frame_id]
    qs = simulate(replace(scenario, duration=scenario.dt * 200), MinimumNorm("mn")).q
    rotations = (len(frames) - 1,) if read_outputs else ()
    return wholebody.frames_floor(robot, frames, qs, steps, translations=read_outputs, rotations=rotations)


def linear_solve_floor(steps: int) -> list[float]:
    """One 6 x 6 linear solve (the core of J+ x for a full-rank J)."""
    rng = np.random.default_rng(0)
    J = rng.normal(size=(6, 7))
    JJt, x = J @ J.T, rng.normal(size=6)
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        np.linalg.solve(JJt, x)
        times.append(time.perf_counter() - t0)
    return times


def captured_problems(scenario: Scenario, settings: QPSettings, n: int):
    """The QPs of ``n`` states of a QP run, as qpsolvers problems."""
    result = simulate(replace(scenario, duration=scenario.dt * n), QPController("qp", settings))
    problems = []
    kin0 = scenario.robot.kinematics(scenario.q0)
    for k, q in enumerate(result.q):
        ctx, _ = evaluate(scenario, q, k * scenario.dt, k, kin0.ee_position, kin0.ee_rotation)
        problems.append(build_qp(ctx, settings, scenario.pairs.names).problem)
    return problems


def _daqp_layout(pr):
    """A qpsolvers problem in daqp's layout: simple bounds first (when it has a box), then inequalities, equalities."""
    n = pr.P.shape[0]
    ms = 0 if pr.lb is None and pr.ub is None else n
    rows = [M for M in (pr.G, pr.A) if M is not None]
    A = np.vstack(rows) if rows else np.zeros((0, n))
    m_ineq = 0 if pr.G is None else len(pr.h)
    bupper = np.concatenate([pr.ub if ms else [], pr.h if m_ineq else [], pr.b])
    blower = np.concatenate([pr.lb if ms else [], np.full(m_ineq, -1e30), pr.b])
    sense = np.zeros(len(bupper), dtype=np.int32)
    sense[ms + m_ineq :] = 5  # equality
    return np.ascontiguousarray(pr.P), np.ascontiguousarray(pr.q), np.ascontiguousarray(A), bupper, blower, sense, ms


def native_daqp(problems, steps: int) -> list[float]:
    """daqp.solve alone on the same QPs (box, inequalities one-sided, equality rows as sense 5)."""
    import daqp

    prepared = [_daqp_layout(pr)[:6] for pr in problems]
    times = []
    for i in range(steps):
        H, f, A, bu, bl, sense = prepared[i % len(prepared)]
        t0 = time.perf_counter()
        x, _, flag, _ = daqp.solve(H, f, A, bu, bl, sense)
        times.append(time.perf_counter() - t0)
        if flag < 1:
            raise RuntimeError(f"native daqp failed with exit flag {flag}")
    return times


def daqp_c_call(problems, steps: int) -> list[float] | None:
    """The C solver of daqp alone (``daqp_quadprog`` through ctypes, as the fused step calls it), same QPs.

    The problem is written into the buffers before the clock starts. None when
    the installed daqp is not one whose struct layout geoavoid verified.
    """
    if daqp_c.library() is None:
        return None
    layouts = [_daqp_layout(pr) for pr in problems]
    n = problems[0].P.shape[0]
    qp = daqp_c.DenseQP(n, max(len(lay[3]) for lay in layouts))
    times = []
    for i in range(steps):
        H, f, A, bu, bl, sense, ms = layouts[i % len(layouts)]
        m = len(bu)
        qp.H[:], qp.f[:], qp.A[: m - ms] = H, f, A
        qp.bupper[:m], qp.blower[:m], qp.sense[:m] = bu, bl, sense
        t0 = time.perf_counter()
        flag, _ = qp.solve(m, ms)
        times.append(time.perf_counter() - t0)
        if flag < 1:
            raise RuntimeError(f"daqp's C solver failed with exit flag {flag}")
    return times


def generic_overhead(problems, solver: str, steps: int) -> dict:
    """geoavoid.solvers.solve against qpsolvers.solve_problem alone on the same QPs."""
    ours, theirs = [], []
    import warnings

    for i in range(steps):
        pr = problems[i % len(problems)]
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            qpsolvers.solve_problem(pr, solver=solver)
        theirs.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        solve(pr, solver)
        ours.append(time.perf_counter() - t0)
    a, b = stats(ours), stats(theirs)
    return {"geoavoid_solve": a, "qpsolvers_solve_problem": b, "ratio_median": a["median_us"] / b["median_us"]}


def peer_rounds(scenario: Scenario, steps: int, warmup: int, rounds: int = 8) -> dict | None:
    """Pink and geoavoid's fused QP with rows on the same step, in interleaved rounds.

    Pink: a frame task on the end effector following the same twist, the sphere
    as a ``BodySphericalBarrier`` between the elbow and the sphere centre
    (d_min = r + r0), solver daqp. None without Pink (``bench`` extra).
    """
    try:
        import pink
        from pink.barriers import BodySphericalBarrier
        from pink.tasks import FrameTask
    except ImportError:
        return None
    robot = scenario.robot
    model = pin.Model(robot.model)
    sphere = scenario.obstacles[0]
    model.addFrame(pin.Frame("obstacle", 0, 0, pin.SE3(np.eye(3), sphere.center), pin.FrameType.OP_FRAME))
    data = model.createData()
    elbow = robot.links[0].frame_end
    barrier = BodySphericalBarrier((elbow, "obstacle"), d_min=sphere.radius + robot.links[0].radius, gain=1.0)
    task = FrameTask(robot.end_effector, position_cost=1.0, orientation_cost=1.0)
    v = scenario.task.velocity
    state = {"q": scenario.q0.copy(), "k": 0}
    state["target"] = (
        pink.Configuration(model, data, state["q"]).get_transform_frame_to_world(robot.end_effector).copy()
    )

    def pink_steps(n: int) -> list[float]:
        times = []
        for _ in range(n):
            if state["k"] == scenario.n_steps:  # start the scenario again
                state["q"], state["k"] = scenario.q0.copy(), 0
                configuration = pink.Configuration(model, data, state["q"])
                state["target"] = configuration.get_transform_frame_to_world(robot.end_effector).copy()
            t0 = time.perf_counter()
            configuration = pink.Configuration(model, data, state["q"])
            state["target"].translation = state["target"].translation + v[:3] * scenario.dt
            task.set_target(state["target"])
            velocity = pink.solve_ik(
                configuration, [task], scenario.dt, solver="daqp", barriers=[barrier], safety_break=False
            )
            state["q"] = pin.integrate(model, state["q"], velocity * scenario.dt)
            times.append(time.perf_counter() - t0)
            state["k"] += 1
        return times

    pink_steps(warmup)
    per_round = max(steps // rounds, 1)
    pink_times: list[float] = []
    qp_times: list[float] = []
    for _ in range(rounds):
        pink_times += pink_steps(per_round)
        qp = QPController("qp_rows_daqp/fused", QPSettings(solver="daqp", k=1.0, rows=ROWS))
        qp_times += closed_loop(scenario, qp, per_round, warmup // 4, raw=True)["times"]
    return {"pink": stats(pink_times), "qp_rows_daqp/fused": stats(qp_times)}


def with_many_spheres(scenario: Scenario, n: int, rng: np.random.Generator, margin: float) -> Scenario:
    """As :func:`with_spheres`, the candidates checked in one batch (10,000 spheres in seconds), broad phase on."""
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
        far = trial.pairs.evaluate(kin).gap.reshape(links, n).min(axis=0) > ROWS.influence_distance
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


def versions() -> dict[str, str]:
    """Versions of the packages measured."""
    out = {"python": platform.python_version()}
    for name in (
        "geoavoid",
        "pin",
        "numpy",
        "qpsolvers",
        "daqp",
        "osqp",
        "proxsuite",
        "quadprog",
        "clarabel",
        "piqp",
        "pin-pink",
    ):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return out


def wholebody_ratios(out: dict) -> dict:
    """The whole-body ratios of ``out["wholebody"]``."""
    wb = out["wholebody"]
    ratios = {
        "wholebody_pink_over_qp": wb["pink"]["median_us"] / wb["modes"]["qp_cascade"]["median_us"] if wb["pink"] else None,
        "wholebody_gp_over_floor": wb["modes"]["gradient_projection"]["median_us"] / wb["floor"]["median_us"],
    }
    if "floor_calls_only" in wb:  # the stricter floor: the calls without the reads the fused step does in place
        ratios["wholebody_gp_over_calls_only_floor"] = (
            wb["modes"]["gradient_projection"]["median_us"] / wb["floor_calls_only"]["median_us"]
        )
    every = out.get("every_self_pair")
    if every:
        ratios["talos_all_self_pairs_over_17_gp"] = every["ratio"]["gradient_projection"]
        ratios["talos_all_self_pairs_over_17_qp"] = every["ratio"]["qp_cascade"]
    scaling = out.get("self_collision_scaling")
    if scaling:
        ratios["self_pairs_50_over_1_gp"] = scaling["ratio_50_over_1"]["gradient_projection"]
        ratios["self_pairs_50_over_1_qp"] = scaling["ratio_50_over_1"]["qp_rows_daqp"]
    return ratios


def _every_self_pair(steps: int) -> dict:
    """The shipped Talos config against every non-adjacent self pair of 17 capsules (:func:`wholebody.every_self_pair`)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        return wholebody.every_self_pair(ROOT, Path(tmp), steps)


def run_wholebody(quick: bool) -> dict:
    """The whole-body part alone (``--only wholebody``)."""
    steps = 1000 if quick else 2000
    out: dict = {"machine": machine(), "versions": versions(), "steps": steps, "warmup": 200, "quick": quick}
    out["wholebody"] = wholebody.run(ROOT, steps, 200)
    out["self_collision_scaling"] = wholebody.self_collision_scaling(ROOT, steps)
    out["every_self_pair"] = _every_self_pair(steps)
    out["ratios"] = wholebody_ratios(out)
    return out


def run(quick: bool, quiet: bool = False) -> dict:
    """Every measurement of the benchmark."""
    steps = 1000 if quick else 2000
    warmup = 200
    solvers = [s for s in ("daqp", "quadprog", "proxqp", "piqp", "osqp", "clarabel") if s in installed_solvers()]
    paper = load_scenario(ROOT / "configs" / "paper_simulation.yaml")
    out: dict = {"machine": machine(), "versions": versions(), "steps": steps, "warmup": warmup, "quick": quick}
    phases = iter(range(1, 9))
    progress = Progress("benchmark", unit="phases", quiet=quiet)

    def phase(name: str) -> None:
        progress.describe(name)
        progress(next(phases), 8)

    out["paper"] = interleaved(
        paper,
        modes(solvers),
        steps,
        warmup,
        breakdown=("gradient_projection", "qp_rows_daqp", "gradient_projection/fused", "qp_rows_daqp/fused"),
    )
    phase("paper scene done; Panda next")
    try:
        panda = load_scenario(ROOT / "configs" / "panda_obstacles.yaml")
    except Exception:  # noqa: BLE001 - the robots extra is optional
        panda = None
    if panda is not None:
        out["panda"] = interleaved(panda, modes(["daqp"] if quick else solvers, PANDA_ROWS), steps, warmup)

    phase("floors next")
    out["floor"] = {
        "pinocchio": stats(pinocchio_floor(paper, steps)),
        "pinocchio_calls_only": stats(pinocchio_floor(paper, steps, read_outputs=False)),
        "linear_solve_6x6": stats(linear_solve_floor(steps)),
    }
    problems = captured_problems(paper, QPSettings(solver="daqp", k=1.0, rows=ROWS), 200)
    out["floor"]["native_daqp"] = stats(native_daqp(problems, steps))
    c_times = daqp_c_call(problems, steps)
    if c_times is not None:
        out["floor"]["daqp_c_call"] = stats(c_times)
    phase("generic path next")
    out["generic_overhead"] = {s: generic_overhead(problems, s, steps // 2) for s in solvers}
    phase("Pink next")
    peers = peer_rounds(paper, steps, warmup)
    out["pink"] = peers["pink"] if peers else None
    out["pink_side_by_side_qp"] = peers["qp_rows_daqp/fused"] if peers else None

    rng = np.random.default_rng(1)
    cases = {f"spheres_{n}": with_spheres(paper, n, rng) for n in (1, 10, 100, 1000)}
    # The broad phase (margin: the largest distance either controller reads, lambda or the rows' influence).
    margin = max(paper.potential.threshold, ROWS.influence_distance)
    for n in (1000, 10000):
        cases[f"spheres_{n}_broad_phase"] = with_many_spheres(paper, n, np.random.default_rng(n), margin)
    cases["boxes_10_floor"] = with_boxes_and_floor(paper, 10, rng)
    cases["all_shapes"] = load_scenario(ROOT / "configs" / "all_shapes.yaml")
    self_scene = self_collision_scenario(paper)
    if self_scene is not None:
        cases["panda_self_collision"] = self_scene
    talos = talos_scenario(paper)
    for name, scenario in (("panda_7", panda), ("talos_32", talos)):
        if scenario is not None:
            cases[name] = Scenario(
                name, scenario.robot, scenario.obstacles[:1], scenario.q0, scenario.task,
                replace(scenario.potential, weights=np.ones(len(scenario.robot.links))), scenario.dt, scenario.duration,
            )  # fmt: skip
    phase("scaling next")
    scaled = scaling_rounds(cases, steps // 2, warmup)
    out["scaling_obstacles"] = {str(n): scaled[f"spheres_{n}"] for n in (1, 10, 100, 1000)}
    out["scaling_obstacles_broad_phase"] = {str(n): scaled[f"spheres_{n}_broad_phase"] for n in (1000, 10000)}
    out["shape_scenes"] = {
        name: {"pairs": cases[name].pairs.n_pairs, "self_pairs": len(cases[name].self_pairs), **scaled[name]}
        for name in ("boxes_10_floor", "all_shapes", "panda_self_collision")
        if name in cases
    }
    out["scaling_dof"] = {
        name: {"nv": cases[name].robot.nv, **scaled[name]} for name in ("panda_7", "talos_32") if name in cases
    }
    phase("paper runs next")
    out["paper_run_wall_ms"] = {}
    for c in modes(["daqp"], fused=False):  # simulate() takes the fused kernel by itself
        walls = [simulate(paper, c).wall_time for _ in range(3 if quick else 5)]
        out["paper_run_wall_ms"][c.name] = 1e3 * float(np.median(walls))

    out["geometry"] = run_geometry(steps // 2, warmup)
    phase("whole body next")
    try:
        out["wholebody"] = wholebody.run(ROOT, steps, warmup)
        out["self_collision_scaling"] = wholebody.self_collision_scaling(ROOT, steps)
        out["every_self_pair"] = _every_self_pair(steps)
    except ModelError:  # the robots extra is optional
        out["wholebody"] = None
    phase("done")
    floor_gp = out["floor"]["pinocchio"]["median_us"] + out["floor"]["linear_solve_6x6"]["median_us"]
    floor_qp = out["floor"]["pinocchio"]["median_us"] + out["floor"]["native_daqp"]["median_us"]
    gp = out["paper"]["gradient_projection/fused"]["step"]["median_us"]
    qp = out["paper"]["qp_rows_daqp/fused"]["step"]["median_us"]
    scaling = out["scaling_obstacles"]
    out["ratios"] = {
        "gradient_projection_over_floor": gp / floor_gp,
        "qp_over_floor": qp / floor_qp,
        "pink_over_qp": (out["pink"]["median_us"] / out["pink_side_by_side_qp"]["median_us"]) if peers else None,
        "obstacles_100_over_1_gp": scaling["100"]["gradient_projection"]["median_us"]
        / scaling["1"]["gradient_projection"]["median_us"],
        "obstacles_100_over_1_qp": scaling["100"]["qp_rows_daqp"]["median_us"]
        / scaling["1"]["qp_rows_daqp"]["median_us"],
        "obstacles_1000_over_1_gp": scaling["1000"]["gradient_projection"]["median_us"]
        / scaling["1"]["gradient_projection"]["median_us"],
        "obstacles_1000_over_1_qp": scaling["1000"]["qp_rows_daqp"]["median_us"]
        / scaling["1"]["qp_rows_daqp"]["median_us"],
        **{f"obstacles_{n}_over_1_{short}_broad_phase": out["scaling_obstacles_broad_phase"][n][label]["median_us"]
           / scaling["1"][label]["median_us"]
           for n in ("1000", "10000") for short, label in (("gp", "gradient_projection"), ("qp", "qp_rows_daqp"))},
        "gradient_projection_over_calls_only_floor": gp
        / (out["floor"]["pinocchio_calls_only"]["median_us"] + out["floor"]["linear_solve_6x6"]["median_us"]),
        "qp_over_calls_only_floor": qp
        / (out["floor"]["pinocchio_calls_only"]["median_us"] + out["floor"]["native_daqp"]["median_us"]),
        # The stricter floor: daqp's C solver without its Python wrapper, as the fused step calls it.
        "qp_over_c_call_floor": qp / (out["floor"]["pinocchio"]["median_us"] + out["floor"]["daqp_c_call"]["median_us"])
        if "daqp_c_call" in out["floor"]
        else None,
        "generic_over_qpsolvers_daqp": out["generic_overhead"]["daqp"]["ratio_median"]
        if "daqp" in out["generic_overhead"]
        else None,
    }
    if out.get("wholebody"):
        out["ratios"].update(wholebody_ratios(out))
    if out.get("geometry"):
        out["ratios"].update(out["geometry"]["ratios"])
    return out


def _row(name, s):
    return f"| {name} | {s['median_us']:.1f} | {s['p95_us']:.1f} | {s['p99_us']:.1f} |"


def wholebody_markdown(r: dict) -> list[str]:
    """The whole-body tables."""
    wb = r.get("wholebody")
    if not wb:
        return []
    robot = wb["robot"]
    lines = [
        "## Whole body: Talos, configs/talos_bimanual.yaml",
        "",
        f"{robot['nv']} joints, {robot['tasks']} tasks in {robot['levels']} levels, {robot['pairs']} pairs "
        f"({robot['self_pairs']} self pairs); each step as `simulate` takes it (the fused stack step in every mode: "
        "the cascade's QPs go to daqp's C entry point from compiled code), and on the plain path (the cascade's QPs "
        "through `daqp.solve`). Rounds of every mode and of Pink interleaved.",
        "",
        "| what | median | p95 | p99 |",
        "|---|---:|---:|---:|",
    ]
    lines += [_row(f"geoavoid {name}", s) for name, s in wb["modes"].items()]
    lines += [_row(f"geoavoid qp_cascade: {label}, daqp's C call", s) for label, s in wb["qp_cascade_per_qp"].items()]
    lines += [_row(f"geoavoid qp_cascade (plain path): {label}, daqp.solve", s)
              for label, s in wb.get("qp_cascade_plain_per_qp", {}).items()]  # fmt: skip
    if wb["pink"]:
        lines.append(_row("Pink: 2 FrameTasks + PostureTask, SelfCollisionBarrier on every pair, daqp", wb["pink"]))
    lines.append(_row("floor: the Pinocchio calls and reads of a step", wb["floor"]))
    if "floor_calls_only" in wb:
        lines.append(_row("floor: the same calls without reading anything out", wb["floor_calls_only"]))
    lines += ["", f"Distance rows of the cascade per step: median {wb['qp_cascade_rows']['median']:.0f}, "
              f"max {wb['qp_cascade_rows']['max']}.", ""]  # fmt: skip
    sc = r.get("self_collision_scaling")
    if sc:
        lines += ["## Self-collision scaling (fused step, Talos, one hand task)", "",
                  "| self pairs | gradient projection median | QP rows daqp median |", "|---:|---:|---:|"]  # fmt: skip
        for n in ("1", "50"):
            lines.append(f"| {n} | {sc['gradient_projection'][n]['median_us']:.1f} | "
                         f"{sc['qp_rows_daqp'][n]['median_us']:.1f} |")  # fmt: skip
        lines.append("")
    every = r.get("every_self_pair")
    if every:
        lines += ["## Every self pair: configs/talos_bimanual.yaml against itself with every pair", "",
                  f"The config as shipped (8 capsules, {every['shipped']['self_pairs']} self pairs after talos.srdf) "
                  f"and with nine more capsules (shoulders, pelvis, wrists, thighs, shins) and every non-adjacent "
                  f"pair of its {every['every']['links']} capsules clear at the start ({every['every']['self_pairs']} "
                  f"of {every['non_adjacent_pairs']}, no SRDF); each step as `simulate` takes it (fused, every step "
                  "compiled), rounds interleaved.", "",
                  "| config | self pairs | gradient projection median | QP cascade median |", "|---|---:|---:|---:|"]  # fmt: skip
        for case in ("shipped", "every"):
            e = every[case]
            lines.append(f"| {case} | {e['self_pairs']} | {e['gradient_projection']['median_us']:.1f} | "
                         f"{e['qp_cascade']['median_us']:.1f} |")  # fmt: skip
        lines.append("")
    return lines


def markdown(r: dict) -> str:
    """The benchmark as Markdown tables."""
    row = _row

    lines = [
        "# geoavoid benchmark",
        "",
        f"- machine: {r['machine']}",
        "- versions: " + ", ".join(f"{k} {v}" for k, v in r["versions"].items()),
        f"- {r['steps']} steps per figure after {r['warmup']} warm-up steps{' (--quick)' if r['quick'] else ''}; times per step in us",
        "",
    ]
    for robot in ("paper", "panda"):
        if robot not in r:
            continue
        lines += [
            f"## Per step, {robot} scenario (evaluate + controller + integrate; /fused: the fused kernel)",
            "",
            "| controller | median | p95 | p99 | step status |",
            "|---|---:|---:|---:|---|",
        ]
        lines += [
            row(name, v["step"]) + f" {', '.join(f'{k} {n}' for k, n in sorted(v['status'].items()))} |"
            for name, v in r[robot].items()
        ]
        lines.append("")
    lines += [
        "## Breakdown of one step (paper scenario)",
        "",
        "| controller / part | median | p95 | p99 |",
        "|---|---:|---:|---:|",
    ]
    for name in ("gradient_projection", "qp_rows_daqp", "gradient_projection/fused", "qp_rows_daqp/fused"):
        for part, s in r["paper"][name].get("breakdown", {}).items():
            lines.append(row(f"{name} / {part}", s))
    lines += ["", "## Floor and peer", "", "| what | median | p95 | p99 |", "|---|---:|---:|---:|"]
    lines += [row(f"floor: {k}", v) for k, v in r["floor"].items()]
    if r["pink"]:
        lines.append(row("Pink: frame task + barrier, daqp", r["pink"]))
        lines.append(
            row("geoavoid QP with rows, daqp, fused (rounds interleaved with Pink's)", r["pink_side_by_side_qp"])
        )
    lines += [
        "",
        "## Generic path (geoavoid.solvers.solve) against qpsolvers.solve_problem alone",
        "",
        "| solver | geoavoid median | qpsolvers median | ratio |",
        "|---|---:|---:|---:|",
    ]
    for s, v in r["generic_overhead"].items():
        lines.append(
            f"| {s} | {v['geoavoid_solve']['median_us']:.1f} | {v['qpsolvers_solve_problem']['median_us']:.1f} | {v['ratio_median']:.2f} |"
        )
    lines += [
        "",
        "## Scaling with sphere obstacles (paper robot)",
        "",
        "| spheres | gradient projection median | QP rows daqp median |",
        "|---:|---:|---:|",
    ]
    for n, v in r["scaling_obstacles"].items():
        lines.append(f"| {n} | {v['gradient_projection']['median_us']:.1f} | {v['qp_rows_daqp']['median_us']:.1f} |")
    for n, v in r.get("scaling_obstacles_broad_phase", {}).items():
        lines.append(f"| {n}, broad phase | {v['gradient_projection']['median_us']:.1f} | "
                     f"{v['qp_rows_daqp']['median_us']:.1f} |")  # fmt: skip
    if r.get("shape_scenes"):
        lines += [
            "",
            "## Other shapes and self-collision (fused)",
            "",
            "| scene | pairs | self pairs | gradient projection median | QP rows daqp median |",
            "|---|---:|---:|---:|---:|",
        ]
        for name, v in r["shape_scenes"].items():
            lines.append(
                f"| {name} | {v['pairs']} | {v['self_pairs']} | {v['gradient_projection']['median_us']:.1f} | {v['qp_rows_daqp']['median_us']:.1f} |"
            )
    if r["scaling_dof"]:
        lines += [
            "",
            "## Scaling with DOF (one sphere)",
            "",
            "| robot | nv | gradient projection median | QP rows daqp median |",
            "|---|---:|---:|---:|",
        ]
        for name, v in r["scaling_dof"].items():
            lines.append(
                f"| {name} | {v['nv']} | {v['gradient_projection']['median_us']:.1f} | {v['qp_rows_daqp']['median_us']:.1f} |"
            )
    lines += ["", "## Paper Section III run (401 steps), wall time", "", "| controller | ms |", "|---|---:|"]
    lines += [f"| {k} | {v:.1f} |" for k, v in r["paper_run_wall_ms"].items()]
    lines += [""] + geometry_markdown(r.get("geometry")) + wholebody_markdown(r)
    lines += ["## Ratios", "", "| ratio | value |", "|---|---:|"]
    lines += [f"| {k} | {'n/a' if v is None else f'{v:.2f}'} |" for k, v in r["ratios"].items()]
    return "\n".join(lines) + "\n"


def write_part(out: Path, stem: str, title: str, result: dict, lead: list[str], body: list[str]) -> None:
    """One part run alone (``--only``): ``out/<stem>.json`` and ``out/<stem>.md`` (printed too), its ratios last."""
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(result, indent=2) + "\n")
    text = "\n".join([f"# {title}", "", *lead, f"- machine: {result['machine']}",
                      "- versions: " + ", ".join(f"{k} {v}" for k, v in result["versions"].items()), "", *body,
                      "| ratio | value |", "|---|---:|",
                      *[f"| {k} | {v:.2f} |" for k, v in result["ratios"].items() if v is not None]]) + "\n"  # fmt: skip
    (out / f"{stem}.md").write_text(text)
    print(text)


def main(argv: list[str] | None = None) -> int:
    """Command line of the benchmark."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1,000 steps per figure (under a minute)")
    parser.add_argument("--out", default="results/benchmark")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--only", choices=["wholebody", "geometry"],
                        help="run one part alone (written as <out>/wholebody.* or <out>/geometry_benchmark.*)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.only == "geometry":
        steps = 1000 if args.quick else 2000
        geo = run_geometry(steps // 2, 200)
        if geo is None:
            print("the geometry part needs the robots extra: pip install '.[robots]'", file=sys.stderr)
            return 2
        lead = [f"Written by `python experiments/benchmark.py --only geometry{' --quick' * args.quick} --out "
                f"{args.out}`: {steps // 2} closed-loop steps per scene and controller, in 8 interleaved rounds "
                "after a warm-up; per-step times in microseconds.", ""]  # fmt: skip
        geo = {"machine": machine(), "versions": versions(), **geo}
        write_part(Path(args.out), "geometry_benchmark", "geoavoid geometry benchmark", geo, lead, geometry_markdown(geo))
        return 0
    if args.only == "wholebody":
        result = run_wholebody(args.quick)
        write_part(Path(args.out), "wholebody", "geoavoid whole-body benchmark", result, [], wholebody_markdown(result))
        return 0
    result = run(args.quick, args.quiet)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "benchmark.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / "benchmark.md").write_text(markdown(result))
    print(markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
