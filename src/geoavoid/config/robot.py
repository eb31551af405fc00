r"""The ``robot:`` block: D-H or URDF, capsule links, joint limits, self pairs; and the SI robot it builds.

Lengths are in the file's ``units`` (``scale`` -> [m]); D-H angles in ``angle_unit``; joint values in [rad].
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import BeforeValidator, Discriminator, Field, Tag, model_validator

from ..collision.self_pairs import self_collision_pairs, srdf_disabled_pairs
from ..exceptions import ConfigError, GeoavoidError, ModelError, UnknownFrame
from ..model import DHRow, LinkSpec, Robot
from ..schema import LENGTH_SCALE, Angle, Name, NonNegative, Positive, StrictModel, Vec3
from .paths import resolve_urdf

_Model = StrictModel


class DHConfig(_Model):
    """A D-H table; each row is ``[theta, alpha, d, a]``."""

    convention: Literal["standard", "modified"] = "standard"
    theta: Literal["home", "offset"] = "home"
    angle_unit: Literal["deg", "rad"] = "deg"
    rows: Annotated[list[Annotated[list[float], Field(min_length=4, max_length=4)]], Field(min_length=1)]


class URDFConfig(_Model):
    """A URDF file; ``example-robot-data:<path>`` resolves inside that package."""

    path: Annotated[str, Field(min_length=1)]
    locked_joints: list[str] = []
    root_joint: Literal["fixed", "planar", "free_flyer"] = "fixed"  # the base: fixed, mobile (x, y, yaw) or floating


class LinkEndConfig(_Model):
    """A point of a body: ``offset`` [length] in the axes of ``frame``, from its origin."""

    frame: Name
    offset: Vec3 = [0.0, 0.0, 0.0]


class LinkConfig(_Model):
    """A capsule link between two points: frame names, or ``{frame, offset}``."""

    tag: ClassVar[str] = "link"
    name: Name
    start: Union[Name, LinkEndConfig]
    end: Union[Name, LinkEndConfig]
    radius: Positive
    weight: NonNegative = 1.0
    body: Name | None = None  # the URDF link it stands for in an SRDF (default: its start frame's body)


class FitConfig(_Model):
    """``fit: {capsules: k}``: k capsules per URDF link, slabs along its meshes' principal axis."""

    capsules: Annotated[int, Field(ge=1, le=8)]


class URDFCollisionLinksConfig(_Model):
    """``{from_urdf_collision: true}``: every capsule, cylinder and sphere collision geometry of the URDF.

    Each becomes a link of ``weight`` named after its geometry
    (:func:`geoavoid.model.urdf_collision_links`).
    """

    tag: ClassVar[str] = "from_urdf_collision"
    from_urdf_collision: Literal[True]
    weight: NonNegative = 1.0
    fit: Union[Literal["capsule"], FitConfig, None] = None  # capsules fitted to each link's meshes and boxes

    @property
    def capsules_per_link(self) -> int:
        """How many capsules ``fit`` asks for per URDF link (0: meshes and boxes are skipped)."""
        if self.fit is None:
            return 0
        return 1 if self.fit == "capsule" else self.fit.capsules


def _link_kind(value: Any) -> str:
    return "from_urdf_collision" if isinstance(value, dict) and "from_urdf_collision" in value else "link"


LinkEntry = Annotated[
    Union[Annotated[LinkConfig, Tag("link")], Annotated[URDFCollisionLinksConfig, Tag("from_urdf_collision")]],
    Discriminator(_link_kind),
]


class JointLimits(_Model):
    """Joint limits [rad], [rad/s]; each list has one entry per joint."""

    lower: list[Angle] | None = None
    upper: list[Angle] | None = None
    velocity: list[Positive] | None = None
    acceleration: list[Positive] | None = None  # [rad/s^2]: bounds the change of a QP's command per step


LinkPair = Annotated[list[Name], Field(min_length=2, max_length=2)]


class SelfPairConfig(_Model):
    """One self pair with its own weight: ``{links: [a, b], weight: w}``."""

    links: LinkPair
    weight: NonNegative


def _auto_or_pairs(value: Any) -> Any:
    """``"auto"`` or a non-empty list of two-name lists, with a message that says which was meant."""
    if isinstance(value, str) and value != "auto":
        raise ValueError("expected 'auto' or a list of [link_a, link_b]")
    if isinstance(value, list):
        for k, pair in enumerate(value):
            if not (isinstance(pair, list) and len(pair) == 2):
                got = f"{len(pair)} names" if isinstance(pair, list) else repr(pair)
                raise ValueError(f"pair {k}: expected two link names [link_a, link_b], not {got}")
    return value


class SelfCollisionConfig(_Model):
    """Link-link pairs: ``auto`` (every pair of links, minus adjacent ones and ``exclude``) or a list."""

    pairs: Annotated[
        Union[Literal["auto"], Annotated[list[LinkPair], Field(min_length=1)]], BeforeValidator(_auto_or_pairs)
    ] = "auto"
    exclude_adjacent: bool = True
    exclude: list[LinkPair] = []
    weights: list[SelfPairConfig] = []  # a pair's own weight instead of the product of its links' weights


class RobotConfig(_Model):
    """Exactly one of ``dh`` and ``urdf``, the capsule links and the end effector."""

    dh: DHConfig | None = None
    urdf: URDFConfig | None = None
    srdf: Annotated[str, Field(min_length=1)] | None = None  # drops the pairs it disables from self_collision auto
    end_effector: Name | None = None
    links: Annotated[list[LinkEntry], Field(min_length=1)]
    joint_limits: JointLimits | None = None
    self_collision: SelfCollisionConfig | None = None

    @model_validator(mode="after")
    def _one_source(self) -> RobotConfig:
        if (self.dh is None) == (self.urdf is None):
            raise ValueError("expected exactly one of 'dh' and 'urdf'")
        if self.dh is not None and any(isinstance(lk, URDFCollisionLinksConfig) for lk in self.links):
            raise ValueError("links: from_urdf_collision needs a 'urdf' robot")
        return self


# ---------------------------------------------------------------- building


def check_length(file: str | Path, key: str, values: list[float] | None, n: int) -> None:
    """A ConfigError at ``key`` unless ``values`` (if given) has ``n`` entries, one per joint."""
    if values is not None and len(values) != n:
        raise ConfigError(str(file), key, f"expected {n} values (one per joint); got {len(values)}")


def _link_end(end: str | LinkEndConfig, scale: float) -> tuple[str, tuple[float, float, float]]:
    """(frame, offset [m]) of a link end."""
    if isinstance(end, str):
        return end, (0.0, 0.0, 0.0)
    return end.frame, tuple(float(v) * scale for v in end.offset)  # type: ignore[return-value]


def build_robot(rc: RobotConfig, units: str, path: str | Path) -> Robot:
    """The :class:`Robot` of a ``robot:`` block, in SI units (``units``: the file's, ``m`` or ``mm``)."""
    scale = LENGTH_SCALE[units]
    links = []
    for lk in rc.links:
        if not isinstance(lk, LinkConfig):
            continue
        (start, start_offset), (end, end_offset) = _link_end(lk.start, scale), _link_end(lk.end, scale)
        links.append(LinkSpec(lk.name, start, end, lk.radius * scale, start_offset, end_offset, lk.body))
    try:
        if rc.dh is not None:
            dh = rc.dh
            n = len(dh.rows)
            limits = rc.joint_limits or JointLimits()
            check_length(path, "robot.joint_limits.lower", limits.lower, n)
            check_length(path, "robot.joint_limits.upper", limits.upper, n)
            check_length(path, "robot.joint_limits.velocity", limits.velocity, n)
            check_length(path, "robot.joint_limits.acceleration", limits.acceleration, n)
            to_rad = math.pi / 180.0 if dh.angle_unit == "deg" else 1.0
            rows = [DHRow(th * to_rad, al * to_rad, d * scale, a * scale) for th, al, d, a in dh.rows]
            robot = Robot.from_dh(
                rows,
                links,
                rc.end_effector,
                dh.convention,
                dh.theta,
                limits.lower,
                limits.upper,
                limits.velocity,
            )
            return _limited(robot, path, acceleration=limits.acceleration)
        assert rc.urdf is not None
        urdf = resolve_urdf(rc.urdf.path, path)
        if not urdf.is_file():
            raise ConfigError(str(path), "robot.urdf.path", f"file {str(urdf)!r} not found")
        entries = [lk for lk in rc.links if isinstance(lk, URDFCollisionLinksConfig)]
        fit = max([lk.capsules_per_link for lk in entries], default=0)
        robot = Robot.from_urdf(urdf, links, rc.end_effector, rc.urdf.locked_joints, root_joint=rc.urdf.root_joint,
                                collision_capsules=bool(entries), fit=fit)  # fmt: skip
        if not robot.links:
            found = ", ".join(f"{n} {k} geometries" for k, n in sorted(robot.collision_kinds.items())) or "no geometry"
            key = f"robot.links[{rc.links.index(entries[0])}]" if entries else "robot.links"
            raise ConfigError(str(path), key, f"from_urdf_collision found no capsule, cylinder or sphere ({found}); "
                              "add fit: capsule to fit capsules to the meshes, or write the links")  # fmt: skip
        limits = rc.joint_limits or JointLimits()
        for key, values, n in (("lower", limits.lower, robot.nq), ("upper", limits.upper, robot.nq),
                               ("velocity", limits.velocity, robot.nv),
                               ("acceleration", limits.acceleration, robot.nv)):  # fmt: skip
            check_length(path, f"robot.joint_limits.{key}", values, n)
        return _limited(robot, path, limits.lower, limits.upper, limits.velocity, limits.acceleration)
    except UnknownFrame as err:
        keys = [f"robot.links[{i}].{end}" for i, lk in enumerate(rc.links) for end in ("start", "end")
                if isinstance(lk, LinkConfig) and _frame_of(getattr(lk, end)) == err.frame]  # fmt: skip
        if rc.end_effector == err.frame:
            keys.append("robot.end_effector")
        raise ConfigError(str(path), keys[0] if keys else "robot", str(err)) from err
    except GeoavoidError as err:
        if isinstance(err, ConfigError):
            raise
        raise ConfigError(str(path), "robot", str(err)) from err


def _limited(robot: Robot, path: str | Path, *limits: Any, **named: Any) -> Robot:
    """``robot.with_limits(...)``, its error reported at ``robot.joint_limits``."""
    try:
        return robot.with_limits(*limits, **named)
    except ModelError as err:
        raise ConfigError(str(path), "robot.joint_limits", str(err)) from err


def _frame_of(end: str | LinkEndConfig | None) -> str | None:
    return end.frame if isinstance(end, LinkEndConfig) else end


def build_self_pairs(rc: RobotConfig, robot: Robot, path: str | Path) -> tuple[tuple[str, str], ...]:
    """The self-collision pairs of ``robot.self_collision`` (none without that block)."""
    sc = rc.self_collision
    if sc is None:
        return ()
    disabled = None
    if rc.srdf is not None:
        srdf = resolve_urdf(rc.srdf, path)
        if not srdf.is_file():
            raise ConfigError(str(path), "robot.srdf", f"file {str(srdf)!r} not found")
        try:
            disabled = srdf_disabled_pairs(srdf)
        except GeoavoidError as err:
            raise ConfigError(str(path), "robot.srdf", str(err)) from err
    try:
        return self_collision_pairs(robot, sc.pairs, sc.exclude_adjacent, sc.exclude, disabled)
    except GeoavoidError as err:
        raise ConfigError(str(path), "robot.self_collision", str(err)) from err


def _link_weights(rc: RobotConfig, robot: Robot) -> dict[str, float]:
    """Each link's weight: its own, or its ``from_urdf_collision`` entry's for the URDF's capsules."""
    own = {lk.name: lk.weight for lk in rc.links if isinstance(lk, LinkConfig)}
    urdf = [lk.weight for lk in rc.links if isinstance(lk, URDFCollisionLinksConfig)]
    return {name: own.get(name, urdf[0] if urdf else 1.0) for name in robot.link_names}


def potential_weights(
    rc: RobotConfig, robot: Robot, self_pairs: tuple[tuple[str, str], ...], path: str | Path
) -> tuple[dict[str, float], dict[tuple[str, str], float]]:
    """The potential's weights (eq. 17b) by link, and the self pairs' own (``robot.self_collision.weights``).

    The scenario spreads them over its pairs: a link's weight for its pairs
    with obstacles, the product of both links' for a self pair without its own.
    """
    own: dict[tuple[str, str], float] = {}
    sc = rc.self_collision
    for j, pw in enumerate(sc.weights if sc is not None else []):
        if frozenset(pw.links) not in {frozenset(p) for p in self_pairs}:
            raise ConfigError(
                str(path), f"robot.self_collision.weights[{j}].links",
                f"{pw.links} is not a self pair; self pairs: {[list(p) for p in self_pairs]}",
            )  # fmt: skip
        own[(pw.links[0], pw.links[1])] = pw.weight
    return _link_weights(rc, robot), own
