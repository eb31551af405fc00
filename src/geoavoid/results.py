"""Results of one simulation: the per-step time series and its summary.

Lengths in [m], angles in [rad], times in [s].
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .timeseries import timeseries_csv

#: A joint limit at or beyond this is "none" [rad/s, rad/s^2] (the box's ``UNBOUNDED``).
LIMITED_BELOW = 1e6
#: A joint is over its limit when its ratio to it exceeds 1 by more than this (the solvers' tolerance).
LIMIT_TOLERANCE = 1e-6


#: A sample's status that already says which fallback it took (a fallback of another name is said beside it).
SAME_FALLBACK = {"relaxed": "relax"}


def samples_text(n: int) -> str:
    """A count of samples as a note says it: "1 sample", "2 samples"."""
    return f"{n} sample" if n == 1 else f"{n} samples"


def contact_spells(inside: np.ndarray) -> int:
    """How many unbroken runs of samples the sorted sample indices ``inside`` (a pair in contact) make."""
    return int(len(inside) and 1 + np.count_nonzero(np.diff(inside) > 1))


def contact_text(t: np.ndarray, inside: np.ndarray) -> str:
    """When a pair is in contact, as a note says it: "from t = 0.000 s to 0.085 s", "... to the end", in spells.

    A single sample reads "at t = 0.085 s". ``t`` (N,) [s] are the run's samples, ``inside`` the sorted
    indices of those in contact (gap < 0).
    """
    if len(inside) == 1:
        return f"at t = {t[inside[0]]:.3f} s"
    end = "the end" if inside[-1] == len(t) - 1 else f"{t[inside[-1]]:.3f} s"
    spells = contact_spells(inside)
    apart = f" ({spells} spells, {len(inside)} samples)" if spells > 1 else ""
    return f"from t = {t[inside[0]]:.3f} s to {end}{apart}"


def limit_ratio_text(ratio: float) -> str:
    """A joint's ratio to its limit as a note prints it: 3 significant digits, or, just over 1, two of the excess.

    1.6 reads "1.6"; a solver's tolerance over the limit, 1.0003, reads "1.00030", not "1" (which read as within it).
    """
    if not 1.0 < ratio < 1.01:
        return f"{ratio:.3g}"
    return f"{ratio:.{1 - math.floor(math.log10(ratio - 1.0))}f}"


@dataclass(frozen=True)
class SimulationResult:
    """The time series of one run, one row per sample ``t_k = k dt``.

    Attributes:
        scenario: Scenario name.
        controller: Controller name.
        mode: Controller mode.
        pair_names: ``"<link>-<obstacle>"`` for each pair.
        t: Time, shape (N,).
        q: Configuration, shape (N, nq).
        qdot: Commanded joint velocity, shape (N, nv).
        gap: Surface gap per pair, shape (N, P).
        centre: Centre distance per pair, shape (N, P).
        H: Criterion value, shape (N,).
        ee_position_error: :math:`|p_d - p|`, shape (N,).
        ee_orientation_error: :math:`|\\log(R_d R^T)|`, shape (N,).
        sigma_min: Smallest singular value of J, shape (N,).
        status: Step status, shape (N,).
        fallback: Fallback that fired ("" for none), shape (N,).
        build_time: Problem assembly time, shape (N,); on the fused path, the QP's
            kernel (distances, potential and the QP's arrays).
        solve_time: Solve time, shape (N,); on the fused path, daqp's C call for the
            QP and the whole kernel for min-norm and gradient projection.
        iterations: Solver iterations (-1 unknown), shape (N,).
        active_rows: Number of distance rows sent to the solver, shape (N,).
        active_pairs: The pairs of those rows, ``";"``-joined, shape (N,).
        slack_norm: Norm of the task slack, shape (N,).
        reason: Why the sample's first QP solve failed ("" when it did not), shape (N,).
        python_reason: Why the sample's step ran on the Python path ("" when it
            ran compiled), shape (N,) (:mod:`geoavoid.engine.capabilities`).
        exact_pairs: How many pairs the sample computed exactly, shape (N,); the
            others were culled by the broad phase and record a lower bound of
            their gap, above ``broad_phase_margin`` [m] (inf: no broad phase).
        wall_time: Wall time of the loop [s], without the first untimed step
            (``compile_time``) and without progress reporting.
        compile_time: Time of that first untimed step [s]: numba compiling or
            loading its kernels, and one step.
        task_names: Names of the stack's tasks (empty for the ``task:`` shorthand,
            whose error is ``ee_position_error`` and ``ee_orientation_error``).
        level_priorities: Priority of each level of the stack.
        task_linear_error: Norm of each task's linear error [m] (NaN when it has
            no linear rows), shape (N, T).
        task_angular_error: Norm of each task's angular or joint error [rad]
            (NaN when it has none), shape (N, T).
        task_residual: :math:`|J_t \\dot q - \\dot x_t|` per task, shape (N, T).
        level_met: Whether each level was met (every task of it within
            :data:`geoavoid.tasks.stack.MET_ABS` + ``MET_REL`` |xdot|), shape (N, L).
        stopped: Why the run stopped early ("" when it ran to the end).
        moving_obstacles: Names of the obstacles that move.
        obstacle_position: Where each moving obstacle's reference point is (the
            sphere's or box's centre, the cylinder's base, the capsule's start,
            the plane's point) at each sample [m], shape (N, len(moving_obstacles), 3).
        violated_rows: The distance rows the sample's command does not meet, as
            ``"<pair>:<violation in m/s>"`` joined by ``";"``, largest first ("" when
            every row is met), shape (N,); see
            :attr:`geoavoid.controllers.base.StepResult.violated_rows`.
        worst_row_violation: The largest of them [m/s] (0 when none), shape (N,).
        velocity_names: Name of each joint velocity (nv,) (:attr:`geoavoid.model.Robot.velocity_names`).
        qdot_max: The robot's speed limit of each joint (nv,) [rad/s] (``UNBOUNDED`` or more: none).
        qddot_max: Its acceleration limit of each joint (nv,) [rad/s^2] (``UNBOUNDED`` or more: none).
        dt: The integration period [s] (for the accelerations).
    """

    scenario: str
    controller: str
    mode: str
    pair_names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    gap: np.ndarray
    centre: np.ndarray
    H: np.ndarray
    ee_position_error: np.ndarray
    ee_orientation_error: np.ndarray
    sigma_min: np.ndarray
    status: np.ndarray
    fallback: np.ndarray
    build_time: np.ndarray
    solve_time: np.ndarray
    iterations: np.ndarray
    active_rows: np.ndarray
    active_pairs: np.ndarray
    slack_norm: np.ndarray
    reason: np.ndarray
    wall_time: float
    stopped: str = ""
    moving_obstacles: tuple[str, ...] = ()
    obstacle_position: np.ndarray | None = None
    compile_time: float = 0.0
    task_names: tuple[str, ...] = ()
    level_priorities: tuple[int, ...] = ()
    task_linear_error: np.ndarray | None = None
    task_angular_error: np.ndarray | None = None
    task_residual: np.ndarray | None = None
    level_met: np.ndarray | None = None
    violated_rows: np.ndarray | None = None
    worst_row_violation: np.ndarray | None = None
    python_reason: np.ndarray | None = None
    exact_pairs: np.ndarray | None = None
    broad_phase_margin: float = math.inf
    velocity_names: tuple[str, ...] = ()
    qdot_max: np.ndarray | None = None
    qddot_max: np.ndarray | None = None
    dt: float = 0.0

    @property
    def steps(self) -> int:
        """Number of integration steps (samples minus one)."""
        return len(self.t) - 1

    @property
    def qdot_norm(self) -> np.ndarray:
        """:math:`|\\dot q|` per sample [rad/s]."""
        return np.linalg.norm(self.qdot, axis=1)

    @property
    def qddot(self) -> np.ndarray:
        """Change of the command per step over dt [rad/s^2], shape (N, nv); from rest (row 0: qdot_0 / dt)."""
        if not len(self.qdot) or not self.dt > 0:
            return np.zeros_like(self.qdot)
        return np.diff(self.qdot, axis=0, prepend=np.zeros((1, self.qdot.shape[1]))) / self.dt

    def joint_limit_summary(self) -> dict[str, Any]:
        r"""Per-joint speed and acceleration peaks, their ratios to the joint's limits, and the joints over them.

        ``max_joint_speed_ratio`` is :math:`\max_{k,i} |\dot q_{k,i}| / \dot q_{max,i}` over the
        joints with a limit (None when none has one); ``exceeded`` lists, per joint over a limit
        (ratio > 1 + ``LIMIT_TOLERANCE``), the samples and the largest ratio.
        """
        out: dict[str, Any] = {"max_joint_speed_rad_s": None, "max_joint_speed_joint": None,
                               "max_joint_speed_ratio": None, "max_joint_speed_ratio_joint": None,
                               "max_joint_acceleration_rad_s2": None, "max_joint_acceleration_ratio": None,
                               "max_joint_acceleration_ratio_joint": None, "exceeded": {}}  # fmt: skip
        if not len(self.qdot):
            return out
        names = self.velocity_names or tuple(f"v{i}" for i in range(self.qdot.shape[1]))
        speed, accel = np.abs(self.qdot), np.abs(self.qddot)
        k, i = np.unravel_index(int(np.argmax(speed)), speed.shape)
        out["max_joint_speed_rad_s"], out["max_joint_speed_joint"] = float(speed[k, i]), names[i]
        out["max_joint_acceleration_rad_s2"] = float(accel.max())
        for what, values, limits in (("speed", speed, self.qdot_max), ("acceleration", accel, self.qddot_max)):
            if limits is None:
                continue
            limited = np.asarray(limits) < LIMITED_BELOW
            if not limited.any():
                continue
            ratio = np.where(limited, values / np.where(limited, limits, 1.0), 0.0)
            k, i = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            out[f"max_joint_{what}_ratio"], out[f"max_joint_{what}_ratio_joint"] = float(ratio[k, i]), names[i]
            for j in np.flatnonzero((ratio > 1.0 + LIMIT_TOLERANCE).any(axis=0)):
                over = ratio[:, j] > 1.0 + LIMIT_TOLERANCE
                out["exceeded"].setdefault(names[j], {})[what] = {
                    "samples": int(over.sum()), "max_ratio": float(ratio[:, j].max()), "limit": float(limits[j]),
                    "first_t": float(self.t[np.flatnonzero(over)[0]]),
                }  # fmt: skip
        return out

    def pair_summary(self, j: int) -> dict[str, Any]:
        """Initial, final and minimal distances of pair ``j``, and penetration."""

        def stats(x: np.ndarray) -> dict[str, float | None]:
            if len(x) == 0:
                return {"initial": None, "final": None, "min": None, "t_min": None}
            i = int(np.argmin(x))
            return {
                "initial": float(x[0]),
                "final": float(x[-1]),
                "min": float(x[i]),
                "t_min": float(self.t[i]),
            }

        inside = np.flatnonzero(self.gap[:, j] < 0.0)
        out = {
            "centre_distance_m": stats(self.centre[:, j]),
            "gap_m": stats(self.gap[:, j]),
            "penetrates": bool(len(inside)),
            "first_penetration_t": float(self.t[inside[0]]) if len(inside) else None,
            "last_penetration_t": float(self.t[inside[-1]]) if len(inside) else None,
            "samples_in_contact": len(inside),
            "contact_spells": contact_spells(inside),
        }
        if math.isfinite(self.broad_phase_margin) and len(self.t):
            # Above the broad phase's margin a recorded gap is a lower bound (the pair was culled there).
            out["gap_m"]["min_is_lower_bound"] = bool(self.gap[:, j].min() > self.broad_phase_margin)
        return out

    def summary(self) -> dict[str, Any]:
        """The per-controller block of ``summary.json``.

        Everything is counted in samples: the controller runs once per sample
        :math:`t_k = k \\Delta t`, k = 0..N, so a run of N integration steps has
        N + 1 samples (the last velocity is computed and recorded, not integrated).
        """
        samples = max(len(self.t), 1)

        def peak(x: np.ndarray) -> float | None:
            return float(np.nanmax(x)) if len(x) and not np.all(np.isnan(x)) else None

        counts = Counter(str(s) for s in self.status)
        fallbacks = Counter(str(f) for f in self.fallback if f)
        return {
            "mode": self.mode,
            "samples": len(self.t),
            "wall_time_s": self.wall_time,
            "wall_time_per_sample_s": self.wall_time / samples,
            "compile_time_s": self.compile_time,
            # The task: shorthand's end-effector errors; a stack's are its first task's, named for it (every task's
            # are in "tasks").
            **({"max_ee_position_error_m": peak(self.ee_position_error),
                "max_ee_orientation_error_rad": peak(self.ee_orientation_error)} if not self.task_names else
               {"first_task": self.task_names[0],
                "max_first_task_linear_error_m": peak(self.ee_position_error),
                "max_first_task_angular_error_rad": peak(self.ee_orientation_error)}),  # fmt: skip
            "max_qdot_norm_rad_s": peak(self.qdot_norm),
            **self.joint_limit_summary(),
            "min_sigma": None if len(self.sigma_min) == 0 else float(np.min(self.sigma_min)),
            "completed": not self.stopped,
            "stopped": self.stopped or None,
            "status_counts": dict(counts),
            "fallback_counts": dict(fallbacks),
            "failure_reasons": dict(Counter(str(r) for r in self.reason if r)),
            "step_path": self.step_path_summary(),
            **({"broad_phase": self.broad_phase_summary()} if math.isfinite(self.broad_phase_margin) else {}),
            "iterations": self._iterations(),
            "row_violations": self.row_violation_summary(),
            "pairs": {name: self.pair_summary(j) for j, name in enumerate(self.pair_names)},
            **({"tasks": self.task_summary(), "levels": self.level_summary()} if self.task_names else {}),
        }

    def broad_phase_summary(self) -> dict[str, Any]:
        """The margin [m], the pairs, and how many each sample computed exactly (median, min, max)."""
        exact = self.exact_pairs if self.exact_pairs is not None and len(self.exact_pairs) else np.zeros(1)
        return {"margin_m": self.broad_phase_margin, "pairs": len(self.pair_names),
                "exact_pairs_median": float(np.median(exact)), "exact_pairs_min": int(exact.min()),
                "exact_pairs_max": int(exact.max()),
                "note": "a pair's recorded gap above margin_m is a lower bound (culled), below it exact"}  # fmt: skip

    def step_path_summary(self) -> dict[str, Any]:
        """How many samples ran compiled and how many on the Python path, with each reason's count."""
        reasons = Counter(str(r) for r in (self.python_reason if self.python_reason is not None else ()) if r)
        python = sum(reasons.values())
        return {"compiled_samples": len(self.t) - python, "python_samples": python, "python_reasons": dict(reasons)}

    def row_violations(self) -> dict[str, dict[str, Any]]:
        """Per pair whose row was not met: samples, the largest violation [m/s] and when, worst pair first."""
        out: dict[str, dict[str, Any]] = {}
        if self.violated_rows is None:
            return out
        for k, text in enumerate(self.violated_rows):
            if not text:
                continue
            for item in str(text).split(";"):
                pair, _, amount = item.rpartition(":")
                value = float(amount)
                entry = out.setdefault(pair, {"samples": 0, "max_m_s": 0.0, "t_max": None, "first_t": float(self.t[k])})
                entry["samples"] += 1
                if value > entry["max_m_s"]:
                    entry["max_m_s"], entry["t_max"] = value, float(self.t[k])
        return dict(sorted(out.items(), key=lambda item: -item[1]["max_m_s"]))

    def row_violation_summary(self) -> dict[str, Any]:
        """``summary.json``'s ``row_violations``: the samples whose command misses a distance row, and per pair."""
        samples = 0 if self.violated_rows is None else int(sum(1 for v in self.violated_rows if v))
        return {"samples": samples, "pairs": self.row_violations()}

    def task_summary(self) -> dict[str, Any]:
        """Per task: its peak and final errors [m, rad] (None where it has no such rows) and residual."""

        def stat(x: np.ndarray, fn) -> float | None:  # noqa: ANN001
            return None if len(x) == 0 or np.all(np.isnan(x)) else float(fn(x))

        out = {}
        for j, name in enumerate(self.task_names):
            lin, ang, res = self.task_linear_error[:, j], self.task_angular_error[:, j], self.task_residual[:, j]
            out[name] = {
                "max_linear_error_m": stat(lin, np.nanmax),
                "final_linear_error_m": stat(lin[-1:], np.nanmax),
                "max_angular_error_rad": stat(ang, np.nanmax),
                "final_angular_error_rad": stat(ang[-1:], np.nanmax),
                "max_residual": stat(res, np.nanmax),
            }
        return out

    def level_summary(self) -> dict[str, Any]:
        """Per level: the samples in which it was met."""
        met = self.level_met if self.level_met is not None else np.zeros((len(self.t), 0), dtype=bool)
        return {
            str(p): {"samples_met": int(met[:, i].sum()), "samples": len(self.t)}
            for i, p in enumerate(self.level_priorities)
        }

    def _iterations(self) -> dict[str, Any]:
        """Solver iterations over the samples that report them: median, max, and how many do not (-1)."""
        known = self.iterations[self.iterations >= 0]
        return {
            "median": float(np.median(known)) if len(known) else None,
            "max": int(known.max()) if len(known) else None,
            "samples_not_reported": int(np.sum(self.iterations < 0)),
        }

    def notes(self) -> str:
        """One line saying what happened beyond plain success ("" when nothing did)."""
        parts = []
        if self.stopped:
            parts.append(f"stopped: {self.stopped}")
        counts = Counter(str(s) for s in self.status)
        said = np.zeros(len(self.t), dtype=bool)  # samples whose fallback their status already names
        for status in sorted(counts):
            if status != "ok":
                these = np.asarray(self.status == status)
                used = {str(f) for f in self.fallback[these]}
                fallback = used.pop() if len(used) == 1 else ""
                what = status
                if fallback and fallback not in (status, SAME_FALLBACK.get(status)):
                    what = f"fell back to {fallback}" if status == "fallback" else f"{status} (fallback {fallback})"
                parts.append(f"{counts[status]} of {len(self.t)} samples {what}")
                if fallback:
                    said |= these
        fallbacks = Counter(str(f) for f, known in zip(self.fallback, said, strict=True) if f and not known)
        for name in sorted(fallbacks):
            parts.append(f"{samples_text(fallbacks[name])} with fallback {name}")
        reasons = Counter(str(r) for r in self.reason if r)
        if reasons:
            reason, count = reasons.most_common(1)[0]
            parts.append(f"most frequent failure of the first solve: {reason} ({samples_text(count)})")
        if counts.get("relaxed") and len(self.ee_position_error):
            relaxed = self.status == "relaxed"
            worst = float(self.ee_position_error[relaxed].max()) * 1e3
            parts.append(f"the relaxed task gave way by up to {worst:.3g} mm of end-effector error")
        for joint, limits in self.joint_limit_summary()["exceeded"].items():
            for what, v in limits.items():
                unit = "rad/s" if what == "speed" else "rad/s^2"
                parts.append(f"{joint} over its {what} limit ({v['limit']:.4g} {unit}) in "
                             f"{samples_text(v['samples'])}, up to {limit_ratio_text(v['max_ratio'])}x, "
                             f"{'at' if v['samples'] == 1 else 'from'} t = {v['first_t']:.3f} s")  # fmt: skip
        violations = self.row_violations()
        if violations:
            samples = self.row_violation_summary()["samples"]
            named = ", ".join(f"{pair} by up to {v['max_m_s'] * 1e3:.3g} mm/s at t = {v['t_max']:.3f} s "
                              f"({samples_text(v['samples'])})"
                              for pair, v in list(violations.items())[:3])  # fmt: skip
            more = f" and {len(violations) - 3} more pairs" if len(violations) > 3 else ""
            parts.append(f"distance rows not met in {samples} of {len(self.t)} samples: {named}{more}")
        for j, name in enumerate(self.pair_names):
            inside = np.flatnonzero(self.gap[:, j] < 0.0)
            if len(inside):
                parts.append(f"{name} penetrates {contact_text(self.t, inside)}")
        if self.level_met is not None:
            for i, p in enumerate(self.level_priorities):
                missed = int(len(self.t) - self.level_met[:, i].sum())
                if missed:
                    above = "the levels above" if i else "the joint box and the distance rows"
                    parts.append(f"level {p} not met in {missed} of {len(self.t)} samples (it gives way to {above})")
        return "; ".join(parts)

    def timeseries_csv(self) -> str:
        """The time series as CSV text, one row per sample (:func:`geoavoid.timeseries.timeseries_csv`)."""
        return timeseries_csv(self)


#: The figures and the 3-D page draw at most this many obstacles: those that come closest to the robot.
MAX_DRAWN_OBSTACLES = 50


def closest_obstacles(
    obstacle_index: np.ndarray, results: Sequence[Any], limit: int = MAX_DRAWN_OBSTACLES
) -> list[int]:
    """The obstacles (indices) whose pairs come closest in any run, at most ``limit``, in their config order.

    ``obstacle_index`` is each pair's obstacle (-1 for a self pair), as
    :attr:`geoavoid.collision.pairs.PairModel.obstacle_index`.
    """
    n = int(obstacle_index.max()) + 1 if len(obstacle_index) else 0
    if n <= limit:
        return list(range(n))
    nearest = np.full(n, np.inf)
    for res in results:
        if len(res.t):
            pair_min = res.gap.min(axis=0)
            for p, o in enumerate(obstacle_index):
                if o >= 0:
                    nearest[o] = min(nearest[o], pair_min[p])
    return sorted(np.argsort(nearest, kind="stable")[:limit].tolist())

