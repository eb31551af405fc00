"""The benchmark's report: benchmark.md and its parts, from the measured JSON."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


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
    lines += [row(f"geoavoid {k} (rounds interleaved with the floors'; the floor ratios' steps)", v)
              for k, v in r.get("floor_steps", {}).items()]  # fmt: skip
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
    for key, label in (("scaling_obstacles_broad_phase", "broad phase"),
                       ("scaling_far_obstacles_broad_phase", "broad phase, all far at the start")):  # fmt: skip
        for n, v in r.get(key, {}).items():
            lines.append(f"| {n}, {label} | {v['gradient_projection']['median_us']:.1f} | "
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
