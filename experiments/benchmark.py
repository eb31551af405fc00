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
* the wall time of the paper's Section III run in each mode;
* the paper run with ``task:`` against the same task as a one-frame stack
  (``one_frame_stack_over_task_{gp,qp}``, :mod:`bench_one_frame_stack`).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from dataclasses import replace
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import numpy as np

from geoavoid import (
    QPSettings,
    load_scenario,
    simulate,
)
from geoavoid.exceptions import ModelError
from geoavoid.progress import Progress
from geoavoid.reports.comparison_report import machine
from geoavoid.scenario import Scenario
from geoavoid.solvers import installed_solvers

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_one_frame_stack  # noqa: E402
import wholebody  # noqa: E402 - experiments/wholebody.py, beside this file
from bench_floors import (  # noqa: E402
    captured_problems,
    floor_rounds,
    generic_overhead,
    peer_rounds,
)
from bench_markdown import (  # noqa: E402
    geometry_markdown,
    markdown,
    wholebody_markdown,
    write_part,
)
from bench_scenes import (  # noqa: E402
    PANDA_ROWS,
    ROOT,
    ROWS,
    fit_seconds,
    geometry_cases,
    modes,
    self_collision_scenario,
    talos_scenario,
    with_boxes_and_floor,
    with_many_spheres,
    with_spheres,
)
from bench_timing import (  # noqa: E402
    interleaved,
    scaling_rounds,
    stats,
)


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
    out: dict = {"machine": machine(), "versions": versions(), "steps": steps, "warmup": warmup, "quick": quick,
                 "date": datetime.now(timezone.utc).strftime("%Y-%m-%d")}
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
    problems = captured_problems(paper, QPSettings(solver="daqp", k=1.0, rows=ROWS), 200)
    # the floors side by side with the fused steps of their ratios (floor_steps)
    out["floor"], out["floor_steps"] = floor_rounds(paper, problems, steps, warmup)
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
        # every added sphere beyond the margin at the start: what far pairs cost
        cases[f"far_spheres_{n}_broad_phase"] = with_many_spheres(paper, n, np.random.default_rng(n), margin, margin)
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
    out["scaling_far_obstacles_broad_phase"] = {
        str(n): scaled[f"far_spheres_{n}_broad_phase"] for n in (1000, 10000)
    }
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
    out["one_frame_stack"] = bench_one_frame_stack.run(ROOT, 5 if quick else 7)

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
    # the fused steps timed in the floors' rounds (out["paper"] has them too, in the rounds of every mode)
    gp = out["floor_steps"]["gradient_projection/fused"]["median_us"]
    qp = out["floor_steps"]["qp_rows_daqp/fused"]["median_us"]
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
        **{f"far_obstacles_{n}_over_1_{short}_broad_phase":
           out["scaling_far_obstacles_broad_phase"][n][label]["median_us"] / scaling["1"][label]["median_us"]
           for n in ("1000", "10000") for short, label in (("gp", "gradient_projection"), ("qp", "qp_rows_daqp"))},
        "gradient_projection_over_calls_only_floor": gp
        / (out["floor"]["pinocchio_calls_only"]["median_us"] + out["floor"]["linear_solve_6x6"]["median_us"]),
        "qp_over_calls_only_floor": qp
        / (out["floor"]["pinocchio_calls_only"]["median_us"] + out["floor"]["native_daqp"]["median_us"]),
        # The stricter floor: daqp's C solver without its Python wrapper, as the fused step calls it.
        "qp_over_c_call_floor": qp / (out["floor"]["pinocchio"]["median_us"] + out["floor"]["daqp_c_call"]["median_us"])
        if "daqp_c_call" in out["floor"]
        else None,
        # What writing task: as a one-frame stack would cost per step (simulate, the same task both ways).
        "one_frame_stack_over_task_gp": out["one_frame_stack"]["gradient_projection"]["stack_over_task"],
        "one_frame_stack_over_task_qp": out["one_frame_stack"]["qp_rows_daqp"]["stack_over_task"],
        "generic_over_qpsolvers_daqp": out["generic_overhead"]["daqp"]["ratio_median"]
        if "daqp" in out["generic_overhead"]
        else None,
    }
    if out.get("wholebody"):
        out["ratios"].update(wholebody_ratios(out))
    if out.get("geometry"):
        out["ratios"].update(out["geometry"]["ratios"])
    return out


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
