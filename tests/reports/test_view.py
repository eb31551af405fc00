"""scene.html: what the page holds, and what a real browser (headless Chromium) shows of it."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import CONFIGS, page_commands, track

from geoavoid import GradientProjection, MinimumNorm, simulate
from geoavoid.cli import main
from geoavoid.reports.scene_page import CAPSULE_COLOR, KIND_COLORS, frame_indices
from geoavoid.reports.view import scene_page

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="no Chromium here (CI installs Debian's chromium)")
BROWSER_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"]


def test_frames_are_subsampled_and_the_page_says_so():
    np.testing.assert_array_equal(frame_indices(7, 10), np.arange(7))
    idx = frame_indices(10_001, 500)
    assert len(idx) <= 500 and idx[0] == 0 and idx[-1] == 10_000 and np.all(np.diff(idx) > 0)


def test_a_page_with_no_run_says_so_in_its_title():
    """It read "all 0 samples"."""
    from geoavoid.config import load_scenario

    html = scene_page(load_scenario(CONFIGS / "paper_simulation.yaml"), [])
    legend = html.split('<div id="geoavoid-legend"><b>')[1].split("</b>")[0]
    assert "no run: the obstacles alone" in legend and "0 samples" not in html, legend


def _objects(commands):
    return {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}


def test_the_page_has_every_controller_obstacle_and_link(tmp_path):
    """Each controller is a group of its link capsules (D-H: no visual meshes) and closest-pair segments, the
    obstacle is drawn once in its kind's colour and moves in the animation, the camera is never animated, and
    the title says how the run was subsampled."""
    path = CONFIGS / "moving_sphere.yaml"
    from geoavoid.config import build_scenario, load_config

    scenario = build_scenario(load_config(path), path)
    from dataclasses import replace

    scenario = replace(scenario, duration=0.5)
    results = [simulate(scenario, MinimumNorm("mn")), simulate(scenario, GradientProjection("gp", 1.0))]
    html = scene_page(scenario, results, max_frames=20)
    assert "https://" not in html.split("<script>")[0] and "MeshCat.Viewer" in html  # the viewer inside, offline
    commands, animation = page_commands(html)
    objects = _objects(commands)
    for controller in ("mn", "gp"):
        for link in ("upper_arm", "forearm"):
            assert f"/run/{controller}/capsules/{link}/body" in objects
        assert f"/run/{controller}/closest/contact" in objects
    ball = objects["/obstacles/sphere/ball"]
    assert ball["materials"][0]["color"] == KIND_COLORS["sphere"]
    assert objects["/run/mn/capsules/upper_arm/body"]["materials"][0]["color"] == CAPSULE_COLOR
    clips = {a["path"] for a in animation["animations"]}
    assert "/obstacles/sphere/ball" in clips and "/run/gp/capsules/forearm/end" in clips
    assert not [p for p in clips if p.startswith("/Cameras")]
    ball_path = track(animation, "/obstacles/sphere/ball")
    assert ball_path.shape == (20, 3) and np.linalg.norm(ball_path[-1] - ball_path[0]) > 0.01  # 20 frames; it moves
    hidden = [c for c in commands if c["type"] == "set_property" and c["property"] == "visible"]
    assert {c["path"]: c["value"] for c in hidden} == {"/run/gp": False}  # the second controller starts hidden
    assert "20 frames of 101 samples (subsampled" in html


@pytest.fixture
def paper_page(paper_cli_run):
    return paper_cli_run.folder / "scene.html"


@pytest.mark.slow
def test_run_writes_the_page_and_no_html_skips_it(paper_page, tmp_path):
    assert paper_page.is_file() and paper_page.stat().st_size > 800_000  # meshcat's viewer (main.min.js) is inside
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(tmp_path), "--quiet", "--no-html"]) == 0
    assert not (tmp_path / "scene.html").exists() and (tmp_path / "scene.png").exists()


def test_view_refreshes_the_page_from_the_saved_time_series(paper_page, capsys):
    before = paper_page.read_text()
    paper_page.unlink()
    assert main(["view", str(paper_page.parent), "--no-open"]) == 0
    assert paper_page.read_text() == before  # the same page from the CSVs as from the run
    assert main(["view", str(paper_page.parent / "nothing_here"), "--no-open"]) == 2
    assert "expected the output folder of geoavoid run (summary.json), compare or sweep" in capsys.readouterr().err


def _shot(page: Path, out: Path, moment: str = "") -> np.ndarray:
    from matplotlib.image import imread

    subprocess.run([CHROMIUM, *BROWSER_FLAGS, "--window-size=1400,700", "--virtual-time-budget=8000",
                    f"--screenshot={out}", page.resolve().as_uri() + moment], check=True, capture_output=True,
                   timeout=120)  # fmt: skip
    return (imread(out)[..., :3] * 255).round().astype(int)


def _capsule_pixels(pixels: np.ndarray) -> int:
    robot = np.array([(CAPSULE_COLOR >> s) & 0xFF for s in (16, 8, 0)])
    return int((np.abs(pixels - robot).max(axis=-1) <= 60).sum())  # the link colour, shaded by the lighting


@needs_chromium
@pytest.mark.slow
def test_headless_chromium_shows_the_robot(paper_page, tmp_path):
    """The paper run's page shows its capsules; the same page with no run in it (an empty scene) does not."""
    pixels = _shot(paper_page, tmp_path / "shot.png")
    assert pixels.std() > 10  # not a blank page
    assert _capsule_pixels(pixels) > 2000, _capsule_pixels(pixels)
    from geoavoid.config import load_scenario

    empty = tmp_path / "empty.html"
    empty.write_text(scene_page(load_scenario(CONFIGS / "paper_simulation.yaml"), []))
    assert _capsule_pixels(_shot(empty, tmp_path / "empty.png")) < 200  # the check fails on an empty scene


@needs_chromium
@pytest.mark.slow
def test_a_point_cloud_shows_in_its_kinds_colour(tmp_path):
    """The shelf's points are drawn in the legend's colour for points; meshcat colours points by their vertex
    colours, so without them every point was black while the legend said cyan."""
    from geoavoid.config import load_scenario

    page = tmp_path / "cloud.html"
    page.write_text(scene_page(load_scenario(CONFIGS / "panda_point_cloud.yaml"), []))
    pixels = _shot(page, tmp_path / "cloud.png")
    cyan = np.array([(KIND_COLORS["points"] >> s) & 0xFF for s in (16, 8, 0)])
    # Points are not lit: their pixels have the colour exactly. The legend's swatch alone has about 120 of them
    # (all there were with black points); the cloud, small in the page's frame of the whole scene, about 1,400.
    assert int((np.abs(pixels - cyan).max(axis=-1) <= 12).sum()) > 600


@needs_chromium
@pytest.mark.slow
def test_the_camera_is_the_same_at_the_first_and_the_last_frame(paper_page, tmp_path):
    """The page read at t = 0 and at the end (#t=...): the robot moved, the camera did not."""
    def camera(moment: str) -> tuple[list[float], str]:
        done = subprocess.run([CHROMIUM, *BROWSER_FLAGS, "--virtual-time-budget=8000", "--dump-dom",
                               paper_page.resolve().as_uri() + moment], capture_output=True, text=True,
                              timeout=120, check=True)  # fmt: skip
        found = re.search(r'data-camera="([^"]+)"', done.stdout)
        clock = re.search(r'id="geoavoid-clock">([^<]+)<', done.stdout)
        return [float(v) for v in found.group(1).split(",")], clock.group(1)

    first, at_first = camera("#t=0")
    last, at_last = camera("#t=2")
    assert at_first == "t = 0.00 s" and at_last == "t = 2.00 s"  # the page did seek
    assert first == last
    forearm = track(page_commands(paper_page.read_text())[1], "/run/minimum_norm/capsules/forearm/end")
    assert np.linalg.norm(forearm[-1] - forearm[0]) > 0.05  # while the robot moved [m]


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
    assert "geoavoid-scene" in text and "/run/qp_daqp/capsules/upper_arm/body" in _objects(page_commands(text)[0])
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
    sweep_page = (tmp_path / "s" / "scene_1_gradient_projection.html").read_text()
    assert "geoavoid-scene" in sweep_page
    # which variation the page shows: its title read "base: all 21 samples", the same for every row
    row = "row 1: potential.kp = 0.0001 (lengths in mm)"
    assert f"({row})" in captured.out and f"base ({row}): all 21 samples" in sweep_page


@pytest.mark.slow
def test_the_page_options_choose_frames_and_panels_and_a_wrong_name_ends_before_the_run(tmp_path, capsys):
    """--html-frames and --html-controllers set what goes in scene.html (and so its size); a controller the
    config does not have is one line, before any simulation, with nothing written."""
    from geoavoid.cli import main
    out = tmp_path / "o"
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(out), "--quiet", "--html-frames", "40",
                 "--html-controllers", "gradient_projection"]) == 0  # fmt: skip
    page = (out / "scene.html").read_text()
    assert "40 frames of 401 samples (subsampled: about one sample in 10)" in page
    groups = {p.split("/")[2] for p in _objects(page_commands(page)[0]) if p.startswith("/run/")}
    assert groups == {"gradient_projection"} and "shown: gradient_projection" in page
    assert main(["view", str(out), "--no-open", "--html-frames", "400"]) == 0  # barely subsampled: said plainly
    assert "400 frames of 401 samples (subsampled: 1 sample left out)" in (out / "scene.html").read_text()
    capsys.readouterr()
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(tmp_path / "x"),
                 "--html-controllers", "gp"]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no controller 'gp' in this run" in err and not (tmp_path / "x").exists()


@pytest.mark.slow
def test_visual_meshes_are_where_pinocchio_places_them(tmp_path):
    """The Panda's visual meshes on the page at t = 0 (their joint's pose times their fixed placement in it) are
    where Pinocchio's own reduced visual model puts them (pin.buildReducedModel with the geometry, the fingers
    locked), to 1e-5 m and 1e-5 in the rotation: the fingers included, whose frames the reduction moves."""
    from dataclasses import replace

    import pinocchio as pin

    from geoavoid.config import load_scenario
    from geoavoid.model import example_robot_data_dir

    scenario = replace(load_scenario(CONFIGS / "panda_obstacles.yaml"), duration=0.02)
    commands, _ = page_commands(scene_page(scenario, [simulate(scenario, MinimumNorm("mn"))]))
    props = {(c["path"], c["property"]): c["value"] for c in commands if c["type"] == "set_property"}

    def pose(path):
        q = props[(path, "quaternion")]
        return pin.SE3(pin.Quaternion(q[3], q[0], q[1], q[2]).matrix(), np.array(props[(path, "position")]))

    urdf = example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"
    full = pin.buildModelFromUrdf(str(urdf))
    visual = pin.buildGeomFromUrdf(full, str(urdf), pin.VISUAL, package_dirs=[str(p) for p in urdf.parents])
    locked = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    model, visual = pin.buildReducedModel(full, visual, locked, pin.neutral(full))
    data, gdata = model.createData(), visual.createData()
    pin.forwardKinematics(model, data, scenario.q0)
    pin.updateGeometryPlacements(model, data, visual, gdata)
    checked = 0
    for obj, oMg in zip(visual.geometryObjects, gdata.oMg, strict=True):
        joint = model.names[obj.parentJoint] if obj.parentJoint else "world"  # the universe does not move
        at = pose(f"/run/mn/joints/{joint}") if obj.parentJoint else pin.SE3.Identity()
        ours = at * pose(f"/run/mn/joints/{joint}/{obj.name}")
        np.testing.assert_allclose(ours.translation, oMg.translation, atol=1e-5, err_msg=obj.name)
        np.testing.assert_allclose(ours.rotation, oMg.rotation, atol=1e-5, err_msg=obj.name)
        checked += 1
    assert checked == 11  # link0 to link7, the hand and both fingers


@pytest.mark.parametrize("config", ["all_shapes", "panda_point_cloud", "xarm7_meshes"])
def test_every_shape_draws_its_page_parts_where_it_is(config):
    """Each registered shape's page_parts (what scene.html draws) lies within the shape's bounding ball, which the
    broad phase and the distances use: the page draws the shape where it is, at its size (a plane is unbounded)."""
    from geoavoid.config import load_scenario
    from geoavoid.geometry import registry

    scenario = load_scenario(CONFIGS / f"{config}.yaml")
    pairs = scenario.pairs
    kinds = set()
    for o, ob in enumerate(scenario.obstacles):
        prm = pairs.base_params[o]
        parts = registry.shape(ob.kind).page_parts(prm, pairs.shape_data[0])
        assert parts and {p.kind for p in parts} <= {"sphere", "cylinder", "box", "mesh", "points"}, ob.kind
        kinds.add(ob.kind)
        if ob.kind == "plane":
            continue
        *centre, radius = registry.shape(ob.kind).bounding_sphere(prm)
        for part in parts:
            at = prm[0:3] + part.position
            if part.kind in ("mesh", "points"):
                extent = np.linalg.norm(prm[0:3] + part.size[0] - centre, axis=1).max()
            elif part.kind == "sphere":
                extent = np.linalg.norm(at - centre) + part.size[0]
            elif part.kind == "cylinder":  # half its length along its axis and its radius across
                extent = np.linalg.norm(at - centre) + np.hypot(0.5 * part.size[0], part.size[1])
            else:  # a box: its half diagonal
                extent = np.linalg.norm(at - centre) + 0.5 * np.linalg.norm(part.size)
            assert extent <= radius * (1 + 1e-9) + 1e-12, (ob.name, part.name, extent, radius)
            assert extent >= 0.5 * radius, (ob.name, part.name, extent, radius)  # and not drawn far too small
    expected = {"all_shapes": {"sphere", "cylinder", "capsule", "box", "plane"}, "panda_point_cloud": {"points"},
                "xarm7_meshes": {"mesh"}}[config]  # fmt: skip
    assert expected <= kinds, kinds  # every registered kind among the three configs


def test_a_dense_visual_mesh_is_clustered_to_the_cell_means_of_its_vertices():
    """``clustered``: at most the target vertex count, each new vertex the mean of the old ones in its grid cell
    (cells found here independently, by NumPy's row-wise unique), faces that index them and are not degenerate."""

    from geoavoid.reports.visual_meshes import clustered

    rng = np.random.default_rng(11)
    V = rng.normal(size=(20000, 3)) * [0.1, 0.05, 0.2]
    F = rng.integers(0, len(V), (30000, 3))
    merged, faces = clustered(V, F, target=3000)
    assert 100 < len(merged) <= 3000 and faces.max() < len(merged) and len(faces) > 0
    assert np.all((faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2]))
    # Which grid gave that count: the first cell size (1/200 of the extent, times 1.3 each try) that fits.
    lo, cell = V.min(axis=0), float(np.max(V.max(axis=0) - V.min(axis=0))) / 200.0
    while len(np.unique(np.floor((V - lo) / cell).astype(np.int64), axis=0)) > 3000:
        cell *= 1.3
    rows, inverse = np.unique(np.floor((V - lo) / cell).astype(np.int64), axis=0, return_inverse=True)
    inverse = inverse.ravel()
    assert len(rows) == len(merged)
    means = np.array([V[inverse == k].mean(axis=0) for k in range(len(rows))])
    np.testing.assert_allclose(merged, means, rtol=0, atol=1e-15)
    expected = inverse[F]
    keep = (expected[:, 0] != expected[:, 1]) & (expected[:, 1] != expected[:, 2]) & (expected[:, 0] != expected[:, 2])
    assert np.array_equal(faces, expected[keep])


def test_the_page_loads_meshcat_without_its_server_and_meshcat_stays_whole(tmp_path):
    """Writing a page imports meshcat's commands and geometry, not its ``__init__`` with the zmq and tornado server
    (0.15 s of each run); a user's ``import meshcat`` afterwards still gets the package whole (its Visualizer)."""
    import subprocess
    import sys

    from conftest import CONFIGS

    probe = (
        "import sys\n"
        "from pathlib import Path\n"
        "from geoavoid import build_controllers, load_config, load_scenario, simulate\n"
        "from geoavoid.reports.view import write_scene_html\n"
        f"path = {str(CONFIGS / 'paper_simulation.yaml')!r}\n"
        "scenario = load_scenario(path)\n"
        "results = [simulate(scenario, c) for c in build_controllers(load_config(path), path, scenario.robot.nv)]\n"
        "page = write_scene_html(Path(sys.argv[1]), scenario, results, 20)\n"
        "print('meshcat.visualizer' in sys.modules, 'zmq' in sys.modules, page.stat().st_size > 100_000)\n"
        "import meshcat\n"
        "from meshcat import Visualizer\n"
        "print(Visualizer is meshcat.visualizer.Visualizer, meshcat.geometry.Sphere.__name__, 'zmq' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", probe, str(tmp_path / "scene.html")], capture_output=True,
                         text=True, check=True).stdout.splitlines()  # fmt: skip
    assert out == ["False False True", "True Sphere True"], out
