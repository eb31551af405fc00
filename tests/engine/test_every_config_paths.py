"""Every shipped run config: the compiled step and the Python path, one stage at a time, give the same run, bit for bit.

The Python path here is the one a step the fused kernel hands back takes
(:class:`geoavoid.engine.step.Step` with the kernel refused for every step): the
same compiled distance, potential and row routines called one at a time,
then the controller's ``step``. Each config runs its first 0.15 s with every
controller it names.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import CONFIGS

from geoavoid import build_controllers, build_scenario, capabilities, load_config, simulate
from geoavoid.exceptions import GeoavoidError

RUN_CONFIGS = []
for _path in sorted(CONFIGS.glob("*.yaml")):
    try:
        load_config(_path)
    except GeoavoidError:  # a comparison or sweep config
        continue
    RUN_CONFIGS.append(_path.stem)


def test_the_list_holds_the_run_configs():
    assert {"paper_simulation", "paper_experiment", "talos_bimanual", "panda_moving_spheres"} <= set(RUN_CONFIGS)
    assert len(RUN_CONFIGS) >= 13


@pytest.mark.parametrize("config", RUN_CONFIGS)
def test_compiled_and_python_paths_give_the_same_run(config, monkeypatch):
    from geoavoid.engine.fused import FusedStep
    from geoavoid.engine.fused_stack import FusedStackStep

    path = CONFIGS / f"{config}.yaml"
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    scenario = replace(scenario, duration=min(scenario.duration, 0.15))
    for controller in build_controllers(cfg, path, scenario.robot.nv):
        compiled = simulate(scenario, controller)
        with monkeypatch.context() as patch:  # every step on the Python path, with the same compiled routines
            for kernel in (FusedStep, FusedStackStep):
                patch.setattr(kernel, "step", lambda self, q, t, **kw: setattr(self, "handed_back", "refused"))
            python = simulate(scenario, controller)
        name = f"{config}/{controller.name}"
        plan = capabilities(scenario, controller)
        if plan.compiled:  # every shipped config's compiled plan takes every step compiled; the other run none
            assert compiled.summary()["step_path"]["python_samples"] == 0, name
            assert set(python.python_reason) == {"refused"}, name
        else:  # both on the Python path, for the plan's reason
            assert set(compiled.python_reason) == set(python.python_reason) == {plan.reason}, name
        assert len(compiled.t) == len(python.t), name
        assert np.abs(compiled.q - python.q).max() == 0.0, (name, np.abs(compiled.q - python.q).max())
        assert np.abs(compiled.gap - python.gap).max() == 0.0, name
        assert list(compiled.status) == list(python.status), name
        assert list(compiled.active_pairs) == list(python.active_pairs), name
