"""scene.html: what the page holds, and what a real browser (headless Chromium) shows of it."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import CONFIGS

from geoavoid import GradientProjection, MinimumNorm, simulate
from geoavoid.cli import main
from geoavoid.view import LINK_COLOR, frame_indices, scene_page

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="no Chromium here (CI installs Debian's chromium)")
BROWSER_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"]


def _figure(html: str) -> dict:
    """The figure JSON plotly wrote into the page."""
    start = html.index("Plotly.newPlot(")
    text = html[start:]
    data = json.JSONDecoder().raw_decode(text[text.index("[") :])[0]
    rest = text[text.index("[") :]
    _, end = json.JSONDecoder().raw_decode(rest)
    layout = json.JSONDecoder().raw_decode(rest[end:].lstrip(", "))[0]
    return {"data": data, "layout": layout, "html": html}


def test_frames_are_subsampled_and_the_page_says_so():
    np.testing.assert_array_equal(frame_indices(7, 10), np.arange(7))
    idx = frame_indices(10_001, 500)
    assert len(idx) <= 500 and idx[0] == 0 and idx[-1] == 10_000 and np.all(np.diff(idx) > 0)


def test_the_page_has_every_controller_obstacle_and_link(tmp_path):
    path = CONFIGS / "moving_sphere.yaml"
    from geoavoid.config import build_scenario, load_config

    scenario = build_scenario(load_config(path), path)
    from dataclasses import replace

    scenario = replace(scenario, duration=0.5)
    results = [simulate(scenario, MinimumNorm("mn")), simulate(scenario, GradientProjection("gp", 1.0))]
    html = scene_page(scenario, results, max_frames=20)
    assert "<script" in html and "https://cdn" not in html.split("Plotly.newPlot")[0][-2000:]  # plotly.js inside
    figure = _figure(html)
    names = [trace.get("name", "") for trace in figure["data"]]
    assert names.count("upper_arm") == 2 and names.count("forearm") == 2 and names.count("ball") == 2
    assert all(trace["color"] == LINK_COLOR for trace in figure["data"] if trace.get("name") in ("upper_arm", "forearm"))
    assert "20 frames of 101 samples (subsampled" in figure["layout"]["title"]["text"]
    assert re.search(r'"frames":\s*\[', html) or "addFrames" in html
    # the witness segment of the closest pair: its gap in its name
    assert any(re.match(r"(upper_arm|forearm)-ball: gap -?\d+\.\d mm", n) for n in names)


@pytest.fixture(scope="module")
def paper_page(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(out), "--quiet"]) == 0
    return out / "scene.html"


def test_run_writes_the_page_and_no_html_skips_it(paper_page, tmp_path):
    assert paper_page.is_file() and paper_page.stat().st_size > 1_000_000  # plotly.js is inside
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(tmp_path), "--quiet", "--no-html"]) == 0
    assert not (tmp_path / "scene.html").exists() and (tmp_path / "scene.png").exists()


def test_view_refreshes_the_page_from_the_saved_time_series(paper_page, capsys):
    before = paper_page.read_text()
    paper_page.unlink()
    assert main(["view", str(paper_page.parent), "--no-open"]) == 0
    assert paper_page.read_text() == before  # the same page from the CSVs as from the run
    assert main(["view", str(paper_page.parent / "nothing_here"), "--no-open"]) == 2
    assert "expected the output folder of geoavoid run (summary.json), compare or sweep" in capsys.readouterr().err


@needs_chromium
@pytest.mark.slow
def test_headless_chromium_shows_the_robot(paper_page, tmp_path):
    from matplotlib.image import imread

    shot = tmp_path / "shot.png"
    subprocess.run([CHROMIUM, *BROWSER_FLAGS, "--window-size=1400,700", "--virtual-time-budget=8000",
                    f"--screenshot={shot}", paper_page.resolve().as_uri()], check=True, capture_output=True,
                   timeout=120)  # fmt: skip
    pixels = (imread(shot)[..., :3] * 255).round().astype(int)
    assert pixels.std() > 10  # not a blank page
    robot = np.array([int(LINK_COLOR[i : i + 2], 16) for i in (1, 3, 5)])
    near = np.abs(pixels - robot).max(axis=-1) <= 40  # the link colour, shaded by the WebGL lighting
    assert near.sum() > 2000, near.sum()


@needs_chromium
@pytest.mark.slow
def test_the_page_logs_no_javascript_error(paper_page, tmp_path):
    def console(page: Path) -> list[str]:
        done = subprocess.run([CHROMIUM, *BROWSER_FLAGS, "--enable-logging=stderr", "--v=0",
                               "--virtual-time-budget=8000", "--dump-dom", page.resolve().as_uri()],
                              capture_output=True, text=True, timeout=120)  # fmt: skip
        return [line for line in done.stderr.splitlines() if "CONSOLE" in line]

    errors = re.compile(r"Uncaught|\bError\b|TypeError|ReferenceError|SyntaxError")
    broken = tmp_path / "broken.html"
    broken.write_text("<html><body><script>undefinedFunction();</script></body></html>")
    assert any(errors.search(line) for line in console(broken))  # the check can fail
    assert [line for line in console(paper_page) if errors.search(line)] == []


@pytest.mark.slow
def test_view_draws_one_row_of_a_compare_folder_and_of_a_sweep_folder(tmp_path, capsys):
    """A compare row from its saved trajectory, a sweep row simulated again (and checked against its row);
    without --row, or with an unknown one, the rows are listed in one line."""
    import yaml

    from geoavoid.cli import main

    scenario = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    scenario["task"]["duration"] = 0.1
    scenario["name"] = "short"
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(scenario))
    (tmp_path / "cmp.yaml").write_text(yaml.safe_dump({
        "name": "cmp", "units": "mm", "scenarios": ["short.yaml"], "solvers": ["daqp"],
        "controllers": [{"name": "gp", "mode": "gradient_projection", "k": 1.0}, {"name": "qp", "mode": "qp", "k": 1.0}]}))
    assert main(["compare", str(tmp_path / "cmp.yaml"), "--out", str(tmp_path / "c")]) == 0
    capsys.readouterr()
    assert main(["view", str(tmp_path / "c"), "--no-open"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--row: choose a row" in err and "short/gp" in err and "short/qp/daqp/default" in err
    assert main(["view", str(tmp_path / "c"), "--row", "short/qp", "--no-open"]) == 0
    page = tmp_path / "c" / "scene_short__qp__daqp__default.html"
    text = page.read_text()
    assert "geoavoid-scene" in text and "frames" in text and "upper_arm" in text
    assert "scene_short__qp__daqp__default.html" in json.loads((tmp_path / "c" / "manifest.json").read_text())["files"]
    assert main(["view", str(tmp_path / "c"), "--row", "short/mn", "--no-open"]) == 2
    assert "no row is 'short/mn'" in capsys.readouterr().err

    base = dict(scenario, name="base")
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    (tmp_path / "sw.yaml").write_text(yaml.safe_dump({"base": "base.yaml", "axes": [
        {"key": "potential.kp", "values": [1e-5, 1e-4]}]}))  # fmt: skip
    assert main(["sweep", str(tmp_path / "sw.yaml"), "--out", str(tmp_path / "s"), "--workers", "1", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["view", str(tmp_path / "s"), "--row", "1:gradient_projection", "--no-open"]) == 0
    captured = capsys.readouterr()
    assert "warning" not in captured.err and "scene_1_gradient_projection.html" in captured.out
    assert "geoavoid-scene" in (tmp_path / "s" / "scene_1_gradient_projection.html").read_text()


def test_the_page_options_choose_frames_and_panels_and_a_wrong_name_ends_before_the_run(tmp_path, capsys):
    """--html-frames and --html-controllers set what goes in scene.html (and so its size); a controller the
    config does not have is one line, before any simulation, with nothing written."""
    from geoavoid.cli import main
    out = tmp_path / "o"
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(out), "--quiet", "--html-frames", "40",
                 "--html-controllers", "gradient_projection"]) == 0  # fmt: skip
    page = (out / "scene.html").read_text()
    assert "40 frames of 401 samples (subsampled: about one sample in 10)" in page
    assert '"text":"gradient_projection"' in page and '"text":"minimum_norm"' not in page
    assert main(["view", str(out), "--no-open", "--html-frames", "400"]) == 0  # barely subsampled: said plainly
    assert "400 frames of 401 samples (subsampled: 1 sample left out)" in (out / "scene.html").read_text()
    capsys.readouterr()
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(tmp_path / "x"),
                 "--html-controllers", "gp"]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no controller 'gp' in this run" in err and not (tmp_path / "x").exists()


def test_capsule_mesh_vertices_lie_on_the_capsule_and_cover_it():
    """Every vertex of the drawn capsule is at distance r from its segment; the poles are at the ends, and the
    mesh reaches around the whole axis (checked from the vertices alone, not from the template)."""
    from geoavoid.view import capsule_mesh

    rng = np.random.default_rng(3)
    for n in (8, 12):
        for _ in range(50):
            a, b = rng.normal(size=3), rng.normal(size=3)
            r = float(rng.uniform(0.01, 0.2))
            pts, tris = capsule_mesh(a, b, r, n)
            u = b - a
            t = np.clip((pts - a) @ u / (u @ u), 0, 1)
            np.testing.assert_allclose(np.linalg.norm(pts - (a + t[:, None] * u), axis=1), r, rtol=1e-12)
            axis = u / np.linalg.norm(u)
            assert np.isclose(((pts - a) @ axis).min(), -r) and np.isclose(((pts - b) @ axis).max(), r)
            assert tris.min() == 0 and tris.max() == len(pts) - 1 and len(tris) == 2 * n * (len(pts) // n - 1)
