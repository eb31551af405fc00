r"""A serial chain of revolute joints from a Denavit-Hartenberg table (standard or modified), as a Pinocchio model.

Lengths in [m], angles in [rad].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin

from ..exceptions import ModelError

Convention = Literal["standard", "modified"]
ThetaReading = Literal["home", "offset"]


@dataclass(frozen=True)
class DHRow:
    """One row of a D-H table: ``theta`` [rad], ``alpha`` [rad], ``d`` [m], ``a`` [m]."""

    theta: float
    alpha: float
    d: float
    a: float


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
