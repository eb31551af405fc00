"""What a step is measured against: its floors (Pinocchio, a linear solve, daqp alone) and a peer (Pink)."""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import qpsolvers

from geoavoid import (
    GradientProjection,
    MinimumNorm,
    QPController,
    QPSettings,
    build_qp,
    evaluate,
    simulate,
)
from geoavoid.scenario import Scenario
from geoavoid.solvers import daqp_c, solve, to_problem

sys.path.insert(0, str(Path(__file__).resolve().parent))
import wholebody  # noqa: E402 - experiments/wholebody.py, beside this file
from bench_scenes import ROWS  # noqa: E402
from bench_timing import closed_loop, stats  # noqa: E402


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


def floor_rounds(scenario: Scenario, problems, steps: int, warmup: int, rounds: int = 8) -> tuple[dict, dict]:
    """The floors and the two fused steps they are the floors of, in ``rounds`` interleaved rounds.

    Returns (floors, steps), each name -> :func:`stats`: the floors
    (:func:`pinocchio_floor` with and without reads, :func:`linear_solve_floor`,
    :func:`native_daqp`, :func:`daqp_c_call` where daqp's C entry is known) and
    the fused gradient projection and QP with rows on ``scenario``. Measured
    in phases of their own, the floors read 1.8x high in two of four full runs
    on 2026-12-24 while the steps did not move: a slow period of this shared
    machine must fall on a ratio's both sides.
    """
    per_round = max(steps // rounds, 1)
    gp = GradientProjection("gradient_projection/fused", 1.0)
    qp = QPController("qp_rows_daqp/fused", QPSettings(solver="daqp", k=1.0, rows=ROWS))
    c_call = daqp_c.library() is not None
    floors: dict[str, list[float]] = {"pinocchio": [], "pinocchio_calls_only": [], "linear_solve_6x6": [],
                                      "native_daqp": [], **({"daqp_c_call": []} if c_call else {})}  # fmt: skip
    timed: dict[str, list[float]] = {gp.name: [], qp.name: []}
    for _ in range(rounds):
        for controller in (gp, qp):
            timed[controller.name] += closed_loop(scenario, controller, per_round, warmup, raw=True)["times"]
        floors["pinocchio"] += pinocchio_floor(scenario, per_round)
        floors["pinocchio_calls_only"] += pinocchio_floor(scenario, per_round, read_outputs=False)
        floors["linear_solve_6x6"] += linear_solve_floor(per_round)
        floors["native_daqp"] += native_daqp(problems, per_round)
        if c_call:
            floors["daqp_c_call"] += daqp_c_call(problems, per_round) or []
    return {k: stats(v) for k, v in floors.items()}, {k: stats(v) for k, v in timed.items()}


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
    """The QPs of ``n`` states of a QP run, in the one QP layout (daqp's)."""
    result = simulate(replace(scenario, duration=scenario.dt * n), QPController("qp", settings))
    problems = []
    kin0 = scenario.robot.kinematics(scenario.q0)
    for k, q in enumerate(result.q):
        ctx, _ = evaluate(scenario, q, k * scenario.dt, k, kin0.ee_position, kin0.ee_rotation)
        problems.append(build_qp(ctx, settings, scenario.pairs.names).layout)
    return problems


def native_daqp(problems, steps: int) -> list[float]:
    """daqp.solve alone on the same QPs (box, inequalities one-sided, equality rows as sense 5)."""
    import daqp

    prepared = [lay[:6] for lay in problems]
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
    layouts = problems
    n = problems[0].H.shape[0]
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
    """geoavoid.solvers.solve against qpsolvers.solve_problem alone on the same QPs.

    Ours is timed on the layout, its conversion included; qpsolvers' on the problems converted before.
    """
    ours, theirs = [], []
    import warnings

    converted = [to_problem(lay) for lay in problems]
    for i in range(steps):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            qpsolvers.solve_problem(converted[i % len(problems)], solver=solver)
        theirs.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        solve(problems[i % len(problems)], solver)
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
