r"""Robot models: a Pinocchio model plus the link segments that carry the capsules.

A robot is built either from a Denavit-Hartenberg table (:func:`dh_model`) or from
a URDF file (:meth:`Robot.from_urdf`). Pinocchio does all kinematics; this module
only names the points the link capsules run between and collects, at one
configuration, everything the distance models and the controllers need
(:class:`KinematicState`).

All lengths are in [m], angles in [rad].
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pinocchio as pin

from ._compiled import njit
from .exceptions import ModelError, UnknownFrame
from .files import c_stderr_captured

logger = logging.getLogger(__name__)


@njit
def point_jacobians(J, points, support, out):  # noqa: ANN001, ANN201 - compiled
    r"""Translational Jacobians of points from the joint Jacobians :math:`J` (6, nv) in the WORLD frame.

    Column c of :math:`J` is a twist at the world origin, so a point p moving
    with it has :math:`v = v_c + \omega_c \times p`; ``support`` (K, nv) says
    which columns move each point. Fills ``out`` (K, 3, nv) [m/rad].
    """  # pragma: no cover - compiled
    for k in range(points.shape[0]):
        px, py, pz = points[k, 0], points[k, 1], points[k, 2]
        for c in range(J.shape[1]):
            if support[k, c]:
                wx, wy, wz = J[3, c], J[4, c], J[5, c]
                out[k, 0, c] = J[0, c] + wy * pz - wz * py
                out[k, 1, c] = J[1, c] + wz * px - wx * pz
                out[k, 2, c] = J[2, c] + wx * py - wy * px
            else:
                out[k, 0, c] = 0.0
                out[k, 1, c] = 0.0
                out[k, 2, c] = 0.0


_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)

#: Doubles per ``pin.SE3`` in ``data.oMf``: the rotation (column-major, 9), then the translation (3).
SE3_DOUBLES = 12


def placements_view(data: pin.Data) -> np.ndarray | None:
    """``data.oMf`` as one read-only array (nframes, 12) that shares Pinocchio's memory, or None.

    Each row is a frame's rotation (column-major) and translation
    (:data:`SE3_DOUBLES`); it follows every ``updateFramePlacements``, so a
    step reads every placement in compiled code instead of one Python access
    per frame (about 0.4 us each). ``data.oMf`` is one ``std::vector``, so
    this holds wherever Pinocchio lays an SE3 out as 12 doubles; the layout
    is checked here, frame by frame (addresses and values), and None returned
    where it does not hold: callers then read frame by frame. The view does not
    keep ``data`` alive: keep a reference to ``data`` beside it.
    """
    oMf = data.oMf
    n = len(oMf)
    if n == 0:
        return None
    first = oMf[0].rotation
    base = first.ctypes.data
    step = SE3_DOUBLES * 8
    view = np.lib.stride_tricks.as_strided(first, shape=(n, SE3_DOUBLES), strides=(step, 8), writeable=False)
    for i in range(n):
        rotation, translation = oMf[i].rotation, oMf[i].translation
        if (rotation.ctypes.data != base + i * step or translation.ctypes.data != base + i * step + 72
                or rotation.strides != (8, 24) or translation.strides != (8,)):  # fmt: skip
            return None
        if not (np.array_equal(view[i, :9], rotation.ravel(order="F")) and np.array_equal(view[i, 9:], translation)):
            return None
    return view


@njit
def gather_translations(placements, frames, out):  # noqa: ANN001, ANN201 - compiled
    """``out[k]`` = the translation [m] of frame ``frames[k]`` in ``placements`` (:func:`placements_view`)."""
    for k in range(len(frames)):
        f = frames[k]
        out[k, 0], out[k, 1], out[k, 2] = placements[f, 9], placements[f, 10], placements[f, 11]


#: What "no limit" is clamped to in the limits the controllers read (Pinocchio uses the largest double).
_UNLIMITED = 1e10

Convention = Literal["standard", "modified"]
ThetaReading = Literal["home", "offset"]
RootJoint = Literal["fixed", "planar", "free_flyer"]


@dataclass(frozen=True)
class DHRow:
    """One row of a D-H table: ``theta`` [rad], ``alpha`` [rad], ``d`` [m], ``a`` [m]."""

    theta: float
    alpha: float
    d: float
    a: float


@dataclass(frozen=True)
class LinkSpec:
    """A link: a capsule of ``radius`` [m] around a segment between two points of the robot.

    The segment runs from the point ``start_offset`` [m] of frame ``frame_start``
    (in that frame's axes; default its origin) to the point ``end_offset`` of
    ``frame_end``. ``body`` names the URDF link the capsule stands for in an
    SRDF (default: the body its start frame moves with, see :meth:`Robot.body_of`).
    """

    name: str
    frame_start: str
    frame_end: str
    radius: float
    start_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    end_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    body: str | None = None


def _rz(angle: float) -> pin.SE3:
    return pin.SE3(pin.utils.rotate("z", angle), np.zeros(3))


def _rx(angle: float) -> pin.SE3:
    return pin.SE3(pin.utils.rotate("x", angle), np.zeros(3))


def _translation(x: float, y: float, z: float) -> pin.SE3:
    return pin.SE3(np.eye(3), np.array([x, y, z], dtype=float))


def dh_model(
    rows: Sequence[DHRow],
    convention: Convention = "standard",
    theta: ThetaReading = "home",
    q_min: Sequence[float] | None = None,
    q_max: Sequence[float] | None = None,
    qdot_max: Sequence[float] | None = None,
) -> pin.Model:
    r"""Build a serial chain of revolute joints from a D-H table.

    Standard (distal) convention, joint i turning about :math:`z_{i-1}`:

    .. math:: A_i = R_z(\theta_i)\, T_z(d_i)\, T_x(a_i)\, R_x(\alpha_i)

    Modified (Craig) convention, row i holding :math:`\alpha_{i-1}, a_{i-1}`:

    .. math:: A_i = R_x(\alpha_{i-1})\, T_x(a_{i-1})\, R_z(\theta_i)\, T_z(d_i)

    With ``theta="home"`` the joint value is the D-H angle, :math:`\theta_i = q_i`,
    and the theta column is only the home posture; with ``theta="offset"``,
    :math:`\theta_i = q_i + \theta^{table}_i`.

    The model gets one operational frame per D-H frame, ``frame_0`` (the base)
    to ``frame_n``, so links and the end effector can be named by frame.

    Args:
        rows: The table, one :class:`DHRow` per joint.
        convention: ``"standard"`` or ``"modified"``.
        theta: ``"home"`` or ``"offset"``.
        q_min: Lower joint limits [rad], default unlimited.
        q_max: Upper joint limits [rad], default unlimited.
        qdot_max: Joint speed limits [rad/s], default unlimited.

    Returns:
        A Pinocchio model with ``len(rows)`` revolute joints named ``joint_1`` ...

    Raises:
        ModelError: On an empty table or an unknown convention.
    """
    if len(rows) == 0:
        raise ModelError("the D-H table has no rows")
    if convention not in ("standard", "modified"):
        raise ModelError(f"unknown D-H convention {convention!r}; expected 'standard' or 'modified'")
    if theta not in ("home", "offset"):
        raise ModelError(f"unknown theta reading {theta!r}; expected 'home' or 'offset'")
    n = len(rows)
    big = 1e10
    lo = np.full(n, -big) if q_min is None else np.asarray(q_min, dtype=float)
    hi = np.full(n, big) if q_max is None else np.asarray(q_max, dtype=float)
    vmax = np.full(n, big) if qdot_max is None else np.asarray(qdot_max, dtype=float)

    model = pin.Model()
    model.name = "dh_robot"
    model.addFrame(pin.Frame("frame_0", 0, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    parent = 0
    placement = pin.SE3.Identity()  # of joint i in the frame of joint i-1
    for i, row in enumerate(rows, start=1):
        offset = _rz(row.theta) if theta == "offset" else pin.SE3.Identity()
        if convention == "standard":
            joint_placement = placement
            # D-H frame i seen from joint i (whose z is z_{i-1}).
            frame_in_joint = offset * _translation(0, 0, row.d) * _translation(row.a, 0, 0) * _rx(row.alpha)
            placement = frame_in_joint
        else:
            joint_placement = _rx(row.alpha) * _translation(row.a, 0, 0) * _translation(0, 0, row.d)
            joint_placement = joint_placement * offset
            frame_in_joint = pin.SE3.Identity()
        joint_id = model.addJoint(
            parent,
            pin.JointModelRZ(),
            joint_placement,
            f"joint_{i}",
            np.array([1e10]),
            vmax[i - 1 : i],
            lo[i - 1 : i],
            hi[i - 1 : i],
        )
        model.appendBodyToJoint(joint_id, pin.Inertia.Identity(), pin.SE3.Identity())
        model.addFrame(pin.Frame(f"frame_{i}", joint_id, 0, frame_in_joint, pin.FrameType.OP_FRAME))
        parent = joint_id
    return model


@dataclass(frozen=True)
class KinematicState:
    r"""Everything the distance models and the controllers read at one configuration.

    Attributes:
        q: Configuration, shape (nq,) [rad].
        ee_position: End-effector position in the base frame, shape (3,) [m].
        ee_rotation: End-effector orientation in the base frame, shape (3, 3).
        J: Geometric end-effector Jacobian in the base frame, linear rows first,
            shape (6, nv): :math:`[v; \omega] = J \dot q`.
        points: Origins of the frames the links run between, shape (K, 3) [m].
        J_points: Their translational Jacobians, shape (K, 3, nv) [m/rad].
        start_index: Index in ``points`` of each link's start, shape (L,).
        end_index: Index in ``points`` of each link's end, shape (L,).

    ``segment_start``, ``segment_end`` (L, 3) and ``J_start``, ``J_end``
    (L, 3, nv) are the same points and Jacobians per link.
    """

    q: np.ndarray
    ee_position: np.ndarray
    ee_rotation: np.ndarray
    J: np.ndarray
    points: np.ndarray
    J_points: np.ndarray
    start_index: np.ndarray
    end_index: np.ndarray

    @property
    def segment_start(self) -> np.ndarray:
        """Start point of each link segment, shape (L, 3) [m]."""
        return self.points[self.start_index]

    @property
    def segment_end(self) -> np.ndarray:
        """End point of each link segment, shape (L, 3) [m]."""
        return self.points[self.end_index]

    @property
    def J_start(self) -> np.ndarray:
        """Translational Jacobian of each start point, shape (L, 3, nv) [m/rad]."""
        return self.J_points[self.start_index]

    @property
    def J_end(self) -> np.ndarray:
        """Translational Jacobian of each end point, shape (L, 3, nv) [m/rad]."""
        return self.J_points[self.end_index]


class Robot:
    """A Pinocchio model, its end-effector frame and its capsule links.

    Args:
        model: The Pinocchio model (copied when a link end has an offset: the
            offset points become operational frames ``<link>_start`` / ``<link>_end``).
        links: The capsule links, each between two points of the robot.
        end_effector: Name of the end-effector frame; None for a robot whose
            tasks name their own frames (``KinematicState.J`` is then zero).
        home: Home configuration, shape (nq,), default ``pin.neutral``.
        skipped_geometries: Names of URDF collision geometries that were not
            turned into capsules (meshes, boxes), for the warnings.

    Raises:
        ModelError: When a frame does not exist, a radius is not positive or
            two links share a name.
    """

    def __init__(
        self,
        model: pin.Model,
        links: Sequence[LinkSpec],
        end_effector: str | None,
        home: np.ndarray | None = None,
        skipped_geometries: Sequence[str] = (),
    ) -> None:
        links = tuple(links)
        names = [link.name for link in links]
        if len(set(names)) != len(names):
            raise ModelError(f"link names must be unique; got {names}")
        if any(np.any(link.start_offset) or np.any(link.end_offset) for link in links):
            model = pin.Model(model)
        self.model = model
        #: The links as given (frames and offsets), before their offset ends became frames of the model.
        self.link_specs = links
        self.links = tuple(self._with_offset_frames(link) for link in links)
        self.data = model.createData()
        self.skipped_geometries = tuple(skipped_geometries)
        #: The URDF the robot was read from (:meth:`from_urdf`; None for D-H), for its visual meshes on the 3-D page.
        self.urdf_path: Path | None = None
        #: How many collision geometries of each kind a URDF's collision model had (``from_urdf``).
        self.collision_kinds: dict[str, int] = {}
        self.ee_frame_id = 0 if end_effector is None else self._frame_id(end_effector)
        self.end_effector = end_effector
        point_names: list[str] = []
        for link in self.links:
            if not (np.isfinite(link.radius) and link.radius > 0):
                raise ModelError(f"link {link.name!r}: radius must be > 0; got {link.radius}")
            for frame in (link.frame_start, link.frame_end):
                self._frame_id(frame)
                if frame not in point_names:
                    point_names.append(frame)
        self.point_names = tuple(point_names)
        self._point_ids = [self._frame_id(name) for name in point_names]
        # Which velocity coordinates move each link point: the joints supporting its frame's joint.
        self._point_support = np.zeros((len(point_names), model.nv), dtype=np.bool_)
        for k, fid in enumerate(self._point_ids):
            for j in model.supports[model.frames[fid].parentJoint]:
                if j:
                    joint = model.joints[j]
                    self._point_support[k, joint.idx_v : joint.idx_v + joint.nv] = True
        self._placements_of: object = None  # the data whose oMf _placements refers to (see _placements)
        self._view_of: tuple[object, np.ndarray | None] = (None, None)  # (data, its placements_view)
        self._point_id_array = np.array(self._point_ids, dtype=np.int64)
        self._start_index = np.array([point_names.index(lk.frame_start) for lk in self.links], int)
        self._end_index = np.array([point_names.index(lk.frame_end) for lk in self.links], int)
        self.link_radii = np.array([link.radius for link in self.links], dtype=float)
        self.home = pin.neutral(model) if home is None else np.asarray(home, dtype=float)
        self.q_min = np.asarray(model.lowerPositionLimit, dtype=float).copy()
        self.q_max = np.asarray(model.upperPositionLimit, dtype=float).copy()
        self.qdot_max = np.minimum(np.asarray(model.velocityLimit, dtype=float), _UNLIMITED)
        #: Joint acceleration limits (nv,) [rad/s^2]; ``_UNLIMITED``: none (URDF has no such field).
        self.qddot_max = np.full(model.nv, _UNLIMITED)
        self._freeze_limits()  # other limits: with_limits, a copy (a scenario's robot is shared)
        # The box works in the velocity space: one coordinate per nv. Joints with
        # nq == nv == 1 have position limits there; the planar and free-flyer
        # bases (and other multi-dof joints) have speed limits only.
        self._box_q = np.full(self.nv, -1, dtype=int)
        for joint in model.joints[1:]:
            if joint.nq == 1 and joint.nv == 1:
                self._box_q[joint.idx_v] = joint.idx_q
        self._identity_box = bool(self.nq == self.nv and np.all(self._box_q == np.arange(self.nv)))

    @property
    def box_lower(self) -> np.ndarray:
        """Lower position limits in the box's coordinates (nv,) [rad or m]; unlimited for multi-dof joints."""
        if self._identity_box:
            return np.maximum(self.q_min, -_UNLIMITED)
        return np.where(self._box_q >= 0, np.maximum(self.q_min[np.maximum(self._box_q, 0)], -_UNLIMITED), -_UNLIMITED)

    @property
    def box_upper(self) -> np.ndarray:
        """Upper position limits in the box's coordinates (nv,) [rad or m]; unlimited for multi-dof joints."""
        if self._identity_box:
            return np.minimum(self.q_max, _UNLIMITED)
        return np.where(self._box_q >= 0, np.minimum(self.q_max[np.maximum(self._box_q, 0)], _UNLIMITED), _UNLIMITED)

    def box_coordinates(self, q: np.ndarray) -> np.ndarray:
        """The configuration in the box's coordinates, shape (nv,): ``q`` of one-dof joints, 0 elsewhere."""
        if self._identity_box:
            return q
        return np.where(self._box_q >= 0, np.asarray(q)[np.maximum(self._box_q, 0)], 0.0)

    def _with_offset_frames(self, link: LinkSpec) -> LinkSpec:
        """``link`` with its offset ends replaced by new operational frames on the same joints."""
        ends = []
        ends_given = (("start", link.frame_start, link.start_offset), ("end", link.frame_end, link.end_offset))
        for which, frame, offset in ends_given:
            if not np.any(offset):
                ends.append(frame)
                continue
            parent = self.model.frames[self._frame_id(frame)]
            name = f"{link.name}_{which}"
            if self.model.existFrame(name):
                raise ModelError(f"link {link.name!r}: the model already has a frame {name!r}")
            placement = parent.placement * pin.SE3(np.eye(3), np.asarray(offset, dtype=float))
            frame_id = self._frame_id(frame)
            self.model.addFrame(pin.Frame(name, parent.parentJoint, frame_id, placement, pin.FrameType.OP_FRAME))
            ends.append(name)
        return LinkSpec(link.name, ends[0], ends[1], link.radius, body=link.body or self.body_of(link.frame_start))

    def frame_id(self, name: str) -> int:
        """Pinocchio id of frame ``name``.

        Raises:
            UnknownFrame: When the model has no such frame.
        """
        return self._frame_id(name)

    def body_of(self, frame: str) -> str:
        """The URDF link (BODY frame) that ``frame`` moves with, as an SRDF names it.

        A BODY frame is its own; any other frame follows its parent frames on
        the same joint until a BODY frame, or else takes the first body that
        joint carries (the joint's name when it carries none, as in a D-H model).
        """
        frames = self.model.frames
        i = self._frame_id(frame)
        while True:
            f = frames[i]
            if f.type == pin.FrameType.BODY:
                return f.name
            parent = f.parentFrame
            if f.type == pin.FrameType.JOINT or parent == i or frames[parent].parentJoint != f.parentJoint:
                break
            i = parent
        carried = [g.name for g in frames if g.type == pin.FrameType.BODY and g.parentJoint == f.parentJoint]
        return carried[0] if carried else self.model.names[f.parentJoint]

    @property
    def nq(self) -> int:
        """Dimension of the configuration vector."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Dimension of the velocity vector."""
        return int(self.model.nv)

    def with_limits(
        self,
        lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None,
        velocity: Sequence[float] | None = None,
        acceleration: Sequence[float] | None = None,
    ) -> Robot:
        """A copy of this robot with other joint limits (None keeps a limit as it is).

        Args:
            lower: Lower position limits (nq,) [rad or m].
            upper: Upper position limits (nq,) [rad or m].
            velocity: Speed limits (nv,) [rad/s], > 0.
            acceleration: Acceleration limits (nv,) [rad/s^2], > 0.

        Raises:
            ModelError: For a list of the wrong length, a non-positive speed or
                acceleration limit, or a lower limit above its upper one.
        """
        robot = copy.copy(self)
        for name, values, n, attr in (("lower", lower, self.nq, "q_min"), ("upper", upper, self.nq, "q_max"),
                                      ("velocity", velocity, self.nv, "qdot_max"),
                                      ("acceleration", acceleration, self.nv, "qddot_max")):  # fmt: skip
            if values is None:
                setattr(robot, attr, getattr(self, attr).copy())
                continue
            array = np.asarray(values, dtype=float)
            if array.shape != (n,):
                raise ModelError(f"joint limits {name}: expected {n} values, one per joint; got {array.size}")
            if name in ("velocity", "acceleration") and not np.all(array > 0):
                raise ModelError(f"joint limits {name}: expected values > 0; got {array.tolist()}")
            setattr(robot, attr, np.minimum(array, _UNLIMITED) if name in ("velocity", "acceleration") else array)
        bad = np.flatnonzero(robot.q_min > robot.q_max)
        if len(bad):
            i = int(bad[0])
            raise ModelError(f"joint limits: joint {i + 1} has lower {robot.q_min[i]:g} above upper {robot.q_max[i]:g}")
        robot._freeze_limits()
        return robot

    def _freeze_limits(self) -> None:
        """Make the limit arrays read-only: a robot's limits change only through :meth:`with_limits`."""
        for limits in (self.q_min, self.q_max, self.qdot_max, self.qddot_max):
            limits.setflags(write=False)

    @property
    def link_support(self) -> np.ndarray:
        """Which joint velocities move each link (L, nv) bool: those supporting either end's frame (a copy)."""
        return self._point_support[self._start_index] | self._point_support[self._end_index]

    def rigidly_attached(self, a: int, b: int) -> bool:
        """Whether links ``a`` and ``b`` (indices) are moved by the same joints at both ends (no relative motion)."""
        rows = self._point_support[[self._start_index[a], self._end_index[a], self._start_index[b], self._end_index[b]]]
        return bool(np.all(rows == rows[0]))

    @property
    def velocity_names(self) -> tuple[str, ...]:
        """Name of each joint velocity (nv,): the joint's name, with ``[i]`` for a joint of several dofs."""
        names = [""] * self.nv
        for j in range(1, self.model.njoints):
            joint = self.model.joints[j]
            for i in range(joint.nv):
                names[joint.idx_v + i] = self.model.names[j] if joint.nv == 1 else f"{self.model.names[j]}[{i}]"
        return tuple(names)

    @property
    def point_frame_ids(self) -> tuple[int, ...]:
        """Pinocchio frame ids of the link points, in the order of ``KinematicState.points``."""
        return tuple(self._point_ids)

    @property
    def link_start_index(self) -> np.ndarray:
        """Index (L,) in ``KinematicState.points`` of each link's start (not to be written)."""
        return self._start_index

    @property
    def link_end_index(self) -> np.ndarray:
        """Index (L,) in ``KinematicState.points`` of each link's end (not to be written)."""
        return self._end_index

    @property
    def one_dof_config_index(self) -> np.ndarray:
        """For each velocity coordinate (nv,), the configuration index of its one-dof joint.

        -1 for the coordinates of multi-dof joints (planar and free-flyer bases), which have no position box.
        """
        return self._box_q

    @property
    def link_point_index(self) -> np.ndarray:
        """Indices (L, 2) int64 of each link's start and end in ``KinematicState.points``."""
        return np.column_stack([self._start_index, self._end_index]).astype(np.int64).reshape(-1, 2)

    @property
    def link_names(self) -> tuple[str, ...]:
        """Names of the capsule links, in order."""
        return tuple(link.name for link in self.links)

    def _frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            known = [f.name for f in self.model.frames]
            raise UnknownFrame(name, known)
        return int(self.model.getFrameId(name))

    def kinematic_arrays(
        self, q: np.ndarray, out: tuple[np.ndarray, np.ndarray] | None = None, end_effector: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The raw outputs of the Pinocchio calls at ``q``, without the :class:`KinematicState`.

        One ``computeJointJacobians`` (which runs the forward kinematics), one
        ``updateFramePlacements``, then one ``getFrameJacobian`` per frame used;
        with ``out``, the link points' Jacobians come from the joint Jacobians
        instead (:func:`point_jacobians`, one compiled call): the plain path and
        the fused steps then check each other.

        Args:
            q: Configuration, shape (nq,) [rad].
            out: Buffers ``(points (K, 3), J_points (K, 3, nv))`` to fill and
                return instead of fresh arrays (a caller that uses them before
                the next call saves about a microsecond).
            end_effector: False skips the end effector's Jacobian and pose
                (a task stack reads its own frames); they are then empty arrays.

        Returns:
            ``(points (K, 3), J_points (K, 3, nv), J (6, nv), ee_position (3,), ee_rotation (3, 3))``,
            as in :class:`KinematicState`; all fresh but the ``out`` buffers.
        """
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        placements, ee = self._placements()
        if out is None:
            points = np.array([placement.translation for placement in placements])
            J_points = np.array([pin.getFrameJacobian(model, data, i, world)[:3] for i in self._point_ids])
        else:  # the fused steps: the point Jacobians from the joint Jacobians, compiled (point_jacobians)
            points, J_points = out
            view = self.placements()
            if view is not None:
                gather_translations(view, self._point_id_array, points)
            else:
                for k in range(len(placements)):
                    points[k] = placements[k].translation
            point_jacobians(data.J, points, self._point_support, J_points)
        if not end_effector:
            return points, J_points, _EMPTY, _EMPTY, _EMPTY
        J = pin.getFrameJacobian(model, data, self.ee_frame_id, world)
        return points, J_points, J, ee.translation.copy(), ee.rotation.copy()

    def __getstate__(self) -> dict:
        """Copies and pickles leave out the references into ``data.oMf`` (a copy takes its own)."""
        state = self.__dict__.copy()
        state["_placements_of"] = None
        state.pop("_placement_refs", None)
        state["_view_of"] = (None, None)
        return state

    def placements(self) -> np.ndarray | None:
        """:func:`placements_view` of the robot's ``data`` (taken again if ``data`` is replaced), or None."""
        data, view = self._view_of
        if data is not self.data:
            self._view_of = (self.data, placements_view(self.data))  # holds data as long as the view
            view = self._view_of[1]
        return view

    def _placements(self) -> tuple[list[pin.SE3], pin.SE3]:
        """References into ``data.oMf`` for the link points and the end effector.

        They stay valid as long as ``data`` (its frame vector never grows) and
        skip a lookup per frame and step; they are taken again if ``data`` is replaced.
        """
        if self._placements_of is not self.data:
            oMf = self.data.oMf
            self._placement_refs = ([oMf[i] for i in self._point_ids], oMf[self.ee_frame_id])
            self._placements_of = self.data
        return self._placement_refs

    def kinematics(self, q: np.ndarray) -> KinematicState:
        """Forward kinematics and Jacobians at ``q`` (see :meth:`kinematic_arrays`).

        Args:
            q: Configuration, shape (nq,) [rad].

        Returns:
            The :class:`KinematicState` at ``q``.
        """
        points, J_points, J, ee_position, ee_rotation = self.kinematic_arrays(q)
        return KinematicState(
            q=np.array(q, dtype=float),
            ee_position=ee_position,
            ee_rotation=ee_rotation,
            J=J,
            points=points,
            J_points=J_points,
            start_index=self._start_index,
            end_index=self._end_index,
        )

    @classmethod
    def from_dh(
        cls,
        rows: Sequence[DHRow],
        links: Sequence[LinkSpec],
        end_effector: str | None = None,
        convention: Convention = "standard",
        theta: ThetaReading = "home",
        q_min: Sequence[float] | None = None,
        q_max: Sequence[float] | None = None,
        qdot_max: Sequence[float] | None = None,
    ) -> Robot:
        """Robot from a D-H table (see :func:`dh_model`); end effector default ``frame_n``."""
        model = dh_model(rows, convention, theta, q_min, q_max, qdot_max)
        home = np.array([r.theta for r in rows]) if theta == "home" else np.zeros(len(rows))
        ee = end_effector if end_effector is not None else f"frame_{len(rows)}"
        return cls(model, links, ee, home=home)

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        links: Sequence[LinkSpec],
        end_effector: str | None,
        locked_joints: Sequence[str] = (),
        locked_values: Sequence[float] | None = None,
        root_joint: RootJoint = "fixed",
        collision_capsules: bool = False,
        package_dirs: Sequence[str | Path] | None = None,
        fit: int = 0,
    ) -> Robot:
        """Robot from a URDF file; meshes are not needed unless ``collision_capsules`` reads them.

        Args:
            path: URDF file.
            links: Capsule links between points of the URDF model.
            end_effector: Frame of the end effector (None: tasks name theirs).
            locked_joints: Joints removed from the model (e.g. gripper fingers),
                held at ``locked_values`` (default: their neutral value).
            locked_values: Values [rad or m] of the locked joints.
            root_joint: ``"fixed"`` (the URDF's root is the world), ``"planar"``
                (x, y, yaw: a mobile base) or ``"free_flyer"`` (a floating base).
            collision_capsules: Also turn the URDF's capsule, cylinder and sphere
                collision geometries into links (:func:`urdf_collision_links`),
                before ``links``.
            package_dirs: Where ``package://`` mesh paths are looked up; default
                the URDF's folder and every folder above it (as a config does).
            fit: With ``collision_capsules``, fit this many capsules to the
                collision meshes (and boxes) of each URDF link
                (:mod:`geoavoid.geometry.fit`: every vertex inside); 0 skips them.

        Raises:
            ModelError: If the file cannot be parsed or a joint is unknown.
        """
        roots = {"fixed": None, "planar": pin.JointModelPlanar, "free_flyer": pin.JointModelFreeFlyer}
        if root_joint not in roots:
            raise ModelError(f"unknown root joint {root_joint!r}; expected one of {list(roots)}")
        try:
            with c_stderr_captured() as printed:
                make_root = roots[root_joint]
                if make_root is None:
                    full = pin.buildModelFromUrdf(str(path))
                else:
                    full = pin.buildModelFromUrdf(str(path), make_root())
                geometry = None
                if collision_capsules:
                    above = [Path(path).resolve().parent, *Path(path).resolve().parents]
                    dirs = [str(d) for d in (above if package_dirs is None else package_dirs)]
                    geometry = pin.buildGeomFromUrdf(full, str(path), pin.COLLISION, package_dirs=dirs)
        except (ValueError, RuntimeError) as err:
            parser = " ".join(printed[0].split()) if printed and printed[0].strip() else ""
            detail = " ".join(str(err).split()) + (f" (the URDF parser: {parser[:200]})" if parser else "")
            raise ModelError(f"cannot read URDF {str(path)!r}: {detail}") from err
        if printed and printed[0].strip():  # a URDF read with complaints: said once, on one line
            logger.warning("URDF %s: %s", path, " ".join(printed[0].split())[:300])
        model = full
        if locked_joints:
            ids = []
            for name in locked_joints:
                if not full.existJointName(name):
                    raise ModelError(f"joint {name!r} is not in {str(path)!r}")
                ids.append(full.getJointId(name))
            q_ref = pin.neutral(full)
            if locked_values is not None:
                for name, value in zip(locked_joints, locked_values, strict=True):
                    q_ref[full.joints[full.getJointId(name)].idx_q] = value
            if geometry is None:
                model = pin.buildReducedModel(full, ids, q_ref)
            else:
                model, geometry = pin.buildReducedModel(full, geometry, ids, q_ref)
        skipped: list[str] = []
        kinds: dict[str, int] = {}
        if geometry is not None:
            from_urdf, skipped, kinds = urdf_collision_links(model, geometry, fit)
            links = [*from_urdf, *links]
        robot = cls(model, links, end_effector, skipped_geometries=skipped)
        robot.collision_kinds = kinds
        robot.urdf_path = Path(path).resolve()
        made = ("capsule", "cylinder", "sphere", "fitted")
        if geometry is not None and skipped and not any(k in kinds for k in made):
            logger.warning("%s: the collision model has no capsule, cylinder or sphere; %d geometries skipped "
                           "(meshes, boxes): pass fit=1 to fit capsules to them", path, len(skipped))  # fmt: skip
        return robot


def urdf_collision_links(
    model: pin.Model, geometry: pin.GeometryModel, fit: int = 0
) -> tuple[list[LinkSpec], list[str], dict[str, int]]:
    r"""Capsule links from a collision :class:`pinocchio.GeometryModel`, the geometries skipped, and a count per kind.

    * a capsule gives the same capsule;
    * a cylinder of radius r and length 2h gives the capsule of the same axis,
      length and radius, which contains it (it adds two half-spheres of radius r);
    * a sphere gives a capsule of zero length;
    * meshes (and boxes) are skipped (returned by name), or with ``fit`` >= 1,
      all of one URDF link's are fitted with ``fit`` capsules containing every
      vertex (:func:`geoavoid.geometry.fit.fit_capsules`), named after that
      link (``<link>_fit``, ``<link>_fit1``, ...);
    * other shapes are skipped.

    Each capsule runs between two new points of its geometry's parent joint
    (its placement times :math:`(0, 0, \pm h)`), stands for the URDF link of
    its parent frame in an SRDF, and is named after the geometry. The counts
    are of ``capsule``, ``cylinder``, ``sphere``, ``mesh``, ``box`` and ``other``
    geometries, and of ``fitted`` capsules.
    """
    import coal

    from .geometry.fit import fit_capsules

    links: list[LinkSpec] = []
    skipped: list[str] = []
    kinds: dict[str, int] = {}
    hulls: dict[str, tuple[str, list[np.ndarray]]] = {}  # body -> (joint frame, vertices in the joint frame)

    def joint_frame_of(obj) -> str:  # noqa: ANN001 - a GeometryObject
        joint_frame = 0  # the universe's frame for a geometry on the world
        if obj.parentJoint:
            joint_frame = next(i for i, f in enumerate(model.frames)
                               if f.type == pin.FrameType.JOINT and f.parentJoint == obj.parentJoint)  # fmt: skip
        return model.frames[joint_frame].name

    for obj in geometry.geometryObjects:
        shape = obj.geometry
        if isinstance(shape, (coal.Capsule, coal.Cylinder)):
            half = float(shape.halfLength)
            kind = "capsule" if isinstance(shape, coal.Capsule) else "cylinder"
        elif isinstance(shape, coal.Sphere):
            half, kind = 0.0, "sphere"
        else:
            kind = "box" if isinstance(shape, coal.Box) else ("mesh" if hasattr(shape, "vertices") else "other")
            kinds[kind] = kinds.get(kind, 0) + 1
            if fit >= 1 and kind in ("mesh", "box"):
                if kind == "box":
                    h = np.asarray(shape.halfSide, dtype=float)
                    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
                    vertices = corners
                else:
                    vertices = np.asarray(shape.vertices(), dtype=float).reshape(-1, 3)
                placed = vertices @ obj.placement.rotation.T + obj.placement.translation
                body = model.frames[obj.parentFrame].name
                hulls.setdefault(body, (joint_frame_of(obj), []))[1].append(placed)
            else:
                skipped.append(obj.name)
            continue
        kinds[kind] = kinds.get(kind, 0) + 1
        start = obj.placement.act(np.array([0.0, 0.0, -half]))
        end = obj.placement.act(np.array([0.0, 0.0, half]))
        name = joint_frame_of(obj)
        links.append(LinkSpec(obj.name.replace("-", "_"), name, name, float(shape.radius),
                              tuple(start), tuple(end), body=model.frames[obj.parentFrame].name))  # fmt: skip
    for body, (frame, parts) in hulls.items():
        try:
            capsules = fit_capsules(np.vstack(parts), fit)
        except ValueError as err:
            raise ModelError(f"link {body!r}: cannot fit capsules to its collision meshes ({err})") from None
        for i, cap in enumerate(capsules):
            name = f"{body}_fit" + (str(i + 1) if len(capsules) > 1 else "")
            links.append(LinkSpec(name.replace("-", "_"), frame, frame, float(cap.radius), tuple(cap.start),
                                  tuple(cap.end), body=body))  # fmt: skip
            kinds["fitted"] = kinds.get("fitted", 0) + 1
    return links, skipped, kinds
