r"""The QP's distance rows: one per pair inside the influence distance, one compiled formula per form.

Rows are written :math:`G \dot q \le h` in [m/s], with
:math:`\dot d = \nabla d \cdot \dot q + n \cdot v_B` (the last term, the
feed-forward of a moving obstacle, as in NEO, Haviland and Corke 2021):

* ``linearized``: :math:`d + \Delta t\,\dot d \ge d_s`;
* ``damper`` (Faverjon and Tournassoud 1987; Kanoun et al. 2011):
  :math:`\dot d \ge -\xi \frac{d - d_s}{d_{in} - d_s}`, :math:`\xi` [m/s];
* ``cbf`` (a control barrier function with a linear class-K function, Pink's
  barriers): :math:`\dot d \ge -\gamma (d - d_s)`, :math:`\gamma` [1/s]. It is
  the damper with :math:`\gamma = \xi / (d_{in} - d_s)`.

so :math:`G = -\nabla d` and :math:`h = n \cdot v_B + \{(d - d_s)/\Delta t,\
\xi (d - d_s)/(d_{in} - d_s),\ \gamma (d - d_s)\}`. The forms are a registry
(:data:`ROW_FORMS`, :func:`register_row_form`); a registered form gives its
bound in Python.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import field_validator, model_validator

from .._compiled import njit, njit_inline
from ..exceptions import ModelError
from ..schema import LENGTH_SCALE, NonNegative, Positive, StrictModel, constructor_rules

RowForm = str  # a name of ROW_FORMS: "none", "linearized", "damper", "cbf", or a registered one


@dataclass(frozen=True)
class RowFormSpec:
    r"""A distance-row form: the bound :math:`h_0(d)` [m/s] of :math:`-\nabla d \cdot \dot q \le h_0(d) + n \cdot v_B`.

    ``bound(gap, rows, dt)`` takes the gaps (r,) [m] of the pairs inside the
    influence distance, the :class:`DistanceRows` (its ``safe_distance``,
    ``influence_distance``, ``xi``, ``gamma``) and the period [s]; ``code`` is
    the form's branch in :func:`fill_distance_rows` (the compiled formula), -1
    for a form registered with a Python ``bound`` only: the QP then runs it on
    the Python path (the step's plan says so).
    """

    name: str
    bound: Callable[[np.ndarray, DistanceRows, float], np.ndarray]
    code: int = -1
    gain: Literal["xi", "gamma"] | None = None  # the gain the compiled formula reads (packed into the row)


#: The row forms by name; the first four are compiled (their ``code`` is their branch in :func:`fill_distance_rows`).
ROW_FORMS: dict[str, RowFormSpec] = {
    "none": RowFormSpec("none", lambda gap, rows, dt: np.full(len(gap), np.inf), 0),
    "linearized": RowFormSpec("linearized", lambda gap, rows, dt: (gap - rows.safe_distance) / dt, 1),
    "damper": RowFormSpec("damper", lambda gap, rows, dt: rows.xi * (gap - rows.safe_distance)
                          / (rows.influence_distance - rows.safe_distance), 2, "xi"),  # fmt: skip
    "cbf": RowFormSpec("cbf", lambda gap, rows, dt: rows.gamma * (gap - rows.safe_distance), 3, "gamma"),
}


def register_row_form(spec: RowFormSpec) -> None:
    """Add a row form (runs on the Python path); a config's ``distance_rows.form`` then takes its name.

    Raises:
        ModelError: For a name already taken.
    """
    if spec.name in ROW_FORMS:
        raise ModelError(f"row form {spec.name!r} is already registered")
    ROW_FORMS[spec.name] = RowFormSpec(spec.name, spec.bound, -1, spec.gain)



@dataclass(frozen=True)
class DistanceRows:
    """Distance inequalities of the QP.

    Attributes:
        form: ``"none"``, ``"linearized"``, ``"damper"``, ``"cbf"`` or a registered form (:data:`ROW_FORMS`).
        safe_distance: :math:`d_s` [m], >= 0.
        influence_distance: :math:`d_{in}` [m], > :math:`d_s`; pairs with a larger gap send no row.
        xi: Damper gain :math:`\\xi` [m/s], > 0.
        gamma: Barrier gain :math:`\\gamma` [1/s], > 0 (``cbf``).

    Raises:
        ModelError: For an unknown form, a negative or non-finite value, or
            :math:`d_{in} \\le d_s`.
    """

    form: RowForm = "none"
    safe_distance: float = 0.0
    influence_distance: float = 0.1
    xi: float = 0.05
    gamma: float = 1.0

    def __post_init__(self) -> None:
        if self.form not in ROW_FORMS:
            raise ModelError(f"distance_rows: unknown row form {self.form!r}; expected one of {list(ROW_FORMS)}")
        if not (math.isfinite(self.safe_distance) and self.safe_distance >= 0):
            raise ModelError(f"distance_rows safe_distance must be a finite number >= 0; got {self.safe_distance!r}")
        for what in ("influence_distance", "xi", "gamma"):
            value = getattr(self, what)
            if not (math.isfinite(value) and value > 0):
                raise ModelError(f"distance_rows {what} must be a finite number > 0; got {value!r}")
        if self.form != "none" and not self.influence_distance > self.safe_distance:
            raise ModelError(
                f"distance_rows: expected influence_distance > safe_distance; got {self.influence_distance!r} "
                f"<= {self.safe_distance!r}"
            )

    @property
    def compiled(self) -> bool:
        """Whether the form has a compiled formula (:func:`fill_distance_rows`)."""
        return ROW_FORMS[self.form].code >= 0

    def packed(self, dt: float) -> np.ndarray:
        """``[form code, d_s, d_in, gain, dt]`` as :func:`fill_distance_rows` takes it (gain xi or gamma)."""
        spec = ROW_FORMS[self.form]
        gain = self.gamma if spec.gain == "gamma" else self.xi
        return np.array([spec.code, self.safe_distance, self.influence_distance, gain, dt], dtype=float)


@njit
def fill_distance_rows(rows, gap, grad, ff, G, h, row_pairs):  # noqa: ANN001, ANN201 - compiled
    """Write the rows :math:`G \\dot q \\le h` of the pairs inside the influence distance; return their number r.

    ``rows`` is :meth:`DistanceRows.packed`; ``gap`` (P,) [m], ``grad`` (P, nv)
    [m/rad], ``ff`` (P,) [m/s]; ``G`` (>= r, nv) and ``h`` (>= r,) receive the
    rows in pair order, ``row_pairs`` (>= r,) the index of each row's pair
    (what names a step's rows: a mask over every pair cost a QP step among
    10,000 spheres about 5 us to key and 1 us to clear). The loop
    is written out, not :func:`fill_distance_rows_of` over ``np.arange(P)``:
    that cost every QP step about half a microsecond (measured).
    """
    r = 0
    for p in range(gap.shape[0]):
        if rows[0] != 0.0 and gap[p] < rows[2]:
            _fill_row(rows, gap, grad, ff, G, h, p, r)
            row_pairs[r] = p
            r += 1
    return r


@njit
def fill_distance_rows_of(rows, gap, grad, ff, G, h, row_pairs, pairs):  # noqa: ANN001, ANN201 - compiled
    """:func:`fill_distance_rows` over the ascending indices ``pairs`` alone, every other pair beyond ``d_in``.

    The same rows, in the same order, with the same ``row_pairs`` (the broad
    phase's exact pairs, where its margin is at least the influence distance).
    """
    r = 0
    for p in pairs:
        if rows[0] != 0.0 and gap[p] < rows[2]:
            _fill_row(rows, gap, grad, ff, G, h, p, r)
            row_pairs[r] = p
            r += 1
    return r


@njit_inline
def _fill_row(rows, gap, grad, ff, G, h, p, r):  # noqa: ANN001, ANN202 - compiled
    """Row r of :math:`G \\dot q \\le h` from pair p: the one formula of each compiled form."""
    form, d_safe, d_in, gain, dt = rows[0], rows[1], rows[2], rows[3], rows[4]
    for v in range(grad.shape[1]):
        G[r, v] = -grad[p, v]
    if form == 1.0:
        h[r] = (gap[p] - d_safe) / dt + ff[p]  # [m/s]
    elif form == 2.0:
        h[r] = gain * (gap[p] - d_safe) / (d_in - d_safe) + ff[p]  # [m/s]
    else:
        h[r] = gain * (gap[p] - d_safe) + ff[p]  # [m/s]


#: Two distance rows are the same row when every entry differs by at most this [m/rad].
SAME_ROW = 1e-12


@njit_inline
def merge_repeated_rows(G, h, r):  # noqa: ANN001, ANN201 - compiled
    """:func:`merge_rows_into` without the record of which row each kept row came from."""
    return merge_rows_into(G, h, r, np.empty(r, dtype=np.int64))


@njit
def merge_rows_into(G, h, r, origin):  # noqa: ANN001, ANN201 - compiled
    r"""Merge the repeated rows among the first ``r`` of :math:`G \dot q \le h`, in place; return how many remain.

    A row equal to an earlier one (every entry within ``SAME_ROW``) is dropped
    and the earlier keeps the smaller bound. Two capsules that meet an obstacle
    at the same point (a URDF's sphere at the end of its cylinder) give the
    same row twice; active-set solvers (daqp, quadprog) report such a
    degenerate set as infeasible. The kept rows stay in order; ``origin[j]``
    (>= r entries) receives the index, among the first ``r``, of kept row j.
    """
    kept = 0
    for i in range(r):
        same = -1
        for j in range(kept):
            equal = True
            for v in range(G.shape[1]):
                if abs(G[i, v] - G[j, v]) > SAME_ROW:
                    equal = False
                    break
            if equal:
                same = j
                break
        if same >= 0:
            h[same] = min(h[same], h[i])
            continue
        if kept != i:
            for v in range(G.shape[1]):
                G[kept, v] = G[i, v]
            h[kept] = h[i]
        origin[kept] = i
        kept += 1
    return kept


class DistanceRowsConfig(StrictModel):
    """Distance inequalities of the QP; lengths in the config's units, ``xi`` in [length/s], ``gamma`` in [1/s].

    ``influence_distance`` and ``xi`` left out are 0.1 m and 0.05 m/s whatever
    the units (:class:`DistanceRows`'s defaults).
    """

    form: RowForm = "none"
    safe_distance: NonNegative = 0.0
    influence_distance: Positive | None = None
    xi: Positive | None = None
    gamma: Positive = 1.0

    @field_validator("form")
    @classmethod
    def _registered(cls, form: str) -> str:
        if form not in ROW_FORMS:
            raise ValueError(f"expected a row form, one of {list(ROW_FORMS)}")
        return form

    @model_validator(mode="after")
    def _rules(self) -> DistanceRowsConfig:
        if self.influence_distance is not None:  # DistanceRows' rules, in the file's units (the order is the same)
            constructor_rules(lambda: DistanceRows(self.form, self.safe_distance, self.influence_distance))
        return self

    def si(self, units: str) -> DistanceRows:
        """The rows in SI units (the defaults where a value is left out); ModelError if d_in <= d_s then."""
        scale = LENGTH_SCALE[units]
        default = DistanceRows()
        influence = default.influence_distance if self.influence_distance is None else self.influence_distance * scale
        xi = default.xi if self.xi is None else self.xi * scale
        return DistanceRows(self.form, self.safe_distance * scale, influence, xi, self.gamma)
