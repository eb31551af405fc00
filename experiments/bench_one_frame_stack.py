"""The paper run with its ``task:`` shorthand against the same task written as a one-frame stack (``tasks:``).

Both run through ``simulate``, each in its own fused step (``task:`` in
``geoavoid.engine.fused``, the stack in ``geoavoid.engine.fused_stack``), in
interleaved rounds: the wall time of the loop per sample [us] (recording
included, the same for both), and the largest joint difference between the
two runs [rad]. The ratio stack / task is what writing ``task:`` as a
one-frame stack (one pipeline for both) would cost each step today.
"""

from __future__ import annotations

import io
import tempfile
from pathlib import Path

import numpy as np
from ruamel.yaml import YAML

from geoavoid import QPController, QPSettings, build_scenario, load_config, simulate
from geoavoid.controllers.gradient_projection import GradientProjection
from geoavoid.limits.distance_rows import DistanceRows
from geoavoid.scenario import Scenario


def paper_scenarios(root: Path) -> tuple[Scenario, Scenario]:
    """``configs/paper_simulation.yaml`` as it is, and with its ``task:`` block as one hard frame task."""
    path = root / "configs" / "paper_simulation.yaml"
    yaml = YAML(typ="safe", pure=True)
    data = yaml.load(path.read_text())
    task = data.pop("task")
    data["simulation"] = {k: task[k] for k in ("initial_joints", "dt", "duration")}
    data["tasks"] = [{"name": "hand", "kind": "frame", "velocity": task["velocity"],
                      "feedback_gain": task["feedback_gain"], "hard": True}]  # fmt: skip
    data.pop("paper_figure", None)
    with tempfile.TemporaryDirectory() as tmp:
        stack_path = Path(tmp) / "paper_as_stack.yaml"
        buffer = io.StringIO()
        yaml.dump(data, buffer)
        stack_path.write_text(buffer.getvalue())
        stack = build_scenario(load_config(stack_path), stack_path)
    return build_scenario(load_config(path), path), stack


def run(root: Path, rounds: int = 7) -> dict:
    """Per controller (gradient projection, the QP with damper rows on daqp): both medians, ratio, difference."""
    task, stack = paper_scenarios(root)
    rows = DistanceRows("damper", 0.01, 0.05, 0.05)
    controllers = {"gradient_projection": GradientProjection("gp", 1.0),
                   "qp_rows_daqp": QPController("qp", QPSettings(solver="daqp", k=1.0, rows=rows))}  # fmt: skip
    out = {}
    for name, controller in controllers.items():
        per_sample = {"task": [], "stack": []}
        runs = {}
        for scenario in (task, stack):
            simulate(scenario, controller)  # kernels loaded
        for _ in range(rounds):
            for label, scenario in (("task", task), ("stack", stack)):
                runs[label] = simulate(scenario, controller)
                per_sample[label].append(runs[label].wall_time / len(runs[label].t) * 1e6)
        a, b = float(np.median(per_sample["task"])), float(np.median(per_sample["stack"]))
        out[name] = {"task_us": a, "stack_us": b, "stack_over_task": b / a,
                     "max_joint_difference_rad": float(np.abs(runs["task"].q - runs["stack"].q).max()),
                     "python_samples": [runs[k].step_path_summary()["python_samples"] for k in ("task", "stack")]}  # fmt: skip
    return out
