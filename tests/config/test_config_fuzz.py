"""Property test: a mutated valid config is either accepted and runs, or rejected in one line."""

from __future__ import annotations

import copy
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIGS
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from geoavoid.config import build_controllers, build_scenario, load_config
from geoavoid.engine.simulation import simulate
from geoavoid.exceptions import ConfigError

BASES = [yaml.safe_load((CONFIGS / f"{name}.yaml").read_text()) for name in ("paper_simulation", "cylinder_tilted")]
BASES.append(copy.deepcopy(BASES[0]))
BASES[2]["controllers"].append({
    "name": "qp", "mode": "qp", "k": 0.01,
    "distance_rows": {"form": "linearized", "safe_distance": 10, "influence_distance": 100},
})
MAX_STEPS = 10  # accepted configs run this many steps at most: the property is about input handling


def _paths(node, prefix=()):
    """Every key path of a nested dict/list."""
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, prefix + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _paths(value, prefix + (i,))


def _parent(data, path):
    node = data
    for key in path[:-1]:
        node = node[key]
    return node


OTHER_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-3, 3), st.sampled_from([0.0, -1.5, 1e-3, float("nan"), float("inf")]),
    st.text(max_size=5), st.lists(st.integers(-2, 2), max_size=8), st.just({"x": 1}),
)


@st.composite
def mutated(draw):
    data = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(data) if p]
        path = draw(st.sampled_from(paths))
        parent = _parent(data, path)
        op = draw(st.sampled_from(["drop", "type", "sign", "add"]))
        if op == "drop":
            if isinstance(parent, list):
                parent.pop(path[-1])
            else:
                del parent[path[-1]]
        elif op == "type":
            parent[path[-1]] = draw(OTHER_VALUES)
        elif op == "sign":
            value = parent[path[-1]]
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                parent[path[-1]] = -value if value else -1
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(["extra", "radiuss", "dt2", "mode_"]))] = 1
    return data


# Derandomized and without an example database: the same 150 mutations on every
# machine, so that CI is reproducible (a stale local database once tripped an
# internal assertion of hypothesis on replay).
@settings(
    max_examples=150, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow]
)
@given(mutated())
@pytest.mark.slow
def test_mutated_config_is_accepted_and_runs_or_rejected_in_one_line(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "mutated.yaml"
        path.write_text(yaml.safe_dump(data))
        try:
            cfg = load_config(path)
            scenario = build_scenario(cfg, path)
            controllers = build_controllers(cfg, path, scenario.robot.nv)
        except ConfigError as err:
            event("rejected")
            message = str(err)
            assert message.startswith(f"{path}: ") and "\n" not in message
            return
        event("accepted")
        short = replace(scenario, duration=min(scenario.duration, MAX_STEPS * scenario.dt))
        for controller in controllers:
            result = simulate(short, controller)
            arrays = (result.q, result.qdot, result.gap, result.centre, result.H, result.ee_position_error)
            assert all(np.all(np.isfinite(a)) for a in arrays)
