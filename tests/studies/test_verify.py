"""geoavoid verify: every recorded trajectory replayed through Pinocchio and measured with coal, between samples too."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from conftest import CONFIGS
from ruamel.yaml import YAML

from geoavoid import load_scenario, simulate
from geoavoid.cli import main
from geoavoid.config import build_controllers, load_config
from geoavoid.studies.verify import verify_run


def _run(config, out, *extra):
    assert main(["run", str(config), "--out", str(out), "--quiet", "--no-html", *extra]) == 0


@pytest.mark.slow
@pytest.mark.parametrize("config", ["paper_simulation", "all_shapes", "moving_sphere"])
def test_coal_agrees_with_the_recorded_gaps_at_the_samples(tmp_path, config):
    """Five exact shapes and a moving obstacle: coal's gaps at the samples are the recorded ones to 1e-9 m, and
    coal's minimum (over the sub-steps too) is never above the sampled one."""
    _run(CONFIGS / f"{config}.yaml", tmp_path)
    report = verify_run(tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    for name, v in report["controllers"].items():
        assert v["max_disagreement_separated_m"] < 1e-9, name
        recorded = min(p["gap_m"]["min"] for p in summary["controllers"][name]["pairs"].values())
        assert v["min_gap_m"] <= recorded + 1e-9
        assert v["checks"] >= v["samples"]
        assert v["penetrates"] == (recorded < 0 or v["min_gap_m"] < 0)


@pytest.mark.slow
def test_run_verify_writes_verify_json_and_the_joint_peaks_match_the_commands(tmp_path, capsys):
    _run(CONFIGS / "paper_simulation.yaml", tmp_path, "--verify")
    out = capsys.readouterr().out
    assert "min gap (coal)" in out and "verification written to" in out
    report = json.loads((tmp_path / "verify.json").read_text())
    path = CONFIGS / "paper_simulation.yaml"
    scenario = load_scenario(path)
    for controller in build_controllers(load_config(path), path):
        run = simulate(scenario, controller)
        # the speeds recovered from the configurations (CSV, 12 digits) are the commands but the last (not integrated)
        v = report["controllers"][controller.name]
        assert v["joints"]["speed"]["max"] == pytest.approx(np.abs(run.qdot[:-1]).max(), rel=1e-6)


def test_a_contact_between_samples_is_found(tmp_path):
    """A ball at 10 m/s crossing the forearm within one 50 ms step: at the samples every gap is positive, coal's
    sub-steps find the ball through the link."""
    data = YAML(typ="safe", pure=True).load((CONFIGS / "paper_simulation.yaml").read_text())
    data["task"].update({"dt": 0.05, "duration": 0.1, "velocity": [0, 0, 0, 0, 0, 0]})
    data["controllers"] = data["controllers"][:1]
    data.pop("paper_figure", None)
    # the forearm's mid-point at q0, in mm; the ball starts 250 mm to one side and passes it at t = 0.025 s
    path = tmp_path / "fast.yaml"
    buffer = io.StringIO()
    YAML(typ="safe", pure=True).dump(data, buffer)
    path.write_text(buffer.getvalue())
    kin = load_scenario(path).robot.kinematics(load_scenario(path).q0)
    mid = 0.5 * (kin.segment_start[1] + kin.segment_end[1]) * 1e3
    axis = kin.segment_end[1] - kin.segment_start[1]
    across = np.cross(axis, [0.0, 0.0, 1.0])
    across /= np.linalg.norm(across)  # perpendicular to the forearm
    data["obstacles"] = [{"type": "sphere", "name": "ball", "center": (mid - 250.0 * across).tolist(), "radius": 20,
                          "motion": {"velocity": (1e4 * across).tolist()}}]
    buffer = io.StringIO()
    YAML(typ="safe", pure=True).dump(data, buffer)
    path.write_text(buffer.getvalue())
    _run(path, tmp_path / "out")
    report = verify_run(tmp_path / "out")
    v = report["controllers"]["minimum_norm"]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    sampled = min(p["gap_m"]["min"] for p in summary["controllers"]["minimum_norm"]["pairs"].values())
    assert sampled > 0.1  # the samples never see it
    assert v["penetrates"] and v["min_gap_pair"] == "forearm-ball" and 0.0 < v["min_gap_t"] < 0.05
    assert v["max_disagreement_separated_m"] < 1e-9


def test_verify_of_a_folder_without_a_run_is_one_line(tmp_path, capsys):
    assert main(["verify", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no summary.json here" in err[0]


def _segment_distance(a0, a1, b0, b1):
    """Reference: the distance between two segments, by a bounded scalar search over the first (the distance from
    a point of it to the second segment is convex along it), to 1e-13 in the parameter."""
    from scipy.optimize import minimize_scalar

    u = b1 - b0

    def to_b(s):
        p = a0 + s * (a1 - a0)
        t = np.clip((p - b0) @ u / (u @ u), 0.0, 1.0)
        return float(np.linalg.norm(p - (b0 + t * u)))

    found = minimize_scalar(to_b, bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-13})
    return min(found.fun, to_b(0.0), to_b(1.0))


def test_a_self_pair_is_measured_exactly_where_coals_capsule_routine_is_not():
    """Two nearly parallel link segments (a Panda self pair of panda_moving_obstacles.yaml at t = 0.21 s under
    qp_damper): coal.distance on two Capsule was 1.05e-6 m off; the verification's GJK on the segments is not.
    Elsewhere both agree; crossing segments give -(r1 + r2), a zero-length link (a sphere) its centre's gap."""
    from geoavoid.studies.verify import capsule, coal_gap, segments_gap

    a0, a1 = np.array([-4.47368414e-05, -5.99999833e-02, 0.333]), np.array([4.47368414e-05, 5.99999833e-02, 0.333])
    b0, b1 = np.array([0.35578277, 0.02479194, 0.54110269]), np.array([0.35578913, 0.03479194, 0.54110248])
    exact = _segment_distance(a0, a1, b0, b1) - 0.06 - 0.05
    assert abs(segments_gap(capsule(a0, a1, 0.06), 0.06, capsule(b0, b1, 0.05), 0.05) - exact) < 1e-11
    assert abs(coal_gap(*capsule(a0, a1, 0.06), *capsule(b0, b1, 0.05)) - exact) > 5e-7  # coal's routine, here
    rng = np.random.default_rng(3)
    overlapping = 0
    for _ in range(300):  # separated and overlapping capsules (GJK then stops with penetration information)
        p = rng.uniform(-0.5, 0.5, (4, 3))
        r1, r2 = rng.uniform(0.01, 0.3, 2)
        ours = segments_gap(capsule(p[0], p[1], r1), r1, capsule(p[2], p[3], r2), r2)
        reference = _segment_distance(*p) - r1 - r2
        assert abs(ours - reference) < 1e-10
        overlapping += reference < 0
    assert 30 < overlapping < 270
    cross = segments_gap(capsule(np.array([-1.0, 0, 0]), np.array([1.0, 0, 0]), 0.1), 0.1,
                         capsule(np.array([0, -1.0, 0]), np.array([0, 1.0, 0]), 0.2), 0.2)  # fmt: skip
    assert cross == pytest.approx(-0.3, abs=1e-12)
    ball = segments_gap(capsule(np.zeros(3), np.zeros(3), 0.1), 0.1,
                        capsule(np.array([1.0, -1, 0.5]), np.array([1.0, 1, 0.5]), 0.2), 0.2)  # fmt: skip
    assert ball == pytest.approx(np.hypot(1.0, 0.5) - 0.3, abs=1e-12)
