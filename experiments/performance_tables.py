"""The tables of docs/performance.md and docs/wholebody.md, written from a benchmark run's JSON (docs/benchmark.json).

    python experiments/performance_tables.py [--json docs/benchmark.json] [--write docs/performance.md docs/wholebody.md]

Without ``--write`` the tables are printed. With it, each table replaces the
lines between its ``<!-- table:NAME -->`` and ``<!-- /table -->`` markers in
the page (a page's tables: :data:`PAGES`), so every figure a table quotes
comes from one run, named with its machine and date.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _us(x: float) -> str:
    return f"{x:.1f}" if x < 1000 else f"{x:.0f}"


def _row(label: str, *stats: dict, spread: bool = False) -> str:
    """A row: the medians (joined by /), and p95 and p99 of a single figure when ``spread``."""
    median = " / ".join(_us(s["median_us"]) for s in stats)
    if spread and len(stats) == 1:
        return f"| {label} | {median} | {_us(stats[0]['p95_us'])} | {_us(stats[0]['p99_us'])} |"
    return f"| {label} | {median} | | |"


def steps_table(r: dict) -> list[str]:
    """Per-step medians of the paper, Panda, shape and floor cases [us]."""
    p, pa, f, s = r["paper"], r["panda"], r["floor"], r.get("shape_scenes", {})
    sc = r["scaling_obstacles"]
    kernel = p["qp_rows_daqp/fused"]["breakdown"]
    lines = [
        "| step | median | p95 | p99 |",
        "|---|---:|---:|---:|",
        _row("paper robot and sphere: gradient projection, fused", p["gradient_projection/fused"]["step"], spread=True),
        _row("paper robot and sphere: QP with damper rows, daqp, fused", p["qp_rows_daqp/fused"]["step"], spread=True),
        _row("paper robot and sphere: gradient projection, architecture path (evaluate + step)",
             p["gradient_projection"]["step"], spread=True),  # fmt: skip
        _row("paper robot and sphere: QP with damper rows, osqp (persistent)", p["qp_rows_osqp"]["step"], spread=True),
        _row("Panda, 2 spheres and a column: gradient projection, fused / architecture path",
             pa["gradient_projection/fused"]["step"], pa["gradient_projection"]["step"]),  # fmt: skip
        _row("Panda, 2 spheres and a column: QP with damper rows, daqp, fused / architecture path",
             pa["qp_rows_daqp/fused"]["step"], pa["qp_rows_daqp"]["step"]),  # fmt: skip
        _row("fused QP step, paper: kernel / daqp's C call / the rest (Pinocchio calls, task, integration)",
             kernel["kernel"], kernel["daqp C call"], kernel["rest"]),  # fmt: skip
        _row("paper robot, 1 / 100 / 1,000 spheres: gradient projection, fused",
             *(sc[n]["gradient_projection"] for n in ("1", "100", "1000"))),  # fmt: skip
    ]
    for key, label in (("boxes_10_floor", "paper robot, 10 oriented boxes and a floor plane"),
                       ("all_shapes", "`configs/all_shapes.yaml`: every kind, a moving ball"),
                       ("panda_self_collision", "Panda, six capsules")):  # fmt: skip
        if key in s:
            count = f"{s[key]['pairs']} pairs, {s[key]['self_pairs']} self"
            lines.append(_row(f"{label} ({count}): gradient projection / QP rows, fused",
                              s[key]["gradient_projection"], s[key]["qp_rows_daqp"]))  # fmt: skip
    lines += [
        _row("floor: the Pinocchio calls of one step, with reading the positions out", f["pinocchio"], spread=True),
        _row("floor: the same calls without reading anything out", f["pinocchio_calls_only"], spread=True),
        _row("floor: one 6 x 6 solve / `daqp.solve` / daqp's C call alone, on the same QP",
             f["linear_solve_6x6"], f["native_daqp"], f["daqp_c_call"]),  # fmt: skip
    ]
    if r.get("pink"):
        lines.append(_row("Pink, frame task + the sphere as a barrier, daqp (rounds interleaved with the fused QP's: "
                          f"{_us(r['pink_side_by_side_qp']['median_us'])})", r["pink"], spread=True))  # fmt: skip
    return lines


#: The ratios the project sets targets for: (key or keys, label, target, bound).
TARGETS = (
    (("gradient_projection_over_floor",), "gradient projection (fused) / its floor", "<= 3", 3.0),
    (("qp_over_floor",), "QP with rows, daqp (fused) / its floor (Pinocchio + `daqp.solve`)", "<= 3", 3.0),
    (("qp_over_c_call_floor",), "the same / the stricter floor (Pinocchio + daqp's C call alone)", "<= 2.5", 2.5),
    (("pink_over_qp",), "Pink / QP with rows, daqp (interleaved)", ">= 5", -5.0),
    (("obstacles_100_over_1_gp", "obstacles_100_over_1_qp"), "100 spheres / 1 sphere, gradient projection / QP rows",
     "<= 3", 3.0),
    (("obstacles_1000_over_1_gp", "obstacles_1000_over_1_qp"), "1,000 spheres / 1, every pair exact", "<= 3", 3.0),
    (("obstacles_1000_over_1_gp_broad_phase", "obstacles_1000_over_1_qp_broad_phase"),
     "1,000 spheres / 1, broad phase", "<= 2", 2.0),
    (("far_obstacles_1000_over_1_gp_broad_phase", "far_obstacles_1000_over_1_qp_broad_phase"),
     "1,000 spheres / 1, broad phase, every added sphere beyond the margin at the start", "<= 2", 2.0),
    (("obstacles_10000_over_1_gp_broad_phase", "obstacles_10000_over_1_qp_broad_phase"),
     "10,000 spheres / 1, broad phase (about 1,100 pairs within lambda)", "<= 5 (gradient projection)", 5.0),
    (("far_obstacles_10000_over_1_gp_broad_phase", "far_obstacles_10000_over_1_qp_broad_phase"),
     "10,000 spheres / 1, broad phase, every added sphere beyond the margin at the start",
     "<= 5 (gradient projection)", 5.0),
    (("talos_all_self_pairs_over_17_gp", "talos_all_self_pairs_over_17_qp"),
     "Talos, every non-adjacent self pair / the shipped 17", "<= 2", 2.0),
    (("generic_over_qpsolvers_daqp",), "`geoavoid.solvers.solve` / `qpsolvers.solve_problem` (daqp)", "little over 1",
     1.5),
)


def ratios_table(r: dict) -> list[str]:
    """The targeted ratios of the run, each with its target and whether this run met it (the first value decides)."""
    lines = _targets_table(r, TARGETS)
    wall = r.get("paper_run_wall_ms")
    if wall:
        lines.append(f"| paper Section III run, 401 steps, wall [ms]: gradient projection / QP rows | "
                     f"{wall['gradient_projection']:.1f} / {wall['qp_rows_daqp']:.1f} | well under 50 ms: "
                     f"{'met' if max(wall['gradient_projection'], wall['qp_rows_daqp']) < 50 else 'over'} in this run |")
    return lines


def broad_phase_table(r: dict) -> list[str]:
    """The broad phase against every pair exact: us per step and the ratio to one sphere."""
    one = r["scaling_obstacles"]["1"]
    cols = [("1,000 spheres", r["scaling_obstacles"]["1000"])]
    for key, label in (("scaling_obstacles_broad_phase", "broad phase"),
                       ("scaling_far_obstacles_broad_phase", "broad phase, far")):  # fmt: skip
        for n, v in r.get(key, {}).items():
            cols.append((f"{int(n):,}, {label}", v))
    head = "| paper robot, fused | 1 sphere | " + " | ".join(c for c, _ in cols) + " |"
    lines = [head, "|---|" + "---:|" * (len(cols) + 1)]
    for mode, label in (("gradient_projection", "gradient projection"), ("qp_rows_daqp", "QP with damper rows, daqp")):
        base = one[mode]["median_us"]
        cells = [f"{_us(v[mode]['median_us'])} ({v[mode]['median_us'] / base:.2f}x)" for _, v in cols]
        lines.append(f"| {label} | {_us(base)} | " + " | ".join(cells) + " |")
    return lines


def wholebody_steps_table(r: dict) -> list[str]:
    """The Talos steps: every mode fused and plain, its QPs, Pink, the floors, the self-pair scaling [us]."""
    wb, sc, every = r["wholebody"], r["self_collision_scaling"], r["every_self_pair"]
    modes, fused, plain = wb["modes"], wb["qp_cascade_per_qp"], wb["qp_cascade_plain_per_qp"]
    lines = [
        "| what | median | p95 | p99 |",
        "|---|---:|---:|---:|",
        _row("geoavoid gradient projection, 2 levels, fused stack step", modes["gradient_projection"], spread=True),
        _row("geoavoid gradient projection, plain path", modes["gradient_projection (plain path)"], spread=True),
        _row("geoavoid QP cascade, 2 levels + final QP, every distance row, daqp, fused stack step",
             modes["qp_cascade"], spread=True),  # fmt: skip
        _row("geoavoid QP cascade, plain path", modes["qp_cascade (plain path)"], spread=True),
        _row("of which, fused: level 1 QP / level 2 QP / final QP, daqp's C call", *fused.values()),
        _row("of which, plain path: level 1 QP / level 2 QP / final QP, `daqp.solve`", *plain.values()),
    ]
    if wb["pink"]:
        lines.append(_row("Pink, one weighted QP with the barrier on every pair, daqp", wb["pink"], spread=True))
    lines += [
        _row("floor: the Pinocchio calls and reads of a step (joint Jacobians, placements, every capsule point's and "
             "task frame's Jacobian and placement, read frame by frame; timed in the same rounds)", wb["floor"],
             spread=True),  # fmt: skip
        _row("floor: the same calls without reading anything out", wb["floor_calls_only"], spread=True),
        _row("fused step, Talos with one hand task: 1 / 50 self pairs, gradient projection",
             sc["gradient_projection"]["1"], sc["gradient_projection"]["50"]),  # fmt: skip
    ]
    every_pair = (f"`configs/talos_bimanual.yaml` as shipped ({every['shipped']['self_pairs']} self pairs) / with "
                  f"{every['every']['links']} capsules and every non-adjacent self pair clear at the start "
                  f"({every['every']['self_pairs']})")  # fmt: skip
    lines += [
        *(_row(f"{every_pair}: {label}", every["shipped"][mode], every["every"][mode])
          for mode, label in (("gradient_projection", "gradient projection"), ("qp_cascade", "QP cascade"))),
        "",
        f"The cascade sent a median of {wb['qp_cascade_rows']['median']:.0f} distance rows per step "
        f"({wb['qp_cascade_rows']['max']} at most).",
    ]
    return lines


#: The whole-body ratios the project sets targets for: (keys, label, target, bound), as :data:`TARGETS`.
WHOLEBODY_TARGETS = (
    (("wholebody_pink_over_qp",), "`wholebody_pink_over_qp`: Pink / the QP cascade", ">= 10", -10.0),
    (("wholebody_gp_over_floor", "wholebody_gp_over_calls_only_floor"),
     "`wholebody_gp_over_floor`: gradient projection / its floor, then / the calls without reads "
     "(`wholebody_gp_over_calls_only_floor`, no target)", "<= 2", 2.0),
    (("self_pairs_50_over_1_gp", "self_pairs_50_over_1_qp"),
     "50 self pairs / 1, fused step, gradient projection / QP rows", "<= 2", 2.0),
    (("talos_all_self_pairs_over_17_gp", "talos_all_self_pairs_over_17_qp"),
     "`talos_all_self_pairs_over_17`: every self pair / the shipped 17, gradient projection / QP cascade", "<= 2", 2.0),
)


def _targets_table(r: dict, targets: tuple) -> list[str]:
    """One row per target: the run's values, the target, and whether this run met it (the first value decides)."""
    lines = ["| ratio (same run) | value | target |", "|---|---:|---|"]
    ratios = r["ratios"]
    for keys, label, target, bound in targets:
        values = [ratios.get(k) for k in keys]
        if any(v is None for v in values):
            continue
        first = values[0]
        met = first <= bound if bound > 0 else first >= -bound
        lines.append(f"| {label} | {' / '.join(f'{v:.2f}' for v in values)} | {target}: "
                     f"{'met' if met else 'over'} in this run |")  # fmt: skip
    return lines


def wholebody_ratios_table(r: dict) -> list[str]:
    """The targeted whole-body ratios of the run."""
    return _targets_table(r, WHOLEBODY_TARGETS)


#: Each page's marked tables.
PAGES = {
    "performance.md": {"steps": steps_table, "ratios": ratios_table, "broad_phase": broad_phase_table},
    "wholebody.md": {"wholebody_steps": wholebody_steps_table, "wholebody_ratios": wholebody_ratios_table},
}


def source_line(r: dict, path: Path) -> str:
    """Which run the tables come from: the file, its date, the machine."""
    date = r.get("date", "undated")
    kind = "quick" if r.get("quick") else "full"
    return f"_From `{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}` (one {kind} run, {date}, " \
           f"{r['machine']}; medians, us per step)._"  # fmt: skip


def fill(page: str, r: dict, path: Path, tables: dict) -> str:
    """The page with each of its marked ``tables`` (a value of :data:`PAGES`) replaced by this run's."""
    for name, table in tables.items():
        pattern = re.compile(rf"(<!-- table:{name} -->\n)(.*?)(<!-- /table -->)", re.S)
        if not pattern.search(page):
            raise SystemExit(f"{name}: no <!-- table:{name} --> ... <!-- /table --> markers in the page")
        body = "\n".join([source_line(r, path), "", *table(r)]) + "\n"
        page = pattern.sub(lambda m, body=body: m.group(1) + body + m.group(3), page)
    return page


def main() -> None:
    """Print the tables, or write them into the page."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=ROOT / "docs" / "benchmark.json")
    parser.add_argument("--write", type=Path, nargs="+", help="the pages whose marked tables to replace "
                        f"(of {', '.join(f'docs/{name}' for name in PAGES)})")  # fmt: skip
    args = parser.parse_args()
    r = json.loads(args.json.read_text())
    if args.write is None:
        for tables in PAGES.values():
            for name, table in tables.items():
                print(f"<!-- table:{name} -->", source_line(r, args.json.resolve()), "", *table(r), "", sep="\n")
        return
    for page in args.write:
        if page.name not in PAGES:
            parser.error(f"--write {page}: no tables for a page of that name; pages: {', '.join(PAGES)}")
        page.write_text(fill(page.read_text(), r, args.json.resolve(), PAGES[page.name]))
        print(f"wrote {len(PAGES[page.name])} tables into {page}")


if __name__ == "__main__":
    main()
