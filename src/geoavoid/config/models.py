"""The root model of a ``geoavoid run`` config; its unions are built from the registries.

``obstacles:`` takes every shape of :mod:`geoavoid.geometry.registry`,
``tasks:`` every kind of :mod:`geoavoid.tasks.registry`, ``controllers:``
every mode of :mod:`geoavoid.controllers.registry`; each member is the model
its module holds, with its ``build()``.
"""

from __future__ import annotations

from types import ModuleType
from typing import Annotated, Literal, Union

from pydantic import Field, model_validator

from ..controllers import registry as controllers
from ..geometry import registry as shapes
from ..geometry.motion import MotionConfig
from ..schema import Angle, AngleVec3, Name, NonNegative, Positive, StrictModel, Vec3, Vec6
from ..tasks import registry as tasks
from ..tasks.schema import OscillationConfig
from .robot import LinkConfig, RobotConfig

_Model = StrictModel

ObstacleConfig = Annotated[Union[shapes.CONFIG_MODELS], Field(discriminator="type")]  # type: ignore[valid-type]


def _task_union() -> object:
    """The ``tasks:`` entry: one of the registered kinds' models, by ``kind``."""
    return Annotated[Union[tasks.config_models()], Field(discriminator="kind")]  # type: ignore[valid-type]


TaskEntryConfig = _task_union()
ControllerConfig = Annotated[Union[controllers.config_models()], Field(discriminator="mode")]  # type: ignore[valid-type]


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

    A pair whose bounds (a link's capsule against an obstacle's bounding ball;
    two links' balls) are farther apart than the margin records a
    lower bound of its gap instead of the exact value; every pair within it
    is exact. The margin must be at least lambda and every controller's
    ``influence_distance``, so that nothing a step reads changes.
    """

    margin: Union[Positive, Literal["auto"]] = "auto"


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


def rebuild_unions() -> None:
    """Rebuild the root config's ``tasks:`` union from the task registry (after a kind was registered at run time)."""
    field = ExperimentConfig.model_fields["tasks"]
    field.annotation = Annotated[list[_task_union()], Field(min_length=1)] | None  # type: ignore[assignment,misc]
    ExperimentConfig.model_rebuild(force=True)


def register_task_kind(module: ModuleType) -> None:
    """Register a task kind from its module (a Task class and its ``CONFIG`` with ``kind:`` and ``build``).

    Run configs then take ``kind: <name>`` in ``tasks:``; a stack evaluates the
    task through its Python ``fill`` (the compiled fill knows the built-in kinds).

    Raises:
        ModelError: For a module without ``CONFIG`` or a kind already registered.
    """
    tasks.register(module)
    rebuild_unions()
