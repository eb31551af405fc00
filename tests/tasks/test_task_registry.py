"""A task kind registered from this file alone: a config takes it, a stack runs it, its Jacobian is right."""

from __future__ import annotations

import sys
import types
from typing import Literal

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import CONFIGS

from geoavoid import simulate
from geoavoid.config import build_controllers, build_scenario, load_config, rebuild_unions, register_task_kind
from geoavoid.exceptions import ConfigError, ModelError
from geoavoid.schema import Name
from geoavoid.tasks import registry
from geoavoid.tasks.base import Task
from geoavoid.tasks.schema import TaskConfigBase


class HeightTask(Task):
    """The height z [m] of a frame's origin held at ``target`` (one linear row)."""

    kind = "height"
    rows = ("z",)
    linear_rows = ("z",)

    def __init__(self, name: str, frame: str, target: float, **options) -> None:
        super().__init__(name, **options)
        self.frame, self.target = frame, float(target)

    def full_value(self, robot, q, t):  # noqa: ANN001, ANN201 - the Task interface
        fid = robot.frame_id(self.frame)
        z = robot.data.oMf[fid].translation[2]
        J = pin.getFrameJacobian(robot.model, robot.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[2:3]
        return np.array([self.target - z]), J, np.zeros(1)


class HeightTaskConfig(TaskConfigBase):
    """``frame`` held at height ``z`` [length]."""

    kind: Literal["height"]
    frame: Name | None = None
    z: float
    feedback_gain: float = 1.0

    def build(self, scale: float, default_frame: str | None) -> HeightTask:
        frame = self.frame or default_frame
        return HeightTask(self.name, frame, self.z * scale, **self.options())


@pytest.fixture
def height_kind():
    module = types.ModuleType("height_task")
    module.HeightTask, module.CONFIG = HeightTask, HeightTaskConfig
    sys.modules["height_task"] = module
    register_task_kind(module)
    yield module
    registry.unregister(module)
    rebuild_unions()
    del sys.modules["height_task"]


def _paper_with(tmp_path, tasks):
    data = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    task = data.pop("task")
    data.pop("paper_figure", None)
    data["simulation"] = {k: task[k] for k in ("initial_joints", "dt", "duration")}
    data["simulation"]["duration"] = 0.2
    data["tasks"] = tasks
    data["controllers"] = [{"name": "gp", "mode": "gradient_projection", "k": 1.0}]
    path = tmp_path / "height.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_registered_kind_is_taken_by_a_config_and_holds_its_height_in_a_stack(height_kind, tmp_path):
    """Priority 1: the hand's position moves as the paper's; priority 2: the elbow frame held at its start height."""
    probe = build_scenario(load_config(_paper_with(tmp_path, [{"name": "hand", "kind": "position"}])), tmp_path)
    probe.robot.kinematics(probe.q0)  # the frame placements at the start
    z0 = float(probe.robot.data.oMf[probe.robot.frame_id("frame_4")].translation[2])
    tasks = [{"name": "hand", "kind": "position", "velocity": [0.0, 0.0, 0.05], "feedback_gain": 1.0},
             {"name": "elbow", "kind": "height", "frame": "frame_4", "z": z0 * 1e3, "priority": 2}]  # mm
    path = _paper_with(tmp_path, tasks)
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    (elbow,) = [t for t in scenario.stack.tasks if t.kind == "height"]
    assert isinstance(elbow, HeightTask) and elbow.target == pytest.approx(z0)
    run = simulate(scenario, build_controllers(cfg, path, scenario.robot.nv)[0])
    assert set(run.status) == {"ok"}
    assert np.nanmax(run.task_linear_error[:, 1]) < 2e-3  # held within 2 mm while the hand moves 10 mm


def test_the_registered_kinds_jacobian_matches_finite_differences(height_kind, paper_robot):
    task = HeightTask("elbow", "frame_4", 0.0)
    robot, rng = paper_robot, np.random.default_rng(3)
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, robot.nq)
        robot.kinematics(q)
        value = task.value(robot, q, 0.0)
        v, eps = rng.normal(size=robot.nv), 1e-6
        errors = []
        for sign in (1.0, -1.0):
            robot.kinematics(pin.integrate(robot.model, q, sign * eps * v))
            errors.append(task.value(robot, q, 0.0).error)
        fd = (errors[0] - errors[1]) / (2 * eps)
        assert np.abs(fd + value.jacobian @ v).max() < 1e-6


def test_an_unknown_kind_names_the_registered_ones_and_a_kind_is_registered_once(height_kind, tmp_path):
    with pytest.raises(ModelError, match="already registered"):
        register_task_kind(height_kind)
    path = _paper_with(tmp_path, [{"name": "hand", "kind": "heigth"}])
    with pytest.raises(ConfigError, match=r"tasks\[0\]\.kind: unknown kind 'heigth'; expected one of .*'height'"):
        load_config(path)
