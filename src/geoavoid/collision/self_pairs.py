"""Self-collision: which link pairs are checked (adjacent links, an SRDF's disabled pairs), and the static pairs.

A link pair touches by construction when the links share a frame or a joint,
or lie on two bodies one joint apart; ``auto`` checks every other pair. A
static pair (a fixed link and a fixed obstacle, or two rigidly attached
links) has a gap no joint can change.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ..exceptions import ModelError

if TYPE_CHECKING:
    from ..model import Robot
    from .pairs import PairModel


def srdf_disabled_pairs(path: str | Path) -> set[frozenset[str]]:
    """The body pairs an SRDF's ``<disable_collisions link1=... link2=...>`` elements disable.

    Raises:
        ModelError: When the file cannot be read or is not XML.
    """
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(str(path)).getroot()
    except (OSError, ET.ParseError) as err:
        raise ModelError(f"cannot read SRDF {str(path)!r}: {err}") from err
    return {frozenset((e.get("link1", ""), e.get("link2", ""))) for e in root.iter("disable_collisions")}


def _joints_of(robot: Robot, link) -> set[int]:  # noqa: ANN001 - a LinkSpec
    frames = robot.model.frames
    return {frames[robot.frame_id(f)].parentJoint for f in (link.frame_start, link.frame_end)}


def adjacent_links(robot: Robot, a: str, b: str) -> bool:
    """Whether links ``a`` and ``b`` touch by construction.

    They share an end frame, an end of one moves with the same joint as an
    end of the other (two capsules of one body, as a URDF's collision
    geometries often are), or each lies on one body and the two bodies are
    one joint apart (a URDF's parent and child links, whose collision
    geometries meet at that joint). Other neighbours are an SRDF's to disable
    (``robot.srdf``), or ``exclude``'s.
    """
    links = {lk.name: lk for lk in robot.links}
    la, lb = links[a], links[b]
    if {la.frame_start, la.frame_end} & {lb.frame_start, lb.frame_end}:
        return True
    ja, jb = _joints_of(robot, la), _joints_of(robot, lb)
    if ja & jb:
        return True
    if len(ja) != 1 or len(jb) != 1:  # a capsule spanning joints (D-H, hand-written): frames decide, as above
        return False
    parents = robot.model.parents  # two bodies one joint apart (a URDF's parent and child links): MoveIt's "Adjacent"
    (a_joint,), (b_joint,) = ja, jb
    return parents[b_joint] == a_joint or parents[a_joint] == b_joint


def self_collision_pairs(
    robot: Robot,
    pairs: str | Sequence[Sequence[str]] = "auto",
    exclude_adjacent: bool = True,
    exclude: Sequence[Sequence[str]] = (),
    disabled_bodies: set[frozenset[str]] | None = None,
) -> tuple[tuple[str, str], ...]:
    """The link pairs to check for self-collision.

    Args:
        robot: The robot and its capsule links.
        pairs: ``"auto"`` (every pair of distinct links) or a list of ``[link_a, link_b]``.
        exclude_adjacent: With ``"auto"``, drop the pairs that touch by
            construction (:func:`adjacent_links`). ``"auto"`` always drops the
            pairs of rigidly attached links (their gap cannot change).
        exclude: Pairs to drop, in either order.
        disabled_bodies: With ``"auto"``, drop the pairs whose links stand for
            two bodies that an SRDF disables (:func:`srdf_disabled_pairs`;
            a link stands for :attr:`~geoavoid.model.LinkSpec.body`), or that
            stand for the same body.

    Raises:
        ModelError: For an unknown link, or a pair naming one link twice.
    """
    names = robot.link_names
    index = {name: n for n, name in enumerate(names)}
    body = {lk.name: lk.body for lk in robot.links}

    def checked(pair: Sequence[str], what: str) -> tuple[str, str]:
        if len(pair) != 2:
            raise ModelError(f"{what}: a pair is two link names; got {list(pair)}")
        a, b = pair
        for name in (a, b):
            if name not in names:
                raise ModelError(f"{what}: unknown link {name!r}; links: {list(names)}")
        if a == b:
            raise ModelError(f"{what}: a pair names link {a!r} twice")
        return a, b

    def disabled(a: str, b: str) -> bool:
        if disabled_bodies is None:
            return False
        return body[a] == body[b] or frozenset((body[a], body[b])) in disabled_bodies

    dropped = {frozenset(checked(p, "exclude")) for p in exclude}
    if isinstance(pairs, str):
        if pairs != "auto":
            raise ModelError(f"pairs: expected 'auto' or a list of [link_a, link_b]; got {pairs!r}")
        chosen = [
            (a, b)
            for n, a in enumerate(names)
            for b in names[n + 1 :]
            if not (exclude_adjacent and adjacent_links(robot, a, b))
            and not disabled(a, b)
            and not robot.rigidly_attached(index[a], index[b])  # static: no joint changes their gap
        ]
    else:
        chosen = [checked(p, "pairs") for p in pairs]
        keys = [frozenset(p) for p in chosen]
        repeated = sorted({"-".join(p) for p, key in zip(chosen, keys, strict=True) if keys.count(key) > 1})
        if repeated:
            raise ModelError(f"pairs: repeated pairs {repeated}")
    return tuple(p for p in chosen if frozenset(p) not in dropped)


def static_pairs(pairs: PairModel, robot: Robot) -> tuple[str, ...]:
    """The pairs whose gap no joint can change.

    A link no joint moves against an obstacle that does not move, or two links
    moved by exactly the same joints (rigidly attached, see :meth:`Robot.rigidly_attached`).
    """
    moved = robot.link_support.any(axis=1)
    out = []
    for p, name in enumerate(pairs.names):
        a, b, o = int(pairs.link_index[p]), int(pairs.other_link[p]), int(pairs.obstacle_index[p])
        if o >= 0 and not moved[a] and not pairs.obstacles[o].motion.moving:
            out.append(name)
        elif b >= 0 and robot.rigidly_attached(a, b):
            out.append(name)
    return tuple(out)
