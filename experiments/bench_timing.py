"""Timing of closed-loop steps: medians and tails, interleaved rounds so that load bursts hit every mode alike."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from geoavoid import (
    GradientProjection,
    QPController,
    QPSettings,
    evaluate,
)
from geoavoid.engine.fused import FusedStep
from geoavoid.scenario import Scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_scenes import ROWS  # noqa: E402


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
