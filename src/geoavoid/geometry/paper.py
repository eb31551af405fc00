r"""The paper's case analysis (Section II), with the errata of docs/design.md corrected.

These closed forms are kept as documented special cases: tests show that each
equals the general kernels of :mod:`geoavoid.geometry.distance` wherever it
applies. The controllers never call them.

Errata corrected here:

1. The on-segment test is :math:`0 \le t \le 1` on the projection parameter,
   not :math:`0 \le x_{D1} \le x_e` (wrong whenever :math:`x_e < 0`, as at the
   paper's own start, :math:`x_e = -237` mm).
2. Case 2: :math:`d_f = |O_1 P| - r - r_0`, P the nearer end point of EW
   (E when :math:`t_2 < 0`, W when :math:`t_2 > 1`), not :math:`OW - r`.
3. Case 3 keeps :math:`d_u` (from the nearer end point of SE); case 4's
   :math:`O_1E` holds only when :math:`t_1 > 1` and :math:`t_2 < 0`.
4. Cylinder: :math:`z_{D2}` gets its missing bracket. The rim construction of
   Fig. 3 (eqs. 11, 12, 14) subtracts r although A is on the rim and
   :math:`AD_3 - r_0` is only an upper bound of the gap, so it is not kept: the
   general kernel covers that relation exactly.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class PaperSphereGaps(NamedTuple):
    """Result of the paper's sphere model: ``case`` in 1..4, gaps [m]."""

    case: int
    d_u: float
    d_f: float


def _parameter(p0: np.ndarray, p1: np.ndarray, x: np.ndarray) -> float:
    u = p1 - p0
    return float((x - p0) @ u / (u @ u))


def paper_sphere_gaps(
    S: np.ndarray, E: np.ndarray, W: np.ndarray, O1: np.ndarray, r: float, r0: float
) -> PaperSphereGaps:
    r"""Surface gaps of upper arm SE and forearm EW to a sphere (paper cases 1-4).

    With :math:`t_1, t_2` the projection parameters of :math:`O_1` on SE and EW:

    * case 1, both in [0, 1]: :math:`d_u = |O_1D_1| - r - r_0`, :math:`d_f = |O_1D_2| - r - r_0` (eq. 1);
    * case 2, only :math:`t_1` in [0, 1]: :math:`d_f` from the nearer end of EW (eq. 2, corrected);
    * case 3, only :math:`t_2` in [0, 1]: :math:`d_u` from the nearer end of SE (eq. 3, completed);
    * case 4, neither: each from its nearer end point; with :math:`t_1 > 1, t_2 < 0`
      both equal :math:`|O_1E| - r - r_0` (eq. 4).
    """
    t1 = _parameter(S, E, O1)
    t2 = _parameter(E, W, O1)
    in1 = 0.0 <= t1 <= 1.0
    in2 = 0.0 <= t2 <= 1.0
    D1 = S + t1 * (E - S)
    D2 = E + t2 * (W - E)
    near_u = D1 if in1 else (S if t1 < 0 else E)
    near_f = D2 if in2 else (E if t2 < 0 else W)
    d_u = float(np.linalg.norm(O1 - near_u)) - r - r0
    d_f = float(np.linalg.norm(O1 - near_f)) - r - r0
    case = 1 if (in1 and in2) else 2 if in1 else 3 if in2 else 4
    return PaperSphereGaps(case, d_u, d_f)


def paper_vertical_cylinder_gap(
    a: np.ndarray, b: np.ndarray, O1: np.ndarray, O2: np.ndarray, r: float, r0: float
) -> float | None:
    r"""Gap of segment a-b to a column with vertical axis O1-O2 (Fig. 2, eq. 7).

    The common normal of the link line and the axis is horizontal; its foot on
    the link, :math:`D`, has parameter

    .. math:: t_D = \frac{(x_1 - x_a)(x_b - x_a) + (y_1 - y_a)(y_b - y_a)}{(x_b-x_a)^2 + (y_b-y_a)^2}

    (this is the paper's :math:`x_{D2}, y_{D2}, z_{D2}` with the bracket of
    :math:`z_{D2}` restored). When D lies on the segment and its height lies on
    the axis (:math:`O_3, O_4 \in O_1O_2`) the gap is
    :math:`d = |O_3 D| - r - r_0`; otherwise the relation does not apply and
    None is returned. The axis must be parallel to z.
    """
    u = b - a
    horizontal = u[0] ** 2 + u[1] ** 2
    if horizontal == 0.0:
        return None
    t = ((O1[0] - a[0]) * u[0] + (O1[1] - a[1]) * u[1]) / horizontal
    if not 0.0 <= t <= 1.0:
        return None
    D = a + t * u
    z_low, z_high = sorted((O1[2], O2[2]))
    if not z_low <= D[2] <= z_high:
        return None
    return float(np.hypot(D[0] - O1[0], D[1] - O1[1])) - r - r0


def paper_elbow_cylinder_gap(E: np.ndarray, O1: np.ndarray, O2: np.ndarray, r: float, r0: float) -> float | None:
    r"""Gap of the elbow point E to a column whose axis O1-O2 it faces (Fig. 4, eq. 15).

    :math:`d_u = d_f = |ED| - r - r_0` with D the foot of E on the axis; valid
    when D lies on the axis segment and E is the point of both links nearest
    to the column (the caller checks the latter). Returns None when D is off
    the axis segment.
    """
    t = _parameter(O1, O2, E)
    if not 0.0 <= t <= 1.0:
        return None
    D = O1 + t * (O2 - O1)
    return float(np.linalg.norm(E - D)) - r - r0
