"""Whole-body runs: the stack through the simulation, the robots and their capsules, the configs."""

from __future__ import annotations

import io

import numpy as np
import pinocchio as pin
import pytest
from conftest import CONFIGS, assert_drawn
from ruamel.yaml import YAML

from geoavoid import build_controllers, build_scenario, load_config, simulate
from geoavoid.collision.self_pairs import srdf_disabled_pairs
from geoavoid.config import load_warnings
from geoavoid.controllers.gradient_projection import GradientProjection
from geoavoid.controllers.minimum_norm import MinimumNorm
from geoavoid.controllers.qp import QPController, QPSettings
from geoavoid.exceptions import ConfigError
from geoavoid.model import example_robot_data_dir


def _write(tmp_path, data, name="c.yaml"):
    path = tmp_path / name
    buffer = io.StringIO()
    YAML(typ="safe", pure=True).dump(data, buffer)
    path.write_text(buffer.getvalue())
    return path


def _read(path):
    return YAML(typ="safe", pure=True).load(path.read_text())


def _paper_as_stack(tmp_path, hard=False):
    """configs/paper_simulation.yaml with its task: block written as a one-task stack."""
    data = _read(CONFIGS / "paper_simulation.yaml")
    task = data.pop("task")
    data["simulation"] = {k: task[k] for k in ("initial_joints", "dt", "duration")}
    data["tasks"] = [{"name": "hand", "kind": "frame", "velocity": task["velocity"],
                      "feedback_gain": task["feedback_gain"], "hard": hard}]  # fmt: skip
    data.pop("paper_figure", None)
    return _write(tmp_path, data)


def _run(path, **options):
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    return scenario, {c.name: simulate(scenario, c, **options) for c in build_controllers(cfg, path, scenario.robot.nv)}


def test_one_task_stack_reproduces_the_task_shorthand(tmp_path, paper_scenario):
    """The paper's run as `tasks:` (one frame task, one level) gives the paper's trajectory: eq. 17 exactly."""
    stack_scenario, _ = _run(_paper_as_stack(tmp_path))
    for controller in (MinimumNorm("mn"), GradientProjection("gp", 1.0)):
        a = simulate(paper_scenario, controller, fast=False)
        b = simulate(stack_scenario, controller)
        assert np.abs(a.q - b.q).max() < 1e-10
        assert np.abs(a.gap - b.gap).max() < 1e-10
        assert np.abs(a.ee_position_error - b.ee_position_error).max() < 1e-10
    assert b.task_names == ("hand",) and b.level_met.all()


def test_a_rank_deficient_one_level_stack_is_handed_back_and_solved_by_the_scheme(tmp_path):
    """One level whose rows repeat (the hand's frame task and its position task): undamped, its J is rank
    deficient at every step. The fused one-level solve (eq. 17) hands each step back with its reason, and the
    Python path's scheme drops the repeated directions: the run of fast=False within rounding."""
    from geoavoid.engine.capabilities import HANDED_BACK

    data = _read(_paper_as_stack(tmp_path))
    data["tasks"].append({"name": "hand_again", "kind": "position", "velocity": data["tasks"][0]["velocity"][:3],
                          "feedback_gain": 0})  # fmt: skip
    scenario, _ = _run(_write(tmp_path, data, "repeated.yaml"))
    pairs = ((MinimumNorm("mn"), MinimumNorm("mn", fast=False)),
             (GradientProjection("gp", 1.0), GradientProjection("gp", 1.0, fast=False)))  # fmt: skip
    for controller, reference in pairs:
        fast, plain = simulate(scenario, controller), simulate(scenario, reference)
        assert fast.step_path_summary() == {"compiled_samples": 0, "python_samples": len(fast.t),
                                            "python_reasons": {HANDED_BACK[2]: len(fast.t)}}  # fmt: skip
        assert np.abs(fast.q - plain.q).max() < 1e-9
        assert fast.level_met.all()


def test_one_hard_level_cascade_is_gradient_projection_step_by_step(tmp_path):
    scenario, _ = _run(_paper_as_stack(tmp_path, hard=True))
    k = 1.0
    qp = simulate(scenario, QPController("qp", QPSettings(solver="daqp", k=k, joint_limits=False)))
    gp = simulate(scenario, GradientProjection("gp", k, fast=False))
    assert set(qp.status) == {"ok"}
    assert np.abs(qp.qdot - gp.qdot).max() < 1e-8 * max(1.0, np.abs(gp.qdot).max())


def _talos(tmp_path, tasks, controllers=None, **extra):
    data = _read(CONFIGS / "talos_bimanual.yaml")
    data["tasks"] = tasks
    data["simulation"]["duration"] = 1.0
    if controllers is not None:
        data["controllers"] = controllers
    data.update(extra)
    return _write(tmp_path, data)


def test_higher_level_is_kept_exactly_while_the_lower_one_is_sacrificed(tmp_path):
    """A hand position (level 1) against a posture of every joint towards a far target (level 2)."""
    far = {f"arm_left_{i}_joint": 0.3 for i in range(1, 8)} | {"arm_left_4_joint": -0.2}
    tasks = [
        {"name": "hand", "kind": "position", "frame": "gripper_left_base_link", "priority": 1,
         "velocity": [0.05, 0.0, 0.0], "feedback_gain": 5.0},
        {"name": "arm", "kind": "posture", "priority": 2, "target": far, "feedback_gain": 2.0,
         "joints": [f"arm_left_{i}_joint" for i in range(1, 8)]},
    ]  # fmt: skip
    controllers = [
        {"name": "gp", "mode": "gradient_projection", "k": 1.0, "damping": {"method": "adaptive", "mu": 0.05,
                                                                          "epsilon": 0.02}},
        {"name": "qp", "mode": "qp", "solver": "daqp", "k": 0.05},
    ]  # fmt: skip
    _, runs = _run(_talos(tmp_path, tasks, controllers, obstacles=[]))
    for name, run in runs.items():
        assert run.level_met[:, 0].all(), name
        assert run.task_residual[:, 0].max() < 1e-6, name  # kept exactly
        assert (~run.level_met[:, 1]).sum() > len(run.t) // 2, name  # sacrificed in most samples
        assert np.nanmax(run.task_angular_error[:, 1]) > 0.1  # the posture error stays large
        assert "level 2 not met in" in run.notes()
        assert run.summary()["levels"]["2"]["samples_met"] < len(run.t) // 2


def test_talos_config_min_norm_collides_and_the_avoiding_modes_do_not():
    path = CONFIGS / "talos_bimanual.yaml"
    scenario, runs = _run(path)
    assert scenario.robot.nv == 18 and scenario.stack.n_levels == 2
    assert len(scenario.self_pairs) >= 10
    assert runs["minimum_norm"].gap.min() < 0  # the baseline collides
    for name in ("gradient_projection", "qp_cascade"):
        run = runs[name]
        assert run.gap.min() > 0, name
        assert run.level_met[:, 0].all(), name  # both hands on their paths throughout
        assert set(run.status) == {"ok"}, name
        assert np.nanmax(run.task_linear_error[:, :2]) < 2e-3, name


def test_capsule_ends_with_offsets_are_points_of_the_frame(tmp_path):
    scenario, _ = _run(_talos(tmp_path, [{"name": "p", "kind": "posture"}], obstacles=[]))
    robot = scenario.robot
    q = robot.home + 0.1
    kin = robot.kinematics(q)
    torso = robot.links[robot.link_names.index("torso")]
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    frame = data.oMf[robot.model.getFrameId("torso_2_link")]
    np.testing.assert_allclose(kin.points[robot.point_names.index(torso.frame_end)],
                               frame.act(np.array([-0.06, 0, 0.26])), atol=1e-14)  # fmt: skip
    assert torso.body == "torso_2_link"


def test_urdf_collision_capsules_contain_the_geometries_and_srdf_removes_pairs(tmp_path):
    """Panda's collision URDF: spheres and cylinders become capsules; panda.srdf disables neighbours."""
    import coal

    data = _read(CONFIGS / "panda_moving_obstacles.yaml")
    path = _write(tmp_path, data)
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    robot = scenario.robot
    urdf = example_robot_data_dir() / "panda_description/urdf/panda_collision.urdf"
    model = pin.buildModelFromUrdf(str(urdf))
    geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION, package_dirs=[str(urdf.parents[2])])
    kept = [g for g in geometry.geometryObjects if isinstance(g.geometry, (coal.Sphere, coal.Cylinder, coal.Capsule))]
    from_urdf = [lk for lk in robot.links if lk.name in {g.name for g in kept}]
    assert len(from_urdf) == len(kept) > 20
    # Every capsule contains its geometry: points sampled on the geometry's surface are within the capsule.
    rng = np.random.default_rng(0)
    q = robot.home
    kin = robot.kinematics(q)
    reduced_q = np.concatenate([q, np.zeros(model.nq - robot.nq)])
    geom_data = geometry.createData()
    pin.updateGeometryPlacements(model, model.createData(), geometry, geom_data, reduced_q)
    for g in kept:
        link = robot.link_names.index(g.name)
        a, b = kin.segment_start[link], kin.segment_end[link]
        placement = geom_data.oMg[geometry.getGeometryId(g.name)]
        shape = g.geometry
        for _ in range(20):
            if isinstance(shape, coal.Cylinder):
                angle, z = rng.uniform(0, 2 * np.pi), rng.uniform(-shape.halfLength, shape.halfLength)
                local = np.array([shape.radius * np.cos(angle), shape.radius * np.sin(angle), z])
            else:
                d = rng.normal(size=3)
                local = shape.radius * d / np.linalg.norm(d)
            p = placement.act(local)
            s = np.clip(np.dot(p - a, b - a) / max(np.dot(b - a, b - a), 1e-30), 0, 1)
            assert np.linalg.norm(p - (a + s * (b - a))) <= robot.link_radii[link] + 1e-9
    disabled = srdf_disabled_pairs(example_robot_data_dir() / "panda_description/srdf/panda.srdf")
    body = {lk.name: lk.body for lk in robot.links}
    assert disabled and scenario.self_pairs
    for a, b in scenario.self_pairs:
        assert frozenset((body[a], body[b])) not in disabled and body[a] != body[b]


def test_planar_base_robot_runs_with_its_box(tmp_path):
    path = CONFIGS / "tiago_base_and_arm.yaml"
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    robot = scenario.robot
    assert robot.nq == robot.nv + 1  # the planar joint: (x, y, cos, sin) for (vx, vy, wz)
    assert np.all(robot.box_lower[:3] <= -1e9) and np.all(robot.box_upper[:3] >= 1e9)
    runs = {c.name: simulate(scenario, c) for c in build_controllers(cfg, path, robot.nv)}
    for name, run in runs.items():
        assert run.task_linear_error[-1, 0] < 0.05 * run.task_linear_error[0, 0], name  # exp(-K t): the base drove
        assert np.abs(run.q[-1, 0]) > 0.5, name
        c, s = run.q[:, 2], run.q[:, 3]
        assert np.abs(c**2 + s**2 - 1).max() < 1e-9  # integrated on the manifold
    # The tool's straight path passes the pillar closer than the two radii: the null-space modes
    # cannot avoid it; the QP's rows come first and the tool task gives way for a while.
    assert runs["minimum_norm"].gap.min() < 0 and runs["gradient_projection"].gap.min() < 0
    qp = runs["qp_cascade"]
    assert qp.gap.min() > 0 and not qp.level_met[:, 0].all()
    assert np.abs(qp.qdot[:, :3]).max() <= 1.0 + 1e-6  # the base's default speed limit in the box
    assert not [w for w in load_warnings(cfg, scenario, path) if "not capped" in w]


@pytest.mark.parametrize(
    ("change", "key", "message"),
    [
        (lambda d: d.pop("simulation"), "", "'tasks' needs 'simulation'"),
        (lambda d: d.update(task={"velocity": [0] * 6, "dt": 0.01, "duration": 1}), "", "exactly one of 'task'"),
        (lambda d: d["tasks"][0].update(frame="no_such_frame"), "tasks[0].frame", "frame 'no_such_frame' is not"),
        (lambda d: d["tasks"][0].update(target={"position": [0.3, 0.3, 0.0]}, feedback_gain=0.0), "tasks[0]",
         "expected feedback_gain > 0"),
        (lambda d: d["tasks"][0].update(kind="pose"), "tasks[0].kind", "unknown kind 'pose'"),
        (lambda d: d["tasks"][1].update(components=["rx"]), "tasks[1].components[0]", "input should be"),
        (lambda d: d["robot"]["links"][0]["start"].update(offset=[0, 0]), "robot.links[0].start", ""),
        (lambda d: d["robot"].update(srdf="missing.srdf"), "robot.srdf", "not found"),
    ],
)
def test_bad_stack_configs_name_the_key(tmp_path, change, key, message):
    data = _read(CONFIGS / "talos_bimanual.yaml")
    change(data)
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError) as info:
        cfg = load_config(path)
        build_scenario(cfg, path)
    assert info.value.key.startswith(key), info.value
    assert message in str(info.value)


@pytest.mark.parametrize("config", ["talos_bimanual", "tiago_base_and_arm", "panda_moving_obstacles"])
def test_point_jacobians_from_joint_jacobians_match_pinocchio(config):
    """The fused steps' point Jacobians (joint Jacobians, compiled) equal getFrameJacobian's, bases included.

    So do the end effector's pose and Jacobian, read in the same compiled call (frame_kinematics).
    """
    path = CONFIGS / f"{config}.yaml"
    robot = build_scenario(load_config(path), path).robot
    pin.seed(0)
    for _ in range(5):
        q = pin.randomConfiguration(robot.model, np.maximum(robot.q_min, -3), np.minimum(robot.q_max, 3))
        plain = robot.kinematic_arrays(q)
        n = len(robot.point_frame_ids)
        fused = robot.kinematic_arrays(q, (np.empty((n, 3)), np.empty((n, 3, robot.nv))))
        assert robot.placements() is not None  # the points were read in place
        assert np.abs(plain[0] - fused[0]).max() == 0.0
        assert np.abs(plain[1] - fused[1]).max() < 1e-13
        assert np.abs(plain[2] - fused[2]).max() < 1e-13  # the end effector's Jacobian, angular rows included
        assert np.array_equal(plain[3], fused[3]) and np.array_equal(plain[4], fused[4])  # its pose
        no_ee = robot.kinematic_arrays(q, (np.empty((n, 3)), np.empty((n, 3, robot.nv))), end_effector=False)
        assert np.array_equal(no_ee[0], fused[0]) and np.array_equal(no_ee[1], fused[1]) and no_ee[2].size == 0
        robot.placements = lambda: None  # the frame-by-frame fallback (an instance attribute over the method)
        try:
            by_frame = robot.kinematic_arrays(q, (np.empty((n, 3)), np.empty((n, 3, robot.nv))))
        finally:
            del robot.placements
        assert np.abs(plain[0] - by_frame[0]).max() == 0.0 and np.abs(plain[1] - by_frame[1]).max() < 1e-13


def test_fused_stack_step_and_compiled_context_equal_the_plain_path(tmp_path):
    """Every mode through the fused stack step (the cascade on daqp's C entry point) equals the plain path."""
    from geoavoid.engine.fused_stack import FusedStackStep

    path = _talos(tmp_path, _read(CONFIGS / "talos_bimanual.yaml")["tasks"])
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    for controller in build_controllers(cfg, path, scenario.robot.nv):
        fused = FusedStackStep(scenario, controller)
        assert fused.fused, controller.name
        a = simulate(scenario, controller, fast=True)
        b = simulate(scenario, controller, fast=False)
        assert np.abs(a.q - b.q).max() < 1e-10, controller.name
        assert np.abs(a.gap - b.gap).max() < 1e-10
        assert np.abs(a.task_residual - b.task_residual).max() < 1e-10
        assert np.nanmax(np.abs(a.task_linear_error - b.task_linear_error)) < 1e-10
        assert (a.level_met == b.level_met).all() and list(a.status) == list(b.status)


@pytest.mark.parametrize("config", ["talos_bimanual", "tiago_base_and_arm", "panda_moving_obstacles"])
def test_fused_cascade_takes_every_step_with_its_policy(config, monkeypatch):
    """The fused cascade equals the plain cascade on the compiled context, policy included; it hands nothing back.

    Same inputs, same routines, same C solver, the same cascade state: the same
    trajectory to the last bit, with the same status and reason in every
    sample. The Panda has a sample whose level-2 QP daqp does not solve at
    first: both paths solve it again with LEVEL_EPS_PROX_RETRY and say so.
    """
    from geoavoid.engine.fused_stack import FusedStackStep

    path = CONFIGS / f"{config}.yaml"
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    controller = next(c for c in build_controllers(cfg, path, scenario.robot.nv) if c.mode == "qp")
    fast = simulate(scenario, controller)
    with monkeypatch.context() as patch:  # every step handed back: the compiled context and solve_cascade
        patch.setattr(FusedStackStep, "_cascade", lambda self, *step: None)
        plain = simulate(scenario, controller)
    assert np.abs(fast.q - plain.q).max() == 0.0
    assert list(fast.status) == list(plain.status) and list(fast.reason) == list(plain.reason)
    assert list(fast.active_pairs) == list(plain.active_pairs)
    assert list(fast.iterations) == list(plain.iterations)
    assert fast.summary()["step_path"]["python_samples"] == 0
    if config == "panda_moving_obstacles":
        retried = [k for k, why in enumerate(fast.reason) if why]
        assert len(retried) == 1 and fast.status[retried[0]] == "ok"
        assert fast.reason[retried[0]] == "the QP of level 2: infeasible (daqp exit flag -1); solved again with eps_prox = 1e-05"


@pytest.mark.slow
def test_compare_writes_the_task_figures_of_a_stack(tmp_path):
    from geoavoid.cli import main

    data = _read(CONFIGS / "talos_bimanual.yaml")
    data["simulation"]["duration"] = 0.2
    _write(tmp_path, data, "talos.yaml")
    comparison = {"name": "wb", "units": "m", "scenarios": ["talos.yaml"], "solvers": ["daqp"],
                  "influence_distance": 0.1, "controllers": data["controllers"][1:]}  # fmt: skip
    path = _write(tmp_path, comparison, "compare.yaml")
    assert main(["compare", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert_drawn(tmp_path / "out" / "tasks_talos_bimanual.png")  # the config's name
    assert_drawn(tmp_path / "out" / "distances_talos_bimanual.png")
    assert_drawn(tmp_path / "out" / "gap_matrix_talos_bimanual.png")  # every pair, where distances_ caps them
    # A stack's rows say in how many samples each level was met (the runs' own level_met, counted here); the
    # report shows that, not one task's error.
    import csv

    with open(tmp_path / "out" / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(comparison["controllers"])
    scenario = build_scenario(load_config(tmp_path / "talos.yaml"), tmp_path / "talos.yaml")
    by_name = {c.name: c for c in build_controllers(load_config(tmp_path / "talos.yaml"), tmp_path / "talos.yaml",
                                                    scenario.robot.nv)}  # fmt: skip
    for row in rows:
        run = simulate(scenario, by_name[row["controller"]])
        assert [int(k) for k in row["levels_met"].split()] == run.level_met.sum(axis=0).tolist(), row
    report = (tmp_path / "out" / "report.md").read_text()
    assert "levels met (samples, level 1 first)" in report and "max ee err" not in report


def test_free_flyer_base_is_integrated_on_its_manifold(tmp_path):
    """Talos on a floating base: 6 base velocities with speed limits only, the quaternion stays unit."""
    data = _read(CONFIGS / "talos_bimanual.yaml")
    data["robot"]["urdf"]["root_joint"] = "free_flyer"
    data["simulation"]["initial_joints"] = [0, 0, 1.0, 0, 0, 0, 1] + data["simulation"]["initial_joints"]
    data["simulation"]["duration"] = 0.5
    data["tasks"].append({"name": "base", "kind": "frame", "frame": "base_link", "priority": 1,
                          "velocity": [0.1, 0, 0, 0, 0, 0.2], "feedback_gain": 2.0})  # fmt: skip
    path = _write(tmp_path, data)
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    robot = scenario.robot
    assert (robot.nq, robot.nv) == (25, 24)
    assert np.all(robot.box_lower[:6] <= -1e9) and np.all(robot.box_upper[:6] >= 1e9)
    for controller in build_controllers(cfg, path, robot.nv):
        run = simulate(scenario, controller)
        assert np.abs(np.linalg.norm(run.q[:, 3:7], axis=1) - 1).max() < 1e-9, controller.name
        assert 0.04 < run.q[-1, 0] < 0.06, controller.name  # the base moved 0.05 m along x (0.1 m/s for 0.5 s)
        assert run.level_met[:, 0].mean() > 0.9, controller.name


def test_urdf_meshes_are_skipped_with_a_warning_that_names_them(tmp_path):
    data = _read(CONFIGS / "talos_bimanual.yaml")
    data["robot"]["links"].append({"from_urdf_collision": True})
    data["robot"].pop("self_collision")
    data["robot"].pop("srdf")
    data["simulation"]["duration"] = 0.05
    path = _write(tmp_path, data)
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    skipped = scenario.robot.skipped_geometries
    assert len(skipped) > 10  # Talos's collision model is mostly meshes
    names = scenario.robot.link_names
    assert names[:4] == ("wrist_left_ft_link_0", "wrist_left_ft_tool_link_0", "wrist_right_ft_link_0",
                         "wrist_right_ft_tool_link_0")  # its four cylinders, before the hand-written links  # fmt: skip
    assert names[4:] == tuple(lk["name"] for lk in data["robot"]["links"][:-1])
    warnings = [w for w in load_warnings(cfg, scenario, path) if "from_urdf_collision skipped" in w]
    assert len(warnings) == 1 and skipped[0] in warnings[0]


def test_a_stack_scenario_pickles_and_runs_the_same(tmp_path):
    """What a Dask worker receives: the scenario pickled, its Pinocchio references taken again."""
    import pickle

    data = _read(CONFIGS / "talos_bimanual.yaml")
    data["simulation"]["duration"] = 0.3
    path = _write(tmp_path, data)
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    controller = build_controllers(cfg, path, scenario.robot.nv)[1]
    a = simulate(scenario, controller)
    b = simulate(pickle.loads(pickle.dumps(scenario)), controller)
    assert np.abs(a.q - b.q).max() == 0.0 and np.abs(a.task_residual - b.task_residual).max() == 0.0


def test_a_deep_copy_per_thread_runs_a_stack_scenario_as_a_serial_run():
    """What the README says of threads: each thread its own copy.deepcopy(scenario) gives the serial result."""
    import copy
    from concurrent.futures import ThreadPoolExecutor

    path = CONFIGS / "talos_bimanual.yaml"
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    controllers = build_controllers(cfg, path, scenario.robot.nv)
    serial = [simulate(scenario, c) for c in controllers]
    with ThreadPoolExecutor(3) as pool:
        threaded = list(pool.map(lambda c: simulate(copy.deepcopy(scenario), c), controllers))
    for a, b in zip(serial, threaded, strict=True):
        assert np.array_equal(a.q, b.q) and np.array_equal(a.gap, b.gap), a.controller
