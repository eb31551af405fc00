r"""Frame placements read in place and the kinematic state the distance models and controllers read.

Pinocchio computes every placement and Jacobian; this module reads
``data.oMf`` as one array (:func:`placements_view`) and, in one compiled call
(:func:`frame_kinematics`), gathers the link points, derives their
translational Jacobians from the joint Jacobians and reads the end
effector's pose and Jacobian. Lengths in [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .._compiled import njit, njit_inline


@njit_inline
def _point_column(J, c, px, py, pz):  # noqa: ANN001, ANN202 - compiled
    r"""Column c of the translational Jacobian of the point p: :math:`v_c + \omega_c \times p`."""
    wx, wy, wz = J[3, c], J[4, c], J[5, c]
    return J[0, c] + wy * pz - wz * py, J[1, c] + wz * px - wx * pz, J[2, c] + wx * py - wy * px


@njit
def frame_kinematics(placements, J, frames, support, points, J_points, J_ee, p_ee, R_ee):  # noqa: ANN001, ANN201
    r"""The link points, their Jacobians and the end effector's pose and Jacobian, from the joint Jacobians.

    Column c of the joint Jacobians :math:`J` (6, nv, WORLD frame) is a twist
    at the world origin, so a point p moving with it has
    :math:`v = v_c + \omega_c \times p`. ``frames`` (K + 1,) are the K link
    points' frames, then the end effector's; ``support`` (K + 1, nv) says
    which columns move each. Fills ``points`` (K, 3) [m] from ``placements``
    (:func:`placements_view`; with no rows, ``points`` are given, read frame
    by frame), their translational Jacobians ``J_points`` (K, 3, nv) [m/rad]
    and, unless ``J_ee`` is empty, the end effector's position ``p_ee`` (3,)
    [m], rotation ``R_ee`` (3, 3) and Jacobian ``J_ee`` (6, nv) in
    LOCAL_WORLD_ALIGNED, :math:`[v_c + \omega_c \times p; \omega_c]` per
    column, as ``pin.getFrameJacobian`` gives them.
    """  # pragma: no cover - compiled
    K = points.shape[0]
    for k in range(K):
        if placements.shape[0]:
            f = frames[k]
            points[k, 0], points[k, 1], points[k, 2] = placements[f, 9], placements[f, 10], placements[f, 11]
        px, py, pz = points[k, 0], points[k, 1], points[k, 2]
        for c in range(J.shape[1]):
            if support[k, c]:
                J_points[k, 0, c], J_points[k, 1, c], J_points[k, 2, c] = _point_column(J, c, px, py, pz)
            else:
                J_points[k, 0, c] = 0.0
                J_points[k, 1, c] = 0.0
                J_points[k, 2, c] = 0.0
    if J_ee.shape[0] == 0:
        return
    f = frames[K]
    px, py, pz = placements[f, 9], placements[f, 10], placements[f, 11]
    p_ee[0], p_ee[1], p_ee[2] = px, py, pz
    for i in range(3):
        for j in range(3):
            R_ee[i, j] = placements[f, i + 3 * j]  # column-major
    for c in range(J.shape[1]):
        if support[K, c]:
            J_ee[0, c], J_ee[1, c], J_ee[2, c] = _point_column(J, c, px, py, pz)
            J_ee[3, c], J_ee[4, c], J_ee[5, c] = J[3, c], J[4, c], J[5, c]
        else:
            for r in range(6):
                J_ee[r, c] = 0.0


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
