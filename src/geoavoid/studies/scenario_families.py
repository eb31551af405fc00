"""Seeded random scenarios of the Table 1 robot, and the modes the soak runs on them.

Scenario i of seed s draws from its own generator, ``default_rng([s, i])``:
a random posture (away from the stretched singularity; joint speeds limited
to 3 rad/s, which the QP modes respect), 1-3 random spheres and cylinders
placed near the links (clear of them at the start) and a random end-effector
velocity. ``experiments/soak.py`` and ``geoavoid sweep`` (``generator:
{kind: soak}``) run the same scenarios.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..controllers.gradient_projection import GradientProjection
from ..controllers.linalg import Damping
from ..controllers.minimum_norm import MinimumNorm
from ..controllers.qp import QPController, QPSettings
from ..geometry import Cylinder, Sphere
from ..limits.distance_rows import DistanceRows
from ..model import Robot
from ..scenario import Scenario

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
            if trial.pairs.evaluate(kin, gradients=False).gap.min() > 0.01:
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
    from ..config import build_scenario, load_config

    path = Path(__file__).parents[1] / "data" / "paper_simulation.yaml"  # a copy of configs/ (a test keeps them equal)
    base = build_scenario(load_config(path), path)
    base = replace(base, robot=base.robot.with_limits(velocity=np.full(base.robot.nv, SPEED_LIMIT)))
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
    from ..geometry.base import perpendicular_basis

    z = axis / np.linalg.norm(axis)
    x, y = perpendicular_basis(z)
    cos_t = rng.uniform(np.cos(half_angle), 1.0)
    phi = rng.uniform(0.0, 2 * np.pi)
    sin_t = np.sqrt(max(0.0, 1.0 - cos_t**2))
    return sin_t * np.cos(phi) * x + sin_t * np.sin(phi) * y + cos_t * z


def fixed_points(robot: Robot, samples: int = 64, seed: int = 0, tolerance: float = 1e-9) -> list[FixedPoint]:
    """Points of the links that no joint moves.

    For each link, the points of its segment (21 along it) at the same place,
    within ``tolerance`` [m], in ``samples`` random configurations within the limits.
    A sphere whose centre comes closer to such a point than the two radii
    touches that link whatever any controller does: the capsule contains the
    ball of its radius around every point of its segment. On the Panda, the
    base capsule along joint 1's axis and the centre of the shoulder capsule.
    """
    from .acm import random_configurations

    qs = random_configurations(robot, samples, seed)
    starts, ends = [], []
    for q in qs:
        state = robot.kinematics(q)
        starts.append(state.segment_start)
        ends.append(state.segment_end)
    a, b = np.array(starts), np.array(ends)  # (samples, L, 3)
    out = []
    for i, link in enumerate(robot.links):
        for s in np.linspace(0.0, 1.0, 21):
            p = a[:, i] + s * (b[:, i] - a[:, i])
            if np.max(np.linalg.norm(p - p[0], axis=1)) <= tolerance:
                out.append(FixedPoint(link.name, p[0].copy(), float(link.radius)))
    return out


class FixedPoint(NamedTuple):
    """A point [m] of link ``link`` (capsule radius ``radius`` [m]) that stays where it is in every configuration."""

    link: str
    point: np.ndarray
    radius: float


def unavoidable_contact(centre: np.ndarray, velocity: np.ndarray, radius: float, duration: float,
                        points: Sequence[FixedPoint]) -> tuple[str, float, float] | None:  # fmt: skip
    """(link, time [s], overlap [m]) of a sphere's deepest certain contact with a link, or None.

    The sphere (``radius`` [m]) moves from ``centre`` [m] at ``velocity``
    [m/s] over ``[0, duration]``; the links are those of ``points``.
    The overlap is a lower bound on what any controller gets: the gap of that
    link is at most ``|c(t) - p| - r_link - r`` at every time t.
    """
    worst = None
    for fp in points:
        rel = centre - fp.point
        vv = float(velocity @ velocity)
        t = 0.0 if vv == 0.0 else float(np.clip(-(rel @ velocity) / vv, 0.0, duration))
        overlap = fp.radius + radius - float(np.linalg.norm(rel + velocity * t))
        if overlap > 0 and (worst is None or overlap > worst[2]):
            worst = (fp.link, t, overlap)
    return worst


#: How many draws a scene of the family gets before the generator gives up on finding an avoidable one.
MAX_DRAWS = 100


class Family(NamedTuple):
    """The variations of :func:`moving_spheres_family` and the draws it rejected."""

    runs: list[dict]
    #: (scene, draw, sphere, link, time [s], overlap [m]) of each rejected draw.
    rejected: list[tuple[int, int, str, str, float, float]]


def moving_spheres_family(base: dict, n: int, seed: int, jitter: float, speed: tuple[float, float],
                          cone_deg: float, fixed: Sequence[FixedPoint] = (), scale: float = 1.0,
                          duration: float = 0.0) -> Family:  # fmt: skip
    """``n`` seeded variations of a run config's moving spheres, as sweep variations (``obstacles[i].*`` values).

    Scene i draws from ``default_rng([seed, i])``: for each sphere of ``base``
    with a ``motion.velocity``, its centre moved by a uniform offset in
    ``[-jitter, jitter]`` per axis, a speed uniform in ``speed`` and a direction
    uniform within ``cone_deg`` of its base velocity's (lengths in the base's unit).

    With ``fixed`` (the robot's :func:`fixed_points`, in m; ``scale`` [m per
    base unit], ``duration`` [s]), a draw in which a sphere certainly touches
    a link (:func:`unavoidable_contact`: no controller can avoid it) is
    rejected and scene i draws again from ``default_rng([seed, i, k])``,
    k = 1, 2, ...; the rejected draws are returned with the reason.

    Raises:
        ValueError: When the base config has no sphere with a constant velocity,
            or a scene finds no avoidable draw in :data:`MAX_DRAWS`.
    """
    movers = [i for i, ob in enumerate(base.get("obstacles") or []) if ob.get("type") == "sphere"
              and isinstance(ob.get("motion"), dict) and "velocity" in ob["motion"]]  # fmt: skip
    if not movers:
        raise ValueError("the base config has no sphere with motion: {velocity: ...} to vary")
    out: list[dict] = []
    rejected: list[tuple[int, int, str, str, float, float]] = []
    for i in range(n):
        for k in range(MAX_DRAWS):
            rng = np.random.default_rng([seed, i] if k == 0 else [seed, i, k])
            values: dict = {}
            contact = None
            for o in movers:
                ob = base["obstacles"][o]
                centre = np.asarray(ob["center"], dtype=float) + rng.uniform(-jitter, jitter, 3)
                direction = _cone(np.asarray(ob["motion"]["velocity"], dtype=float), np.radians(cone_deg), rng)
                velocity = rng.uniform(*speed) * direction
                values[f"obstacles[{o}].center"] = [round(float(v), 6) for v in centre]
                values[f"obstacles[{o}].motion.velocity"] = [round(float(v), 6) for v in velocity]
                hit = unavoidable_contact(np.array(values[f"obstacles[{o}].center"]) * scale,
                                          np.array(values[f"obstacles[{o}].motion.velocity"]) * scale,
                                          float(ob["radius"]) * scale, duration, fixed)  # fmt: skip
                if hit is not None and contact is None:
                    contact = (str(ob.get("name", f"obstacles[{o}]")), *hit)
            if contact is None:
                out.append(values)
                break
            rejected.append((i, k, *contact))
        else:
            raise ValueError(f"scene {i}: no draw of {MAX_DRAWS} is avoidable (a sphere always crosses a link that "
                             "no joint moves); lower jitter or change the base's spheres")  # fmt: skip
    return Family(out, rejected)
