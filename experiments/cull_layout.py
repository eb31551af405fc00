"""How the broad phase's cull depends on where its arrays sit: gap and centre placed at 64 offsets modulo 4 KiB.

    python experiments/cull_layout.py [--obstacles 10000]

The cull (``geoavoid.collision.pairs._cull``) streams the obstacles' balls
in and every culled pair's gap and centre out. Where stores and loads meet
at the same offset modulo 4 KiB, the processor's memory disambiguation
stalls (4K aliasing), and where the arrays sit is the allocator's choice, so
the same scene ran fast in some processes and slow in others. This script
takes the paper robot among N spheres, every added sphere beyond the margin
(the benchmark's ``far_spheres_N_broad_phase`` scene), places gap and centre
at each of 8 x 8 offsets and prints the cull's median time at each, the best,
the worst and how many placements take more than 1.3x the best.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_scenes import ROWS, with_many_spheres  # noqa: E402

from geoavoid import load_scenario  # noqa: E402
from geoavoid.collision.pairs import WITNESS_WIDTH, _cull  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def placed(n: int, offset: int) -> np.ndarray:
    """A float64 array of ``n`` zeros whose first element sits at ``offset`` modulo 4096 bytes."""
    raw = np.zeros(n * 8 + 8192, dtype=np.uint8)
    start = (offset - raw.ctypes.data) % 4096
    return raw[start : start + n * 8].view(np.float64)


def main() -> None:
    """Time the cull at every placement and print the table and its summary."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--obstacles", type=int, default=10000)
    parser.add_argument("--repeats", type=int, default=100)
    args = parser.parse_args()
    paper = load_scenario(ROOT / "configs" / "paper_simulation.yaml")
    margin = max(paper.potential.threshold, ROWS.influence_distance)
    scene = with_many_spheres(paper, args.obstacles, np.random.default_rng(args.obstacles), margin, margin)
    pairs = scene.pairs
    P = scene.robot.kinematics(scene.q0).points
    links, body_bound, margin, _, exact, _ = pairs.culling()
    times = {}
    for g in range(0, 4096, 512):
        for c in range(64, 4096, 512):
            gap, centre = placed(pairs.n_pairs, g), placed(pairs.n_pairs, c)
            witness = np.zeros((pairs.n_pairs, WITNESS_WIDTH))
            _cull(P, pairs.table, pairs.radius, links, body_bound, margin, 0, margin, gap, centre, witness, exact,
                  pairs.cull_state())  # fmt: skip
            ts = []
            for _ in range(args.repeats):
                kept = pairs.cull_state()  # nothing kept: every call is a full pass over the balls
                start = time.perf_counter()
                _cull(P, pairs.table, pairs.radius, links, body_bound, margin, 0, margin, gap, centre, witness, exact,
                      kept)  # fmt: skip
                ts.append(time.perf_counter() - start)
            times[g, c] = 1e6 * float(np.median(ts))
    print(f"cull of {pairs.n_pairs} pairs, median us; rows: gap's offset, columns: centre's (mod 4096 B)")
    print("gap\\centre " + " ".join(f"{c:>6d}" for c in range(64, 4096, 512)))
    for g in range(0, 4096, 512):
        print(f"{g:>10d} " + " ".join(f"{times[g, c]:6.1f}" for c in range(64, 4096, 512)))
    best, worst = min(times.values()), max(times.values())
    slow = sum(t > 1.3 * best for t in times.values())
    print(f"best {best:.1f} us, worst {worst:.1f} us, {slow} of {len(times)} placements over 1.3x the best")


if __name__ == "__main__":
    main()
