"""Redraw every figure that ``README.md`` and ``docs/`` show, from the shipped configs, with the code as it is.

Each figure is the file a user's own command writes (``geoavoid run``,
``geoavoid sweep``, ``geoavoid compare``), copied into ``docs/`` under the
name the pages use; the Talos page is a screenshot of its ``scene.html`` in
headless Chromium at t = 2 s (skipped, and said, without Chromium). So a
figure in the docs is never older than the code that draws it::

    python experiments/doc_figures.py                 # every figure (about 10 min on 2 cores)
    python experiments/doc_figures.py --only fig5     # the figures whose doc name contains "fig5"

``docs/comparison_solve_times.png`` is not among them (:data:`TIMING_RECORDS`):
it is a timing record, of the run of ``docs/solver_comparison_report.md``, and
is redrawn with it.
The commands run in a temporary folder; nothing but the copied figures, and
the reports of the two documented sweeps (``docs/soak_sweep_report.md``,
``docs/moving_spheres_family_report.md``: of the run that drew their figure),
is written.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: (figure in docs/, the command's arguments after ``geoavoid``, the file it writes under its --out folder).
FIGURES = [
    ("fig5_paper_simulation.png", ["run", "configs/paper_simulation.yaml", "--no-html"], "fig5.png"),
    ("gaps_all_shapes.png", ["run", "configs/all_shapes.yaml", "--no-html"], "distances.png"),
    ("scene_moving_sphere.png", ["run", "configs/moving_sphere.yaml", "--no-html"], "scene.png"),
    ("scene_html_talos.png", ["run", "configs/talos_bimanual.yaml"], "scene.html"),
    ("wholebody_talos_tasks.png", ["run", "configs/talos_bimanual.yaml"], "tasks.png"),
    ("comparison_distances_cylinder_vertical.png", ["compare", "configs/solver_comparison.yaml"],
     "distances_cylinder_vertical.png"),
    ("sweep_paper_gains_min_gap.png", ["sweep", "configs/sweeps/paper_gains.yaml"], "heatmap_min_gap.png"),
    ("sweep_paper_gains_peak_speed.png", ["sweep", "configs/sweeps/paper_gains.yaml"], "heatmap_peak_speed.png"),
    ("soak_min_gap_by_controller.png", ["sweep", "configs/sweeps/soak.yaml"], "min_gap_by_controller.png"),
    ("moving_spheres_family_min_gap.png", ["sweep", "configs/sweeps/moving_spheres_family.yaml"],
     "min_gap_by_controller.png"),
]  # fmt: skip
#: Figures in docs/ that this script does not redraw, and which command does.
TIMING_RECORDS = {"comparison_solve_times.png": "geoavoid compare configs/solver_comparison.yaml (solve_times.png), "
                                                "with docs/solver_comparison_report.md"}  # fmt: skip
#: (report in docs/, the sweep's arguments, {figure the report links: its name in docs/}): the report of the
#: run that drew the figure, so the page's numbers and its figure are of one run.
REPORTS = [
    ("soak_sweep_report.md", ["sweep", "configs/sweeps/soak.yaml"],
     {"min_gap_by_controller.png": "soak_min_gap_by_controller.png"}),
    ("moving_spheres_family_report.md", ["sweep", "configs/sweeps/moving_spheres_family.yaml"],
     {"min_gap_by_controller.png": "moving_spheres_family_min_gap.png"}),
]  # fmt: skip
#: In a documented report, what follows this line is written by hand and kept when the report is rewritten.
HAND_WRITTEN = "<!-- written by hand below: doc_figures.py keeps it -->"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                  "--use-angle=swiftshader", "--window-size=1400,800", "--virtual-time-budget=8000"]  # fmt: skip


def chromium() -> str | None:
    """Debian's ``chromium`` (or Chrome) on the PATH, or None."""
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


def screenshot(page: Path, out: Path, moment: str = "#t=2.0") -> None:
    """A headless Chromium screenshot of ``page`` at ``moment`` (the page's ``#t=`` fragment, [s])."""
    browser = chromium()
    assert browser is not None
    subprocess.run([browser, *CHROMIUM_FLAGS, f"--screenshot={out}", page.resolve().as_uri() + moment],
                   check=True, capture_output=True, timeout=180)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Run each chosen figure's command once, copy (or screenshot) its file into ``--docs``; 0 when done."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None, help="redraw the figures whose docs/ name contains one")
    parser.add_argument("--docs", type=Path, default=ROOT / "docs", help="where the figures go (default: docs/)")
    args = parser.parse_args(argv)
    chosen = [f for f in FIGURES if args.only is None or any(s in f[0] for s in args.only)]
    done: dict[tuple[str, ...], Path] = {}  # a command runs once for the figures it writes
    with tempfile.TemporaryDirectory() as tmp:
        for name, command, written in chosen:
            key = tuple(command)
            if key not in done:
                out = Path(tmp) / f"run{len(done)}"
                start = time.perf_counter()
                subprocess.run([sys.executable, "-m", "geoavoid", *command, "--out", str(out), "--quiet"], cwd=ROOT,
                               check=True, stdout=subprocess.DEVNULL)  # fmt: skip
                print(f"geoavoid {' '.join(command)}: {time.perf_counter() - start:.1f} s", file=sys.stderr)
                done[key] = out
            source = done[key] / written
            if written.endswith(".html"):
                if chromium() is None:
                    print(f"{name}: not redrawn (no Chromium on the PATH: apt-get install chromium)", file=sys.stderr)
                    continue
                screenshot(source, args.docs / name)
            else:
                shutil.copyfile(source, args.docs / name)
            print(f"{name}: redrawn from {written} of geoavoid {' '.join(command)}", file=sys.stderr)
        for name, command, links in REPORTS:
            if tuple(command) in done:
                text = (done[tuple(command)] / "report.md").read_text()
                for written, shown in links.items():
                    text = text.replace(f"]({written})", f"]({shown})")
                page = args.docs / name
                old = page.read_text() if page.is_file() else ""
                if HAND_WRITTEN in old:  # the page's own words about the run stay
                    text = text.rstrip("\n") + "\n\n" + HAND_WRITTEN + old.split(HAND_WRITTEN, 1)[1]
                page.write_text(text)
                print(f"{name}: the report of geoavoid {' '.join(command)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
