"""The whole-body part of the benchmark: the Talos scene in every mode, its floor, and Pink on the same problem.

Used by ``experiments/benchmark.py`` (``--only wholebody`` runs this part alone).

* geoavoid: ``configs/talos_bimanual.yaml`` (18 joints, two hand tasks at
  level 1, a torso-and-head posture at level 2, a table, a pole, 17 self
  pairs): min-norm and gradient projection with the recursive null-space
  scheme, the QP cascade on daqp with every distance row (damper form, every
  pair inside 0.08 m), each closed-loop step as ``simulate`` takes it (the
  fused stack step of :mod:`geoavoid.engine.fused_stack` in every mode; the cascade's
  QPs go to daqp's C entry point from compiled code), and on the plain path
  (``evaluate`` + the controller, the cascade's QPs through ``daqp.solve``);
  for the cascade the solve time of each of its QPs on both paths and the
  number of distance rows.
* floor: the Pinocchio calls such a step reads: joint Jacobians (with the
  forward kinematics), frame placements, and the Jacobian and placement of
  every capsule end point and task frame, read out frame by frame as
  Pinocchio's Python API gives them; and the same calls without reading
  anything out; both timed in the modes' interleaved rounds. (The fused
  step reads the placements in place, :func:`geoavoid.model.placements_view`,
  and derives the point Jacobians from the joint Jacobians, so its own
  Pinocchio part costs less than either.)
* Pink (``bench`` extra) on the same problem: a FrameTask per hand (the right
  one position only), a PostureTask on the torso and head joints (cost 0 on
  the arms), one weighted QP on daqp; every pair of the scene (the 17 self
  pairs and the 16 link-obstacle pairs, as coal capsules, a box and a
  cylinder) in one ``SelfCollisionBarrier``, and the joint velocity limits.
* self-collision scaling: the fused step (one end-effector task) on Talos with
  one self pair against 50.
* every self pair: ``configs/talos_bimanual.yaml`` as shipped (17 self pairs
  after its SRDF) against the same config with nine more capsules (shoulders,
  pelvis, wrists, thighs, shins) and every non-adjacent pair of its 17
  capsules that is clear at the start, no SRDF: gradient projection and the
  QP cascade, interleaved.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace

import numpy as np
import pinocchio as pin
from pink_peer import pink_steps_factory  # noqa: E402

from geoavoid import GradientProjection, QPController, QPSettings, evaluate, simulate
from geoavoid.collision.self_pairs import self_collision_pairs
from geoavoid.config import build_controllers, build_scenario, load_config, read_yaml
from geoavoid.engine.fused import FusedStep
from geoavoid.engine.fused_stack import FusedStackStep
from geoavoid.limits.distance_rows import DistanceRows
from geoavoid.model import LinkSpec, Robot
from geoavoid.scenario import Scenario
from geoavoid.tasks.end_effector import EndEffectorVelocityTask


def _stats(samples) -> dict:
    x = np.asarray(samples) * 1e6
    return {"median_us": float(np.median(x)), "p95_us": float(np.percentile(x, 95)),
            "p99_us": float(np.percentile(x, 99)), "n": int(len(x))}  # fmt: skip


def talos(root):
    """The Talos scene and its controllers (those of the config)."""
    path = root / "configs" / "talos_bimanual.yaml"
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    return scenario, build_controllers(cfg, path, scenario.robot.nv)


def _steps(scenario: Scenario, controller, n: int, state: dict, plain: bool = False) -> tuple[list[float], list]:
    """``n`` closed-loop steps from ``state`` as ``simulate`` takes them; times and results.

    The fused stack step for min-norm and gradient projection, the compiled
    context and the cascade for the QP; ``plain``: evaluate + controller.
    """
    robot = scenario.robot
    times, results = [], []
    fused = None if plain else FusedStackStep(scenario, controller)
    for _ in range(n):
        if state["k"] == scenario.n_steps:
            state["q"], state["k"] = scenario.q0.copy(), 0
            controller.reset()
        t0 = time.perf_counter()
        t = state["k"] * scenario.dt
        result = fused.step(state["q"], t) if fused is not None and fused.fused else None
        if result is None:
            ctx = (
                fused.context(state["q"], t, state["k"])[0] if fused is not None else evaluate(scenario, state["q"], t)[0]
            )
            result = controller.step(ctx)
        state["q"] = pin.integrate(robot.model, state["q"], result.qdot * scenario.dt)
        times.append(time.perf_counter() - t0)
        results.append(result)
        state["k"] += 1
    return times, results


def frames_floor(robot, frames, qs: np.ndarray, steps: int, translations: bool = True, rotations=()) -> list[float]:  # noqa: ANN001
    """Times of the Pinocchio calls of one step: joint Jacobians, placements, one frame Jacobian per frame.

    With ``translations`` each frame's position is read out too, and the
    rotation of the frames at the indices ``rotations`` (through references
    kept from one step to the next, as ``Robot`` keeps them). ``qs``: the
    configurations cycled through.
    """
    model, data = robot.model, robot.data
    placements = [data.oMf[f] for f in frames]
    rotated = [placements[i] for i in rotations]
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    times = []
    for i in range(steps):
        q = qs[i % len(qs)]
        t0 = time.perf_counter()
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for f, placement in zip(frames, placements, strict=True):
            pin.getFrameJacobian(model, data, f, world)
            if translations:
                placement.translation  # noqa: B018
        for placement in rotated:
            placement.rotation  # noqa: B018
        times.append(time.perf_counter() - t0)
    return times


def floor(scenario: Scenario, qs: np.ndarray, steps: int, reads: bool = True) -> list[float]:
    """The Pinocchio calls and reads of one stacked step: every capsule point, every task frame (with its rotation).

    ``reads`` False: the calls alone, nothing read out.
    """
    robot = scenario.robot
    frames = list(robot.point_frame_ids)
    frames += [robot.frame_id(t.frame) for t in scenario.stack.tasks if hasattr(t, "frame")]
    return frames_floor(robot, frames, qs, steps, translations=reads, rotations=range(len(frames)) if reads else ())


def self_collision_scaling(root, steps: int, rounds: int = 8) -> dict | None:
    """The fused gradient-projection and QP steps on Talos (one hand task) with 1 and with 50 self pairs."""
    scenario, _ = talos(root)
    robot = scenario.robot
    extra = [
        LinkSpec("left_shoulder", "arm_left_1_joint", "arm_left_2_joint", 0.07),
        LinkSpec("right_shoulder", "arm_right_1_joint", "arm_right_2_joint", 0.07),
        LinkSpec("pelvis", "base_link", "base_link", 0.15),
        LinkSpec("left_wrist", "arm_left_6_joint", "arm_left_7_joint", 0.04),
        LinkSpec("right_wrist", "arm_right_6_joint", "arm_right_7_joint", 0.04),
    ]
    links = [LinkSpec(lk.name, lk.frame_start, lk.frame_end, lk.radius, body=lk.body) for lk in robot.links] + extra
    whole = Robot(robot.model, links, "gripper_right_base_link")
    pairs = self_collision_pairs(whole, "auto", exclude_adjacent=True)
    # Only pairs clear at the start (what an SRDF's "adjacent" and "never" pairs leave out).
    probe = Scenario("probe", whole, (), scenario.q0, EndEffectorVelocityTask(np.zeros(6)),
                     replace(scenario.potential, weights=np.ones(len(pairs))), scenario.dt, scenario.duration,
                     self_pairs=pairs)  # fmt: skip
    gap = probe.pairs.evaluate(whole.kinematics(scenario.q0)).gap
    pairs = tuple(p for p, g in zip(pairs, gap, strict=True) if g > 0.02)
    if len(pairs) < 50:
        return None
    task = EndEffectorVelocityTask(np.array([0.0, -0.05, 0.0, 0, 0, 0]))
    out: dict = {"self_pairs": [1, 50]}
    cases = {}
    for n in (1, 50):
        chosen = pairs[:n]
        cases[n] = Scenario(f"talos_self_{n}", whole, (), scenario.q0, task,
                            replace(scenario.potential, weights=np.ones(n)), scenario.dt, scenario.duration,
                            self_pairs=chosen)  # fmt: skip
    rows = DistanceRows("damper", safe_distance=0.01, influence_distance=0.08, xi=0.1)
    pooled = {(n, m): [] for n in cases for m in ("gradient_projection", "qp_rows_daqp")}
    for _ in range(rounds):
        for n, sc in cases.items():
            for m, controller in (("gradient_projection", GradientProjection("gp", 1.0)),
                                  ("qp_rows_daqp", QPController("qp", QPSettings(solver="daqp", k=0.05, rows=rows)))):  # fmt: skip
                kin = whole.kinematics(sc.q0)
                fused = FusedStep(sc, controller, kin.ee_position, kin.ee_rotation)
                q = sc.q0.copy()
                for k in range(steps // rounds + 20):
                    t0 = time.perf_counter()
                    result = fused.step(q, k * sc.dt)
                    elapsed = time.perf_counter() - t0
                    if result is None:
                        raise RuntimeError(f"the fused step handed back step {k} of {sc.name} ({m})")
                    q = pin.integrate(whole.model, q, result.qdot * sc.dt)
                    if k >= 20:
                        pooled[(n, m)].append(elapsed)
    for (n, m), times in pooled.items():
        out.setdefault(m, {})[str(n)] = _stats(times)
    out["ratio_50_over_1"] = {m: out[m]["50"]["median_us"] / out[m]["1"]["median_us"]
                              for m in ("gradient_projection", "qp_rows_daqp")}  # fmt: skip
    return out


#: The capsules the every-pair case adds to the Talos config's eight (legs locked, so theirs move with the base).
EXTRA_CAPSULES = [
    {"name": "left_shoulder", "start": "arm_left_1_joint", "end": "arm_left_2_joint", "radius": 0.07},
    {"name": "right_shoulder", "start": "arm_right_1_joint", "end": "arm_right_2_joint", "radius": 0.07},
    {"name": "pelvis", "start": {"frame": "base_link", "offset": [0, 0.08, 0]},
     "end": {"frame": "base_link", "offset": [0, -0.08, 0]}, "radius": 0.12},
    {"name": "left_wrist", "start": "arm_left_6_joint", "end": "arm_left_7_joint", "radius": 0.04},
    {"name": "right_wrist", "start": "arm_right_6_joint", "end": "arm_right_7_joint", "radius": 0.04},
    {"name": "left_thigh", "start": "leg_left_3_joint", "end": "leg_left_4_joint", "radius": 0.08},
    {"name": "left_shin", "start": "leg_left_4_joint", "end": "leg_left_5_joint", "radius": 0.07},
    {"name": "right_thigh", "start": "leg_right_3_joint", "end": "leg_right_4_joint", "radius": 0.08},
    {"name": "right_shin", "start": "leg_right_4_joint", "end": "leg_right_5_joint", "radius": 0.07},
]  # fmt: skip


def every_self_pair(root, tmp, steps: int, rounds: int = 8) -> dict:
    """The shipped Talos config against itself with every non-adjacent self pair of 17 capsules clear at the start.

    ``tmp`` is a folder for the modified config. Returns the pair counts, the
    step times of gradient projection and the QP cascade (fused, as
    ``simulate`` takes them) in both, and their ratios (every pair over shipped).
    """
    path = root / "configs" / "talos_bimanual.yaml"
    data = json.loads(json.dumps(read_yaml(path)))  # plain dicts and lists
    data["robot"].pop("srdf")
    data["robot"]["links"] = list(data["robot"]["links"]) + EXTRA_CAPSULES
    data["robot"]["self_collision"] = {"pairs": "auto", "exclude_adjacent": True}
    every = tmp / "talos_every_self_pair.yaml"
    every.write_text(json.dumps(data))  # JSON is YAML
    probe = build_scenario(load_config(every), every)
    gap = probe.pairs.evaluate(probe.robot.kinematics(probe.q0)).gap[-len(probe.self_pairs):]
    data["robot"]["self_collision"] = {"pairs": [list(p) for p, g in zip(probe.self_pairs, gap, strict=True) if g > 0.02]}
    every.write_text(json.dumps(data))
    scenario = build_scenario(load_config(every), every)
    for controller in build_controllers(load_config(every), every, scenario.robot.nv):  # every step compiled
        run = simulate(replace(scenario, duration=1.0), controller)
        if run.summary()["step_path"]["python_samples"]:
            raise RuntimeError(f"{controller.name}: steps on the Python path: {run.summary()['step_path']}")
    cases = {"shipped": talos(root), "every": (build_scenario(load_config(every), every), None)}
    cases["every"] = (cases["every"][0], build_controllers(load_config(every), every, cases["every"][0].robot.nv))
    modes = ("gradient_projection", "qp_cascade")
    states = {(c, m): {"q": cases[c][0].q0.copy(), "k": 0} for c in cases for m in modes}
    controllers = {(c, m): next(x for x in cases[c][1] if x.name == m) for c in cases for m in modes}
    times: dict = {key: [] for key in states}
    per_round = max(steps // rounds, 1)
    for key in states:
        _steps(cases[key[0]][0], controllers[key], 100, states[key])  # compiled and warm
    for _ in range(rounds):
        for key in states:
            times[key] += _steps(cases[key[0]][0], controllers[key], per_round, states[key])[0]
    out: dict = {"non_adjacent_pairs": len(probe.self_pairs)}
    out.update({c: {"self_pairs": len(cases[c][0].self_pairs), "pairs": cases[c][0].pairs.n_pairs,
                     "links": len(cases[c][0].robot.links),
                     **{m: _stats(times[(c, m)]) for m in modes}} for c in cases})  # fmt: skip
    out["ratio"] = {m: out["every"][m]["median_us"] / out["shipped"][m]["median_us"] for m in modes}
    return out


def run(root, steps: int, warmup: int, rounds: int = 8) -> dict:
    """Every whole-body figure (see the module docstring)."""
    scenario, controllers = talos(root)
    by_name = {c.name: c for c in controllers}
    mn, gp, qp = by_name["minimum_norm"], by_name["gradient_projection"], by_name["qp_cascade"]
    modes = {"minimum_norm": mn, "gradient_projection": gp, "qp_cascade": qp,
             "gradient_projection (plain path)": gp, "qp_cascade (plain path)": qp}  # fmt: skip
    per_round = max(steps // rounds, 1)
    states = {name: {"q": scenario.q0.copy(), "k": 0} for name in modes}
    times: dict[str, list[float]] = {name: [] for name in modes}
    levels: dict[str, list[tuple[float, ...]]] = {"qp_cascade": [], "qp_cascade (plain path)": []}
    rows: list[int] = []
    try:
        pink_steps = pink_steps_factory(scenario, len(scenario.pairs.names))
    except ImportError:
        pink_steps = None
    pink_times: list[float] = []
    for name, controller in modes.items():
        _steps(scenario, controller, warmup, states[name], plain="plain" in name)
    if pink_steps is not None:
        pink_steps(warmup)
    floors: dict[str, list[float]] = {"floor": [], "floor_calls_only": []}
    for _ in range(rounds):
        for name, controller in modes.items():
            t, results = _steps(scenario, controller, per_round, states[name], plain="plain" in name)
            times[name] += t
            if name in levels:
                levels[name] += [r.level_solve_times for r in results]
            if name == "qp_cascade":
                rows += [len(r.active_rows) for r in results]
        if pink_steps is not None:
            pink_times += pink_steps(per_round)
        # The floors in the same rounds: timed in a phase of their own after them, the floor read 14.5 and
        # 23.0 us in two quick runs of the same code on 2026-12-24 while the steps did not move.
        qs = np.array([states["minimum_norm"]["q"]] + [scenario.q0])
        floors["floor"] += floor(scenario, qs, per_round)
        floors["floor_calls_only"] += floor(scenario, qs, per_round, reads=False)
    out = {
        "robot": {
            "nv": scenario.robot.nv,
            "pairs": scenario.pairs.n_pairs,
            "self_pairs": len(scenario.self_pairs),
            "levels": scenario.stack.n_levels,
            "tasks": len(scenario.stack.tasks),
        },  # fmt: skip
        "modes": {name: _stats(t) for name, t in times.items()},
        "floor": _stats(floors["floor"]),
        "floor_calls_only": _stats(floors["floor_calls_only"]),
        "pink": _stats(pink_times) if pink_times else None,
        "qp_cascade_per_qp": _per_qp(levels["qp_cascade"]),
        "qp_cascade_plain_per_qp": _per_qp(levels["qp_cascade (plain path)"]),
        "qp_cascade_rows": {"median": float(np.median(rows)), "max": int(np.max(rows))},
    }
    return out


def _per_qp(levels: list[tuple[float, ...]]) -> dict:
    """Statistics of each QP of the cascade (level 1, level 2, ..., the final QP) over the steps."""
    depth = max(len(level) for level in levels)
    out = {}
    for i in range(depth):
        got = [level[i] for level in levels if len(level) > i]
        out["final QP" if i == depth - 1 else f"level {i + 1} QP"] = _stats(got)
    return out
