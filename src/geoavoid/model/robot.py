r"""Robot models: a Pinocchio model plus the link segments that carry the capsules.

A robot is built either from a Denavit-Hartenberg table (:func:`~.dh.dh_model`) or from
a URDF file (:meth:`Robot.from_urdf`, :mod:`.urdf`). Pinocchio does all kinematics; this module
only names the points the link capsules run between and collects, at one
configuration, everything the distance models and the controllers need
(:class:`~.placements.KinematicState`).

All lengths are in [m], angles in [rad].
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import ModelError, UnknownFrame
from .dh import Convention, DHRow, ThetaReading, dh_model
from .limits import JointBox, JointLimits
from .links import LinkSpec
from .placements import KinematicState, frame_kinematics, placements_view
from .urdf import read_urdf

_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)
_NO_JACOBIAN, _NO_POSITION = np.zeros((0, 0)), np.zeros(0)  # frame_kinematics without the end effector (unwritten)
_NO_PLACEMENTS = np.zeros((0, 12))  # frame_kinematics with the points read frame by frame
_NO_PLACEMENTS.setflags(write=False)  # the type of placements_view's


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
        self._placements_of: object = None  # the data whose oMf _placements refers to (see _placements)
        # (data, its placements_view, data.J): data.J is a view of Pinocchio's memory too, taken once
        self._view_of: tuple[object, np.ndarray | None, np.ndarray | None] = (None, None, None)
        self._point_id_array = np.array(self._point_ids, dtype=np.int64)
        # frame_kinematics' frames and supports: the link points', then the end effector's
        self._frame_id_array = np.append(self._point_id_array, self.ee_frame_id)
        self._frame_support = self.frame_support(self._frame_id_array)
        self._point_support = self._frame_support[:-1]  # which velocity coordinates move each link point
        self._start_index = np.array([point_names.index(lk.frame_start) for lk in self.links], int)
        self._end_index = np.array([point_names.index(lk.frame_end) for lk in self.links], int)
        self.link_radii = np.array([link.radius for link in self.links], dtype=float)
        self.home = pin.neutral(model) if home is None else np.asarray(home, dtype=float)
        self.limits = JointLimits.of_model(model)  # other limits: with_limits, a copy (a scenario's robot is shared)
        self.box = JointBox.of_model(model)

    @property
    def q_min(self) -> np.ndarray:
        """Lower position limits (nq,) [rad or m], read-only."""
        return self.limits.q_min

    @property
    def q_max(self) -> np.ndarray:
        """Upper position limits (nq,) [rad or m], read-only."""
        return self.limits.q_max

    @property
    def qdot_max(self) -> np.ndarray:
        """Speed limits (nv,) [rad/s], read-only; :data:`~.limits.UNLIMITED` for none."""
        return self.limits.qdot_max

    @property
    def qddot_max(self) -> np.ndarray:
        """Acceleration limits (nv,) [rad/s^2], read-only; :data:`~.limits.UNLIMITED` for none."""
        return self.limits.qddot_max

    @property
    def box_lower(self) -> np.ndarray:
        """Lower position limits in the box's coordinates (nv,) [rad or m]; unlimited for multi-dof joints."""
        return self.box.lower(self.q_min)

    @property
    def box_upper(self) -> np.ndarray:
        """Upper position limits in the box's coordinates (nv,) [rad or m]; unlimited for multi-dof joints."""
        return self.box.upper(self.q_max)

    def frame_support(self, frame_ids: Sequence[int] | np.ndarray) -> np.ndarray:
        """Which velocity coordinates move each frame, shape (len(frame_ids), nv): the joints supporting its joint."""
        model = self.model
        support = np.zeros((len(frame_ids), model.nv), dtype=np.bool_)
        for k, fid in enumerate(frame_ids):
            for j in model.supports[model.frames[int(fid)].parentJoint]:
                if j:
                    joint = model.joints[j]
                    support[k, joint.idx_v : joint.idx_v + joint.nv] = True
        return support

    def box_coordinates(self, q: np.ndarray) -> np.ndarray:
        """The configuration in the box's coordinates, shape (nv,): ``q`` of one-dof joints, 0 elsewhere."""
        return self.box.coordinates(q)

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
        """A copy of this robot with other joint limits (:meth:`~.limits.JointLimits.replaced`; None keeps one).

        ``lower``, ``upper`` (nq,) [rad or m], ``velocity`` (nv,) [rad/s] > 0,
        ``acceleration`` (nv,) [rad/s^2] > 0; a ModelError for a wrong length,
        a non-positive limit, or a lower limit above its upper one.
        """
        robot = copy.copy(self)
        robot.limits = self.limits.replaced(lower, upper, velocity, acceleration)
        return robot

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
        return self.box.config_index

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
        instead (:func:`~.placements.frame_kinematics`, one compiled call): the plain path and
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
        view = None if out is None else self.placements()
        if view is not None:  # the fused steps: one compiled call, the points, their Jacobians, the end effector's
            points, J_points = out
            DJ = self._view_of[2]
            if not end_effector:
                frame_kinematics(view, DJ, self._frame_id_array, self._frame_support, points, J_points,
                                 _NO_JACOBIAN, _NO_POSITION, _NO_JACOBIAN)  # fmt: skip
                return points, J_points, _EMPTY, _EMPTY, _EMPTY
            J, p, R = np.empty((6, model.nv)), np.empty(3), np.empty((3, 3))
            frame_kinematics(view, DJ, self._frame_id_array, self._frame_support, points, J_points, J, p, R)
            return points, J_points, J, p, R
        placements, ee = self._placements()
        if out is None:
            points = np.array([placement.translation for placement in placements])
            J_points = np.array([pin.getFrameJacobian(model, data, i, world)[:3] for i in self._point_ids])
        else:  # no placements view: the points frame by frame, their Jacobians from the joint Jacobians
            points, J_points = out
            for k in range(len(placements)):
                points[k] = placements[k].translation
            frame_kinematics(_NO_PLACEMENTS, data.J, self._frame_id_array, self._frame_support, points, J_points,
                             _NO_JACOBIAN, _NO_POSITION, _NO_JACOBIAN)  # fmt: skip
        if not end_effector:
            return points, J_points, _EMPTY, _EMPTY, _EMPTY
        J = pin.getFrameJacobian(model, data, self.ee_frame_id, world)
        return points, J_points, J, ee.translation.copy(), ee.rotation.copy()

    def __getstate__(self) -> dict:
        """Copies and pickles leave out the references into ``data.oMf`` (a copy takes its own)."""
        state = self.__dict__.copy()
        state["_placements_of"] = None
        state.pop("_placement_refs", None)
        state["_view_of"] = (None, None, None)
        return state

    def placements(self) -> np.ndarray | None:
        """:func:`placements_view` of the robot's ``data`` (taken again if ``data`` is replaced), or None."""
        return self._views()[1]

    def joint_jacobians(self) -> np.ndarray:
        """Pinocchio's joint Jacobians ``data.J`` (6, nv), a view of its memory taken once per ``data``.

        What ``computeJointJacobians`` fills (WORLD frame, at the world origin);
        reading ``data.J`` makes a new array object on every access.
        """
        J = self._views()[2]
        assert J is not None
        return J

    def _views(self) -> tuple[object, np.ndarray | None, np.ndarray | None]:
        """(data, its placements_view, data.J), taken again if ``data`` is replaced."""
        if self._view_of[0] is not self.data:
            self._view_of = (self.data, placements_view(self.data), self.data.J)  # holds data as long as the views
        return self._view_of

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
        """The :class:`KinematicState` at ``q`` (nq,) [rad]: kinematics and Jacobians (:meth:`kinematic_arrays`)."""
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
        cls, path: str | Path, links: Sequence[LinkSpec], end_effector: str | None, *options: Any, **named: Any
    ) -> Robot:
        """Robot from a URDF file, ``links`` after its collision capsules.

        ``end_effector``: the frame of the end effector (None: tasks name
        theirs); ``options`` and ``named``: the arguments of
        :func:`~.urdf.read_urdf` after ``path`` (locked joints and their
        values, root joint, collision capsules, package dirs, fit).
        """
        read = read_urdf(path, *options, **named)
        robot = cls(read.model, [*read.capsules, *links], end_effector, skipped_geometries=read.skipped)
        robot.collision_kinds = read.kinds
        robot.urdf_path = Path(path).resolve()
        return robot
