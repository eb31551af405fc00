"""Figures and pages that read at any size: capped panels, curves and obstacles, every style in a legend."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml
from conftest import CONFIGS

import geoavoid.reports.figures as report
from geoavoid import load_scenario, simulate
from geoavoid.config import build_controllers, load_config, load_warnings
from geoavoid.results import MAX_DRAWN_OBSTACLES, closest_obstacles


@pytest.fixture(scope="module")
def crowded(tmp_path_factory):
    """The paper scene with 300 more spheres far around it: 602 pairs, one near sphere."""
    data = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    rng = np.random.default_rng(0)
    centres = rng.uniform(-3000, 3000, (300, 3))
    centres[:, 2] = np.abs(centres[:, 2]) + 2000
    data["obstacles"] += [{"type": "sphere", "name": f"far{i}", "center": c.round(1).tolist(), "radius": 20}
                          for i, c in enumerate(centres)]  # fmt: skip
    data["task"]["duration"] = 0.2
    path = tmp_path_factory.mktemp("crowded") / "crowded.yaml"
    path.write_text(yaml.safe_dump(data))
    scenario = load_scenario(path)
    results = [simulate(scenario, c) for c in build_controllers(load_config(path), path)]
    return path, scenario, results


def _figure_of(monkeypatch, draw):
    saved = []
    monkeypatch.setattr(report, "save_figure", lambda fig, path, dpi=120: saved.append(fig) or path)
    draw()
    return saved[0]


def test_the_gap_figure_caps_panels_and_curves_and_names_every_style(crowded, monkeypatch, tmp_path):
    _, scenario, results = crowded
    fig = _figure_of(monkeypatch, lambda: report.plot_distances(scenario, results, tmp_path / "d.png"))
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert 1 <= len(panels) <= report.MAX_PANELS
    assert panels[0].get_title().startswith("sphere")  # the body that comes closest first
    assert "closest of 301 bodies (gap_matrix.png has every pair)" in fig.get_suptitle()
    for ax in panels:
        drawn = [ln for ln in ax.get_lines() if len(ln.get_xdata()) and ln.get_color() != "k"]  # not the 0 line
        assert 1 <= len(drawn) <= report.MAX_CURVES
        styles = {(ln.get_linestyle(), str(ln.get_marker())) for ln in drawn}
        legend = {(h.get_linestyle(), str(h.get_marker())) for h in ax.get_legend().legend_handles}
        assert styles == legend  # every style drawn is in the panel's legend, and only those
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_a_compares_gap_figure_names_the_matrix_file_that_compare_writes(crowded, monkeypatch, tmp_path):
    """A compare folder has no gap_matrix.png: its figure named a file that was not there."""
    _, scenario, results = crowded
    series = {res.controller: (res.t, res.gap) for res in results}
    fig = _figure_of(monkeypatch, lambda: report.plot_gaps("crowded", scenario.pairs.names, scenario.robot.link_names,
                                                           series, tmp_path / "d.png", matrix="gap_matrix_crowded.png"))
    assert "closest of 301 bodies (gap_matrix_crowded.png has every pair)" in fig.get_suptitle()
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_a_controller_whose_gaps_a_later_one_covers_is_named_under_it_in_the_legend(monkeypatch, tmp_path):
    """Gradient projection and the QP without rows solve the same problem: the QP's curves, drawn later, cover
    gradient projection's, whose legend entry says so (and by how much they differ) instead of leaving its colour
    unseen. A run whose gaps differ by more than about a pixel of the smallest panel somewhere, or whose time grid
    differs, is not named under another."""
    t = np.linspace(0.0, 1.0, 11)
    gap = np.column_stack([0.1 - 0.05 * t, 0.2 + 0.0 * t])  # panels of about 60 mm and 20 mm: 0.08 mm is a pixel
    apart = gap.copy()
    apart[5, 1] += 0.002  # 2 mm at one sample: seen
    near = gap + 3e-5  # 0.03 mm everywhere: not seen
    series = {"minimum_norm": (t, apart), "gradient_projection": (t, gap + 1e-7), "qp_near": (t, near),
              "qp": (t, gap), "short": (t[:5], gap[:5])}
    assert report.hidden_under(series, 1e-4) == {"gradient_projection": ("qp", pytest.approx(1e-7)),
                                                 "qp_near": ("qp", pytest.approx(3e-5))}  # fmt: skip
    assert report.hidden_under(series, 1e-8) == {}
    fig = _figure_of(monkeypatch, lambda: report.plot_gaps("", ["upper_arm-sphere", "forearm-sphere"],
                                                          ["upper_arm", "forearm"], series, tmp_path / "d.png"))
    labels = [text.get_text() for text in fig.legends[0].get_texts()]
    assert labels == ["minimum_norm", "gradient_projection\n(under qp: the same gaps)",
                      "qp_near\n(under qp: gaps within 0.03 mm)", "qp", "short"]  # fmt: skip
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_the_task_figure_names_a_postures_right_axis_for_its_joints(monkeypatch, tmp_path):
    """tasks.png: a frame task's dashed curve is its angular error, a posture's its turning joints' error; equal
    curves of two controllers both show."""
    data = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    task = data.pop("task")
    data.pop("paper_figure", None)
    data["simulation"] = {"initial_joints": task["initial_joints"], "dt": task["dt"], "duration": 0.05}
    data["tasks"] = [{"name": "hand", "kind": "frame", "velocity": list(task["velocity"])[:3] + [0.0, 0.0, 0.1],
                      "priority": 1},
                     {"name": "wrist", "kind": "posture", "joints": ["joint_7"], "target": {"joint_7": 0.5},
                      "priority": 2}]  # fmt: skip
    data["controllers"] = [{"name": "mn", "mode": "minimum_norm"}, {"name": "gp", "mode": "gradient_projection", "k": 1.0}]
    path = tmp_path / "stack.yaml"
    path.write_text(yaml.safe_dump(data))
    scenario = load_scenario(path)
    results = [simulate(scenario, c, fast=False) for c in build_controllers(load_config(path), path)]
    fig = _figure_of(monkeypatch, lambda: report.plot_tasks(scenario, results, tmp_path / "tasks.png"))
    titled = {tuple(ax.get_position().bounds): ax.get_title().split(" ")[0] for ax in fig.axes if ax.get_title()}
    right = {titled[tuple(ax.get_position().bounds)]: ax.get_ylabel() for ax in fig.axes
             if ax.get_ylabel().endswith("[deg]")}  # fmt: skip
    assert right == {"hand": "angular error [deg]", "wrist": "joint error [deg]"}
    # The posture has no linear rows: its error is on the panel's own axis, not on a right one beside an empty one.
    wrist = [ax for ax in fig.axes if titled.get(tuple(ax.get_position().bounds)) == "wrist"]
    assert len(wrist) == 1 and wrist[0].get_ylabel() == "joint error [deg]" and len(wrist[0].get_yticks()) > 1
    # Both controllers meet the hand's task alike: the first is drawn wider, so it shows at the second's edges.
    hand = next(ax for ax in fig.axes if ax.get_title().startswith("hand"))
    first, second = (ln for ln in hand.get_lines() if ln.get_linestyle() == "-")
    assert first.get_color() != second.get_color() and first.get_linewidth() > second.get_linewidth() + 1.0
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_the_task_and_gap_figures_keep_their_legends_inside(monkeypatch, tmp_path):
    """Five controllers on a one-task stack: tasks.png's legend (eight entries under two panels) ran off both sides
    of the figure in one row; it wraps. The gap figure widens for a long "under" note instead of covering a panel."""
    data = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    task = data.pop("task")
    data.pop("paper_figure", None)
    data["simulation"] = {"initial_joints": task["initial_joints"], "dt": task["dt"], "duration": 0.05}
    data["tasks"] = [{"name": "hand", "kind": "frame", "velocity": task["velocity"]}]
    data["controllers"] = [{"name": "minimum_norm", "mode": "minimum_norm"}] + [
        {"name": f"gradient_projection_k{k}", "mode": "gradient_projection", "k": float(k)} for k in (1, 2, 3, 4)]
    path = tmp_path / "five.yaml"
    path.write_text(yaml.safe_dump(data))
    scenario = load_scenario(path)
    results = [simulate(scenario, c, fast=False) for c in build_controllers(load_config(path), path)]
    import matplotlib.pyplot as plt

    for draw in (lambda: report.plot_tasks(scenario, results, tmp_path / "tasks.png"),
                 lambda: report.plot_distances(scenario, results, tmp_path / "d.png")):  # fmt: skip
        fig = _figure_of(monkeypatch, draw)
        fig.canvas.draw()
        box, page = fig.legends[0].get_window_extent(), fig.bbox
        assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0, (box, page)
        panels = [ax.get_window_extent() for ax in fig.axes if ax.get_visible()]
        assert all(p.x1 <= box.x0 or p.y1 <= box.y0 or box.y1 <= p.y0 for p in panels)  # no panel under it
        plt.close(fig)


def test_the_gap_figure_shades_the_band_of_lower_bounds_of_a_broad_phase(crowded, monkeypatch, tmp_path):
    """With a broad phase, the band above its margin (where recorded gaps are culled pairs' lower bounds) is shaded
    in each panel that reaches it, under the curves, and the title says so; without one, nothing is shaded."""
    from dataclasses import replace

    import matplotlib.colors as mcolors
    import matplotlib.pyplot as plt

    path, scenario, results = crowded

    def bands(fig):
        shade = mcolors.to_rgba(report.BOUND_SHADE)
        return [(ax, patch) for ax in fig.axes if ax.get_visible() for patch in ax.patches
                if patch.get_facecolor() == shade]  # fmt: skip

    fig = _figure_of(monkeypatch, lambda: report.plot_distances(scenario, results, tmp_path / "d.png"))
    assert not bands(fig) and "margin" not in fig.get_suptitle()
    plt.close(fig)
    culled = replace(scenario, broad_phase_margin=0.25)
    runs = [simulate(culled, c) for c in build_controllers(load_config(path), path)]
    fig = _figure_of(monkeypatch, lambda: report.plot_distances(culled, runs, tmp_path / "d.png"))
    shaded = bands(fig)
    assert shaded and "broad phase's margin (250 mm)" in fig.get_suptitle()
    for ax, patch in shaded:
        low = patch.get_path().transformed(patch.get_patch_transform()).get_extents().y0
        assert ax.get_ylim()[1] > 250.0 and low == pytest.approx(max(250.0, ax.get_ylim()[0]))
    reaching = [ax for ax in fig.axes if ax.get_visible() and ax.get_ylim()[1] > 250.0]
    assert {id(ax) for ax, _ in shaded} == {id(ax) for ax in reaching}  # every panel that reaches the band
    plt.close(fig)


def test_the_gap_matrix_shows_the_closest_links_and_bodies(crowded, monkeypatch, tmp_path):
    _, scenario, results = crowded
    fig = _figure_of(monkeypatch, lambda: report.plot_distance_matrix(scenario, results, tmp_path / "m.png"))
    images = [ax.get_images()[0] for ax in fig.axes if ax.get_images()]
    assert len(images) == len(results)
    values = images[0].get_array()
    assert values.shape == (2, report.MATRIX_SIZE)  # 2 links; the 40 closest of 301 bodies
    assert "the 40 closest of 301 bodies" in fig.get_suptitle()
    # the cell of the near sphere and the upper arm holds the first controller's smallest gap of that pair [mm]
    ax = next(ax for ax in fig.axes if ax.get_images())
    row = [t.get_text() for t in ax.get_yticklabels()].index("upper_arm")
    col = [t.get_text() for t in ax.get_xticklabels()].index("sphere")
    sphere = scenario.pairs.names.index("upper_arm-sphere")
    assert values[row, col] == pytest.approx(results[0].gap[:, sphere].min() * 1e3, rel=1e-12)
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_the_gap_matrix_hatches_the_lower_bounds_that_its_colours_would_read_as_gaps(monkeypatch, tmp_path):
    """With a broad phase of margin 50 mm, a cell whose smallest gap is above the margin is a culled pair's bound:
    hatched where it is within the colours (70 mm), not where the saturated green holds anyway (500 mm), nor an
    exact gap (20 mm); without a broad phase nothing is hatched and the title says nothing of it."""
    import matplotlib.pyplot as plt

    names = ["a-o1", "a-o2", "a-o3", "b-o1", "b-o2", "b-o3"]
    smallest = np.array([0.02, 0.07, 0.5, 0.3, 0.09, 0.03])
    gap = np.vstack([smallest + 0.01, smallest, smallest + 0.2])  # (3 samples, 6 pairs) [m]
    series = {"gp": (np.arange(3.0), gap)}

    def hatched_cells(fig):
        ax = next(ax for ax in fig.axes if ax.get_images())
        rows = [t.get_text() for t in ax.get_yticklabels()]
        cols = [t.get_text() for t in ax.get_xticklabels()]
        cells = set()
        for patch in ax.patches:
            assert patch.get_hatch() == report.BOUND_HATCH
            x, y = patch.get_xy()
            cells.add(f"{rows[round(y + 0.5)]}-{cols[round(x + 0.5)]}")
        return cells

    fig = _figure_of(monkeypatch, lambda: report.plot_gap_matrix("t", names, ["a", "b"], series, tmp_path / "m.png",
                                                                   margin=0.05))  # fmt: skip
    assert hatched_cells(fig) == {"a-o2", "b-o2"}  # 70 and 90 mm: above the margin, below the saturated green
    assert "hatched: above the broad phase's margin (50 mm)" in fig.get_suptitle()
    plt.close(fig)
    fig = _figure_of(monkeypatch, lambda: report.plot_gap_matrix("t", names, ["a", "b"], series, tmp_path / "m.png"))
    assert hatched_cells(fig) == set() and "hatched" not in fig.get_suptitle()
    plt.close(fig)


def test_a_small_gap_matrix_writes_each_pairs_smallest_gap_in_its_cell(crowded, monkeypatch, tmp_path):
    """Two links and three obstacles: each pair's smallest gap [mm] in its cell, none in the cell of no pair;
    the crowded scene's 2 x 40 cells are colours only."""
    import matplotlib.pyplot as plt

    names = ["a-o1", "a-o2", "b-o1", "b-o3"]
    gap = np.array([[0.0213, -0.004, 0.5, 0.09], [0.03, 0.01, 0.7, 0.1]])  # (2 samples, 4 pairs) [m]
    fig = _figure_of(monkeypatch, lambda: report.plot_gap_matrix("t", names, ["a", "b"], {"gp": (np.arange(2.0), gap)},
                                                                   tmp_path / "m.png"))  # fmt: skip
    ax = next(ax for ax in fig.axes if ax.get_images())
    rows = [t.get_text() for t in ax.get_yticklabels()]
    cols = [t.get_text() for t in ax.get_xticklabels()]
    written = {f"{rows[round(t.get_position()[1])]}-{cols[round(t.get_position()[0])]}": t.get_text() for t in ax.texts}
    assert written == {"a-o1": "21", "a-o2": "-4.0", "b-o1": "500", "b-o3": "90"}
    plt.close(fig)
    _, scenario, results = crowded
    fig = _figure_of(monkeypatch, lambda: report.plot_distance_matrix(scenario, results, tmp_path / "m.png"))
    assert all(not ax.texts for ax in fig.axes)
    plt.close(fig)


def test_the_scene_draws_the_closest_obstacles_only_and_says_so(crowded):
    _, scenario, results = crowded
    drawn = closest_obstacles(scenario.pairs.obstacle_index, results)
    assert len(drawn) == MAX_DRAWN_OBSTACLES and 0 in drawn  # the near sphere among them
    from conftest import page_commands

    from geoavoid.reports.view import scene_page

    page = scene_page(scenario, results, max_frames=5)
    assert f"the {MAX_DRAWN_OBSTACLES} closest of 301 obstacles drawn" in page
    drawn_paths = [c["path"] for c in page_commands(page)[0] if c["type"] == "set_object" and "/obstacles/" in c["path"]]
    names = {path.split("/")[3] for path in drawn_paths}
    assert names == {scenario.obstacles[o].name for o in drawn}  # the drawn obstacles only


def test_scene_png_names_its_colours_and_no_frame_label_sits_on_another(monkeypatch, tmp_path):
    """scene.png's legend names the obstacles' colours (red at t = 0, orange where the moving ones end), and of
    the frames' names none starts within LABEL_SPACING_PX of another (in all_shapes.yaml the base post's top,
    frame_2, is 103.5 mm above frame_0, on top of it in the view)."""
    path = CONFIGS / "all_shapes.yaml"
    scenario = replace(load_scenario(path), duration=0.05)
    results = [simulate(scenario, c, fast=False) for c in build_controllers(load_config(path), path)[:1]]
    fig = _figure_of(monkeypatch, lambda: report.plot_scene(scenario, results, tmp_path / "scene.png"))
    ax = fig.axes[0]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "obstacles at t = 0" in legend and "moving obstacles at t = 0.05 s" in legend
    names = [t for t in ax.texts if t.get_text().strip()]
    assert 1 <= len(names) < len(scenario.robot.point_names)  # coinciding frames: some names are left out
    where = report._on_screen(ax, np.array([t.get_position_3d() for t in names]))
    gaps = [np.hypot(*(where[i] - where[j])) for i in range(len(names)) for j in range(i)]
    assert min(gaps, default=np.inf) >= report.LABEL_SPACING_PX
    assert report.spread_labels(np.array([[0.0, 0.0], [10.0, 0.0], [40.0, 0.0], [45.0, 0.0]]), 30.0) == [0, 2]
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_far_obstacle_warnings_collapse_into_a_count(crowded):
    path, scenario, _ = crowded
    lines = load_warnings(load_config(path), scenario, path)
    far = [line for line in lines if "beyond twice the arm's extent" in line]
    assert len(far) == 11 and "290 more obstacles beyond twice the arm's extent" in far[-1]
