r"""YAML configuration: schema, validation with one-line errors, and unit conversion.

A config file is validated by the pydantic models below (strict types, no
unknown keys, finite numbers), then turned into SI objects by
:func:`build_scenario` and :func:`build_controllers`. Every error is a
:class:`~geoavoid.exceptions.ConfigError` naming the file, the key path and
what was expected.

Units: ``units: mm`` (or ``m``) applies to every length (D-H d and a, link
and obstacle radii, points, thresholds), to the linear part of the task
velocity, and to :math:`k_p` [length^-2]. Angles of the D-H table are in
``angle_unit`` (``deg`` or ``rad``); joint vectors are in [rad] and may be
written as expressions of ``pi`` (``"9*pi/10"``). The gain :math:`k` is in
[rad^2/s], the feedback gain in [1/s], damping in the units of J's singular
values (SI), whatever ``units`` says.
"""

from __future__ import annotations

import difflib
import math
import reprlib
import types
import typing
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Union

import numpy as np
import pinocchio as pin
from pydantic import BaseModel, BeforeValidator, Discriminator, Field, Tag, ValidationError, model_validator
from ruamel.yaml import YAML, YAMLError
from ruamel.yaml.constructor import DuplicateKeyError

from .collision import self_collision_pairs, srdf_disabled_pairs, static_pairs
from .controllers.base import Controller
from .controllers.gradient_projection import GradientProjection
from .controllers.linalg import Damping
from .controllers.minimum_norm import MinimumNorm
from .controllers.qp import DistanceRows, QPController, QPSettings
from .exceptions import ConfigError, GeoavoidError, ModelError, SolverError, UnknownFrame
from .geometry import registry
from .geometry.motion import MotionConfig, Static
from .geometry.shapes import Obstacle
from .potential import QuadraticPotential
from .robot import DHRow, LinkSpec, Robot
from .scenario import Scenario
from .schema import Angle, AngleVec3, Name, NonNegative, Positive, PositiveInt, StrictModel, Vec3, Vec6, parse_angle
from .solvers import check_settings, check_solver
from .task import EndEffectorVelocityTask
from .tasks import (
    CentreOfMassTask,
    FrameTask,
    OrientationTask,
    PositionTask,
    PostureTask,
    Task,
    TaskStack,
    Trajectory,
)

__all__ = [
    "ExperimentConfig",
    "build_controllers",
    "build_scenario",
    "load_config",
    "load_scenario",
    "parse_angle",
    "read_yaml",
    "validate",
]

LENGTH_SCALE = {"m": 1.0, "mm": 1e-3}

_Model = StrictModel


# ---------------------------------------------------------------- robot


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
    (:func:`geoavoid.robot.urdf_collision_links`).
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


# ---------------------------------------------------------------- obstacles


# Each kind's config model lives in its shape module (geoavoid.geometry.<kind>); the registry lists them.
ObstacleConfig = Annotated[Union[registry.CONFIG_MODELS], Field(discriminator="type")]  # type: ignore[valid-type]


# ---------------------------------------------------------------- task, potential


class OscillationConfig(_Model):
    """A moving target: ``amplitude`` [length] of a sinusoid of ``frequency`` [Hz] on the position."""

    amplitude: Vec3
    frequency: Positive


class TaskConfig(_Model):
    """The end-effector motion and the timing of the run."""

    initial_joints: list[Angle] | None = None
    velocity: Vec6
    oscillation: OscillationConfig | None = None
    feedback_gain: NonNegative = 0.0
    dt: Positive
    duration: Positive


class SimulationConfig(_Model):
    """Timing of a ``tasks:`` run: ``dt`` and ``duration`` [s], and the initial joints."""

    initial_joints: list[Angle] | None = None
    dt: Positive
    duration: Positive


class TargetConfig(_Model):
    """A fixed desired pose: ``position`` [length] in the base frame, ``rpy`` [rad] (roll, pitch, yaw)."""

    position: Vec3 | None = None
    rpy: AngleVec3 | None = None


class _TaskConfigBase(_Model):
    name: Name
    priority: PositiveInt = 1
    weight: Positive = 1.0
    hard: bool = False
    feedback_gain: NonNegative = 0.0

    @model_validator(mode="after")
    def _target_needs_gain(self) -> _TaskConfigBase:
        if getattr(self, "target", None) is not None and self.feedback_gain == 0:
            raise ValueError("a target is reached through feedback; expected feedback_gain > 0 [1/s]")
        return self


Spatial = Literal["x", "y", "z", "rx", "ry", "rz"]
Linear = Literal["x", "y", "z"]
Angular = Literal["rx", "ry", "rz"]


class FrameTaskConfig(_TaskConfigBase):
    """6-D pose of ``frame`` (default ``robot.end_effector``): ``velocity`` [length/s, rad/s] or a target."""

    kind: Literal["frame"]
    frame: Name | None = None
    velocity: Vec6 = [0.0] * 6
    oscillation: OscillationConfig | None = None
    target: TargetConfig | None = None
    components: Annotated[list[Spatial], Field(min_length=1)] | None = None


class PositionTaskConfig(_TaskConfigBase):
    """Position of ``frame``'s origin: ``velocity`` [length/s] or ``target.position``."""

    kind: Literal["position"]
    frame: Name | None = None
    velocity: Vec3 = [0.0] * 3
    oscillation: OscillationConfig | None = None
    target: TargetConfig | None = None
    components: Annotated[list[Linear], Field(min_length=1)] | None = None


class OrientationTaskConfig(_TaskConfigBase):
    """Orientation of ``frame``: ``angular_velocity`` [rad/s] or ``target.rpy``."""

    kind: Literal["orientation"]
    frame: Name | None = None
    angular_velocity: Vec3 = [0.0] * 3
    target: TargetConfig | None = None
    components: Annotated[list[Angular], Field(min_length=1)] | None = None


class PostureTaskConfig(_TaskConfigBase):
    """Joints (default all) held at their initial values or driven to ``target`` {joint: value [rad]}."""

    kind: Literal["posture"]
    joints: Annotated[list[Name], Field(min_length=1)] | None = None
    target: dict[str, Angle] | None = None
    feedback_gain: NonNegative = 1.0


class CentreOfMassTaskConfig(_TaskConfigBase):
    """The centre of mass: ``velocity`` [length/s] or ``target.position``; needs a model with inertias."""

    kind: Literal["centre_of_mass"]
    velocity: Vec3 = [0.0] * 3
    oscillation: OscillationConfig | None = None
    target: TargetConfig | None = None
    components: Annotated[list[Linear], Field(min_length=1)] | None = None


TaskEntryConfig = Annotated[
    Union[FrameTaskConfig, PositionTaskConfig, OrientationTaskConfig, PostureTaskConfig, CentreOfMassTaskConfig],
    Field(discriminator="kind"),
]


class PotentialConfig(_Model):
    """Eq. 16: ``kp`` [length^-2], ``threshold`` lambda [length]."""

    kp: Positive
    threshold: Positive
    threshold_on: Literal["gap", "centre"] = "gap"


class ObstaclesFromConfig(_Model):
    """A scene URDF whose collision elements become obstacles (:mod:`geoavoid.geometry.scene_urdf`).

    ``urdf``: the file (relative to the config, or ``example-robot-data:<path>``);
    ``position`` [length] and ``rpy`` [rad]: where its root goes in the world;
    ``motion``: one motion for every obstacle of the scene.
    """

    urdf: Annotated[str, Field(min_length=1)]
    position: Vec3 = [0.0, 0.0, 0.0]
    rpy: AngleVec3 = [0.0, 0.0, 0.0]
    motion: MotionConfig | None = None


class BroadPhaseConfig(_Model):
    """Cull far pairs: ``margin`` [length], or ``auto``, the largest distance a step reads.

    A pair whose bounding balls are farther apart than the margin records a
    lower bound of its gap instead of the exact value; every pair within it
    is exact. The margin must be at least lambda and every controller's
    ``influence_distance``, so that nothing a step reads changes.
    """

    margin: Union[Positive, Literal["auto"]] = "auto"


# ---------------------------------------------------------------- controllers


class DampingConfig(_Model):
    """Damped least squares: ``none``, ``constant`` (mu) or ``adaptive`` (mu, epsilon)."""

    method: Literal["none", "constant", "adaptive"] = "none"
    mu: NonNegative = 0.0
    epsilon: NonNegative = 0.0

    @model_validator(mode="after")
    def _complete(self) -> DampingConfig:
        if self.method == "constant" and self.mu <= 0:
            raise ValueError("method 'constant' needs mu > 0")
        if self.method == "adaptive" and (self.mu <= 0 or self.epsilon <= 0):
            raise ValueError("method 'adaptive' needs mu > 0 and epsilon > 0")
        return self


class MinimumNormConfig(_Model):
    """:math:`\\dot q = J^\\# \\dot x`."""

    mode: Literal["minimum_norm"]
    name: Name
    damping: DampingConfig = DampingConfig()
    speed_scaling: bool = False  # scale the command into the joint speed limits, direction kept


class GradientProjectionConfig(_Model):
    """Eq. 17 with ``k`` > 0 [rad^2/s]."""

    mode: Literal["gradient_projection"]
    name: Name
    k: Positive
    damping: DampingConfig = DampingConfig()
    speed_scaling: bool = False  # scale the command into the joint speed limits, direction kept


class DistanceRowsConfig(_Model):
    """Distance inequalities of the QP; lengths in the config's units, ``xi`` in [length/s], ``gamma`` in [1/s].

    ``influence_distance`` and ``xi`` left out are 0.1 m and 0.05 m/s whatever
    the units (:class:`~geoavoid.controllers.rows.DistanceRows`'s defaults).
    """

    form: Literal["none", "linearized", "damper", "cbf"] = "none"
    safe_distance: NonNegative = 0.0
    influence_distance: Positive | None = None
    xi: Positive | None = None
    gamma: Positive = 1.0

    @model_validator(mode="after")
    def _ordered(self) -> DistanceRowsConfig:
        given = self.influence_distance
        if self.form != "none" and given is not None and given <= self.safe_distance:
            raise ValueError("expected influence_distance > safe_distance")
        return self

    def si(self, units: str) -> DistanceRows:
        """The rows in SI units (the defaults where a value is left out); ModelError if d_in <= d_s then."""
        scale = LENGTH_SCALE[units]
        default = DistanceRows()
        influence = default.influence_distance if self.influence_distance is None else self.influence_distance * scale
        xi = default.xi if self.xi is None else self.xi * scale
        return DistanceRows(self.form, self.safe_distance * scale, influence, xi, self.gamma)


SettingValue = Union[bool, int, float, str]


def _flat_settings(value: Any) -> Any:
    """A controller's ``solver_settings`` are flat: ``{eps_abs: 1e-9, ...}`` for its own solver."""
    if isinstance(value, dict):
        for key, item in value.items():
            if isinstance(item, (dict, list)):
                raise ValueError(
                    f"settings of one controller are flat, {{name: value}} for its solver; {key!r} holds a "
                    f"{type(item).__name__} (per-solver profiles belong to a comparison config)"
                )
    return value


class QPConfig(_Model):
    """The QP step (docs/design.md, section 5)."""

    mode: Literal["qp"]
    name: Name
    solver: Annotated[str, Field(min_length=1)] = "daqp"
    solver_settings: Annotated[dict[str, SettingValue], BeforeValidator(_flat_settings)] = {}
    k: Positive
    weight: Union[Positive, list[Positive]] = 1.0
    task: Literal["hard", "relaxed"] = "hard"
    slack_weight: Positive = 1e6
    distance_rows: DistanceRowsConfig = DistanceRowsConfig()
    joint_limits: bool = True
    on_failure: Annotated[
        list[Literal["relax", "least_violation", "gradient_projection", "stop"]], Field(min_length=1)
    ] = ["relax", "least_violation", "gradient_projection"]
    warm_start: bool | None = None  # None: on, except for the active-set solvers daqp and quadprog
    default_speed_limit: NonNegative = 10.0  # [rad/s] for joints without a speed limit, when distance rows are on


ControllerConfig = Annotated[Union[MinimumNormConfig, GradientProjectionConfig, QPConfig], Field(discriminator="mode")]


class ExperimentConfig(_Model):
    """A whole ``geoavoid run`` config."""

    name: Name | None = None
    description: str = ""
    units: Literal["m", "mm"] = "m"
    paper_figure: bool = False  # also write fig5.png, the paper's Fig. 5 (centre distances to spheres)
    robot: RobotConfig
    obstacles: list[ObstacleConfig] = []
    task: TaskConfig | None = None  # the shorthand: one frame task on robot.end_effector, with the timing
    tasks: Annotated[list[TaskEntryConfig], Field(min_length=1)] | None = None
    simulation: SimulationConfig | None = None  # the timing of a tasks: run
    potential: PotentialConfig
    controllers: Annotated[list[ControllerConfig], Field(min_length=1)]
    broad_phase: BroadPhaseConfig | None = None  # cull far pairs (large scenes); off: every pair exact
    obstacles_from: list[ObstaclesFromConfig] = []  # scene URDFs: their collision elements as obstacles

    @model_validator(mode="after")
    def _task_or_tasks(self) -> ExperimentConfig:
        if (self.task is None) == (self.tasks is None):
            raise ValueError("expected exactly one of 'task' (one end-effector task) and 'tasks' (a stack)")
        if self.tasks is not None and self.simulation is None:
            raise ValueError("'tasks' needs 'simulation' (dt, duration, initial_joints)")
        if self.task is not None and self.simulation is not None:
            raise ValueError("'simulation' goes with 'tasks'; with 'task' the timing is in 'task'")
        if self.task is not None and self.robot.end_effector is None:
            raise ValueError("'task' moves robot.end_effector; expected robot.end_effector (a frame name)")
        if self.tasks is not None and self.robot.end_effector is None:
            unnamed = [t.name for t in self.tasks if getattr(t, "frame", "") is None]
            if unnamed:
                raise ValueError(f"tasks {unnamed} name no frame and robot.end_effector is not set")
        return self

    @property
    def timing(self) -> TaskConfig | SimulationConfig:
        """The block with ``dt``, ``duration`` and ``initial_joints``."""
        timing = self.task if self.task is not None else self.simulation
        assert timing is not None
        return timing

    @model_validator(mode="after")
    def _unique_names(self) -> ExperimentConfig:
        for what, items in (
            ("obstacles", self.obstacles),
            ("controllers", self.controllers),
            ("robot.links", [lk for lk in self.robot.links if isinstance(lk, LinkConfig)]),
            ("tasks", self.tasks or []),
        ):
            names = [item.name for item in items]
            dupes = sorted({n for n in names if names.count(n) > 1})
            if dupes:
                raise ValueError(f"{what}: names must be unique; repeated: {dupes}")
        clash = sorted({ob.name for ob in self.obstacles} & {getattr(lk, "name", "") for lk in self.robot.links})
        if clash:
            raise ValueError(f"obstacles: names must differ from link names (pairs are named <a>-<b>); both: {clash}")
        return self


# ---------------------------------------------------------------- error messages


def _unwrap(annotation: Any) -> Any:
    """Strip Annotated and Optional from a type."""
    while True:
        origin = typing.get_origin(annotation)
        if origin is Annotated:
            annotation = typing.get_args(annotation)[0]
        elif origin is Union or origin is types.UnionType:
            args = [a for a in typing.get_args(annotation) if a is not type(None)]
            if len(args) == 1:
                annotation = args[0]
            else:
                return annotation
        else:
            return annotation


def _walk(model: Any, loc: tuple[Any, ...]) -> tuple[Any, list[str]]:
    """Follow ``loc`` through the schema; return the model reached and the path shown.

    Tags of discriminated unions (which pydantic puts in ``loc``) are dropped
    from the path shown.
    """
    shown: list[str] = []
    current: Any = model
    for part in loc:
        current = _unwrap(current)
        if isinstance(part, int):
            shown.append(f"[{part}]")
            if typing.get_origin(current) is list:
                current = typing.get_args(current)[0]
            continue
        if typing.get_origin(current) is Union:
            members = [_unwrap(m) for m in typing.get_args(current)]
            members = [m for m in members if isinstance(m, type) and issubclass(m, BaseModel)]
            tagged = [m for m in members if part in _tags(m)]
            if tagged:
                current = tagged[0]
                continue
        shown.append(f".{part}" if shown else str(part))
        if isinstance(current, type) and issubclass(current, BaseModel) and part in current.model_fields:
            current = current.model_fields[part].annotation
        else:
            current = None
    return _unwrap(current), shown


def _tags(model: type[BaseModel]) -> tuple[str, ...]:
    own = getattr(model, "tag", None)
    if isinstance(own, str):
        return (own,)
    for field_name in ("type", "mode", "kind"):
        field = model.model_fields.get(field_name)
        if field is not None and typing.get_origin(field.annotation) is Literal:
            return typing.get_args(field.annotation)
    return ()


def _format_error(error: Any, model: type[BaseModel] | None = None) -> tuple[str, str]:
    """(key path, what was expected) for one pydantic error of ``model`` (default: a run config)."""
    model = model or ExperimentConfig
    loc = tuple(error["loc"])
    kind = error["type"]
    received = error.get("input")
    if kind == "extra_forbidden":
        parent, shown = _walk(model, loc[:-1])
        key = str(loc[-1])
        path = "".join(shown + [f".{key}" if shown else key])
        valid = sorted(parent.model_fields) if isinstance(parent, type) and issubclass(parent, BaseModel) else []
        close = difflib.get_close_matches(key, valid, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return path, f"unknown key {key!r}{hint}; expected one of {valid}"
    _, shown = _walk(model, loc)
    path = "".join(shown)
    if kind == "missing":
        return path, "required key is missing"
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        ctx = error.get("ctx", {})
        tag = str(ctx.get("discriminator", "")).strip("'")
        expected = ctx.get("expected_tags") or "a known kind"
        if kind == "union_tag_not_found":
            return f"{path}.{tag}", f"required key is missing; expected one of {expected}"
        return f"{path}.{tag}", f"unknown {tag} {ctx.get('tag')!r}; expected one of {expected}"
    message = error["msg"]
    if message.startswith("Value error, "):
        message = message[len("Value error, ") :]
    return path, f"{message[0].lower()}{message[1:]}; got {_short(received)}"


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 3, 6, 6, 40, 40


def _short(value: Any) -> str:
    """A bounded ``repr``: a few items of a few levels (never the whole of a large or aliased value)."""
    text = _REPR.repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


#: Bounds of a config file, checked before anything else reads it.
MAX_FILE_BYTES = 10_000_000
#: ... of the values it holds once its aliases are expanded, and of its nesting depth.
MAX_VALUES = 1_000_000
MAX_DEPTH = 64
#: Every number of a config, in the file's units, is within this bound (larger ones overflow once scaled or squared).
MAX_ABS = 1e12


def _check_bounds(data: Any, path: str | Path) -> None:
    """Check the expanded size and depth of the YAML data, and every number's magnitude.

    Aliases count as many times as they are used; a number out of bounds is a
    ConfigError naming its key.
    """
    sizes: dict[int, int] = {}

    def size(node: Any, depth: int) -> int:
        if depth > MAX_DEPTH:
            raise ConfigError(str(path), "", f"nested deeper than {MAX_DEPTH} levels")
        if not isinstance(node, (dict, list)):
            return 1
        if id(node) in sizes:  # an alias: its expanded size once more, counted without walking it again
            return sizes[id(node)]
        items = node.values() if isinstance(node, dict) else node
        total = 1
        for item in items:
            total += size(item, depth + 1)
            if total > MAX_VALUES:
                raise ConfigError(str(path), "", f"the file expands to more than {MAX_VALUES:,} values (YAML anchors "
                                  "and aliases count each time they are used)")  # fmt: skip
        sizes[id(node)] = total
        return total

    size(data, 0)

    def numbers(node: Any, key: str, seen: set[int]) -> None:
        if isinstance(node, bool):
            return
        if isinstance(node, (int, float)):
            if math.isfinite(node) and abs(node) > MAX_ABS:  # inf and NaN: the models' "finite number" says it
                raise ConfigError(str(path), key, f"{_short(node)} is beyond the bound of {MAX_ABS:g} on every number "
                                  "(in the file's units)")  # fmt: skip
            return
        if isinstance(node, (dict, list)):
            if id(node) in seen:
                return
            seen.add(id(node))
            pairs = node.items() if isinstance(node, dict) else enumerate(node)
            for k, item in pairs:
                numbers(item, f"{key}[{k}]" if isinstance(node, list) else (f"{key}.{k}" if key else str(k)), seen)

    numbers(data, "", set())


# ---------------------------------------------------------------- loading


def _yaml() -> YAML:
    """A safe YAML 1.2 reader (ruamel.yaml): ``1e-9`` is a float, ``yes`` a string, a repeated key an error."""
    reader = YAML(typ="safe", pure=True)
    reader.allow_duplicate_keys = False
    return reader


def read_yaml(path: str | Path) -> Any:
    """Read a YAML 1.2 file; raise :class:`ConfigError` if missing, unreadable or invalid.

    Numbers are read as YAML 1.2 reads them (``1e-9`` and ``1.0e-4`` are
    floats; PyYAML's YAML 1.1 would make the first a string); a key given twice
    in one mapping is refused with its line.
    """
    p = Path(path)
    try:
        if p.exists() and not p.is_file():
            raise ConfigError(str(path), "", "not a regular file; expected a YAML config file")
        if p.is_file() and p.stat().st_size > MAX_FILE_BYTES:
            raise ConfigError(str(path), "", f"{p.stat().st_size:,} bytes; a config is at most {MAX_FILE_BYTES:,}")
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise ConfigError(str(path), "", "file not found") from err
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(str(path), "", f"cannot read the file ({err.__class__.__name__}: {err})") from err
    try:
        data = _yaml().load(text)
    except RecursionError as err:
        raise ConfigError(str(path), "", f"nested deeper than the YAML reader follows (at most {MAX_DEPTH} "
                          "levels)") from err
    except DuplicateKeyError as err:
        mark = err.problem_mark
        key = str(err.problem).split('"')[1] if '"' in str(err.problem) else "?"
        raise ConfigError(str(path), "", f"duplicate key {key!r} at line {mark.line + 1}") from err
    except YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "somewhere"
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(str(path), "", f"invalid YAML at {where}: {problem}") from err
    if data is None:
        raise ConfigError(str(path), "", "the file is empty (or only comments); expected a mapping of config keys")
    if not isinstance(data, dict):
        raise ConfigError(str(path), "", f"expected a mapping of config keys; got {type(data).__name__}")
    _check_bounds(data, path)
    return data


def validate(model: type[BaseModel], data: Any, path: str | Path) -> Any:
    """Validate ``data`` against ``model``; the first error becomes a :class:`ConfigError`."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        errors = err.errors()
        # An unknown key usually explains a missing one (a typo): report it first.
        errors.sort(key=lambda e: e["type"] != "extra_forbidden")
        key, expected = _format_error(errors[0], model)
        raise ConfigError(str(path), key, expected) from None


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate a ``geoavoid run`` config.

    Raises:
        ConfigError: Also for a comparison config, saying so.
    """
    data = read_yaml(path)
    if "scenarios" in data and "robot" not in data:
        raise ConfigError(
            str(path), "", "this is a comparison config (it has 'scenarios'); run it with geoavoid compare, "
            "or give geoavoid run a config with 'robot', 'task', 'potential' and 'controllers'",
        )  # fmt: skip
    sweep_key = next((k for k in ("axes", "generator", "base") if k in data), None)
    if sweep_key is not None and "robot" not in data:
        raise ConfigError(
            str(path), "", f"this is a sweep config (it has {sweep_key!r}); run it with geoavoid sweep, "
            "or give geoavoid run a config with 'robot', 'task', 'potential' and 'controllers'",
        )  # fmt: skip
    return validate(ExperimentConfig, data, path)


def resolved_config(cfg: ExperimentConfig, path: str | Path) -> dict[str, Any]:
    """The config with every default filled and its file paths absolute: it loads from anywhere as the run did.

    ``example-robot-data:`` paths stay as they are (they name a package, not a place).
    """
    data = cfg.model_dump(mode="json", exclude_none=True, warnings=False)
    robot = data.get("robot", {})

    def absolute(value: str) -> str:
        if value.startswith("example-robot-data:"):
            return value
        p = Path(value)
        return str(p if p.is_absolute() else (Path(path).parent / p).resolve())

    if "urdf" in robot:
        robot["urdf"]["path"] = absolute(robot["urdf"]["path"])
    if "srdf" in robot:
        robot["srdf"] = absolute(robot["srdf"])
    for entry in data.get("obstacles_from", []):
        entry["urdf"] = absolute(entry["urdf"])
    for obstacle in data.get("obstacles", []):
        if obstacle.get("file"):  # a mesh's or a cloud's file
            obstacle["file"] = absolute(obstacle["file"])
    return data


# ---------------------------------------------------------------- building objects


def resolve_urdf(path: str, config_path: str | Path) -> Path:
    """Find a URDF: ``example-robot-data:<relative path>`` or a path relative to the config."""
    prefix = "example-robot-data:"
    if path.startswith(prefix):
        from .robots import example_robot_data_dir

        return example_robot_data_dir() / path[len(prefix) :]
    p = Path(path)
    return p if p.is_absolute() else Path(config_path).parent / p


def input_files(cfg: ExperimentConfig, path: str | Path) -> tuple[Path, ...]:
    """Every file a run of the config reads.

    The config, its URDF and SRDF, the meshes ``fit`` fits capsules to, scene
    URDFs with their meshes, and the files of mesh and point-cloud obstacles.

    What a resumed comparison or sweep keys its rows on
    (:func:`~geoavoid._version.inputs_digest`). A file that does not exist is
    left out (loading the config names it).
    """
    files = [Path(path)]
    rc = cfg.robot
    urdf = resolve_urdf(rc.urdf.path, path) if rc.urdf is not None else None
    if urdf is not None:
        files.append(urdf)
    if rc.srdf is not None:
        files.append(resolve_urdf(rc.srdf, path))
    for entry in cfg.obstacles_from:
        scene = resolve_urdf(entry.urdf, path)
        files.append(scene)
        files.extend(_collision_meshes(scene) if scene.is_file() else [])
    files.extend(resolve_urdf(oc.file, path) for oc in cfg.obstacles if getattr(oc, "file", None))
    fitted = any(isinstance(lk, URDFCollisionLinksConfig) and lk.capsules_per_link for lk in rc.links)
    if urdf is not None and fitted and urdf.is_file():
        files.extend(_collision_meshes(urdf))
    return tuple(dict.fromkeys(f for f in files if f.is_file()))


def _collision_meshes(urdf: Path) -> list[Path]:
    """The mesh files of a URDF's ``<collision>`` elements, found as Robot.from_urdf finds them.

    ``package://`` under the URDF's folder or any folder above it, else relative to the URDF.
    """
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError):
        return []  # loading the robot says what is wrong with the file
    above = [urdf.resolve().parent, *urdf.resolve().parents]
    found = []
    for mesh in root.iterfind(".//collision/geometry/mesh"):
        name = mesh.get("filename", "")
        if name.startswith("package://"):
            candidates = [d / name[len("package://") :] for d in above]
        else:
            name = name.removeprefix("file://")
            candidates = [Path(name) if Path(name).is_absolute() else urdf.parent / name]
        found.extend([c for c in candidates if c.is_file()][:1])
    return found


def _check_length(file: str | Path, key: str, values: list[float] | None, n: int) -> None:
    if values is not None and len(values) != n:
        raise ConfigError(str(file), key, f"expected {n} values (one per joint); got {len(values)}")


def _link_end(end: str | LinkEndConfig, scale: float) -> tuple[str, tuple[float, float, float]]:
    """(frame, offset [m]) of a link end."""
    if isinstance(end, str):
        return end, (0.0, 0.0, 0.0)
    return end.frame, tuple(float(v) * scale for v in end.offset)  # type: ignore[return-value]


def build_robot(cfg: ExperimentConfig, path: str | Path) -> Robot:
    """The :class:`Robot` of a config, in SI units."""
    scale = LENGTH_SCALE[cfg.units]
    rc = cfg.robot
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
            _check_length(path, "robot.joint_limits.lower", limits.lower, n)
            _check_length(path, "robot.joint_limits.upper", limits.upper, n)
            _check_length(path, "robot.joint_limits.velocity", limits.velocity, n)
            _check_length(path, "robot.joint_limits.acceleration", limits.acceleration, n)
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
            _check_length(path, f"robot.joint_limits.{key}", values, n)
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


def build_obstacles(cfg: ExperimentConfig, path: str | Path) -> tuple[Obstacle, ...]:
    """The obstacles of a config, in SI units, each with its motion; then those of its scene URDFs."""
    scale = LENGTH_SCALE[cfg.units]
    obstacles: list[Obstacle] = []
    for i, oc in enumerate(cfg.obstacles):
        try:
            motion = Static() if oc.motion is None else oc.motion.build(scale)
            if getattr(oc, "file", None):  # a mesh's or a cloud's file, relative to the config
                oc = oc.model_copy(update={"file": str(resolve_urdf(oc.file, path))})
            obstacles.append(oc.build(scale, motion))
        except GeoavoidError as err:
            raise ConfigError(str(path), f"obstacles[{i}]", str(err)) from err
    taken = {ob.name for ob in obstacles} | {lk.name for lk in cfg.robot.links if isinstance(lk, LinkConfig)}
    for i, (scene, _) in enumerate(scene_obstacles(cfg, path)):
        for ob in scene:
            if ob.name in taken:
                raise ConfigError(str(path), f"obstacles_from[{i}].urdf", f"its element {ob.name!r} has the name of "
                                  "another obstacle or a link; names must differ")  # fmt: skip
            taken.add(ob.name)
        obstacles.extend(scene)
    return tuple(obstacles)


def scene_obstacles(cfg: ExperimentConfig, path: str | Path) -> list[tuple[list, dict[str, int]]]:
    """Each ``obstacles_from`` entry's obstacles [SI] and its skipped elements per kind (meshes)."""
    from .geometry.scene_urdf import obstacles_from_urdf

    scale = LENGTH_SCALE[cfg.units]
    out = []
    for i, entry in enumerate(cfg.obstacles_from):
        urdf = resolve_urdf(entry.urdf, path)
        if not urdf.is_file():
            raise ConfigError(str(path), f"obstacles_from[{i}].urdf", f"file {str(urdf)!r} not found")
        try:
            motion = Static() if entry.motion is None else entry.motion.build(scale)
            R = pin.rpy.rpyToMatrix(*(float(x) for x in entry.rpy))
            out.append(obstacles_from_urdf(urdf, np.asarray(entry.position, dtype=float) * scale, R, motion))
        except GeoavoidError as err:
            raise ConfigError(str(path), f"obstacles_from[{i}]", str(err)) from err
    return out


def build_self_pairs(cfg: ExperimentConfig, robot: Robot, path: str | Path) -> tuple[tuple[str, str], ...]:
    """The self-collision pairs of ``robot.self_collision`` (none without that block)."""
    sc = cfg.robot.self_collision
    if sc is None:
        return ()
    disabled = None
    if cfg.robot.srdf is not None:
        srdf = resolve_urdf(cfg.robot.srdf, path)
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


def _link_weights(cfg: ExperimentConfig, robot: Robot) -> dict[str, float]:
    """Each link's weight: its own, or its ``from_urdf_collision`` entry's for the URDF's capsules."""
    own = {lk.name: lk.weight for lk in cfg.robot.links if isinstance(lk, LinkConfig)}
    urdf = [lk.weight for lk in cfg.robot.links if isinstance(lk, URDFCollisionLinksConfig)]
    return {name: own.get(name, urdf[0] if urdf else 1.0) for name in robot.link_names}


def potential_weights(
    cfg: ExperimentConfig, robot: Robot, self_pairs: tuple[tuple[str, str], ...], path: str | Path
) -> tuple[dict[str, float], dict[tuple[str, str], float]]:
    """The potential's weights (eq. 17b) by link, and the self pairs' own (``robot.self_collision.weights``).

    The scenario spreads them over its pairs: a link's weight for its pairs
    with obstacles, the product of both links' for a self pair without its own.
    """
    own: dict[tuple[str, str], float] = {}
    sc = cfg.robot.self_collision
    for j, pw in enumerate(sc.weights if sc is not None else []):
        if frozenset(pw.links) not in {frozenset(p) for p in self_pairs}:
            raise ConfigError(
                str(path), f"robot.self_collision.weights[{j}].links",
                f"{pw.links} is not a self pair; self pairs: {[list(p) for p in self_pairs]}",
            )  # fmt: skip
        own[(pw.links[0], pw.links[1])] = pw.weight
    return _link_weights(cfg, robot), own


def _trajectory(tc: Any, scale: float) -> Trajectory:
    """The SI :class:`~geoavoid.tasks.Trajectory` of a task block with velocity, oscillation and target."""
    target = getattr(tc, "target", None)
    oscillation = getattr(tc, "oscillation", None)
    velocity = np.array(tc.velocity[:3], dtype=float) * scale
    return Trajectory(
        velocity,
        None if oscillation is None else np.array(oscillation.amplitude) * scale,
        0.0 if oscillation is None else oscillation.frequency,
        None if target is None or target.position is None else np.array(target.position) * scale,
    )


def build_task(tc: Any, cfg: ExperimentConfig) -> Task:
    """One :class:`~geoavoid.tasks.Task` from its validated ``tasks:`` entry, in SI units."""
    scale = LENGTH_SCALE[cfg.units]
    options = {"priority": tc.priority, "weight": tc.weight, "hard": tc.hard, "feedback_gain": tc.feedback_gain}
    if isinstance(tc, PostureTaskConfig):
        return PostureTask(tc.name, tc.joints, tc.target, **options)
    options["components"] = tc.components
    if isinstance(tc, CentreOfMassTaskConfig):
        return CentreOfMassTask(tc.name, _trajectory(tc, scale), **options)
    frame = tc.frame or cfg.robot.end_effector
    assert frame is not None  # ExperimentConfig checks that every task has a frame
    rotation = None
    if tc.target is not None and tc.target.rpy is not None:
        rotation = pin.rpy.rpyToMatrix(*tc.target.rpy)
    if isinstance(tc, OrientationTaskConfig):
        return OrientationTask(tc.name, frame, None, tc.angular_velocity, rotation, **options)
    if isinstance(tc, PositionTaskConfig):
        return PositionTask(tc.name, frame, _trajectory(tc, scale), **options)
    return FrameTask(tc.name, frame, _trajectory(tc, scale), tc.velocity[3:], rotation, **options)


def build_stack(cfg: ExperimentConfig, path: str | Path) -> TaskStack:
    """The :class:`~geoavoid.tasks.TaskStack` of ``tasks:``."""
    assert cfg.tasks is not None
    tasks = []
    for i, tc in enumerate(cfg.tasks):
        try:
            tasks.append(build_task(tc, cfg))
        except GeoavoidError as err:
            raise ConfigError(str(path), f"tasks[{i}]", str(err)) from err
    return TaskStack(tasks)


def _check_within_limits(path: str | Path, key: str, robot: Robot, q0: np.ndarray) -> None:
    """q0 inside the robot's position limits, else a ConfigError naming the first joint outside and its limits."""
    outside = np.flatnonzero((q0 < robot.q_min - 1e-12) | (q0 > robot.q_max + 1e-12))
    if len(outside):
        i = int(outside[0])
        names = [robot.model.names[j] for j in range(1, robot.model.njoints) for _ in range(robot.model.joints[j].nq)]
        name = names[i] if i < len(names) else f"q{i + 1}"
        more = f" (and {len(outside) - 1} more joints)" if len(outside) > 1 else ""
        raise ConfigError(str(path), key, f"joint {name} (value {i + 1}) starts at {q0[i]:.6g}, outside its limits "
                          f"[{robot.q_min[i]:.6g}, {robot.q_max[i]:.6g}]{more}")  # fmt: skip


def build_scenario(cfg: ExperimentConfig, path: str | Path) -> Scenario:
    """The SI :class:`Scenario` of a validated config."""
    scale = LENGTH_SCALE[cfg.units]
    robot = build_robot(cfg, path)
    obstacles = build_obstacles(cfg, path)
    self_pairs = build_self_pairs(cfg, robot, path)
    tc = cfg.timing
    block = "task" if cfg.task is not None else "simulation"
    if tc.initial_joints is None:
        q0 = robot.home.copy()
    else:
        _check_length(path, f"{block}.initial_joints", tc.initial_joints, robot.nq)
        q0 = np.array(tc.initial_joints, dtype=float)
        _check_within_limits(path, f"{block}.initial_joints", robot, q0)
    if tc.duration < tc.dt:
        raise ConfigError(str(path), f"{block}.duration", f"expected duration >= dt = {tc.dt}; got {tc.duration}")
    task = stack = None
    if cfg.task is not None:
        velocity = np.array(cfg.task.velocity, dtype=float)
        velocity[:3] *= scale  # [length/s] -> [m/s]
        osc = cfg.task.oscillation
        task = EndEffectorVelocityTask(velocity, cfg.task.feedback_gain,
                                       None if osc is None else np.array(osc.amplitude) * scale,
                                       0.0 if osc is None else osc.frequency)  # fmt: skip
    else:
        stack = build_stack(cfg, path)
    pc = cfg.potential
    link_weights, self_pair_weights = potential_weights(cfg, robot, self_pairs, path)
    potential = QuadraticPotential(
        kp=pc.kp / scale**2,  # [length^-2] -> [m^-2]
        threshold=pc.threshold * scale,
        threshold_on=pc.threshold_on,
        link_weights=link_weights,
        self_pair_weights=self_pair_weights,
    )
    try:
        scenario = Scenario(
            name=cfg.name or Path(path).stem,
            robot=robot,
            obstacles=obstacles,
            q0=q0,
            task=task,
            potential=potential,
            dt=tc.dt,
            duration=tc.duration,
            self_pairs=self_pairs,
            stack=stack,
            broad_phase_margin=broad_phase_margin(cfg, path),
        )
    except UnknownFrame as err:
        keys = [f"tasks[{i}].frame" for i, t in enumerate(cfg.tasks or []) if getattr(t, "frame", None) == err.frame]
        raise ConfigError(str(path), keys[0] if keys else "tasks", str(err)) from err
    except GeoavoidError as err:
        raise ConfigError(str(path), "tasks" if stack is not None else "task", str(err)) from err
    _check_run_size(scenario, len(cfg.controllers), path, f"{block}.dt")
    return scenario


def broad_phase_margin(cfg: ExperimentConfig, path: str | Path) -> float:
    """The broad phase's margin [m] of a config (inf without ``broad_phase``).

    Raises:
        ConfigError: At ``broad_phase.margin`` when it is below the largest
            distance a step reads (lambda, every controller's influence distance).
    """
    if cfg.broad_phase is None:
        return math.inf
    scale = LENGTH_SCALE[cfg.units]
    reads = {"potential.threshold": cfg.potential.threshold * scale}
    for i, cc in enumerate(cfg.controllers):
        if isinstance(cc, QPConfig) and cc.distance_rows.form != "none":
            influence = cc.distance_rows.si(cfg.units).influence_distance
            reads[f"controllers[{i}].distance_rows.influence_distance"] = influence
    key, largest = max(reads.items(), key=lambda kv: kv[1])
    margin = cfg.broad_phase.margin
    if margin == "auto":
        return largest
    if margin * scale < largest:
        raise ConfigError(str(path), "broad_phase.margin", f"expected at least {largest / scale:g} (the largest "
                          f"distance a step reads, {key}), so that culling changes nothing a step reads; got "
                          f"{margin:g}")  # fmt: skip
    return margin * scale


#: The most samples of one run, and the most memory its time series may take [bytes], before a run is refused.
MAX_SAMPLES = 10_000_000
MAX_SERIES_BYTES = 4 * 2**30


def _check_run_size(scenario: Scenario, controllers: int, path: str | Path, key: str) -> None:
    """Refuse a run whose sample count or time-series memory is beyond the bounds, with the numbers."""
    samples = scenario.n_steps + 1
    per_sample = 8 * (scenario.robot.nq + scenario.robot.nv * 2 + 2 * scenario.pairs.n_pairs + 24)
    need = samples * per_sample * max(controllers, 1)
    if samples > MAX_SAMPLES or need > MAX_SERIES_BYTES:
        raise ConfigError(str(path), key, f"{samples:,} samples (duration {scenario.duration:g} s / dt "
                          f"{scenario.dt:g} s) would take about {need / 2**30:.1f} GiB of time series for "
                          f"{controllers} controllers; a run is at most {MAX_SAMPLES:,} samples and "
                          f"{MAX_SERIES_BYTES / 2**30:.0f} GiB")  # fmt: skip


def load_scenario(path: str | Path) -> Scenario:
    """The SI :class:`Scenario` of a config file (its controllers are not built)."""
    return build_scenario(load_config(path), path)


def _damping(dc: DampingConfig) -> Damping:
    return Damping(dc.method, dc.mu, dc.epsilon)


def qp_settings(cc: QPConfig, units: str, solver: str | None = None) -> QPSettings:
    """SI :class:`QPSettings` of a validated QP block (``solver`` overrides its solver)."""
    return QPSettings(
        solver=solver or cc.solver,
        solver_settings=dict(cc.solver_settings),
        k=cc.k,
        weight=tuple(cc.weight) if isinstance(cc.weight, list) else cc.weight,
        task=cc.task,
        rho=cc.slack_weight,
        rows=cc.distance_rows.si(units),
        joint_limits=cc.joint_limits,
        on_failure=tuple(cc.on_failure),
        warm_start=cc.warm_start,
        default_speed_limit=cc.default_speed_limit,
    )


def build_controller(cc: Any, units: str = "m", solver: str | None = None) -> Controller:
    """A controller from its validated config block (``solver`` overrides a QP's solver)."""
    if isinstance(cc, MinimumNormConfig):
        return MinimumNorm(cc.name, _damping(cc.damping), speed_scaling=cc.speed_scaling)
    if isinstance(cc, GradientProjectionConfig):
        return GradientProjection(cc.name, cc.k, _damping(cc.damping), speed_scaling=cc.speed_scaling)
    if isinstance(cc, QPConfig):
        return QPController(cc.name, qp_settings(cc, units, solver))
    raise TypeError(f"no controller for {type(cc).__name__}")


def arm_reach(robot: Robot, frame: str) -> tuple[np.ndarray, float] | None:
    """The first moving joint's origin [m] and the reach [m] of ``frame`` from it, or None when it cannot be bounded.

    For a chain of revolute joints the distances between consecutive joint
    origins (and from the last to the frame) do not depend on q: their sum
    bounds how far the frame can be from the first joint. A chain with any
    other joint (prismatic, planar, free-flyer) is not bounded this way.
    """
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    fid = robot.frame_id(frame)
    chain = [j for j in model.supports[model.frames[fid].parentJoint] if j > 0]
    revolute = ("JointModelR", "JointModelRevolute")
    if not chain or not all(model.joints[j].shortname().startswith(revolute) for j in chain):
        return None
    points = [data.oMi[j].translation.copy() for j in chain] + [data.oMf[fid].translation.copy()]
    return points[0], float(sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:], strict=False)))


def _reach_warnings(cfg: ExperimentConfig, robot: Robot, scale: float, path: str | Path) -> list[str]:
    """A task target (``tasks[i].target.position``) farther from the first joint than the arm reaches."""
    out = []
    for i, tc in enumerate(cfg.tasks or []):
        target = getattr(tc, "target", None)
        if target is None or target.position is None:
            continue
        frame = getattr(tc, "frame", None) or cfg.robot.end_effector
        reach = arm_reach(robot, frame) if frame else None
        if reach is None:
            continue
        origin, length = reach
        distance = float(np.linalg.norm(np.asarray(target.position) * scale - origin))
        if distance > length * (1 + 1e-9):
            out.append(f"{path}: tasks[{i}].target.position: {distance / scale:.4g} {cfg.units} from the first joint, "
                       f"beyond the reach of {frame!r} ({length / scale:.4g} {cfg.units}): "
                       "the task cannot be met")  # fmt: skip
    return out


#: Pairs named one line each by :func:`load_warnings` (in contact, inside the safe distance); the rest are counted.
PAIRS_LISTED = 10


def load_warnings(cfg: ExperimentConfig, scenario: Scenario, path: str | Path = "<config>") -> list[str]:
    """One line per plausibility warning of a valid config (the run goes on): ``<file>: <key>: <what>``.

    * gradient projection on a robot with no redundancy for its task (nv <= 6):
      its null space is empty, so it moves exactly as min-norm;
    * QP distance rows on joints without a speed limit: the box caps them at
      ``default_speed_limit``;
    * ``units: mm`` with every link shorter than 1 mm (lengths that look like metres), ``units: m``
      with a link longer than 10 m (millimetres);
    * initial joint values beyond 2 pi;
    * an obstacle whose gap to every link exceeds twice the arm's extent at the start;
    * URDF collision geometries that are not capsules, cylinders or spheres (skipped);
    * a QP's ``task:`` key in a config with a task stack (it applies to the shorthand only);
    * every pair in contact (gap <= 0) or inside a QP's safe distance at q0, with its gap
      (at most ``PAIRS_LISTED`` lines each, then a count);
    * the static pairs, whose gap no joint can change (:func:`~geoavoid.collision.static_pairs`);
    * lengths that look like the wrong unit: link radii, safe and influence distances
      above 1 m in a metre file, or below 1 mm in a millimetre file;
    * a task target beyond the arm's reach (:func:`arm_reach`).
    """
    out = []
    for i, (scene, skipped) in enumerate(scene_obstacles(cfg, path) if cfg.obstacles_from else []):
        if skipped:
            listed = ", ".join(f"{n} {k}" for k, n in sorted(skipped.items()))
            out.append(f"{path}: obstacles_from[{i}].urdf: {len(scene)} obstacles read; {listed} elements skipped "
                       "(not a box, cylinder, sphere, capsule or mesh)")  # fmt: skip
    robot = scenario.robot
    unlimited_joints = bool(np.any(robot.qdot_max >= 1e6))
    task_rows = 6 if scenario.stack is None else scenario.stack.dim
    for i, cc in enumerate(cfg.controllers):
        if isinstance(cc, GradientProjectionConfig) and robot.nv <= task_rows:
            out.append(
                f"{path}: controllers[{i}]: gradient projection on a robot with {robot.nv} joints for "
                f"{task_rows} task rows has no null space: it moves exactly as min-norm"
            )
        if isinstance(cc, QPConfig) and scenario.stack is not None and "task" in cc.model_fields_set:
            out.append(
                f"{path}: controllers[{i}].task: applies to the task: shorthand only; a stack sets hard: per task "
                "(a failed level relaxes its hard rows when on_failure has relax)"
            )
        if isinstance(cc, QPConfig) and cc.distance_rows.form != "none" and unlimited_joints:
            limit = cc.default_speed_limit
            what = f"capped at {limit:g} rad/s (default_speed_limit)" if limit > 0 else "not capped (limit 0)"
            out.append(f"{path}: controllers[{i}].distance_rows: joints without a speed limit are {what}")
    kinds = robot.collision_kinds
    if robot.skipped_geometries:
        names = list(robot.skipped_geometries)
        shown = ", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
        out.append(f"{path}: robot.links: from_urdf_collision skipped {len(names)} geometries that are not capsules, "
                   f"cylinders or spheres (meshes, boxes; fit: capsule fits capsules to them): {shown}")  # fmt: skip
    if kinds.get("fitted"):
        read = ", ".join(f"{n} {k} geometries" for k, n in sorted(kinds.items()) if k != "fitted")
        out.append(f"{path}: robot.links: from_urdf_collision read {read}; {kinds['fitted']} capsules fitted to the "
                   "meshes and boxes, every vertex inside (geoavoid links CONFIG prints them as a links: block)")
    kin = robot.kinematics(scenario.q0)
    lengths = np.linalg.norm(kin.segment_end - kin.segment_start, axis=1)
    if cfg.units == "mm" and len(lengths) and lengths.max() < 1e-3:
        out.append(f"{path}: units: every link is shorter than 1 mm; are the lengths in metres?")
    if cfg.units == "m" and len(lengths) and lengths.max() > 10.0:
        out.append(f"{path}: units: a link is {lengths.max():.4g} m long; are the lengths in millimetres?")
    if cfg.timing.initial_joints is not None and np.any(np.abs(scenario.q0) > 2 * math.pi):
        block = "task" if cfg.task is not None else "simulation"
        biggest = np.abs(scenario.q0).max()
        out.append(f"{path}: {block}.initial_joints: values beyond 2 pi rad ({biggest:.3g}); degrees?")
    scale = LENGTH_SCALE[cfg.units]
    looks = (lambda v: v > 1.0, "above 1 m; millimetres in a metre file?") if cfg.units == "m" else (
        lambda v: v < 1e-3, "below 1 mm; metres in a millimetre file?")  # fmt: skip
    for lk in robot.links:
        if looks[0](lk.radius):
            out.append(f"{path}: robot.links: link {lk.name!r} has radius {lk.radius / scale:g} {cfg.units}, "
                       f"{looks[1]}")  # fmt: skip
    rows = [(i, cc.distance_rows) for i, cc in enumerate(cfg.controllers)
            if isinstance(cc, QPConfig) and cc.distance_rows.form != "none"]  # fmt: skip
    for i, dr in rows:
        si = dr.si(cfg.units)
        for key, value in (("safe_distance", si.safe_distance), ("influence_distance", si.influence_distance)):
            if value > 0 and looks[0](value):
                out.append(f"{path}: controllers[{i}].distance_rows.{key}: {value / scale:g} {cfg.units}, {looks[1]}")
    pairs = scenario.pairs.evaluate(kin)
    safe = max([dr.si(cfg.units).safe_distance for _, dr in rows], default=0.0)
    static = set(static_pairs(scenario.pairs, robot))
    order = np.argsort(pairs.gap, kind="stable")
    touching = [int(p) for p in order if pairs.gap[p] <= 0.0 and scenario.pairs.names[p] not in static]
    close = [int(p) for p in order if 0.0 < pairs.gap[p] < safe and scenario.pairs.names[p] not in static]
    inside = f"inside the safe distance ({safe:g} m) at the start"
    for chosen, what in ((touching, "in contact at the start"), (close, inside)):
        for p in chosen[:PAIRS_LISTED]:
            out.append(f"{path}: pairs: {scenario.pairs.names[p]} {what}: gap {pairs.gap[p] / scale:.4g} {cfg.units}")
        if len(chosen) > PAIRS_LISTED:
            out.append(f"{path}: pairs: {len(chosen) - PAIRS_LISTED} more pairs {what} (the time series has every gap)")
    if static:
        names = [n for n in scenario.pairs.names if n in static]
        gaps = {n: pairs.gap[scenario.pairs.names.index(n)] / scale for n in names}
        shown = ", ".join(f"{n} (gap {gaps[n]:.4g} {cfg.units})" for n in names[:PAIRS_LISTED])
        more = f" and {len(names) - PAIRS_LISTED} more" if len(names) > PAIRS_LISTED else ""
        out.append(f"{path}: pairs: {len(names)} static pairs, whose gap no joint can change (a fixed link and a fixed "
                   f"obstacle, or rigidly attached links): {shown}{more}; their rows constrain nothing else, and a "
                   "violated one is reported in every sample")  # fmt: skip
    out += _reach_warnings(cfg, robot, scale, path)
    if cfg.robot.srdf is not None:
        named = set().union(*srdf_disabled_pairs(resolve_urdf(cfg.robot.srdf, path))) - {""}
        bodies = {f.name for f in robot.model.frames if f.type == pin.FrameType.BODY}
        unknown = sorted(named - bodies)
        if unknown:
            shown = ", ".join(unknown[:8]) + (f" and {len(unknown) - 8} more" if len(unknown) > 8 else "")
            what = "none of its" if len(unknown) == len(named) else f"{len(unknown)} of its {len(named)}"
            out.append(f"{path}: robot.srdf: {what} links are links of this robot ({shown}); its "
                       "disable_collisions entries for them do nothing")  # fmt: skip
    if scenario.obstacles:
        extent = float(np.linalg.norm(kin.points - kin.points[:1], axis=1).max())
        gaps = pairs.gap
        far = []
        for o, ob in enumerate(scenario.obstacles):
            mine = gaps[scenario.pairs.obstacle_index == o]
            if len(mine) and extent > 0 and mine.min() > 2 * extent:
                far.append((o, ob.name, float(mine.min())))
        for o, name, gap in far[:PAIRS_LISTED]:
            out.append(f"{path}: obstacles[{o}]: {name!r} is {gap:.3g} m from every link, beyond twice the arm's "
                       f"extent ({extent:.3g} m); is it where you meant?")  # fmt: skip
        if len(far) > PAIRS_LISTED:
            out.append(f"{path}: obstacles: {len(far) - PAIRS_LISTED} more obstacles beyond twice the arm's extent")
    return out


def build_controllers(cfg: ExperimentConfig, path: str | Path = "<config>", nv: int | None = None) -> list[Controller]:
    """The controllers of a config, in order.

    Raises:
        ConfigError: For an uninstalled solver or a weight vector of the wrong size.
    """
    controllers = []
    for i, cc in enumerate(cfg.controllers):
        if isinstance(cc, QPConfig):
            if isinstance(cc.weight, list) and nv is not None and len(cc.weight) != nv:
                raise ConfigError(
                    str(path), f"controllers[{i}].weight", f"expected {nv} values (one per joint); got {len(cc.weight)}"
                )
            try:
                check_solver(cc.solver)
            except SolverError as err:
                raise ConfigError(str(path), f"controllers[{i}].solver", str(err)) from None
            for name, problem in check_settings(cc.solver, dict(cc.solver_settings)):
                raise ConfigError(str(path), f"controllers[{i}].solver_settings.{name}", problem)
            try:
                cc.distance_rows.si(cfg.units)
            except ModelError:  # only with the default influence distance: a given one is checked on load
                raise ConfigError(str(path), f"controllers[{i}].distance_rows",
                                  "expected influence_distance > safe_distance; influence_distance is left out, "
                                  "and its default is 0.1 m") from None  # fmt: skip
        controllers.append(build_controller(cc, cfg.units))
    return controllers
