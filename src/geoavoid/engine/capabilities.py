"""Whether a (scenario, controller) step runs compiled, and if not, why: one answer for the task and the stack.

The compiled steps (:mod:`geoavoid.engine.fused` for the one-task shorthand,
:mod:`geoavoid.engine.fused_stack` for a task stack) and the Python path compute
the same step from the same routines. :func:`capabilities` says which runs
every step of a run; a compiled step may still hand one step back to the
Python path (a QP daqp does not solve, where the failure policy applies; a
non-finite velocity), and the run records each such sample with its reason
(``SimulationResult.python_reason``, ``step_path`` in ``summary.json``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

from .._compiled import HAVE_NUMBA, monotonic_clock
from ..exceptions import ModelError

if TYPE_CHECKING:
    from ..controllers.base import Controller
    from ..scenario import Scenario

#: Why a compiled step hands one step back to the Python path (its code -> the reason recorded per sample).
HANDED_BACK = {
    1: "daqp did not solve a QP of the step: its failure policy runs on the Python path",
    2: "rank-deficient task Jacobian without damping: the Python path takes the step and drops the singular "
       "directions",
    3: "a non-finite velocity: the Python path records it and holds still",
}


class Capabilities(NamedTuple):
    """How the steps of a controller run on a scenario.

    Attributes:
        compiled: Every step runs compiled (unless one is handed back).
        kernel: ``"fused"`` (the ``task:`` shorthand) or ``"fused_stack"`` (``tasks:``).
        reason: Why every step runs on the Python path ("" when compiled).
    """

    compiled: bool
    kernel: str
    reason: str


def capabilities(scenario: Scenario, controller: Controller) -> Capabilities:
    """Whether the steps of ``controller`` on ``scenario`` run compiled, and if not, why."""
    stack = scenario.stack is not None
    kernel = "fused_stack" if stack else "fused"
    reason = _why_not(scenario, controller, stack)
    return Capabilities(not reason, kernel, reason)


def check_margin(scenario: Scenario, controller: Controller) -> None:
    """Refuse a broad phase margin [m] below the distance rows' influence distance of ``controller``.

    A culled pair's recorded gap is a lower bound above the margin, with no
    gradient: below the influence distance it would get a distance row. (The
    scenario itself refuses a margin below lambda.)

    Raises:
        ModelError: Naming both distances.
    """
    settings = getattr(controller, "settings", None)
    rows = getattr(settings, "rows", None)
    if rows is None or rows.form == "none":
        return
    margin = scenario.pairs.margin
    if margin < rows.influence_distance:
        raise ModelError(f"{controller.name}: the broad phase margin of scenario {scenario.name!r}, {margin:g} m, is "
                         f"below the distance rows' influence distance, {rows.influence_distance:g} m; give a margin "
                         "of at least the largest distance a step reads, so that culling changes nothing")  # fmt: skip


def _why_not(scenario: Scenario, controller: Controller, stack: bool) -> str:
    if not HAVE_NUMBA:
        return "numba is not installed"
    if not stack and scenario.robot.nq != scenario.robot.nv:
        return f"the fused step needs nq == nv; this robot has nq = {scenario.robot.nq}, nv = {scenario.robot.nv}"
    plan = controller.fused_plan(stack=True) if stack else controller.fused_plan()
    if isinstance(plan, str):
        return plan
    if plan.kind == "qp" and monotonic_clock() is None:
        return "this platform's C library has no clock_gettime to time the QP solves from compiled code"
    return ""
