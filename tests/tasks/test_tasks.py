"""Tasks: every kind's Jacobian against finite differences of its error, masks, and the stack."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import CONFIGS

from geoavoid.exceptions import ModelError
from geoavoid.model import Robot, example_robot_data_dir
from geoavoid.tasks import (
    CentreOfMassTask,
    FrameTask,
    OrientationTask,
    PositionTask,
    PostureTask,
    Task,
    TaskStack,
    Trajectory,
)

TALOS_LOCKED = [f"leg_{s}_{i}_joint" for s in ("left", "right") for i in range(1, 7)] + [
    "gripper_left_joint", "gripper_right_joint"]  # fmt: skip


@pytest.fixture(scope="module")
def talos():
    path = example_robot_data_dir() / "talos_data/robots/talos_reduced.urdf"
    return Robot.from_urdf(path, [], None, TALOS_LOCKED)


def _random_q(robot, rng):
    lo, hi = np.maximum(robot.q_min, -3), np.minimum(robot.q_max, 3)
    return lo + (hi - lo) * rng.uniform(0.2, 0.8, robot.nq)


def _error(task, robot, q, t=0.0):
    robot.kinematics(q)
    return task.value(robot, q, t).error


def _tasks():
    return [
        FrameTask("hand", "gripper_left_base_link"),
        PositionTask("elbow", "arm_right_4_joint"),
        OrientationTask("head", "head_2_link"),
        PostureTask("torso", ["torso_1_joint", "torso_2_joint", "arm_left_4_joint"]),
        PostureTask("all"),
        CentreOfMassTask("com"),
        FrameTask("hand_xz", "gripper_right_base_link", components=["x", "z", "ry"]),
    ]


@pytest.mark.parametrize("index", range(7), ids=[t.name for t in _tasks()])
def test_task_jacobian_matches_finite_differences(talos, index):
    r"""At zero error (the task started at q), :math:`de/dq\, v = -J v` for every kind (central differences)."""
    rng = np.random.default_rng(index)
    robot = talos
    for _ in range(3):
        q = _random_q(robot, rng)
        task = _tasks()[index]
        task.start(robot, q)
        robot.kinematics(q)
        value = task.value(robot, q, 0.0)
        assert np.abs(value.error).max() < 1e-12  # started here
        assert value.jacobian.shape == (task.dim, robot.nv)
        v = rng.normal(size=robot.nv)
        eps = 1e-6
        fd = (_error(task, robot, pin.integrate(robot.model, q, eps * v))
              - _error(task, robot, pin.integrate(robot.model, q, -eps * v))) / (2 * eps)  # fmt: skip
        assert np.abs(fd + value.jacobian @ v).max() < 1e-6 * max(1.0, np.abs(fd).max())


def test_every_registered_task_kind_has_a_finite_difference_case():
    """A kind registered in geoavoid.tasks.registry is checked against finite differences above: it needs a case in
    _tasks() (this fails until it has one)."""
    import typing

    from geoavoid.tasks.registry import TASKS

    registered = {typing.get_args(m.CONFIG.model_fields["kind"].annotation)[0] for m in TASKS}
    assert registered == {t.kind for t in _tasks()}, registered


def test_linear_rows_are_exact_away_from_zero_error(talos):
    """Position and CoM errors are differences of points: their Jacobian holds at any error."""
    rng = np.random.default_rng(7)
    robot = talos
    q0 = _random_q(robot, rng)
    for task in (PositionTask("p", "arm_left_7_joint"), CentreOfMassTask("c")):
        task.start(robot, q0)
        q = _random_q(robot, rng)  # far from q0: a large error
        robot.kinematics(q)
        value = task.value(robot, q, 0.0)
        assert np.linalg.norm(value.error) > 0.01
        v = rng.normal(size=robot.nv)
        fd = (_error(task, robot, pin.integrate(robot.model, q, 1e-6 * v))
              - _error(task, robot, pin.integrate(robot.model, q, -1e-6 * v))) / 2e-6  # fmt: skip
        assert np.abs(fd + value.jacobian @ v).max() < 1e-6


def test_mask_keeps_rows_and_commands_feed_forward_plus_feedback(talos):
    robot = talos
    q = robot.home.copy()
    full = FrameTask("f", "gripper_right_base_link", Trajectory(np.array([0.1, 0.0, -0.2])), [0.0, 0.3, 0.0],
                     feedback_gain=4.0)  # fmt: skip
    masked = FrameTask("m", "gripper_right_base_link", Trajectory(np.array([0.1, 0.0, -0.2])), [0.0, 0.3, 0.0],
                       feedback_gain=4.0, components=["z", "ry"])  # fmt: skip
    for task in (full, masked):
        task.start(robot, q)
    q1 = pin.integrate(robot.model, q, np.full(robot.nv, 0.05))
    robot.kinematics(q1)
    a, b = full.value(robot, q1, 0.5), masked.value(robot, q1, 0.5)
    assert np.array_equal(b.jacobian, a.jacobian[[2, 4]]) and np.array_equal(b.error, a.error[[2, 4]])
    np.testing.assert_allclose(a.command, np.array([0.1, 0, -0.2, 0, 0.3, 0]) + 4.0 * a.error, atol=1e-15)
    assert b.linear_error == pytest.approx(abs(a.error[2])) and b.angular_error == pytest.approx(abs(a.error[4]))


def test_centre_of_mass_first_leaves_frame_jacobians_right(talos):
    """JacobianCenterOfMass recomputes kinematics: a frame task after it still reads the right Jacobian."""
    robot = talos
    q = _random_q(robot, np.random.default_rng(3))
    stack = TaskStack([CentreOfMassTask("com"), FrameTask("hand", "gripper_left_base_link", priority=2)])
    stack.start(robot, q)
    robot.kinematics(q)
    value = stack.evaluate(robot, q, 0.0)
    data = robot.model.createData()
    fid = robot.frame_id("gripper_left_base_link")
    J = pin.computeFrameJacobian(robot.model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    assert np.abs(value.values[1].jacobian - J).max() < 1e-12


def test_stack_levels_weights_and_errors(talos):
    robot = talos
    stack = TaskStack([
        PositionTask("a", "arm_left_7_joint", priority=2, weight=4.0),
        PostureTask("b", ["head_1_joint"], priority=1),
        PositionTask("c", "arm_right_7_joint", priority=2, hard=True),
    ])  # fmt: skip
    assert stack.priorities == (1, 2) and stack.level_tasks == ((1,), (0, 2))
    stack.start(robot, robot.home)
    value = stack.evaluate(robot, robot.home, 0.0)
    level = value.levels[1]
    assert np.allclose(level.J[:3], 2.0 * value.values[0].jacobian) and list(level.hard) == [False] * 3 + [True] * 3
    with pytest.raises(ModelError, match="unique"):
        TaskStack([PostureTask("x"), PostureTask("x")])
    with pytest.raises(ModelError, match="components"):
        PositionTask("p", "arm_left_7_joint", components=["rx"])
    with pytest.raises(ModelError, match="not in the model"):
        PostureTask("p", ["no_such_joint"]).start(robot, robot.home)
    no_mass = Robot(pin.buildSampleModelManipulator(), [], None)
    no_mass.model.inertias[1] = pin.Inertia.Zero()
    for i in range(no_mass.model.njoints):
        no_mass.model.inertias[i] = pin.Inertia.Zero()
    with pytest.raises(ModelError, match="no inertias"):
        CentreOfMassTask("c").start(no_mass, pin.neutral(no_mass.model))


@pytest.mark.parametrize("view", [True, False], ids=["placements_view", "frame_by_frame"])
def test_compiled_pose_tasks_equal_the_python_reference(talos, view, monkeypatch):
    """TaskStack.fill (the compiled pose and posture rows) against each task's Python full_value.

    The references: pin.log3, getFrameJacobian, pin.difference. With the
    placements read in place (placements_view) and frame by frame (its fallback).
    Halfway, the robot's ``data`` is replaced: the tables the stack keeps for
    the kernels (``compiled_tables``, views of the old data) are taken again.
    """
    robot = talos
    if not view:
        monkeypatch.setattr(robot, "placements", lambda: None)
    rng = np.random.default_rng(11)
    q0 = _random_q(robot, rng)
    tasks = [
        FrameTask("a", "gripper_left_base_link", Trajectory(np.array([0.1, -0.2, 0.05]), np.array([0.0, 0.02, 0.03]),
                  0.4), [0.2, -0.1, 0.3], feedback_gain=3.0),
        FrameTask("b", "arm_right_7_joint", Trajectory(np.zeros(3), target=np.array([0.3, -0.4, 0.1])),
                  target_rotation=pin.rpy.rpyToMatrix(0.3, -2.9, 3.1), feedback_gain=2.0, components=["x", "ry", "rz"]),
        PositionTask("c", "head_2_link", Trajectory(np.array([0.0, 0.0, 0.1])), priority=2, feedback_gain=1.0),
        OrientationTask("d", "arm_left_4_joint", None, [0.0, 0.5, -0.5], priority=2, components=["rx", "rz"]),
        PostureTask("e", ["torso_1_joint"], priority=3),
        PostureTask("f", ["arm_left_4_joint", "head_1_joint"], {"head_1_joint": 0.3}, priority=3, feedback_gain=2.5),
    ]  # fmt: skip
    stack = TaskStack(tasks)
    stack.start(robot, q0)
    assert stack.python_filled == ()  # every row compiled, the postures' too
    saved = robot.data
    try:
        for trial in range(20):
            if trial == 10:
                robot.data = robot.model.createData()
            q = _random_q(robot, rng)
            t = rng.uniform(0, 5)
            robot.kinematics(q)
            stack.fill(robot, q, t)
            for n, i in enumerate(stack.order):
                a, b = stack.task_rows[n], stack.task_rows[n + 1]
                J, x, e = np.empty((b - a, robot.nv)), np.empty(b - a), np.empty(b - a)
                Task.fill(tasks[i], robot, q, t, J, x, e)  # the Python reference
                assert np.abs(stack.J[a:b] - J).max() < 1e-12, (trial, tasks[i].name)
                assert np.abs(stack.error[a:b] - e).max() < 1e-9, (trial, tasks[i].name)
                assert np.abs(stack.command[a:b] - x).max() < 1e-8, (trial, tasks[i].name)
    finally:
        robot.data = saved


def test_placements_view_is_data_omf_in_place(talos):
    """Every frame's rotation and translation, after each new configuration, without reading them again."""
    from geoavoid.model import placements_view

    robot = talos
    data = robot.model.createData()
    view = placements_view(data)
    assert view is not None and view.shape == (robot.model.nframes, 12) and not view.flags.writeable
    rng = np.random.default_rng(4)
    for _ in range(3):
        pin.framesForwardKinematics(robot.model, data, _random_q(robot, rng))
        for f in range(robot.model.nframes):
            np.testing.assert_array_equal(view[f, :9].reshape(3, 3, order="F"), data.oMf[f].rotation)
            np.testing.assert_array_equal(view[f, 9:], data.oMf[f].translation)


def _batched_log3(R):
    """The deferred errors' batched log3 on one rotation."""
    from geoavoid.tasks.end_effector import rotation_vectors

    return rotation_vectors(R[None])[0]


def _batched_exp3(w):
    from geoavoid.tasks.end_effector import rotations

    return rotations(np.asarray(w, dtype=float)[None])[0]


def test_the_batched_exp3_is_pinocchios():
    rng = np.random.default_rng(14)
    for angle in (0.0, 1e-13, 1e-9, 1e-3, 0.5, 3.0, np.pi, 7.0):
        for _ in range(10):
            axis = rng.normal(size=3)
            w = angle * axis / np.linalg.norm(axis)
            np.testing.assert_allclose(_batched_exp3(w), pin.exp3(w), rtol=0.0, atol=1e-14)


@pytest.mark.parametrize("log3", ["compiled", "batched"])
def test_compiled_log3_near_zero_and_pi(log3):
    """The compiled log3 (the steps' pose errors) and its batched twin (the deferred errors)."""
    from geoavoid.tasks import compiled

    log3 = compiled.log3 if log3 == "compiled" else _batched_log3
    rng = np.random.default_rng(12)
    for angle in (0.0, 1e-9, 1e-6, 1e-3, 0.5, 3.0, np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-9):
        for _ in range(20):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            R = pin.exp3(angle * axis)
            expected = pin.log3(R)
            got = log3(R)
            if angle > np.pi - 1e-5:  # the axis sign is ambiguous at pi: compare rotations
                assert np.abs(pin.exp3(got) - R).max() < 1e-6
            else:
                assert np.abs(got - expected).max() < 1e-9 * max(1.0, angle), angle
    # Just short of pi, where sin(theta) is 1e-4 to 1e-2: against the rotation vector R was made from (an angle
    # from acos alone lost up to 7e-8 rad there; Pinocchio's log3 is within 5e-11, this within 2e-12).
    for gap in (1.5e-4, 3e-4, 1e-3, 3.6e-3, 1e-2):
        for _ in range(50):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            got = log3(pin.exp3((np.pi - gap) * axis))
            assert np.abs(got - (np.pi - gap) * axis).max() < 1e-11, gap


def test_the_end_effector_pose_error_is_pinocchios_formula():
    """task:'s compiled desired pose and pose error (the steps'), its desired pose in numpy (the calls outside a
    step) and its deferred errors in a batch (pose_errors: numpy and Pinocchio) against p0 + v t + a sin(2 pi f t),
    exp3(w t) R0 and [p_d - p; log3(R_d R^T)] with Pinocchio's exp3 and log3."""
    from geoavoid.tasks.compiled import end_effector_desired_pose
    from geoavoid.tasks.end_effector import EndEffectorVelocityTask

    rng = np.random.default_rng(13)
    for k in range(300):
        v = rng.normal(size=6)
        if k % 3 == 0:
            v[3:] = 0.0  # no rotation: R_d = R0
        amplitude = rng.normal(size=3) * 0.05 if k % 2 else None
        task = EndEffectorVelocityTask(v, 2.0, amplitude, 0.7 if amplitude is not None else 0.0)
        t, p, p0 = rng.uniform(0.0, 3.0, size=4), rng.normal(size=(4, 3)), rng.normal(size=3)
        R, R0 = np.array([pin.exp3(rng.normal(size=3)) for _ in range(4)]), pin.exp3(rng.normal(size=3))
        expected = []
        for ti, pi, Ri in zip(t, p, R):
            p_d = p0 + v[:3] * ti + (amplitude * np.sin(2.0 * np.pi * 0.7 * ti) if amplitude is not None else 0.0)
            R_d = pin.exp3(v[3:] * ti) @ R0
            for got_p, got_R in (task.desired_pose(ti, p0, R0),
                                 end_effector_desired_pose(ti, p0, R0, v, task._amplitude, task.frequency)):
                np.testing.assert_allclose(got_p, p_d, rtol=0.0, atol=1e-12)
                np.testing.assert_allclose(got_R, R_d, rtol=0.0, atol=1e-12)
            expected.append(np.concatenate([p_d - pi, pin.log3(R_d @ Ri.T)]))
            np.testing.assert_allclose(task.pose_error(ti, pi, Ri, p0, R0), expected[-1], rtol=0.0, atol=1e-9)
        batch = task.pose_errors(t, p, R, p0, R0)
        np.testing.assert_allclose(batch, expected, rtol=0.0, atol=1e-9)
        compiled = [task.pose_error(ti, pi, Ri, p0, R0) for ti, pi, Ri in zip(t, p, R)]  # the same formula
        np.testing.assert_allclose(batch, compiled, rtol=0.0, atol=1e-13)


def test_the_deferred_errors_of_an_open_loop_run_are_the_steps_errors(paper_scenario):
    """Open loop, the fused step records no error and the run computes them afterwards (pose_errors); the
    Python path computes each step's (the compiled pose_error): the same columns."""
    from geoavoid import MinimumNorm, simulate

    fused = simulate(paper_scenario, MinimumNorm("mn"))
    plain = simulate(paper_scenario, MinimumNorm("mn"), fast=False)
    assert fused.step_path_summary()["python_samples"] == 0  # every step fused: every error deferred
    assert plain.step_path_summary()["compiled_samples"] == 0
    np.testing.assert_allclose(fused.ee_position_error, plain.ee_position_error, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(fused.ee_orientation_error, plain.ee_orientation_error, rtol=0.0, atol=1e-12)
    assert fused.ee_position_error.max() > 1e-5  # the open loop drifts: the columns are not zeros


def test_a_stack_runs_summary_names_its_first_tasks_errors_for_that_task():
    """A stack has no single end-effector: summary.json gives its first task's errors under that task's name
    (and every task's in "tasks"); the task: shorthand keeps its end-effector keys."""
    from dataclasses import replace

    from geoavoid import simulate
    from geoavoid.config import build_controllers, load_config, load_scenario

    path = CONFIGS / "panda_moving_spheres.yaml"
    scenario = replace(load_scenario(path), duration=0.05)
    run = simulate(scenario, build_controllers(load_config(path))[0])
    s = run.summary()
    assert s["first_task"] == "reach" and "max_ee_position_error_m" not in s
    assert s["max_first_task_linear_error_m"] == pytest.approx(s["tasks"]["reach"]["max_linear_error_m"])
    paper = replace(load_scenario(CONFIGS / "paper_simulation.yaml"), duration=0.05)
    shorthand = simulate(paper, build_controllers(load_config(CONFIGS / "paper_simulation.yaml"))[0]).summary()
    assert "max_ee_position_error_m" in shorthand and "first_task" not in shorthand


def test_a_posture_reports_prismatic_joints_and_base_translations_in_metres_apart_from_its_angles():
    """Tiago's torso lift is prismatic, its base planar: their rows are the posture's linear rows [m], the
    others its angular rows [rad]; each norm is over its own rows (one norm of both mixed metres and radians)."""
    from geoavoid import load_scenario

    scenario = load_scenario(CONFIGS / "tiago_base_and_arm.yaml")
    robot = scenario.robot
    model = robot.model
    task = PostureTask("posture", ["torso_lift_joint", "head_1_joint"])
    task.start(robot, scenario.q0)
    np.testing.assert_array_equal(task.linear_mask, [True, False])
    q = scenario.q0.copy()
    q[model.joints[model.getJointId("torso_lift_joint")].idx_q] += 0.03  # [m]
    q[model.joints[model.getJointId("head_1_joint")].idx_q] += 0.2  # [rad]
    robot.kinematics(q)
    value = task.value(robot, q, 0.0)
    assert value.linear_error == pytest.approx(0.03, abs=1e-12)
    assert value.angular_error == pytest.approx(0.2, abs=1e-12)
    base = [model.names[j] for j in range(1, model.njoints) if model.joints[j].shortname() == "JointModelPlanar"]
    assert base  # Tiago's mobile base
    whole = PostureTask("all")
    whole.start(robot, scenario.q0)
    planar = model.joints[model.getJointId(base[0])]
    np.testing.assert_array_equal(whole.linear_mask[planar.idx_v : planar.idx_v + 3], [True, True, False])
    prismatic = {model.joints[j].idx_v for j in range(1, model.njoints) if model.joints[j].shortname().startswith("JointModelP")
                 and model.joints[j].shortname() != "JointModelPlanar"}  # fmt: skip
    assert {int(i) for i in np.flatnonzero(whole.linear_mask)} == prismatic | {planar.idx_v, planar.idx_v + 1}


def test_a_free_flyer_posture_has_three_linear_rows_then_three_angular():
    from geoavoid.tasks.posture import translations

    assert translations(pin.JointModelFreeFlyer()) == [True] * 3 + [False] * 3
    assert translations(pin.JointModelPZ()) == [True]
    assert translations(pin.JointModelPrismaticUnaligned()) == [True]
    assert translations(pin.JointModelTranslation()) == [True] * 3
    assert translations(pin.JointModelRUBZ()) == [False] and translations(pin.JointModelSpherical()) == [False] * 3
