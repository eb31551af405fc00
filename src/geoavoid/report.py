"""Figures and tables from results: Fig. 5 of the paper, the scene, the summary table."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .files import atomic_write  # noqa: E402
from .geometry import registry  # noqa: E402
from .results import SimulationResult  # noqa: E402
from .scenario import Scenario  # noqa: E402

_LINESTYLES = ["-", "--", "-.", ":"]


def _save(fig: plt.Figure, path: str | Path) -> Path:
    out = atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)
    return out


def plot_distances(scenario: Scenario, results: Sequence[SimulationResult], path: str | Path, title: str = "") -> Path:
    """Fig. 5: centre distance [mm] of each (link, obstacle) pair against time, per controller.

    The dotted lines are the contact distances :math:`r + r_0` of each pair.
    Curves of the paper's links and modes carry its labels: u1, f1 (upper arm,
    forearm, minimum norm) and u2, f2 (gradient projection).
    """
    fig, ax = plt.subplots(figsize=(7, 4.5))
    pairs = scenario.pairs
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    paper_index = {"minimum_norm": 1, "gradient_projection": 2}
    paper_link = {"upper_arm": "u", "forearm": "f"}
    for i, res in enumerate(results):
        for j, name in enumerate(res.pair_names):
            link = scenario.robot.links[int(pairs.link_index[j])].name
            label = f"{name} ({res.controller})"
            if res.mode in paper_index and link in paper_link:
                label = f"{paper_link[link]}{paper_index[res.mode]}: {label}"
            ax.plot(
                res.t,
                res.centre[:, j] * 1e3,
                _LINESTYLES[j % len(_LINESTYLES)],
                color=colors[i % len(colors)],
                label=label,
            )
    contact = sorted(set(np.round((pairs.obstacle_radius + pairs.r0) * 1e3, 9)))
    for value in contact:
        ax.axhline(value, color="k", linestyle=":", linewidth=1)
        ax.annotate(f"r + r0 = {value:g} mm", (0, value), textcoords="offset points", xytext=(4, 3), fontsize=8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance from obstacle core to link [mm]")
    ax.set_title(title or f"{scenario.name}: link-obstacle distances (Fig. 5)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return _save(fig, path)


def _draw_obstacles(ax, scenario: Scenario, t: float, color: str, only: Sequence[int] | None = None) -> None:
    """The obstacles (all, or those of ``only``) at time ``t`` [s], each with its kind's drawing (the registry's)."""
    params, _ = scenario.pairs.params_at(t)
    for o in range(len(scenario.obstacles)) if only is None else only:
        registry.shape(scenario.obstacles[o].kind).draw(ax, params[o], color)


def plot_scene(scenario: Scenario, results: Sequence[SimulationResult], path: str | Path) -> Path:
    """3-D view [mm] of the links at t = 0 and at the end, one panel per controller."""
    n = max(len(results), 1)
    fig = plt.figure(figsize=(5 * n, 5))
    robot = scenario.robot
    for i, res in enumerate(results):
        ax = fig.add_subplot(1, n, i + 1, projection="3d")
        _draw_obstacles(ax, scenario, 0.0, "tab:red")
        if scenario.pairs.moving and len(res.t):  # moving obstacles: also where they are at the end
            _draw_obstacles(ax, scenario, float(res.t[-1]), "tab:orange", scenario.pairs.moving)
        if len(res.t) == 0:
            ax.set_title(f"{res.controller}: stopped before the first step")
            continue
        for q, style, label in ((res.q[0], "o-", "t = 0"), (res.q[-1], "s-", f"t = {res.t[-1]:g} s")):
            kin = robot.kinematics(q)
            if label == "t = 0":
                for k, name in enumerate(robot.point_names):
                    x, y, z = kin.points[k] * 1e3
                    ax.text(x, y, z, f" {name}", fontsize=7, color="tab:blue")
            for j, (a, b) in enumerate(zip(kin.segment_start, kin.segment_end, strict=True)):
                seg = np.array([a, b]) * 1e3
                ax.plot(
                    seg[:, 0],
                    seg[:, 1],
                    seg[:, 2],
                    style,
                    color="tab:blue" if label == "t = 0" else "tab:green",
                    linewidth=3,
                    label=label if j == 0 else None,
                )
        ax.set_title(res.controller)
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        ax.legend(fontsize=8)
        try:
            ax.set_box_aspect((1, 1, 1))
            limits = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
            centre, half = limits.mean(axis=1), (limits[:, 1] - limits[:, 0]).max() / 2
            ax.set_xlim3d(centre[0] - half, centre[0] + half)
            ax.set_ylim3d(centre[1] - half, centre[1] + half)
            ax.set_zlim3d(centre[2] - half, centre[2] + half)
        except AttributeError:  # pragma: no cover - old matplotlib
            pass
    fig.tight_layout()
    return _save(fig, path)


def summary_table(results: Sequence[SimulationResult]) -> str:
    """A plain-text table: per controller and pair, min gap, final centre distance, penetration."""
    header = f"{'controller':<22} {'pair':<24} {'centre t=0':>11} {'centre end':>11} {'min gap':>9} {'penetrates':>12} {'max|qdot|':>10}"
    lines = [header, "-" * len(header)]
    for res in results:
        if len(res.t) == 0:
            lines.append(f"{res.controller:<22} stopped before the first step: {res.stopped}")
            continue
        for j, name in enumerate(res.pair_names):
            s = res.pair_summary(j)
            first = s["first_penetration_t"]
            pen = f"from {first:.3f} s" if first is not None else "no"
            lines.append(
                f"{res.controller:<22} {name:<24} {s['centre_distance_m']['initial'] * 1e3:>8.2f} mm"
                f" {s['centre_distance_m']['final'] * 1e3:>8.2f} mm {s['gap_m']['min'] * 1e3:>6.1f} mm"
                f" {pen:>12} {res.qdot_norm.max():>10.3f}"
            )
    lines.append("(lengths in mm, |qdot| in rad/s)")
    return "\n".join(lines)
