r"""The sweep config: a base run config and the axes to vary (grid or seeded random), or a generator.

An axis is a key of the base config (``potential.kp``,
``robot.links[*].radius``, ``obstacles[0].center``, ...); :func:`load_sweep`
checks every variation is a valid run config before anything runs, naming
the sweep file's key. Values are in the base config's units.
"""

from __future__ import annotations

import copy
import itertools
import re
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from ..config import build_scenario, read_yaml, validate
from ..exceptions import ConfigError
from ..schema import Name, PositiveInt, StrictModel

if TYPE_CHECKING:
    from .scenario_families import Family


_INDEX = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+|\*)\])?$")


class RandomRange(StrictModel):
    """Uniform (or log-uniform) samples between ``low`` and ``high``."""

    low: float
    high: float
    log: bool = False

    @model_validator(mode="after")
    def _ordered(self) -> RandomRange:
        if not self.high > self.low:
            raise ValueError("expected high > low")
        if self.log and not self.low > 0:
            raise ValueError("a log range needs low > 0")
        return self


class Axis(StrictModel):
    """One varied key: ``values`` (a grid axis) or ``random`` (a random axis)."""

    key: Annotated[str, Field(min_length=1)]
    values: Annotated[list[Any], Field(min_length=1)] | None = None
    random: RandomRange | None = None

    @model_validator(mode="after")
    def _one(self) -> Axis:
        if (self.values is None) == (self.random is None):
            raise ValueError("expected exactly one of 'values' and 'random'")
        return self


class GeneratorConfig(StrictModel):
    """Generated scenarios.

    ``soak``: the soak's random scenarios (:mod:`geoavoid.studies.scenario_families`),
    scenario i of ``seed``, every soak mode (no ``base``).
    ``moving_spheres``: a seeded family of the ``base`` config's scene
    (:func:`geoavoid.studies.scenario_families.moving_spheres_family`): each sphere with a
    ``motion.velocity`` gets its centre moved by up to ``jitter`` per axis,
    a speed in ``speed`` and a direction within ``cone_deg`` of its base
    direction; the base's controllers run on each. With ``avoidable_only``
    (the default), a draw in which a sphere certainly touches a link that no
    joint moves (:func:`geoavoid.studies.scenario_families.unavoidable_contact`) is drawn
    again, and the report lists it.
    """

    kind: Literal["soak", "moving_spheres"]
    scenarios: PositiveInt
    seed: int = 0
    duration: Annotated[float, Field(gt=0)] = 0.5  # [s] (soak)
    threshold: Annotated[float, Field(gt=0)] | None = None  # lambda [m] instead of the paper's (soak)
    kp: Annotated[float, Field(gt=0)] | None = None  # [m^-2] instead of the paper's (soak)
    jitter: Annotated[float, Field(ge=0)] = 0.15  # [base length unit] per axis (moving_spheres)
    speed: Annotated[list[Annotated[float, Field(gt=0)]], Field(min_length=2, max_length=2)] = [0.1, 0.3]  # [unit/s]
    cone_deg: Annotated[float, Field(ge=0, le=180)] = 30.0  # (moving_spheres)
    avoidable_only: bool = True  # redraw scenes no controller can pass (moving_spheres)

    @model_validator(mode="after")
    def _speeds(self) -> GeneratorConfig:
        if self.speed[0] > self.speed[1]:
            raise ValueError(f"speed: expected [low, high] with low <= high; got {self.speed}")
        return self


class SweepConfig(StrictModel):
    """A ``geoavoid sweep`` config: a ``base`` run config and ``axes``, or a scenario ``generator``."""

    name: Name | None = None
    description: str = ""
    base: Annotated[str, Field(min_length=1)] | None = None
    generator: GeneratorConfig | None = None
    mode: Literal["grid", "random"] = "grid"
    samples: PositiveInt = 10  # random mode: how many variations
    seed: int = 0
    axes: list[Axis] = []
    batch_size: PositiveInt = 10
    max_variations: PositiveInt = 100_000  # a larger sweep is refused before anything is built (raise it to run one)
    influence_distance: Annotated[float, Field(gt=0)] = 0.1  # [m], for samples_inside_influence

    verify: bool = False  # measure every run with coal, between samples too (studies.verify): verified_* columns
    target_tolerance: Annotated[float, Field(gt=0)] | None = None  # [m]: success = no contact, final ee error <= this

    @model_validator(mode="after")
    def _consistent(self) -> SweepConfig:
        family = self.generator is not None and self.generator.kind == "moving_spheres"
        if family and self.base is None:
            raise ValueError("generator moving_spheres varies a 'base' run config; expected 'base'")
        if not family and (self.base is None) == (self.generator is None):
            raise ValueError("expected exactly one of 'base' (a run config) and 'generator'")
        if self.base is not None and not self.axes and not family:
            raise ValueError("a sweep of a base config needs 'axes'")
        if self.generator is not None and self.axes:
            raise ValueError("a generator sweep varies the scenario; it takes no 'axes'")
        keys = [axis.key for axis in self.axes]
        repeated = sorted({k for k in keys if keys.count(k) > 1})
        if repeated:
            raise ValueError(f"axes: the key {repeated[0]!r} is on two axes; expected each key on one axis")
        for axis in self.axes:
            if self.mode == "grid" and axis.values is None:
                raise ValueError(f"axis {axis.key!r}: a grid sweep needs 'values'")
        return self


def set_key(data: dict, key: str, value: Any) -> None:
    """Set ``key`` (``a.b[2].c``, ``[*]`` for every item) in the nested ``data``.

    Raises:
        KeyError: With the part of the key that does not exist.
    """
    parts = key.split(".")
    nodes: list[Any] = [data]
    for n, part in enumerate(parts):
        m = _INDEX.match(part)
        if m is None:
            raise KeyError(f"{part!r} is not a key or key[index]")
        name, index = m.group(1), m.group(2)
        last = n == len(parts) - 1
        nxt: list[Any] = []
        for node in nodes:
            if not isinstance(node, dict) or name not in node:
                raise KeyError(f"{'.'.join(parts[: n + 1])!r} is not in the base config")
            if index is None:
                if last:
                    node[name] = copy.deepcopy(value)
                else:
                    nxt.append(node[name])
                continue
            items = node[name]
            if not isinstance(items, list):
                raise KeyError(f"{'.'.join(parts[: n + 1])!r} is not a list")
            chosen = range(len(items)) if index == "*" else [int(index)]
            for i in chosen:
                if i >= len(items):
                    raise KeyError(f"{name}[{i}] is not in the base config ({len(items)} items)")
                if last:
                    items[i] = copy.deepcopy(value)
                else:
                    nxt.append(items[i])
        nodes = nxt


def variation_count(cfg: SweepConfig) -> int:
    """How many variations the sweep has (without building them)."""
    if cfg.generator is not None:
        return cfg.generator.scenarios
    if cfg.mode == "grid":
        return int(np.prod([len(a.values or []) for a in cfg.axes])) if cfg.axes else 0
    return cfg.samples


def variations(cfg: SweepConfig) -> list[dict[str, Any]]:
    """The varied values of every variation, in order (grid: row-major over the axes; random: seeded)."""
    if cfg.mode == "grid":
        keys = [a.key for a in cfg.axes]
        return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(a.values for a in cfg.axes))]
    rng = np.random.default_rng(cfg.seed)
    out = []
    for _ in range(cfg.samples):
        row = {}
        for a in cfg.axes:
            if a.values is not None:
                row[a.key] = a.values[int(rng.integers(len(a.values)))]
            else:
                assert a.random is not None
                lo, hi = a.random.low, a.random.high
                row[a.key] = float(np.exp(rng.uniform(np.log(lo), np.log(hi))) if a.random.log else rng.uniform(lo, hi))
        out.append(row)
    return out


def load_sweep(path: str | Path) -> tuple[SweepConfig, Path | None, dict, list[dict[str, Any]]]:
    """Read a sweep config, its base config and every variation; check each variation is a valid config.

    Raises:
        ConfigError: Naming the sweep file's key (an axis that does not exist
            in the base, a value the base cannot take) before anything runs.
    """
    from ..config import ExperimentConfig

    data = read_yaml(path)
    for key, kind, command in (("robot", "run", "geoavoid run"), ("scenarios", "comparison", "geoavoid compare")):
        if key in data and "base" not in data and "generator" not in data:
            raise ConfigError(str(path), "", f"this is a {kind} config (it has {key!r}); run it with {command}, or "
                              "give geoavoid sweep a sweep config with 'base' and 'axes', or a 'generator' "
                              "(configs/sweeps/)")  # fmt: skip
    cfg = validate(SweepConfig, data, path)
    count = variation_count(cfg)
    if count > cfg.max_variations:
        raise ConfigError(str(path), "max_variations", f"the sweep has {count:,} variations, above the bound of "
                          f"{cfg.max_variations:,}; set max_variations to run it (each variation is one run of "
                          "every controller)")  # fmt: skip
    if cfg.generator is not None and cfg.generator.kind == "soak":
        return cfg, None, {}, [{"scenario": i} for i in range(cfg.generator.scenarios)]
    assert cfg.base is not None
    base_path = Path(cfg.base) if Path(cfg.base).is_absolute() else Path(path).parent / cfg.base
    if not base_path.is_file():
        raise ConfigError(str(path), "base", f"run config {cfg.base!r} not found")
    base = read_yaml(base_path)
    validate(ExperimentConfig, base, base_path)
    if cfg.generator is not None:
        runs = family(cfg, path, base_path, base).runs
    else:
        runs = variations(cfg)
    for i, axis in enumerate(cfg.axes):
        probe = copy.deepcopy(base)
        try:
            set_key(probe, axis.key, runs[0][axis.key])
        except KeyError as err:
            raise ConfigError(str(path), f"axes[{i}].key", str(err.args[0])) from None
    for k, values in enumerate(runs):
        data = with_values(base, values)
        try:
            validate(ExperimentConfig, data, f"{path} (variation {k}: {values})")
        except ConfigError as err:
            raise ConfigError(str(path), "axes", f"variation {k} {values} is not a valid config: {err}") from None
    return cfg, base_path, base, runs


def with_values(base: dict, values: dict[str, Any]) -> dict:
    """A copy of the base config (YAML data) with the values of one variation set at their keys."""
    data = copy.deepcopy(base)
    for key, value in values.items():
        set_key(data, key, value)
    return data


def family(cfg: SweepConfig, path: str | Path, base_path: Path, base: dict) -> Family:
    """The scenes of a ``moving_spheres`` generator (and the draws it rejected as unavoidable); deterministic."""
    from ..config import LENGTH_SCALE, ExperimentConfig
    from .scenario_families import fixed_points, moving_spheres_family

    g = cfg.generator
    assert g is not None and g.kind == "moving_spheres"
    fixed, scale, duration = [], 1.0, 0.0
    if g.avoidable_only:
        experiment = validate(ExperimentConfig, base, base_path)
        scenario = build_scenario(experiment, base_path)
        fixed, scale, duration = fixed_points(scenario.robot), LENGTH_SCALE[experiment.units], scenario.duration
    try:
        return moving_spheres_family(base, g.scenarios, g.seed, g.jitter, tuple(g.speed), g.cone_deg, fixed, scale,
                                     duration)  # fmt: skip
    except ValueError as err:
        raise ConfigError(str(path), "generator", str(err)) from None
