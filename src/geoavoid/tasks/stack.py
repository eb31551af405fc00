r"""A stack of tasks in priority levels, and its value at one step.

Tasks with the same ``priority`` form one level; level 1 is the highest.
Inside a level, task t's rows are scaled by :math:`\sqrt{w_t}`, so the
least-squares problem of the level is :math:`\min \sum_t w_t |J_t \dot q - \dot x_t|^2`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..exceptions import ModelError
from .base import Task, TaskValue
from .compiled import HEADER, WIDTH, fill_tasks, pack_pose, unpack_layout
from .frame import FrameTask
from .posture import PostureTask

if TYPE_CHECKING:
    from ..model import Robot

#: A task's level is met when :math:`|J_t \dot q - \dot x_t| \le` ``MET_ABS + MET_REL`` :math:`|\dot x_t|`.
MET_ABS = 1e-5
MET_REL = 1e-3


class Level(NamedTuple):
    """One priority level at one step.

    Attributes:
        priority: Its priority (1 the highest).
        tasks: Indices of its tasks in the stack.
        J: Weighted Jacobian rows of its tasks, stacked, shape (m, nv).
        xdot: Weighted commanded velocities, stacked, shape (m,).
        hard: Per row, whether the row belongs to a hard task, shape (m,).
    """

    priority: int
    tasks: tuple[int, ...]
    J: np.ndarray
    xdot: np.ndarray
    hard: np.ndarray


class StackValue(NamedTuple):
    """Every task's :class:`~geoavoid.tasks.base.TaskValue` and the levels, at one step."""

    values: tuple[TaskValue, ...]
    levels: tuple[Level, ...]

    def residuals(self, qdot: np.ndarray) -> np.ndarray:
        """:math:`|J_t \\dot q - \\dot x_t|` per task, unweighted, shape (T,) [m/s, rad/s]."""
        return np.array([np.linalg.norm(v.jacobian @ qdot - v.command) for v in self.values])

    def met(self, qdot: np.ndarray) -> np.ndarray:
        """Per level, whether every task of it is met by ``qdot`` (see ``MET_ABS``, ``MET_REL``), shape (L,)."""
        residual = self.residuals(qdot)
        ok = residual <= MET_ABS + MET_REL * np.array([np.linalg.norm(v.command) for v in self.values])
        return np.array([bool(ok[list(level.tasks)].all()) for level in self.levels])


class TaskStack:
    """Tasks grouped into priority levels.

    Args:
        tasks: The tasks; names must be unique.

    Raises:
        ModelError: With no task or repeated names.
    """

    def __init__(self, tasks: Sequence[Task]) -> None:
        self.tasks = tuple(tasks)
        if not self.tasks:
            raise ModelError("a task stack needs at least one task")
        names = [t.name for t in self.tasks]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ModelError(f"task names must be unique; repeated: {dupes}")
        priorities = sorted({t.priority for t in self.tasks})
        self.priorities = tuple(priorities)
        self.level_tasks = tuple(tuple(i for i, t in enumerate(self.tasks) if t.priority == p) for p in priorities)

    def __getstate__(self) -> dict:
        """Copies and pickles leave out the references into ``data.oMf`` (taken again on the next fill)."""
        state = self.__dict__.copy()
        state["_pose_refs"] = (None, [])
        state["_tables"] = (None, None)
        return state

    @property
    def names(self) -> tuple[str, ...]:
        """Task names, in order."""
        return tuple(t.name for t in self.tasks)

    @property
    def n_levels(self) -> int:
        """Number of priority levels."""
        return len(self.priorities)

    @property
    def dim(self) -> int:
        """Total number of task rows (after :meth:`start` for posture tasks)."""
        return sum(t.dim for t in self.tasks)

    def start(self, robot: Robot, q0: np.ndarray) -> None:
        r"""Start every task at ``q0`` (their start poses) and lay out the buffers; leaves the kinematics at ``q0``.

        The rows of every task are stacked level by level (:attr:`order`), in
        :attr:`J`, :attr:`command` and :attr:`error`; :attr:`task_rows` (T + 1)
        and :attr:`level_rows` (L + 1) are the offsets, in that order;
        :attr:`row_weight` is :math:`\sqrt{w_t}` per row and :attr:`row_linear`
        whether a row is linear.
        """
        for task in self.tasks:
            task.start(robot, q0)
        robot.kinematics(q0)
        self.order = tuple(i for members in self.level_tasks for i in members)
        dims = [self.tasks[i].dim for i in self.order]
        self.task_rows = np.concatenate([[0], np.cumsum(dims)]).astype(np.int64)
        rows_of_level = [sum(self.tasks[i].dim for i in members) for members in self.level_tasks]
        self.level_rows = np.concatenate([[0], np.cumsum(rows_of_level)]).astype(np.int64)
        m = int(self.task_rows[-1])
        self.J = np.zeros((m, robot.nv))
        self.command = np.zeros(m)
        self.error = np.zeros(m)
        self.row_weight = np.concatenate(
            [np.full(d, np.sqrt(self.tasks[i].weight)) for i, d in zip(self.order, dims, strict=True)]
        )
        self.row_linear = np.concatenate([self.tasks[i].linear_mask for i in self.order]).astype(np.bool_)
        self.row_hard = np.concatenate([np.full(d, self.tasks[i].hard) for i, d in zip(self.order, dims, strict=True)])
        # Per task in stack order: its rows, where its linear and angular rows are (for the error norms).
        self._slices = []
        for n, i in enumerate(self.order):
            a, b = int(self.task_rows[n]), int(self.task_rows[n + 1])
            linear = self.row_linear[a:b]
            self._slices.append((i, a, b, np.flatnonzero(linear) + a, np.flatnonzero(~linear) + a))
        self._setup_pose_kernel(robot)
        self._pack(robot.nv)
        self._level_slices = [(int(self.level_rows[k]), int(self.level_rows[k + 1]), self.row_hard[self.level_rows[k] :
                               self.level_rows[k + 1]].copy()) for k in range(len(self.priorities))]  # fmt: skip

    def _setup_pose_kernel(self, robot: Robot) -> None:
        """Pose tasks and one-dof postures go through :func:`~geoavoid.tasks.compiled.fill_tasks`; others ``fill``."""
        pose: list[tuple[int, int]] = []
        posture: list[tuple[int, int]] = []
        other: list[tuple[int, int]] = []
        for n, i in enumerate(self.order):
            task = self.tasks[i]
            if isinstance(task, FrameTask):
                pose.append((n, i))
            elif isinstance(task, PostureTask) and np.all(robot.one_dof_config_index[task.velocity_rows] >= 0):
                posture.append((n, i))  # one-dof joints only
            else:
                other.append((n, i))
        self._other = [(i, int(self.task_rows[n]), int(self.task_rows[n + 1])) for n, i in other]
        self._pose: list[FrameTask] = [self.tasks[i] for _, i in pose]  # type: ignore[misc]  # FrameTask by the test above
        T = len(pose)
        self._pose_params = np.array([pack_pose(task) for task in self._pose]).reshape(T, WIDTH)
        self._pose_rows = np.full((T, 6), -1, dtype=np.int64)
        for k, task in enumerate(self._pose):
            first = {"frame": 0, "position": 0, "orientation": 3}[task.kind]
            self._pose_rows[k, : task.dim] = first + task.mask
        self._pose_offsets = np.array([self.task_rows[n] for n, _ in pose], dtype=np.int64)
        self._pose_frames = np.array([robot.frame_id(task.frame) for task in self._pose], dtype=np.int64)
        self._pose_support = robot.frame_support(self._pose_frames)
        # Posture rows: (buffer row, q index, v index), (target, gain).
        table, values = [], []
        for n, i in posture:
            held = self.tasks[i]
            assert isinstance(held, PostureTask)
            for r, v in enumerate(held.velocity_rows):
                iq = int(robot.one_dof_config_index[v])
                table.append((int(self.task_rows[n]) + r, iq, int(v)))
                values.append((float(held.q_reference[iq]), held.feedback_gain))
        self._posture = np.array(table, dtype=np.int64).reshape(-1, 3)
        self._posture_values = np.array(values, dtype=float).reshape(-1, 2)
        self._compiled = bool(T or len(table))
        self._pose_placements = np.zeros((T, 12))  # where the placements are read one by one (no placements_view)
        self._pose_refs: tuple[object, list] = (None, [])
        self._tables: tuple[object, tuple | None] = (None, None)  # (data, compiled_tables) while read in place

    def _pack(self, nv: int) -> None:
        """The static tables in three arrays (:attr:`layout`); the attributes become views of them."""
        P, R, M = len(self._pose), len(self._posture), len(self.command)
        ints = np.concatenate([[self.n_levels, len(self.tasks), P, R, M, nv], self.level_rows, self.task_rows,
                               self._pose_rows.ravel(), self._pose_offsets, self._posture.ravel()]).astype(np.int64)
        floats = np.concatenate([self.row_weight, self._pose_params.ravel(), self._posture_values.ravel()])
        bools = np.concatenate([self.row_linear, self.row_hard, self._pose_support.ravel()]).astype(np.bool_)
        #: The buffers and tables as the fused kernels take them (:func:`~geoavoid.tasks.compiled.unpack_layout`):
        #: (J, command, error, ints, floats, bools).
        self.layout = (self.J, self.command, self.error, ints, floats, bools)
        (_, _, _, self.level_rows, self.task_rows, self.row_weight, self.row_linear, self.row_hard, self._pose_rows,
         self._pose_offsets, self._posture, self._pose_params, self._posture_values,
         self._pose_support) = unpack_layout.py_func(self.layout)  # fmt: skip  # the same views, nothing compiled
        assert len(ints) == HEADER + self.n_levels + len(self.tasks) + 2 + 7 * P + 3 * R

    def _placements(self, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
        """The frame placements (F, 12) the pose tasks read, and each pose task's row there."""
        view = robot.placements()
        if view is not None:
            return view, self._pose_frames
        data = robot.data
        if self._pose_refs[0] is not data:  # references into data.oMf, taken again if data is replaced
            self._pose_refs = (data, [data.oMf[int(f)] for f in self._pose_frames])
        for k, placement in enumerate(self._pose_refs[1]):
            self._pose_placements[k, :9] = placement.rotation.ravel(order="F")
            self._pose_placements[k, 9:] = placement.translation
        return self._pose_placements, np.arange(len(self._pose_frames))

    @property
    def python_filled(self) -> tuple[str, ...]:
        """The tasks whose rows :meth:`fill` computes in Python (after :meth:`start`); the others' are compiled."""
        return tuple(self.tasks[i].name for i, _, _ in self._other)

    def compiled_tables(self, robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The placements :func:`~geoavoid.tasks.compiled.fill_tasks` reads at this step: (Jw, placements, frames).

        Besides :attr:`layout`, q and t (after :meth:`start`). The fused steps
        hand them to their kernel, which fills the compiled rows there
        (:meth:`fill_in_python` fills the others before).
        """
        of, tables = self._tables
        if of is robot.data and tables is not None:  # views of this data's memory: the same tuple each step
            return tables
        placements, frames = self._placements(robot)
        tables = (robot.joint_jacobians(), placements, frames)
        if placements is not self._pose_placements:  # read in place (not copied frame by frame): kept
            self._tables = (robot.data, tables)
        return tables

    def fill_in_python(self, robot: Robot, q: np.ndarray, t: float) -> None:
        """The rows of the tasks :attr:`python_filled` names, at ``q`` (kinematics computed there), time ``t`` [s]."""
        for i, a, b in self._other:
            self.tasks[i].fill(robot, q, t, self.J[a:b], self.command[a:b], self.error[a:b])

    def fill(self, robot: Robot, q: np.ndarray, t: float) -> None:
        """Every task's rows at ``q`` (kinematics computed there), time ``t`` [s], into the buffers."""
        if self._compiled:
            fill_tasks(self.compiled_tables(robot), self.layout, q, float(t))
        self.fill_in_python(robot, q, t)

    def evaluate(self, robot: Robot, q: np.ndarray, t: float) -> StackValue:
        """Every task and level at ``q`` (the robot's kinematics already computed there), time ``t`` [s]."""
        self.fill(robot, q, t)
        values: list[TaskValue | None] = [None] * len(self.tasks)
        e = self.error
        for i, a, b, lin_rows, ang_rows in self._slices:
            lin = math.sqrt(float(e[lin_rows] @ e[lin_rows])) if len(lin_rows) else math.nan
            ang = math.sqrt(float(e[ang_rows] @ e[ang_rows])) if len(ang_rows) else math.nan
            values[i] = TaskValue(e[a:b].copy(), self.J[a:b].copy(), self.command[a:b].copy(), lin, ang)
        w = self.row_weight
        levels = tuple(
            Level(priority, members, w[a:b, None] * self.J[a:b], w[a:b] * self.command[a:b], hard)
            for priority, members, (a, b, hard) in zip(self.priorities, self.level_tasks, self._level_slices,
                                                        strict=True)
        )  # fmt: skip
        return StackValue(tuple(values), levels)  # type: ignore[arg-type]
