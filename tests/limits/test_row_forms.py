"""Row forms as a registry: a form registered from this file alone validates in a config and runs the QP."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import CONFIGS

from geoavoid import simulate
from geoavoid.config import build_controllers, load_config
from geoavoid.controllers.qp import DistanceRows, QPController, QPSettings
from geoavoid.limits.distance_rows import ROW_FORMS, RowFormSpec, register_row_form
from geoavoid.exceptions import ConfigError, ModelError


@pytest.fixture
def doubled_cbf():
    """A form of the test's own, ``cbf`` with twice its gamma: h0 = 2 gamma (d - d_s), Python only."""
    register_row_form(RowFormSpec("doubled_cbf", lambda gap, rows, dt: 2.0 * rows.gamma * (gap - rows.safe_distance)))
    yield "doubled_cbf"
    ROW_FORMS.pop("doubled_cbf")


def test_the_built_in_forms_are_compiled_and_a_name_is_taken_once(doubled_cbf):
    assert [name for name, spec in ROW_FORMS.items() if spec.code >= 0] == ["none", "linearized", "damper", "cbf"]
    assert not DistanceRows(doubled_cbf).compiled and DistanceRows("cbf").compiled
    with pytest.raises(ModelError, match="already registered"):
        register_row_form(RowFormSpec("cbf", lambda gap, rows, dt: gap))


def test_each_built_in_bound_is_its_defining_inequality():
    """The Python bound of each compiled form is the formula of limits/distance_rows.py: linearized (d - d_s)/dt,
    damper xi (d - d_s)/(d_in - d_s), cbf gamma (d - d_s)."""
    gap = np.array([0.02, 0.05, 0.09])
    rows = DistanceRows("cbf", safe_distance=0.01, influence_distance=0.1, xi=0.05, gamma=3.0)
    dt = 0.005
    np.testing.assert_allclose(ROW_FORMS["linearized"].bound(gap, rows, dt), (gap - 0.01) / dt, rtol=1e-15)
    np.testing.assert_allclose(ROW_FORMS["damper"].bound(gap, rows, dt), 0.05 * (gap - 0.01) / 0.09, rtol=1e-15)
    np.testing.assert_allclose(ROW_FORMS["cbf"].bound(gap, rows, dt), 3.0 * (gap - 0.01), rtol=1e-15)


def test_a_registered_form_runs_the_qp_on_the_python_path_and_equals_its_compiled_twin(doubled_cbf, paper_scenario):
    """doubled_cbf with gamma = 1 gives the rows of the compiled cbf with gamma = 2: the same run, to 1e-12, on the
    Python path (the reason names the form) against the compiled one."""
    registered = QPController("qp", QPSettings(k=1.0, rows=DistanceRows(doubled_cbf, 0.01, 0.1, gamma=1.0)))
    twin = QPController("qp", QPSettings(k=1.0, rows=DistanceRows("cbf", 0.01, 0.1, gamma=2.0)))
    a, b = simulate(paper_scenario, registered), simulate(paper_scenario, twin)
    assert a.active_rows.max() > 0  # the rows are active: the form was exercised
    np.testing.assert_allclose(a.q, b.q, atol=1e-12, rtol=0)
    paths_a, paths_b = a.step_path_summary(), b.step_path_summary()
    assert paths_b["python_samples"] == 0 and paths_a["compiled_samples"] == 0
    (reason,) = paths_a["python_reasons"]
    assert "registered row form 'doubled_cbf'" in reason


def test_a_config_takes_a_registered_form_by_name_and_refuses_an_unknown_one(doubled_cbf, tmp_path):
    data = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    data["controllers"] = [{"name": "qp", "mode": "qp", "k": 1.0, "distance_rows": {"form": doubled_cbf}}]
    path = tmp_path / "own_form.yaml"
    path.write_text(yaml.safe_dump(data))
    (controller,) = build_controllers(load_config(path), path)
    assert controller.settings.rows.form == doubled_cbf
    data["controllers"][0]["distance_rows"]["form"] = "tripled_cbf"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"controllers\[0\]\.distance_rows\.form: expected a row form, one of "
                                          r"\['none', 'linearized', 'damper', 'cbf', 'doubled_cbf'\]; got 'tripled_cbf'"):
        load_config(path)
