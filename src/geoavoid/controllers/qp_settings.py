"""The QP controller's settings in SI units (what :class:`~geoavoid.controllers.qp.QPConfig` builds)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, Union

import numpy as np

from ..limits.distance_rows import DistanceRows
from ..solvers import backend
from ..solvers.layout import UNBOUNDED

FailureAction = Literal["relax", "least_violation", "gradient_projection", "stop"]


@dataclass(frozen=True)
class QPSettings:
    """Settings of the QP controller.

    Attributes:
        solver: qpsolvers name of the solver.
        solver_settings: Keyword settings of that solver.
        k: Gain on :math:`\\nabla H` in the cost [rad^2/s], > 0.
        weight: Diagonal of W, shape (nv,) or scalar.
        task: ``"hard"`` or ``"relaxed"`` (slack with weight ``rho``).
        rho: Slack weight :math:`\\rho`.
        rows: The distance inequalities.
        joint_limits: Send the joint position and velocity limits as box bounds.
        on_failure: Fallback actions, in order.
        warm_start: Pass the previous step's solution as the initial guess;
            None (default) means on for every solver but the active-set ones
            (daqp, quadprog), which these small QPs only slow down (daqp: 5.2
            against 3.8 us per call, measured).
        fast: Native solver call where available (daqp), a persistent OSQP
            (setup once, ``update`` after), and no SVD for the recorded singular
            value; False is the plain path through ``qpsolvers.solve_problem``.
        default_speed_limit: Speed limit [rad/s] of the joints that have none,
            applied in the box when distance rows are on (0: none). Hard rows
            on unlimited joints let a step ask for 1,000 rad/s and more, where a
            first-order row no longer predicts the next gap.
    """

    solver: str = "daqp"
    solver_settings: dict[str, Any] = field(default_factory=dict)
    k: float = 1.0
    weight: float | tuple[float, ...] = 1.0
    task: Literal["hard", "relaxed"] = "hard"
    rho: float = 1e6
    rows: DistanceRows = DistanceRows()
    joint_limits: bool = True
    on_failure: tuple[FailureAction, ...] = ("relax", "least_violation", "gradient_projection")
    warm_start: bool | None = None
    fast: bool = True
    default_speed_limit: float = 10.0

    def speed_limits(self, qdot_max: np.ndarray) -> np.ndarray:
        """The joint speed limits [rad/s] of the box: ``qdot_max``, with :attr:`default_speed_limit` where unlimited."""
        if self.rows.form == "none" or not self.default_speed_limit > 0:
            return qdot_max
        return np.where(qdot_max >= UNBOUNDED, self.default_speed_limit, qdot_max)

    @property
    def use_warm_start(self) -> bool:
        """Whether the previous solution is passed to the solver."""
        if self.warm_start is None:
            return backend(self.solver).warm_start_by_default
        return self.warm_start


SettingValue = Union[bool, int, float, str]


def flat_settings(value: Any) -> Any:
    """A controller's ``solver_settings`` are flat: ``{eps_abs: 1e-9, ...}`` for its own solver."""
    if isinstance(value, dict):
        for key, item in value.items():
            if isinstance(item, (dict, list)):
                raise ValueError(
                    f"settings of one controller are flat, {{name: value}} for its solver; {key!r} holds a "
                    f"{type(item).__name__} (per-solver profiles belong to a comparison config)"
                )
    return value
