"""An allowed-collision matrix for self-collision, computed as MoveIt's setup assistant does, written as SRDF.

Over the bodies the capsule links stand for (:attr:`~geoavoid.model.LinkSpec.body`),
a pair of bodies is disabled, with MoveIt's reason, when it is

* ``Adjacent``: two of their capsules touch by construction
  (:func:`~geoavoid.collision.self_pairs.adjacent_links`: a shared frame or joint);
* ``Default``: in collision (a capsule gap <= 0) at the config's initial pose;
* ``Always``: in collision in every random configuration;
* ``Never``: in collision in none of them.

The random configurations are drawn uniformly within the joint limits
(``pinocchio.randomConfiguration``; joints without limits in [-pi, pi], a
mobile base at its neutral pose, which does not change self-collision). The
gaps are geoavoid's exact capsule-capsule distances. ``robot.srdf`` reads the
file back: with ``self_collision: {pairs: auto}``, the disabled body pairs are
left out.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..collision.pairs import PairModel
from ..collision.self_pairs import adjacent_links
from ..model import Robot

REASONS = ("Adjacent", "Default", "Always", "Never")


class DisabledPair(NamedTuple):
    """One ``<disable_collisions>`` entry: two bodies and MoveIt's reason."""

    body1: str
    body2: str
    reason: str


def random_configurations(robot: Robot, n: int, seed: int = 0) -> np.ndarray:
    """``n`` configurations (n, nq) uniform within the joint limits; unlimited joints in [-pi, pi], bases neutral."""
    model = robot.model
    lower, upper = np.maximum(robot.q_min, -np.pi), np.minimum(robot.q_max, np.pi)
    neutral = pin.neutral(model)
    base = np.zeros(model.nq, dtype=bool)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq != 1:  # planar, free-flyer, spherical, continuous: their neutral pose
            base[joint.idx_q : joint.idx_q + joint.nq] = True
    rng = np.random.default_rng(seed)
    q = lower + rng.uniform(0.0, 1.0, (n, model.nq)) * (upper - lower)
    q[:, base] = neutral[base]
    return q


def allowed_collisions(robot: Robot, q_default: np.ndarray, samples: int = 10_000, seed: int = 0) -> list[DisabledPair]:
    """The body pairs to disable (module docstring), in the order of the links."""
    names = robot.link_names
    body = [lk.body or lk.name for lk in robot.links]
    capsule_pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]
                     if body[names.index(a)] != body[names.index(b)]]  # fmt: skip
    if not capsule_pairs:
        return []
    pairs = PairModel(robot, (), capsule_pairs)
    of_pair = [frozenset((body[names.index(a)], body[names.index(b)])) for a, b in capsule_pairs]
    keys = list(dict.fromkeys(of_pair))  # the body pairs, in order
    column = {key: [p for p, k in enumerate(of_pair) if k == key] for key in keys}

    def colliding(q: np.ndarray) -> dict[frozenset[str], bool]:
        gap = pairs.evaluate(robot.kinematics(q), gradients=False).gap
        return {key: bool(np.any(gap[column[key]] <= 0.0)) for key in keys}

    at_default = colliding(np.asarray(q_default, dtype=float))
    hits = dict.fromkeys(keys, 0)
    for q in random_configurations(robot, samples, seed):
        for key, hit in colliding(q).items():
            hits[key] += hit
    out = []
    for key in keys:
        a, b = sorted(key, key=lambda name: body.index(name))
        adjacent = any(adjacent_links(robot, capsule_pairs[p][0], capsule_pairs[p][1]) for p in column[key])
        if adjacent:
            reason = "Adjacent"
        elif at_default[key]:
            reason = "Default"
        elif hits[key] == samples:
            reason = "Always"
        elif hits[key] == 0:
            reason = "Never"
        else:
            continue
        out.append(DisabledPair(a, b, reason))
    return out


def srdf_text(robot_name: str, disabled: Sequence[DisabledPair], samples: int, seed: int) -> str:
    """The SRDF of ``disabled``: one ``<disable_collisions link1 link2 reason>`` per body pair."""
    root = ET.Element("robot", {"name": robot_name})
    root.append(ET.Comment(f" geoavoid acm: {samples} random configurations (seed {seed}); reasons as MoveIt's "
                           "setup assistant: Adjacent, Default, Always, Never "))  # fmt: skip
    for entry in disabled:
        ET.SubElement(root, "disable_collisions", {"link1": entry.body1, "link2": entry.body2, "reason": entry.reason})
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def acm_summary(disabled: Sequence[DisabledPair], n_bodies: int) -> str:
    """One line: how many body pairs are disabled for each reason, of how many."""
    total = n_bodies * (n_bodies - 1) // 2
    counts = ", ".join(f"{sum(1 for d in disabled if d.reason == r)} {r}" for r in REASONS)
    return f"{len(disabled)} of {total} body pairs disabled ({counts}); {total - len(disabled)} kept"


def write_srdf(path: str | Path, text: str) -> Path:
    """Write the SRDF text to ``path`` (its folder created) and return it."""
    from ..files import write_text

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text(out, text)
    return out
