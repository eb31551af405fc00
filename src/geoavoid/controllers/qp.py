r"""The step as a quadratic program.

Decision variable :math:`x = \dot q` (n) [rad/s], or :math:`x = (\dot q, s)`
with a task slack :math:`s` (6) [m/s, rad/s] when the task is relaxed:

.. math::

    \min_x\ \tfrac12 \dot q^T W \dot q + k \nabla H(q)^T \dot q\ (+ \tfrac12 \rho |s|^2)

    \text{s.t.}\ J \dot q = \dot x \quad (\text{or } J \dot q + s = \dot x)

    \mathrm{clip}\big(\tfrac{q_{min} - q}{\Delta t}\big) \le \dot q \le \mathrm{clip}\big(\tfrac{q_{max} - q}{\Delta t}\big),
    \quad \mathrm{clip} \text{ to } [-\dot q_{max}, \dot q_{max}]

    \text{linearised: } d_i + \Delta t\, \dot d_i \ge d_s
    \quad\text{damper: } \dot d_i \ge -\xi \frac{d_i - d_s}{d_{in} - d_s}
    \quad\text{cbf: } \dot d_i \ge -\gamma (d_i - d_s)

with :math:`\dot d_i = \nabla d_i \cdot \dot q + n_i \cdot v_{B,i}`: one
distance row per pair whose surface gap is below the influence distance
:math:`d_{in}`, written in [m/s] (:mod:`.rows` builds them, and the box). With :math:`W = I` and no
active inequality the KKT conditions give
:math:`\dot q = J^+ \dot x - k (I - J^+ J) \nabla H`: gradient projection.

A task stack (several tasks or levels) is solved as the cascade of
:mod:`.cascade`, whose last QP is this one.

On a failed step the ``on_failure`` policy applies in order: ``relax``
(solve again with the task slack; a cascade relaxes its hard task rows),
``least_violation`` (the safety level of :mod:`.safety`: the rows and the box
that have no common solution are solved for their least violation, box hard,
and the tasks in what remains; the rows are never dropped),
``gradient_projection`` (the closed form, brought into the box), or ``stop``
(raise :class:`~geoavoid.exceptions.NoSolutionFound` naming the step and the
rows). The default is ``relax, least_violation, gradient_projection``: only a
solver error reaches gradient projection.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BeforeValidator, Field

from ..exceptions import ModelError, NoSolutionFound
from ..limits.distance_rows import DistanceRows, DistanceRowsConfig
from ..limits.joint_box import has_acceleration_limits, unlimited, velocity_bounds
from ..objectives import cost_matrix, potential_cost
from ..schema import Name, NonNegative, Positive, StrictModel
from ..solvers import REGISTRY, SolveOutcome, backend, check_solver, solve
from ..solvers.layout import UNBOUNDED, QPLayout, inequalities, with_row_upper
from .base import ControlContext, Controller, FusedPlan, StepResult
from .cascade import retried_message, solve_cascade
from .gradient_projection import GradientProjection
from .linalg import Damping, sigma_min_of
from .qp_problem import QPProblem, build_qp, distance_rows, joint_velocity_bounds
from .qp_settings import FailureAction, QPSettings, SettingValue, flat_settings
from .safety import into_box, least_violation, relaxed_bounds, row_violations, scale_into_box, violated_rows

__all__ = ["UNBOUNDED", "DistanceRows", "QPController", "QPProblem", "QPSettings", "build_qp", "velocity_bounds"]




class QPController(Controller):
    """The QP step with the solver and the policies of :class:`QPSettings`."""

    mode = "qp"

    def __init__(self, name: str, settings: QPSettings) -> None:
        super().__init__(name)
        if not (np.isfinite(settings.k) and settings.k > 0):
            raise ModelError(f"QP gain k must be > 0; got {settings.k}")
        weights = np.atleast_1d(np.asarray(settings.weight, dtype=float))
        if not (np.all(np.isfinite(weights)) and np.all(weights > 0)):
            raise ModelError(f"QP weight must be finite numbers > 0; got {settings.weight!r}")
        if not (np.isfinite(settings.default_speed_limit) and settings.default_speed_limit >= 0):
            raise ModelError(f"QP default_speed_limit must be a finite number >= 0 [rad/s]; got {settings.default_speed_limit!r}")
        if not (np.isfinite(settings.rho) and settings.rho > 0):
            raise ModelError(f"QP slack_weight must be a finite number > 0; got {settings.rho!r}")
        self.settings = settings
        check_solver(settings.solver)
        self._fallback = GradientProjection(f"{name}/fallback", settings.k, Damping())
        self._previous: np.ndarray | None = None
        self._persistent = self._new_persistent()

    def reset(self) -> None:
        """Forget the warm start and any persistent solver."""
        self._previous = None
        self._persistent = self._new_persistent()

    @property
    def solver_setups(self) -> int | None:
        """How many times the persistent solver (OSQP) was set up since the last reset; None without one.

        Set up once per problem shape, updated in place otherwise: a count
        near the number of steps says the QP's shape changes every step.
        """
        return None if self._persistent is None else int(self._persistent.setups)

    def _new_persistent(self):  # noqa: ANN202 - the back end's own type
        """The back end's solver kept across steps (OSQP), on the fast path; else None."""
        make = backend(self.settings.solver).persistent
        return make(self.settings.solver_settings) if self.settings.fast and make is not None else None

    def fused_plan(self, stack: bool = False) -> FusedPlan | str:
        """The fused QP needs daqp's C entry point, cold started, default settings and a hard task.

        ``stack``: for a task stack's cascade, where the tasks say which rows
        are hard (``task:`` of the settings is not read).
        """
        from ..solvers import daqp_c

        s = self.settings
        name = f"controller {self.name!r}"
        if not s.fast:
            return f"{name} has fast=False (the plain path, by request)"
        if not backend(s.solver).compiled_entry:
            compiled = " or ".join(n for n, b in REGISTRY.items() if b.compiled_entry)
            return f"{name} uses solver {s.solver!r}; the fused QP runs {compiled} only"
        if s.task != "hard" and not stack:
            return f"{name} has a relaxed task; the fused QP has a hard task only"
        if s.solver_settings:
            return f"{name} has solver_settings {sorted(s.solver_settings)}; the fused QP runs daqp's defaults"
        if s.use_warm_start:
            return f"{name} warm-starts; the fused QP runs cold"
        if not s.rows.compiled:
            return f"{name} has the registered row form {s.rows.form!r}, which has no compiled formula"
        if daqp_c.library() is None:
            return "daqp's C entry point is not available (a daqp version whose struct layout was not checked)"
        return FusedPlan("qp", s.k, Damping(), s)

    def _solve(self, qp: QPProblem):
        initvals = None
        if self.settings.use_warm_start and self._previous is not None and len(self._previous) == qp.layout.f.shape[0]:
            initvals = self._previous
        if self._persistent is not None:
            return self._persistent.solve(qp.layout, initvals)
        return solve(
            qp.layout, self.settings.solver, self.settings.solver_settings, initvals, native=self.settings.fast
        )

    def _box(self, ctx: ControlContext) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The joint box of the step [rad/s], or (None, None) when the QP has none."""
        qdot_max = self.settings.speed_limits(ctx.qdot_max)
        if self.settings.joint_limits and (
            not unlimited(ctx.q_min, ctx.q_max, qdot_max) or has_acceleration_limits(ctx.qddot_max)
        ):
            return joint_velocity_bounds(ctx, qdot_max)
        return None, None

    def _solve_once(self, problem: QPLayout) -> SolveOutcome:
        """One cold solve with the controller's solver and settings (the safety level's QPs)."""
        return solve(problem, self.settings.solver, self.settings.solver_settings, None, native=self.settings.fast)

    def _in_box(self, ctx: ControlContext, G: np.ndarray, h: np.ndarray, row_pairs: tuple[str, ...],
                build_time: float, solve_time: float, iterations: int, active: tuple[str, ...], reason: str,
                level_solve_times: tuple[float, ...] = ()) -> StepResult:  # fmt: skip
        """The last fallback: gradient projection brought into the box (:func:`.safety.scale_into_box`)."""
        result = self._fallback.step(ctx)
        self._previous = None
        lb, ub = self._box(ctx)
        qdot = scale_into_box(result.qdot, lb, ub)
        return StepResult(
            qdot, status="fallback", sigma_min=result.sigma_min, build_time=build_time,
            solve_time=solve_time + result.solve_time, iterations=iterations, active_rows=active,
            fallback="gradient_projection", reason=reason, level_solve_times=level_solve_times,
            violated_rows=row_violations(G, h, qdot, row_pairs),
        )  # fmt: skip

    def _step_stack(self, ctx: ControlContext, names: tuple[str, ...]) -> StepResult:
        """The cascade of :mod:`.cascade` for a task stack, with the failure policy."""
        assert ctx.stack is not None
        s = self.settings
        start = time.perf_counter()
        nv = ctx.kin.J.shape[1]
        W = cost_matrix(nv, False, s.weight, s.rho)
        G, h, row_names, row_pairs = distance_rows(ctx, s.rows, names)
        lb, ub = self._box(ctx)
        build_time = time.perf_counter() - start

        solver = backend(s.solver)
        level_settings, retry = solver.level_settings(s.solver_settings)  # daqp: eps_prox for semi-definite levels
        retried: list[str] = []

        def solve_stage(stage: QPLayout, settings: dict):
            return solve(stage, s.solver, settings, None, native=s.fast)

        def solve_one(stage: QPLayout, priority: int):
            outcome = solve_stage(stage, level_settings if priority else s.solver_settings)
            if outcome.found or not (priority and retry is not None):
                return outcome
            second = solve_stage(stage, retry)
            if second.found:  # said in the record: the first attempt's reason, and the second's setting
                changed = {k: v for k, v in retry.items() if level_settings.get(k) != v}
                retried.append(retried_message(priority, outcome.message, changed))
            it = outcome.iterations + second.iterations if min(outcome.iterations, second.iterations) >= 0 else -1
            return replace(second, solve_time=outcome.solve_time + second.solve_time, iterations=it)

        relax = s.rho if "relax" in s.on_failure else None
        levels, linear = ctx.stack.levels, potential_cost(s.k, ctx.potential.gradient, nv)
        start = time.perf_counter()
        result = solve_cascade(levels, W, linear, G, h, lb, ub, solve_one, relax)
        cascade_time = time.perf_counter() - start
        times = result.level_solve_times
        J1 = ctx.stack.levels[0].J
        sigma_min = float(sigma_min_of(np.ascontiguousarray(J1)) if J1.shape[0] <= J1.shape[1] else 0.0)
        status = "relaxed" if result.relaxed else ("level_skipped" if result.skipped else "ok")
        fallback = "relax" if result.relaxed else ""
        qdot, iterations = result.qdot, result.iterations
        violations: tuple[tuple[str, float], ...] = ()
        messages = [*retried, result.message]
        if qdot is None:
            where = "the final QP" if result.failed == 0 else f"the QP of level {result.failed}"
            reason = f"{where}: {result.message}"
            for action in s.on_failure:
                if action == "least_violation" and len(h):
                    start = time.perf_counter()
                    lv = least_violation(G, h, lb, ub, self._solve_once)
                    times = (*times, lv.outcome.solve_time)
                    if lv.qdot is None:
                        reason += f"; the least-violation QP: {lv.outcome.message}"
                        cascade_time += time.perf_counter() - start
                        continue
                    second = solve_cascade(levels, W, linear, G, relaxed_bounds(h, lv.slack), lb, ub, solve_one, relax)
                    cascade_time += time.perf_counter() - start
                    times = (*times, *second.level_solve_times)
                    qdot = lv.qdot if second.qdot is None else into_box(second.qdot, lb, ub)
                    if second.qdot is None:
                        reason += f"; the tasks' QP after the least-violation QP: {second.message}; the least-violation QP's command was sent"
                    status = fallback = "least_violation"
                    violations = violated_rows(lv.slack, row_pairs)
                    messages = [reason, *retried]
                    break
                if action == "gradient_projection":
                    solve_time = float(sum(times))
                    return self._in_box(ctx, G, h, row_pairs, build_time + cascade_time - solve_time, solve_time,
                                        iterations, row_names, reason, times)  # fmt: skip
            else:
                raise NoSolutionFound(ctx.step, reason, row_names, result.failed_stage)
        solve_time = float(sum(times))
        return StepResult(
            qdot,
            status=status,
            reason="; ".join(m for m in messages if m),
            sigma_min=sigma_min,
            build_time=build_time + cascade_time - solve_time,  # the cascade's own linear algebra counts as building
            solve_time=solve_time,
            iterations=iterations,
            active_rows=row_names,
            fallback=fallback,
            level_solve_times=times,
            violated_rows=violations,
        )

    def step(self, ctx: ControlContext) -> StepResult:
        """Joint velocity [rad/s] of the QP, or what the policy of :attr:`QPSettings.on_failure` gives."""
        names = ctx.pair_names or tuple(f"pair{i}" for i in range(len(ctx.pairs.gap)))
        if ctx.stack is not None:
            return self._step_stack(ctx, names)
        start = time.perf_counter()
        qp = build_qp(ctx, self.settings, names)
        build_time = time.perf_counter() - start
        outcome = self._solve(qp)
        solve_time, iterations = outcome.solve_time, outcome.iterations
        status, fallback = "ok", ""
        first_reason = ""
        violations: tuple[tuple[str, float], ...] = ()
        nv = qp.nv
        G_x, _, h = inequalities(qp.layout)  # the distance rows
        G = G_x[:, :nv]
        if not outcome.found:
            reason = first_reason = outcome.message
            for action in self.settings.on_failure:
                if action == "relax" and not qp.relaxed:
                    start = time.perf_counter()
                    qp = build_qp(ctx, self.settings, names, relaxed=True)
                    build_time += time.perf_counter() - start
                    outcome = self._solve(qp)
                    solve_time += outcome.solve_time
                    if outcome.found:
                        status, fallback = "relaxed", "relax"
                        break
                    reason = outcome.message
                elif action == "least_violation" and len(h):
                    lb, ub = self._box(ctx)
                    lv = least_violation(G, h, lb, ub, self._solve_once)
                    solve_time += lv.outcome.solve_time
                    if lv.qdot is None:
                        first_reason += f"; the least-violation QP: {lv.outcome.message}"
                        continue
                    # The tasks in what remains: the relaxed QP with the rows moved out by their violations.
                    relaxed = qp if qp.relaxed else build_qp(ctx, self.settings, names, relaxed=True)
                    h_ = inequalities(relaxed.layout)[2]
                    second = self._solve_once(with_row_upper(relaxed.layout, relaxed_bounds(h_, lv.slack)))
                    solve_time += second.solve_time
                    if second.found and second.x is not None:
                        x = second.x
                        qdot = into_box(x[:nv], lb, ub)
                        slack = float(np.linalg.norm(x[nv:]))
                    else:
                        first_reason += f"; the tasks' QP after the least-violation QP: {second.message}; the least-violation QP's command was sent"
                        qdot, slack = lv.qdot, float(np.linalg.norm(ctx.xdot - ctx.kin.J @ lv.qdot))
                    self._previous = None
                    return StepResult(
                        qdot, status="least_violation", sigma_min=self._sigma_min(ctx), build_time=build_time,
                        solve_time=solve_time, iterations=iterations, active_rows=qp.row_names, slack_norm=slack,
                        fallback="least_violation", reason=first_reason,
                        violated_rows=violated_rows(lv.slack, qp.row_pairs),
                    )  # fmt: skip
                elif action == "gradient_projection":
                    return self._in_box(ctx, G, h, qp.row_pairs, build_time, solve_time, iterations, qp.row_names,
                                        first_reason)  # fmt: skip
                elif action == "stop":
                    raise NoSolutionFound(ctx.step, reason, qp.row_names, qp.layout)
            else:
                raise NoSolutionFound(ctx.step, reason, qp.row_names, qp.layout)
        assert outcome.x is not None
        x = outcome.x
        self._previous = x
        qdot = x[: qp.nv]
        slack = float(np.linalg.norm(x[qp.nv :])) if qp.relaxed else 0.0
        return StepResult(
            qdot,
            status=status,
            sigma_min=self._sigma_min(ctx),
            build_time=build_time,
            solve_time=solve_time,
            iterations=iterations if status == "ok" else outcome.iterations,
            active_rows=qp.row_names,
            slack_norm=slack,
            fallback=fallback,
            reason=first_reason,
            violated_rows=violations,
        )

    def _sigma_min(self, ctx: ControlContext) -> float:
        """Smallest singular value of the task Jacobian (an SVD on the plain path)."""
        J = ctx.kin.J
        if self.settings.fast:
            return float(sigma_min_of(np.ascontiguousarray(J)))
        return float(np.linalg.svd(J, compute_uv=False)[-1])


class QPConfig(StrictModel):
    """The QP step (docs/design.md, section 5)."""

    mode: Literal["qp"]
    name: Name
    solver: Annotated[str, Field(min_length=1)] = "daqp"
    solver_settings: Annotated[dict[str, SettingValue], BeforeValidator(flat_settings)] = {}
    k: Positive
    weight: Union[Positive, list[Positive]] = 1.0
    task: Literal["hard", "relaxed"] = "hard"
    slack_weight: Positive = 1e6
    distance_rows: DistanceRowsConfig = DistanceRowsConfig()
    joint_limits: bool = True
    on_failure: Annotated[
        list[FailureAction], Field(min_length=1)
    ] = ["relax", "least_violation", "gradient_projection"]
    warm_start: bool | None = None  # None: on, except for the active-set solvers daqp and quadprog
    default_speed_limit: NonNegative = 10.0  # [rad/s] for joints without a speed limit, when distance rows are on

    def settings(self, units: str, solver: str | None = None) -> QPSettings:
        """The SI :class:`QPSettings` of this block (``solver`` overrides its solver)."""
        return QPSettings(
            solver=solver or self.solver,
            solver_settings=dict(self.solver_settings),
            k=self.k,
            weight=tuple(self.weight) if isinstance(self.weight, list) else self.weight,
            task=self.task,
            rho=self.slack_weight,
            rows=self.distance_rows.si(units),
            joint_limits=self.joint_limits,
            on_failure=tuple(self.on_failure),
            warm_start=self.warm_start,
            default_speed_limit=self.default_speed_limit,
        )

    def build(self, units: str = "m", solver: str | None = None) -> QPController:
        """The QP controller of this block, in SI units (``solver`` overrides its solver)."""
        return QPController(self.name, self.settings(units, solver))


CONFIG = QPConfig
