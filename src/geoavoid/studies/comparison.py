r"""The solver comparison: a matrix of scenarios x controllers x solvers (x settings).

A comparison config names scenario configs (their own controllers are
ignored), the controllers to run on each, the solvers for the QP controllers
(``installed`` for every solver qpsolvers finds) and, per solver, one or more
named settings profiles. Each (scenario, controller, solver, settings) is one
run and one row of ``results.csv``; a run that raises becomes a row with
``status = error`` and the reason.

Metrics of a row (lengths in [m], times in [s]):

* ``min_gap_m``, ``penetrates``: smallest surface gap over pairs and samples;
* ``samples_inside_influence``: samples where some gap is below the influence distance;
* ``max_ee_error_m``, ``rms_ee_error_m``: end-effector position error;
* ``chattering``: :math:`\sum_k |\dot q_{k+1} - \dot q_k|` [rad/s];
* ``solve_time_median_s``, ``_p95_s``, ``_p99_s``: per-step solve time (for
  min-norm and gradient projection, the linear algebra of the step);
  every run takes the architecture path (``simulate(..., fast=False)``), so
  that each solver is timed through the same interface: ``daqp.solve``, a
  persistent OSQP, ``qpsolvers.solve_problem`` for the others (the fused
  path's direct C call to daqp would rank daqp by its binding, not its speed);
* ``failed_samples`` (a first solve failed: relaxed, fell back, skipped a
  level, or solved on a second attempt), ``relaxed_samples``, ``fallback_samples``,
  ``level_skipped_samples`` (a task stack's cascade: a level QP failed after
  the first and the step kept the levels above it);
* ``levels_met`` (a task stack): per priority level, level 1 first, the
  number of samples in which it was met, separated by spaces ("" for ``task:``).
"""

from __future__ import annotations

import logging
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import Field

from ..config import (
    LENGTH_SCALE,
    ControllerConfig,
    ExperimentConfig,
    build_controller,
    build_controllers,
    build_scenario,
    input_files,
    read_yaml,
    validate,
)
from ..controllers.qp import QPConfig, SettingValue
from ..engine.simulation import simulate
from ..exceptions import ConfigError, GeoavoidError, SolverError
from ..results import SimulationResult
from ..scenario import Scenario
from ..schema import Name, Positive, StrictModel
from ..solvers import check_settings, check_solver, installed_solvers

logger = logging.getLogger(__name__)

COLUMNS = (
    "scenario",
    "controller",
    "mode",
    "solver",
    "settings",
    "status",
    "min_gap_m",
    "penetrates",
    "samples_inside_influence",
    "max_ee_error_m",
    "rms_ee_error_m",
    "final_ee_error_m",
    "levels_met",
    "max_qdot_norm_rad_s",
    "max_joint_speed_ratio",
    "chattering",
    "solve_time_median_s",
    "solve_time_p95_s",
    "solve_time_p99_s",
    "failed_samples",
    "relaxed_samples",
    "fallback_samples",
    "least_violation_samples",
    "level_skipped_samples",
    "samples",
    "wall_time_s",
    "error",
    "inputs_sha256",
)


class ComparisonConfig(StrictModel):
    """A ``geoavoid compare`` config."""

    name: Name | None = None
    description: str = ""
    units: Literal["m", "mm"] = "m"
    scenarios: Annotated[list[Annotated[str, Field(min_length=1)]], Field(min_length=1)]
    controllers: Annotated[list[ControllerConfig], Field(min_length=1)]
    solvers: Union[Literal["installed"], Annotated[list[Annotated[str, Field(min_length=1)]], Field(min_length=1)]] = (
        "installed"
    )
    solver_settings: dict[str, dict[Name, dict[str, SettingValue]]] = {}
    influence_distance: Positive | None = None  # in ``units``; left out: 0.1 m


def load_comparison(path: str | Path) -> ComparisonConfig:
    """Read and validate a comparison config."""
    data = read_yaml(path)
    if "robot" in data and "scenarios" not in data:
        raise ConfigError(
            str(path), "", "this is a run config (it has 'robot'); run it with geoavoid run, or give geoavoid compare "
            "a comparison config with 'scenarios', 'controllers' and 'solvers' (configs/solver_comparison.yaml)",
        )  # fmt: skip
    return validate(ComparisonConfig, data, path)


@dataclass(frozen=True)
class Run:
    """One cell of the matrix."""

    scenario: str
    controller: str
    mode: str
    solver: str
    settings: str
    controller_config: Any
    solver_settings: dict[str, Any]

    @property
    def key(self) -> tuple[str, str, str, str]:
        """(scenario, controller, solver, settings)."""
        return (self.scenario, self.controller, self.solver, self.settings)


@dataclass
class Comparison:
    """A validated comparison: its scenarios and the runs of its matrix."""

    path: str
    config: ComparisonConfig
    scenarios: dict[str, Scenario]
    runs: list[Run]
    solvers: list[str]
    inputs: dict[str, tuple[Path, ...]] = field(default_factory=dict)
    _digests: dict[str, str] = field(default_factory=dict, repr=False)

    def inputs_digest(self, scenario: str) -> str:
        """SHA-256 of everything a row of ``scenario`` depends on; a row whose digest differs is stale.

        The comparison config, the files the scenario's config reads
        (:func:`~geoavoid.config.input_files`: the config, URDF, SRDF, fitted
        meshes) and the package's version and code
        (:func:`~geoavoid._version.inputs_digest`). Each row carries it in
        ``inputs_sha256``; a resume checks it row by row.
        """
        if scenario not in self._digests:
            from .._version import inputs_digest

            self._digests[scenario] = inputs_digest((Path(self.path), *self.inputs.get(scenario, ())))
        return self._digests[scenario]


def _scenario_path(entry: str, path: str | Path) -> Path:
    p = Path(entry)
    if p.is_absolute() or p.exists():
        return p
    return Path(path).parent / p


def prepare(path: str | Path) -> Comparison:
    """Validate a comparison config and everything it names; build the matrix.

    Raises:
        ConfigError: For any invalid entry, before anything runs.
    """
    cfg = load_comparison(path)
    scenarios: dict[str, Scenario] = {}
    inputs: dict[str, tuple[Path, ...]] = {}
    for i, entry in enumerate(cfg.scenarios):
        scenario_path = _scenario_path(entry, path)
        if not scenario_path.is_file():
            raise ConfigError(str(path), f"scenarios[{i}]", f"scenario config {entry!r} not found")
        experiment: ExperimentConfig = validate(ExperimentConfig, read_yaml(scenario_path), scenario_path)
        scenario = build_scenario(experiment, scenario_path)
        build_controllers(experiment, scenario_path, scenario.robot.nv)  # validated, then ignored
        if scenario.name in scenarios:
            raise ConfigError(str(path), f"scenarios[{i}]", f"scenario name {scenario.name!r} appears twice")
        scenarios[scenario.name] = scenario
        inputs[scenario.name] = input_files(experiment, scenario_path)
    names = [c.name for c in cfg.controllers]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ConfigError(str(path), "controllers", f"names must be unique; repeated: {dupes}")
    solvers = installed_solvers() if cfg.solvers == "installed" else list(cfg.solvers)
    for i, solver in enumerate(solvers):
        try:
            check_solver(solver)
        except SolverError as err:
            raise ConfigError(str(path), f"solvers[{i}]", str(err)) from None
    for solver in cfg.solver_settings:
        if solver not in solvers:
            raise ConfigError(
                str(path),
                f"solver_settings.{solver}",
                f"solver {solver!r} is not in the comparison; solvers: {solvers}",
            )
        for profile, settings in cfg.solver_settings[solver].items():
            for name, problem in check_settings(solver, dict(settings)):
                raise ConfigError(str(path), f"solver_settings.{solver}.{profile}.{name}", problem)
    runs: list[Run] = []
    for scenario_name in scenarios:
        for cc in cfg.controllers:
            if isinstance(cc, QPConfig):
                for solver in solvers:
                    profiles = cfg.solver_settings.get(solver) or {"default": {}}
                    for profile, settings in profiles.items():
                        runs.append(Run(scenario_name, cc.name, cc.mode, solver, profile, cc, dict(settings)))
            else:
                runs.append(Run(scenario_name, cc.name, cc.mode, "-", "-", cc, {}))
    return Comparison(str(path), cfg, scenarios, runs, solvers, inputs)


def _percentile(x: np.ndarray, p: float) -> float:
    return float(np.percentile(x, p)) if len(x) else float("nan")


def _or_empty(value: float | None) -> float | str:
    """A metric that may not apply (None): "" in the table."""
    return "" if value is None else float(value)


def metrics(result: SimulationResult, influence_distance: float) -> dict[str, Any]:
    """The metric columns of one finished (or stopped) run."""
    gap = result.gap
    qdot = result.qdot
    n = len(result.t)
    fallback = np.array([f == "gradient_projection" for f in result.fallback], dtype=bool)
    relaxed = np.array([s == "relaxed" for s in result.status], dtype=bool)
    skipped = np.array([s == "level_skipped" for s in result.status], dtype=bool)
    least = np.array([s == "least_violation" for s in result.status], dtype=bool)
    return {
        "status": "stopped" if result.stopped else "ok",
        "min_gap_m": float(gap.min()) if gap.size else "",
        "penetrates": bool(gap.size and gap.min() < 0),
        "samples_inside_influence": int(np.sum(gap.min(axis=1) < influence_distance)) if gap.size else 0,
        "max_ee_error_m": float(result.ee_position_error.max()) if n else "",
        "rms_ee_error_m": float(np.sqrt(np.mean(result.ee_position_error**2))) if n else "",
        "final_ee_error_m": float(result.ee_position_error[-1]) if n else "",
        "levels_met": " ".join(str(lv["samples_met"]) for lv in result.level_summary().values()),
        "max_qdot_norm_rad_s": float(result.qdot_norm.max()) if n else "",
        "max_joint_speed_ratio": _or_empty(result.joint_limit_summary()["max_joint_speed_ratio"]),
        "chattering": float(np.linalg.norm(np.diff(qdot, axis=0), axis=1).sum()) if n > 1 else 0.0,
        "solve_time_median_s": _percentile(result.solve_time, 50),
        "solve_time_p95_s": _percentile(result.solve_time, 95),
        "solve_time_p99_s": _percentile(result.solve_time, 99),
        "failed_samples": int(np.sum(relaxed | fallback | skipped | (np.asarray(result.reason, dtype=str) != ""))),
        "relaxed_samples": int(relaxed.sum()),
        "fallback_samples": int(fallback.sum()),
        "least_violation_samples": int(least.sum()),
        "level_skipped_samples": int(skipped.sum()),
        "samples": len(result.t),
        "wall_time_s": result.wall_time,
        "error": result.stopped,
    }


def execute(comparison: Comparison, run: Run) -> tuple[dict[str, Any], SimulationResult | None]:
    """Run one cell; a crash becomes a row with ``status = error`` and the reason."""
    row: dict[str, Any] = {
        "scenario": run.scenario,
        "controller": run.controller,
        "mode": run.mode,
        "solver": run.solver,
        "settings": run.settings,
        "inputs_sha256": comparison.inputs_digest(run.scenario),
    }
    cfg = comparison.config
    try:
        cc = run.controller_config
        if isinstance(cc, QPConfig):
            cc = cc.model_copy(update={"solver_settings": run.solver_settings})
        controller = build_controller(cc, cfg.units, None if run.solver == "-" else run.solver)
        result = simulate(comparison.scenarios[run.scenario], controller, fast=False)  # same path for every solver
    except (GeoavoidError, ArithmeticError, ValueError, RuntimeError, TypeError) as err:
        logger.debug("run %s failed:\n%s", run.key, traceback.format_exc())
        row.update({c: "" for c in COLUMNS if c not in row})
        row.update({"status": "error", "error": f"{type(err).__name__}: {err}".replace("\n", " ")})
        return row, None
    influence = 0.1 if cfg.influence_distance is None else cfg.influence_distance * LENGTH_SCALE[cfg.units]
    row.update(metrics(result, influence))
    return row, result


def run_matrix(
    comparison: Comparison,
    done: dict[tuple[str, str, str, str], dict[str, Any]] | None = None,
    on_row: Callable[[dict[str, Any], SimulationResult | None, int, int], None] | None = None,
    on_start: Callable[[Run], None] | None = None,
) -> Iterator[tuple[Run, dict[str, Any], SimulationResult | None]]:
    """Run every cell not in ``done``; yield (run, row, result) as each finishes (``on_start(run)`` before each)."""
    done = done or {}
    total = len(comparison.runs)
    for i, run in enumerate(comparison.runs):
        if run.key in done:
            yield run, done[run.key], None
            continue
        if on_start is not None:
            on_start(run)
        row, result = execute(comparison, run)
        if on_row is not None:
            on_row(row, result, i + 1, total)
        yield run, row, result
