"""The controller interface.

Every mode turns the same :class:`ControlContext` into a :class:`StepResult`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Literal, NamedTuple

import numpy as np

from ..collision.pairs import PairDistances
from ..collision.potential import PotentialValue
from ..model import KinematicState
from ..tasks import StackValue
from .linalg import Damping


@dataclass(frozen=True)
class ControlContext:
    """What every controller reads at one step.

    Attributes:
        step: Step index.
        t: Time [s].
        dt: Integration period [s].
        q: Configuration, shape (nq,) [rad].
        kin: Kinematics at q.
        pairs: Distances of every (link, obstacle) pair.
        potential: Value and gradient of the criterion H.
        xdot: Commanded end-effector twist, shape (6,) [m/s, rad/s].
        q_min: Lower joint limits in the box's coordinates, shape (nv,) [rad]
            (:meth:`~geoavoid.model.Robot.box_coordinates`; unlimited for base joints).
        q_max: Upper joint limits, likewise, shape (nv,) [rad].
        qdot_max: Joint speed limits, shape (nv,) [rad/s].
        pair_names: ``"<link>-<obstacle>"`` of each pair, in the order of ``pairs``.
        stack: The task stack's value (a ``tasks:`` scenario), or None: then
            ``xdot`` and ``kin.J`` are the one end-effector task.
        q_box: ``q`` in the box's coordinates, shape (nv,); None means ``q`` itself.
        qddot_max: Joint acceleration limits, shape (nv,) [rad/s^2]; None or
            ``UNBOUNDED`` entries: none.
        qdot_previous: The joint velocity commanded at the previous step, shape
            (nv,) [rad/s]; None: the robot is at rest. With ``qddot_max`` it bounds
            the change of the command: :math:`|\\dot q - \\dot q_{prev}| \\le \\ddot q_{max} \\Delta t`.
    """

    step: int
    t: float
    dt: float
    q: np.ndarray
    kin: KinematicState
    pairs: PairDistances
    potential: PotentialValue
    xdot: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    qdot_max: np.ndarray
    pair_names: tuple[str, ...] = ()
    stack: StackValue | None = None
    q_box: np.ndarray | None = None
    qddot_max: np.ndarray | None = None
    qdot_previous: np.ndarray | None = None


@dataclass(frozen=True)
class StepResult:
    """Outcome of one controller step.

    Attributes:
        qdot: Joint velocity, shape (nv,) [rad/s]; always finite.
        status: ``"ok"``, or what happened (``"relaxed"``, ``"fallback"``, ...).
        sigma_min: Smallest singular value of J [m/rad or 1/1].
        build_time: Time spent assembling the problem [s].
        solve_time: Time spent in the solver or the linear algebra [s].
        iterations: Solver iterations, -1 when not reported.
        active_rows: Names of the distance rows sent to the solver.
        slack_norm: Norm of the task slack [m/s], 0 when unused.
        fallback: Name of the fallback that fired, "" when none.
        reason: Why the first solve failed (the solver's status or the error it
            raised) when a fallback fired, "" otherwise.
        level_solve_times: Per QP of a cascade, its solve time [s] (empty otherwise).
        violated_rows: ``(pair, violation [m/s])`` of each distance row the command
            does not meet, largest first: the rows the safety level could not meet
            (:mod:`.safety`), or the rows a fallback without them violates; empty
            when every row is met.
    """

    qdot: np.ndarray
    status: str = "ok"
    sigma_min: float = float("nan")
    build_time: float = 0.0
    solve_time: float = 0.0
    iterations: int = -1
    active_rows: tuple[str, ...] = field(default_factory=tuple)
    slack_norm: float = 0.0
    fallback: str = ""
    reason: str = ""
    level_solve_times: tuple[float, ...] = ()
    violated_rows: tuple[tuple[str, float], ...] = ()


def scale_into_speed_limits(result: StepResult, qdot_max: np.ndarray) -> StepResult:
    r"""``result`` with its command scaled by one factor into :math:`|\dot q_i| \le \dot q_{max,i}` (direction kept).

    :math:`\alpha = \min(1, \min_i \dot q_{max,i} / |\dot q_i|)`; a scaled sample has status ``speed_scaled``.
    The option ``speed_scaling`` of min-norm and gradient projection (off by
    default: the paper's method as published).
    """
    speed = np.abs(result.qdot)
    over = speed > qdot_max
    if not np.any(over):
        return result
    alpha = float(np.min(qdot_max[over] / speed[over]))
    status = "speed_scaled" if result.status == "ok" else result.status
    return replace(result, qdot=alpha * result.qdot, status=status)


class FusedPlan(NamedTuple):
    """What the fused step (:mod:`geoavoid.engine.fused`) needs to run a controller.

    Attributes:
        kind: ``"solve"`` (the damped solve of min-norm and gradient projection)
            or ``"qp"`` (the QP on daqp's C entry point).
        k: Gain on the potential's gradient [rad^2/s] (0 for min-norm).
        damping: Damping of the solve (``"solve"``).
        settings: The QP's settings (``"qp"``).
    """

    kind: Literal["solve", "qp"]
    k: float
    damping: Damping
    settings: Any = None


class Controller(ABC):
    """A velocity-level controller; subclasses set ``mode`` and implement :meth:`step`.

    Args:
        name: Name of this controller in a config and in the results.
    """

    mode: ClassVar[str]

    def __init__(self, name: str) -> None:
        self.name = name

    def reset(self) -> None:  # noqa: B027 - optional hook
        """Forget any state kept between steps (warm starts); called before a run."""

    def fused_plan(self, stack: bool = False) -> FusedPlan | str:
        """How the fused step runs this controller, or the reason it cannot (a sentence).

        ``stack``: the plan for a task stack (:mod:`geoavoid.engine.fused_stack`).
        """
        return f"controller {self.name!r} (mode {self.mode}) has no fused step"

    @abstractmethod
    def step(self, ctx: ControlContext) -> StepResult:
        """Joint velocity for the step described by ``ctx``."""
