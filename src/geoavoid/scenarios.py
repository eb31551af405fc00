"""Seeded random scenarios of the Table 1 robot, and the modes the soak runs on them.

Scenario i of seed s draws from its own generator, ``default_rng([s, i])``:
a random posture (away from the stretched singularity; joint speeds limited
to 3 rad/s, which the QP modes respect), 1-3 random spheres and cylinders
placed near the links (clear of them at the start) and a random end-effector
velocity. ``experiments/soak.py`` and ``geoavoid sweep`` (``generator:
{kind: soak}``) run the same scenarios.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from .controllers.gradient_projection import GradientProjection
from .controllers.linalg import Damping
from .controllers.minimum_norm import MinimumNorm
from .controllers.qp import QPController, QPSettings
from .controllers.rows import DistanceRows
from .geometry import Cylinder, Sphere
from .scenario import Scenario

DAMPING = Damping("adaptive", 0.05, 0.05)
#: Joint speed limit [rad/s] given to the Table 1 robot, which has none: without
#: it the QP meets hard rows with joint speeds of 1,000 rad/s and more, where a
#: first-order row no longer predicts the next gap.
SPEED_LIMIT = 3.0


def controllers():
    """Every mode, as the soak runs them."""
    return [
        MinimumNorm("minimum_norm", DAMPING),
        GradientProjection("gradient_projection", 1.0, DAMPING),
        QPController("qp", QPSettings(solver="daqp", k=1.0)),
        QPController("qp_linearized", QPSettings(solver="daqp", k=0.01, rows=DistanceRows("linearized", 0.005, 0.1))),
        QPController("qp_damper", QPSettings(solver="daqp", k=0.01, rows=DistanceRows("damper", 0.005, 0.1, 0.05))),
    ]


def random_scenario(base: Scenario, rng: np.random.Generator, duration: float, index: int) -> Scenario:
    """A random posture, obstacles near the links (clear at the start) and a random task."""
    robot = base.robot
    while True:
        q0 = rng.uniform(-np.pi, np.pi, robot.nq)
        kin = robot.kinematics(q0)
        if np.linalg.svd(kin.J, compute_uv=False)[-1] > 0.05:
            break
    obstacles = []
    for k in range(rng.integers(1, 4)):
        link = rng.integers(len(robot.links))
        a, b = kin.segment_start[link], kin.segment_end[link]
        point = a + rng.uniform(0, 1) * (b - a)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        radius = rng.uniform(0.03, 0.1)
        for _ in range(50):
            clearance = rng.uniform(0.01, 0.08)
            centre = point + direction * (radius + robot.links[link].radius + clearance)
            if rng.uniform() < 0.5:
                obstacle = Sphere(f"sphere{k}", centre, radius)
            else:
                axis = rng.normal(size=3)
                axis *= rng.uniform(0.05, 0.2) / np.linalg.norm(axis)
                obstacle = Cylinder(f"cylinder{k}", centre - axis, centre + axis, radius)
            trial_weights = np.ones(len(robot.links) * (len(obstacles) + 1))
            trial_potential = replace(base.potential, weights=trial_weights)
            trial = Scenario("trial", robot, (*obstacles, obstacle), q0, base.task, trial_potential, base.dt, duration)
            if trial.pairs.evaluate(kin).gap.min() > 0.01:
                obstacles.append(obstacle)
                break
    velocity = np.concatenate([rng.normal(size=3) * 0.03, np.zeros(3)])
    weights = np.ones(len(robot.links) * len(obstacles))
    return Scenario(
        f"soak{index}",
        robot,
        tuple(obstacles),
        q0,
        replace(base.task, velocity=velocity),
        replace(base.potential, weights=weights),
        base.dt,
        duration,
    )




def soak_base(threshold: float | None = None, kp: float | None = None) -> Scenario:
    """The paper's Section III scenario with the soak's speed limit (and lambda [m] or kp [m^-2] replaced)."""
    from .config import build_scenario, load_config

    path = Path(__file__).parent / "data" / "paper_simulation.yaml"  # a copy of configs/ (a test keeps them equal)
    base = build_scenario(load_config(path), path)
    base.robot.qdot_max[:] = SPEED_LIMIT
    if threshold is not None or kp is not None:
        base = replace(base, potential=replace(
            base.potential, threshold=threshold or base.potential.threshold, kp=kp or base.potential.kp
        ))  # fmt: skip
    return base


def soak_scenario(base: Scenario, seed: int, index: int, duration: float) -> Scenario:
    """Scenario ``index`` of ``seed``: the same whichever run, process or machine draws it."""
    return random_scenario(base, np.random.default_rng([seed, index]), duration, index)


def _cone(axis: np.ndarray, half_angle: float, rng: np.random.Generator) -> np.ndarray:
    """A unit vector uniform on the spherical cap of ``half_angle`` [rad] around ``axis``."""
    from .geometry.base import perpendicular_basis

    z = axis / np.linalg.norm(axis)
    x, y = perpendicular_basis(z)
    cos_t = rng.uniform(np.cos(half_angle), 1.0)
    phi = rng.uniform(0.0, 2 * np.pi)
    sin_t = np.sqrt(max(0.0, 1.0 - cos_t**2))
    return sin_t * np.cos(phi) * x + sin_t * np.sin(phi) * y + cos_t * z


def moving_spheres_family(base: dict, n: int, seed: int, jitter: float, speed: tuple[float, float],
                          cone_deg: float) -> list[dict]:  # fmt: skip
    """``n`` seeded variations of a run config's moving spheres, as sweep variations (``obstacles[i].*`` values).

    Scene i draws from ``default_rng([seed, i])``: for each sphere of ``base``
    with a ``motion.velocity``, its centre moved by a uniform offset in
    ``[-jitter, jitter]`` per axis, a speed uniform in ``speed`` and a direction
    uniform within ``cone_deg`` of its base velocity's (lengths in the base's unit).

    Raises:
        ValueError: When the base config has no sphere with a constant velocity.
    """
    movers = [i for i, ob in enumerate(base.get("obstacles") or []) if ob.get("type") == "sphere"
              and isinstance(ob.get("motion"), dict) and "velocity" in ob["motion"]]  # fmt: skip
    if not movers:
        raise ValueError("the base config has no sphere with motion: {velocity: ...} to vary")
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        values: dict = {}
        for o in movers:
            ob = base["obstacles"][o]
            centre = np.asarray(ob["center"], dtype=float) + rng.uniform(-jitter, jitter, 3)
            direction = _cone(np.asarray(ob["motion"]["velocity"], dtype=float), np.radians(cone_deg), rng)
            velocity = rng.uniform(*speed) * direction
            values[f"obstacles[{o}].center"] = [round(float(v), 6) for v in centre]
            values[f"obstacles[{o}].motion.velocity"] = [round(float(v), 6) for v in velocity]
        out.append(values)
    return out

