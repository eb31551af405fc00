"""Shared fixtures: the paper's robot and scenario, and one paper run of the CLI, built once per session."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from geoavoid.config import build_scenario, load_config

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

# Table 1 of the paper: [theta, alpha] in degrees, [d, a] in metres.
TABLE1 = [
    (0, -90, 0.0, 0.0),
    (90, 90, 0.1035, 0.0),
    (90, 0, 0.0, 0.262),
    (90, 90, 0.0, 0.0),
    (0, -60, 0.363, 0.0),
    (0, 60, 0.0, 0.0),
    (0, 0, 0.0, 0.0),
]
Q0_SIMULATION = np.array([0, np.pi / 10, 9 * np.pi / 10, np.pi / 6, 0, np.pi / 2, 0])


@pytest.fixture(scope="session")
def paper_scenario():
    """Scenario of configs/paper_simulation.yaml (SI units)."""
    path = CONFIGS / "paper_simulation.yaml"
    return build_scenario(load_config(path), path)


@pytest.fixture(scope="session")
def paper_experiment_scenario():
    """Scenario of configs/paper_experiment.yaml (SI units)."""
    path = CONFIGS / "paper_experiment.yaml"
    return build_scenario(load_config(path), path)


@pytest.fixture(scope="session")
def paper_robot(paper_scenario):
    """The 7-DOF robot of Table 1 with r0 = 40 mm links."""
    return paper_scenario.robot


class CliRun(NamedTuple):
    """A finished ``geoavoid run``: its results folder and what it printed on stdout."""

    folder: Path
    stdout: str


@pytest.fixture(scope="session")
def paper_cli_run(tmp_path_factory) -> CliRun:
    """``geoavoid run configs/paper_simulation.yaml`` with the default outputs, once for the CLI, README and view
    tests (a test that changes the folder puts it back)."""
    from geoavoid.cli import main

    out = tmp_path_factory.mktemp("paper_run")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(out)])
    assert code == 0, printed.getvalue()
    return CliRun(out, printed.getvalue())


def portable(data: dict) -> dict:
    """A shipped config's YAML data with its obstacles' relative ``file`` paths made absolute (to copy it elsewhere)."""
    for ob in data.get("obstacles", []):
        if "file" in ob and not Path(ob["file"]).is_absolute():
            ob["file"] = str(CONFIGS / ob["file"])
    return data


def page_commands(html: str) -> tuple[list[dict], dict | None]:
    """The meshcat commands a ``scene.html`` holds (decoded from its msgpack base64), and its animation command."""
    import base64
    import re

    import umsgpack

    block = html[html.index("function geoavoidRun") :]
    listed = block[block.index("[") : block.index("].forEach(geoavoidRun)")]
    commands = [umsgpack.unpackb(base64.b64decode(c)) for c in re.findall(r'"([A-Za-z0-9+/=]+)"', listed)]
    animation = re.search(r'var geoavoidAnimation = "([A-Za-z0-9+/=]*)"', html).group(1)
    return commands, (umsgpack.unpackb(base64.b64decode(animation)) if animation else None)


def track(animation: dict, path: str, name: str = "position") -> np.ndarray:
    """The values (frames, k) of one property of one animated path of a page's animation."""
    clip = next(a for a in animation["animations"] if a["path"] == path)["clip"]
    found = next(t for t in clip["tracks"] if t["name"] == f".{name}")
    values = np.frombuffer(found["values"].data, np.float32)
    return values.reshape(len(np.frombuffer(found["times"].data, np.float32)), -1)


def assert_drawn(path, min_px=200, min_ink=0.01):
    """A PNG that shows something: at least ``min_px`` pixels each way and ``min_ink`` of them not background.

    Fails on an empty figure (all white) or a blank canvas, which the PNG signature alone would let pass.
    """
    import matplotlib.image as mpimg

    image = mpimg.imread(str(path))
    assert image.ndim == 3 and min(image.shape[:2]) >= min_px, (path, image.shape)
    rgb = image[..., :3]
    background = np.median(rgb.reshape(-1, 3), axis=0)
    ink = np.mean(np.abs(rgb - background).sum(axis=2) > 0.1)
    assert ink >= min_ink, f"{path}: only {ink:.2%} of the pixels differ from the background"
    return ink
