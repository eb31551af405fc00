"""Randomised soak: many seeded scenarios, every mode; counts collisions, fallbacks, NaN, crashes.

The scenarios are those of ``geoavoid.studies.scenario_families`` (``geoavoid sweep
configs/sweeps/soak.yaml`` runs the same ones on Dask): each draws a random posture of the Table 1 robot (avoiding the
stretched singularity; joint speeds limited to 3 rad/s, which the QP modes
respect), 1-3 random spheres and cylinders placed near the links (clear of
them at the start), and a random end-effector velocity, then runs every mode
for ``duration`` seconds.

    python experiments/soak.py [--scenarios 1000] [--seed 0] [--duration 0.5] [--out DIR]

writes ``DIR/soak.json`` and prints a table per mode: runs, collision-free
runs, runs that hit each fallback, NaN runs, crashed runs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from geoavoid import simulate
from geoavoid.studies.scenario_families import SPEED_LIMIT, controllers, random_scenario, soak_base, soak_scenario  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
def soak(
    n_scenarios: int = 1000,
    seed: int = 0,
    duration: float = 0.5,
    only: list[int] | None = None,
    threshold: float | None = None,
    kp: float | None = None,
) -> dict:
    """Run the soak; return per-mode counts and which scenarios collided.

    Scenario i draws from its own generator, ``default_rng([seed, i])``, so
    that ``only=[i]`` (``--only i``) runs exactly the scenario i of a full soak.
    ``threshold`` [m] and ``kp`` [m^-2] replace the paper's lambda and kp.
    """
    base = soak_base(threshold, kp)
    modes: dict[str, dict] = {}
    start = time.perf_counter()
    indices = range(n_scenarios) if only is None else only
    for i in indices:
        scenario = soak_scenario(base, seed, i, duration)
        for controller in controllers():
            stats = modes.setdefault(
                controller.name,
                {
                    "runs": 0,
                    "collision_free": 0,
                    "nan_runs": 0,
                    "crashed_runs": 0,
                    "runs_with_fallback": Counter(),
                    "steps_with_fallback": Counter(),
                    "crashes": [],
                    "collisions": [],
                },
            )
            stats["runs"] += 1
            try:
                result = simulate(scenario, controller)
            except Exception as err:  # noqa: BLE001 - counting crashes is the point
                stats["crashed_runs"] += 1
                stats["crashes"].append(f"{scenario.name}: {type(err).__name__}: {err}")
                continue
            arrays = (result.q, result.qdot, result.gap, result.H)
            if not all(np.all(np.isfinite(a)) for a in arrays):
                stats["nan_runs"] += 1
            if result.gap.size == 0 or result.gap.min() >= 0:
                stats["collision_free"] += 1
            else:
                k, j = np.unravel_index(np.argmin(result.gap), result.gap.shape)
                first = int(np.flatnonzero(result.gap.min(axis=1) < 0)[0])
                stats["collisions"].append(
                    {"scenario": i, "pair": result.pair_names[j], "first_t": float(result.t[first]),
                     "min_gap_mm": float(result.gap[k, j]) * 1e3}
                )  # fmt: skip
            fired = Counter(str(f) for f in result.fallback if f)
            for name, count in fired.items():
                stats["runs_with_fallback"][name] += 1
                stats["steps_with_fallback"][name] += count
    for stats in modes.values():
        stats["runs_with_fallback"] = dict(stats["runs_with_fallback"])
        stats["steps_with_fallback"] = dict(stats["steps_with_fallback"])
    return {
        "scenarios": len(indices),
        "seed": seed,
        "duration_s": duration,
        "wall_time_s": time.perf_counter() - start,
        "modes": modes,
    }


def main(argv: list[str] | None = None) -> int:
    """Command line of the soak."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=0.5)
    parser.add_argument("--only", type=int, nargs="+", help="run only these scenario indices (as in a full soak)")
    parser.add_argument("--threshold", type=float, help="lambda [m] instead of the paper's 0.25")
    parser.add_argument("--kp", type=float, help="kp [m^-2] instead of the paper's 100")
    parser.add_argument("--out", default="results/soak")
    args = parser.parse_args(argv)
    report = soak(args.scenarios, args.seed, args.duration, args.only, args.threshold, args.kp)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "soak.json").write_text(json.dumps(report, indent=2) + "\n")
    print(
        f"{report['scenarios']} scenarios x {len(report['modes'])} modes, {report['duration_s']} s each, "
        f"seed {report['seed']}, {report['wall_time_s']:.0f} s wall"
    )
    print(f"{'mode':<22} {'runs':>6} {'collision-free':>15} {'NaN':>5} {'crashed':>8}  fallbacks (runs)")
    for mode, s in report["modes"].items():
        print(
            f"{mode:<22} {s['runs']:>6} {s['collision_free']:>15} {s['nan_runs']:>5} {s['crashed_runs']:>8}  {s['runs_with_fallback'] or '-'}"
        )
    for mode, s in report["modes"].items():
        for c in s["collisions"]:
            print(f"collided: {mode}: scenario {c['scenario']}: {c['pair']} from t = {c['first_t']:.3f} s, "
                  f"min gap {c['min_gap_mm']:.1f} mm (rerun: python experiments/soak.py --seed {report['seed']} "
                  f"--duration {report['duration_s']} --only {c['scenario']})")  # fmt: skip
    return 1 if any(s["nan_runs"] or s["crashed_runs"] for s in report["modes"].values()) else 0


if __name__ == "__main__":
    sys.exit(main())
