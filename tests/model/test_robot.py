"""Robot kinematics against an independent D-H product and finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import TABLE1

from geoavoid.exceptions import ModelError
from geoavoid.model import DHRow, LinkSpec, Robot, dh_model


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _trans(x, y, z):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def dh_frames(table, q, convention, theta):
    """Independent D-H product: homogeneous matrices of frames 0..n."""
    frames = [np.eye(4)]
    T = np.eye(4)
    for (th, al, d, a), qi in zip(table, q):
        angle = qi + (th if theta == "offset" else 0.0)
        if convention == "standard":
            A = _rz(angle) @ _trans(0, 0, d) @ _trans(a, 0, 0) @ _rx(al)
        else:
            A = _rx(al) @ _trans(a, 0, 0) @ _rz(angle) @ _trans(0, 0, d)
        T = T @ A
        frames.append(T)
    return frames


def _rows():
    return [DHRow(np.deg2rad(t), np.deg2rad(al), d, a) for t, al, d, a in TABLE1]


@pytest.mark.parametrize("convention", ["standard", "modified"])
@pytest.mark.parametrize("theta", ["home", "offset"])
def test_dh_frames_match_independent_product(convention, theta):
    rng = np.random.default_rng(1)
    rows = _rows()
    table = [(r.theta, r.alpha, r.d, r.a) for r in rows]
    model = dh_model(rows, convention, theta)
    data = model.createData()
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 7)
        pin.framesForwardKinematics(model, data, q)
        expected = dh_frames(table, q, convention, theta)
        for i, T in enumerate(expected):
            M = data.oMf[model.getFrameId(f"frame_{i}")]
            assert np.max(np.abs(M.homogeneous - T)) < 1e-9


def test_paper_key_points_at_start(paper_robot):
    """E and W at the paper's initial posture, from the independent product."""
    from conftest import Q0_SIMULATION

    table = [(np.deg2rad(t), np.deg2rad(al), d, a) for t, al, d, a in TABLE1]
    frames = dh_frames(table, Q0_SIMULATION, "standard", "home")
    kin = paper_robot.kinematics(Q0_SIMULATION)
    np.testing.assert_allclose(kin.segment_start[0], 0.0, atol=1e-12)  # S = base origin
    np.testing.assert_allclose(kin.segment_end[0], frames[3][:3, 3], atol=1e-12)  # E
    np.testing.assert_allclose(kin.segment_end[1], frames[5][:3, 3], atol=1e-12)  # W
    np.testing.assert_allclose(kin.ee_position, frames[7][:3, 3], atol=1e-12)
    assert kin.segment_end[0][0] == pytest.approx(-0.23698, abs=1e-5)  # x_e < 0 (erratum 1)


def _numeric_jacobian(robot, q, point_fn, eps=1e-6):
    cols = []
    for i in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[i] = eps
        plus = point_fn(pin.integrate(robot.model, q, dq))
        minus = point_fn(pin.integrate(robot.model, q, -dq))
        cols.append((plus - minus) / (2 * eps))
    return np.column_stack(cols)


def test_jacobians_match_finite_differences(paper_robot):
    rng = np.random.default_rng(2)
    robot = paper_robot
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, robot.nq)
        kin = robot.kinematics(q)
        J_lin = _numeric_jacobian(robot, q, lambda x: robot.kinematics(x).ee_position)
        np.testing.assert_allclose(kin.J[:3], J_lin, atol=1e-8)
        R = kin.ee_rotation

        def rot_vec(x, R=R):
            return pin.log3(robot.kinematics(x).ee_rotation @ R.T)

        np.testing.assert_allclose(kin.J[3:], _numeric_jacobian(robot, q, rot_vec), atol=1e-8)
        for link in range(len(robot.links)):
            J_end = _numeric_jacobian(robot, q, lambda x, k=link: robot.kinematics(x).segment_end[k])
            np.testing.assert_allclose(kin.J_end[link], J_end, atol=1e-8)


SMALL_URDF = """<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"/>
  <link name="l1"/>
  <link name="l2"/>
  <link name="tip"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="10" velocity="1.5"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="2.5"/>
  </joint>
  <joint name="grip" type="prismatic">
    <parent link="l2"/><child link="tip"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.04" effort="10" velocity="0.1"/>
  </joint>
</robot>
"""


def test_urdf_robot_from_a_written_file(tmp_path):
    path = tmp_path / "two_link.urdf"
    path.write_text(SMALL_URDF)
    links = [LinkSpec("arm", "l1", "l2", 0.03), LinkSpec("hand", "l2", "tip", 0.02)]
    robot = Robot.from_urdf(path, links, "tip", locked_joints=["grip"], locked_values=[0.0])
    assert robot.nq == 2
    np.testing.assert_allclose(robot.q_min, [-2, -1])
    np.testing.assert_allclose(robot.qdot_max, [1.5, 2.5])
    q = np.array([np.pi / 2, 0.0])
    kin = robot.kinematics(q)
    np.testing.assert_allclose(kin.segment_start[0], [0, 0, 0.1], atol=1e-12)
    np.testing.assert_allclose(kin.segment_end[0], [0, 0.3, 0.1], atol=1e-12)
    np.testing.assert_allclose(kin.ee_position, [0, 0.5, 0.1], atol=1e-12)
    J = _numeric_jacobian(robot, q, lambda x: robot.kinematics(x).ee_position)
    np.testing.assert_allclose(kin.J[:3], J, atol=1e-8)


def test_urdf_errors(tmp_path):
    path = tmp_path / "two_link.urdf"
    path.write_text(SMALL_URDF)
    with pytest.raises(ModelError, match="frame 'nope' is not in the model"):
        Robot.from_urdf(path, [LinkSpec("arm", "l1", "nope", 0.03)], "tip")
    with pytest.raises(ModelError, match="joint 'j9' is not in"):
        Robot.from_urdf(path, [LinkSpec("arm", "l1", "l2", 0.03)], "tip", locked_joints=["j9"])
    with pytest.raises(ModelError, match="radius must be > 0"):
        Robot.from_urdf(path, [LinkSpec("arm", "l1", "l2", 0.0)], "tip")
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'>")
    with pytest.raises(ModelError, match="cannot read URDF"):
        Robot.from_urdf(broken, [LinkSpec("arm", "a", "a", 0.03)], "a")


def test_panda_from_example_robot_data():
    from geoavoid.model import example_robot_data_dir

    try:
        root = example_robot_data_dir()
    except ModelError:
        pytest.skip("example-robot-data not installed (pip install 'geoavoid[robots]')")
    links = [
        LinkSpec("upper_arm", "panda_link1", "panda_link4", 0.06),
        LinkSpec("forearm", "panda_link4", "panda_link7", 0.05),
    ]
    robot = Robot.from_urdf(
        root / "panda_description/urdf/panda.urdf", links, "panda_hand",
        locked_joints=["panda_finger_joint1", "panda_finger_joint2"],
    )
    assert robot.nq == 7
    rng = np.random.default_rng(3)
    q = rng.uniform(robot.q_min, robot.q_max)
    kin = robot.kinematics(q)
    J = _numeric_jacobian(robot, q, lambda x: robot.kinematics(x).ee_position)
    np.testing.assert_allclose(kin.J[:3], J, atol=1e-8)


def test_dh_errors():
    with pytest.raises(ModelError, match="no rows"):
        dh_model([])
    with pytest.raises(ModelError, match="unknown D-H convention 'craig'"):
        dh_model(_rows(), convention="craig")  # type: ignore[arg-type]
    with pytest.raises(ModelError, match="link names must be unique"):
        Robot.from_dh(_rows(), [LinkSpec("a", "frame_0", "frame_3", 0.04)] * 2)


def test_panda_config_runs_every_controller(tmp_path):
    """configs/panda_obstacles.yaml: min-norm hits the ball, gradient projection and the
    QP with the damper do not (needs the robots extra).
    """
    from conftest import CONFIGS

    from geoavoid.config import build_controllers, build_scenario, load_config
    from geoavoid.engine.simulation import simulate
    from geoavoid.model import example_robot_data_dir

    try:
        example_robot_data_dir()
    except ModelError:
        pytest.skip("example-robot-data not installed (pip install 'geoavoid[robots]')")
    path = CONFIGS / "panda_obstacles.yaml"
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    assert scenario.robot.nq == 7 and len(scenario.pairs.names) == 9
    runs = {c.name: simulate(scenario, c) for c in build_controllers(cfg, path, scenario.robot.nv)}
    assert runs["minimum_norm"].gap.min() < 0
    assert runs["gradient_projection"].gap.min() > 0
    assert runs["qp_damper"].gap.min() > 0.01 - 2e-4 and set(runs["qp_damper"].status) == {"ok"}


def test_kinematic_arrays_follow_a_replaced_data(paper_robot):
    """The cached references into data.oMf are taken again when data is replaced (or the robot copied)."""
    import copy

    rng = np.random.default_rng(5)
    q = rng.uniform(-1, 1, paper_robot.nq)
    reference = paper_robot.kinematic_arrays(q)
    copied = copy.deepcopy(paper_robot)  # after a first call, so that the references exist
    for got, expected in zip(copied.kinematic_arrays(q), reference, strict=True):
        np.testing.assert_array_equal(got, expected)
    for robot in (copied, paper_robot):
        saved = robot.data
        robot.data = robot.model.createData()
        try:
            for got, expected in zip(robot.kinematic_arrays(q), reference, strict=True):
                np.testing.assert_array_equal(got, expected)
            _assert_buffered_equal(robot, q, reference)  # the placements view and data.J taken again too
        finally:
            robot.data = saved
    _assert_buffered_equal(paper_robot, q, reference)


def _assert_buffered_equal(robot, q, reference):
    """kinematic_arrays with buffers (the fused steps' path) against the plain ``reference`` at ``q``."""
    out = (np.empty_like(reference[0]), np.empty_like(reference[1]))
    got = robot.kinematic_arrays(q, out)
    for k, expected in enumerate(reference):
        if k in (1, 2):  # with buffers, the Jacobians come from the joint Jacobians: another computation
            np.testing.assert_allclose(got[k], expected, rtol=0, atol=1e-14)
        else:
            np.testing.assert_array_equal(got[k], expected)
