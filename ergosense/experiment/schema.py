"""The typed config schema (Hydra ConfigStore), derived from the library's own definitions.

A default is written once: the groups ``solver``, ``objective``, ``combine``, ``closed_loop``
are built field by field from :class:`~ergosense.core.solver.SolverSettings`,
:class:`~ergosense.core.objective.ObjectiveSettings`, :class:`~ergosense.combine.CombineSettings`
and :class:`~ergosense.mission.MissionSettings`; ``problem`` from the keyword defaults of
:func:`~ergosense.make_problem`; the dataset keys from the map builders' keyword defaults.
Only what exists nowhere in the library (the experiment's own keys: setups, budgets, scenarios,
the prior) is defined here. A wrong key or a wrong type fails at composition.

The ``method`` group has one entry per registered method (:func:`register_methods`), generated
from :mod:`ergosense.methods` (built-ins and plugins alike).
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from ..combine import CombineSettings
from ..core.objective import ObjectiveSettings
from ..core.problem import make_problem
from ..core.solver import SolverSettings
from ..maps import perturb_maps, synthetic_maps, terrain_maps
from ..methods import method_names
from ..mission import MissionSettings
from .naming import job_dir_name

DEFAULT_METHOD = "mosse_systematic_polish"
_SIMPLE = {"int": int, "float": float, "bool": bool, "str": str}


def _config_type(annotation, default):
    """The OmegaConf type of a library field: its simple annotation, else from its default."""
    name = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", "")
    if name in _SIMPLE:
        return _SIMPLE[name]
    if isinstance(default, bool | int | float | str):
        return type(default)
    if isinstance(default, list | tuple) and default:
        return list[type(default[0])]
    return Any


def _field(annotation, default):
    """A dataclass field of the config type with ``default`` (lists copied per instance)."""
    typ = _config_type(annotation, default)
    if isinstance(default, list | tuple):
        value = list(default)
        return typ, field(default_factory=lambda: list(value))
    return typ, field(default=default)


def from_dataclass(name: str, cls, exclude=()) -> type:
    """A config dataclass with ``cls``'s fields and defaults, minus ``exclude``."""
    fields = []
    for f in dataclasses.fields(cls):
        if f.name in exclude:
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if f.metadata.get("config") == "number or list":  # one value or one per sensor: the
            # settings class checks it (a list-typed key would refuse a number)
            fields.append((f.name, Any, field(default_factory=lambda v=list(default): list(v))))
            continue
        fields.append((f.name, *_field(f.type, default)))
    return dataclasses.make_dataclass(name, fields)


def from_signature(name: str, func, keys, rename=None) -> type:
    """A config dataclass with the keyword defaults ``keys`` of ``func`` (``rename``: config
    name -> parameter name)."""
    params = inspect.signature(func).parameters
    rename = rename or {}
    fields = []
    for key in keys:
        p = params[rename.get(key, key)]
        fields.append((key, *_field(p.annotation, p.default)))
    return dataclasses.make_dataclass(name, fields)


def default_of(func, name: str):
    """The keyword default of parameter ``name`` of ``func``."""
    value = inspect.signature(func).parameters[name].default
    return list(value) if isinstance(value, tuple) else value


SolverConfig = from_dataclass("SolverConfig", SolverSettings,
                              exclude=("iterations", "seed", "objective"))
ObjectiveConfig = from_dataclass("ObjectiveConfig", ObjectiveSettings)
CombineConfig = from_dataclass("CombineConfig", CombineSettings)
ClosedLoopConfig = from_dataclass("ClosedLoopConfig", MissionSettings)
ProblemConfig = from_signature(
    "ProblemConfig", make_problem,
    ("K", "T", "dt", "u_max", "omega_max", "dynamics", "domain", "one_sensor_at_a_time"))


@dataclass
class MethodConfig:
    name: str = DEFAULT_METHOD
    polish_iterations: Any = None  # int, or None for iterations // 3


@dataclass
class DatasetConfig:
    """Every dataset's keys (each option sets ``name``; any key can be swept across options)."""

    name: str = "synthetic"
    grid: int = default_of(synthetic_maps, "grid")
    n_maps: int = default_of(synthetic_maps, "n_maps")
    # synthetic
    n_peaks: list[int] = field(default_factory=lambda: default_of(synthetic_maps, "n_peaks"))
    width: list[float] = field(default_factory=lambda: default_of(synthetic_maps, "width"))
    margin: float = default_of(synthetic_maps, "margin")
    # terrain (and files with an elevation model)
    window: float = default_of(terrain_maps, "window")
    sun_azimuth: list[float] = field(
        default_factory=lambda: default_of(terrain_maps, "sun_azimuth"))
    sun_elevation: list[float] = field(
        default_factory=lambda: default_of(terrain_maps, "sun_elevation"))
    n_entropy_samples: int = default_of(terrain_maps, "n_entropy_samples")
    # files (the files option sets window: 1.0, the whole maps)
    paths: list[str] = field(default_factory=list)
    # a user's prior: one file per file of `paths` (same order, formats, grid and windows);
    # empty: the prior is the truth perturbed by `prior.*`
    prior_paths: list[str] = field(default_factory=list)
    elevation_path: Any = None
    dx: Any = None
    dy: Any = None
    objective_names: Any = None
    # DEM-derived layers after the user maps (files with elevation_path; terrain): a list among
    # entropy, shade, slope; None = all three with an elevation model, none without
    derived: Any = None


@dataclass
class ScenarioConfig:
    name: str = "single"
    team_sizes: list[int] = field(default_factory=lambda: [1])
    per_size: bool = False


@dataclass
class PriorConfig:
    """An inaccurate prior: plan on perturbed maps (:func:`ergosense.maps.perturb_maps`)."""

    # multiplicative phi*exp(a z) | additive max(0, phi + a max(phi) z) | shift (features warped)
    model: str = default_of(perturb_maps, "model")
    noise: float = 0.0     # a: std of the log-multiplier / of the residual over max(phi) (0: exact)
    length: float = 4.0    # smoothing length of z (and of the shift's warp), in grid cells
    shift: float = default_of(perturb_maps, "shift")  # largest displacement of `shift`, cells


@dataclass
class Config:
    method: MethodConfig = field(default_factory=MethodConfig)
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    problem: ProblemConfig = field(default_factory=ProblemConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    objective: ObjectiveConfig = field(default_factory=ObjectiveConfig)
    combine: CombineConfig = field(default_factory=CombineConfig)
    prior: PriorConfig = field(default_factory=PriorConfig)
    closed_loop: ClosedLoopConfig = field(default_factory=ClosedLoopConfig)
    name: str = "default"
    budget: Any = field(default_factory=lambda: [0.1, 0.25, 0.5, 0.85])
    setups: int = 25
    team_sizes: list[int] = field(default_factory=lambda: [3, 4, 5, 6, 7, 8, 9, 10])
    per_size: bool = False
    seed: int = SolverSettings.seed
    iterations: int = SolverSettings.iterations
    device: str = "cpu"
    dtype: str = "float32"
    threads: int = 1
    progress: bool = True
    save_plans: bool = True
    cache_dir: Any = None
    memory_limit_gb: Any = None  # refuse a job whose estimated peak is above (null: available)


def register_methods(cs: ConfigStore | None = None) -> None:
    """One ``method/<name>`` config per registered method."""
    cs = cs or ConfigStore.instance()
    for name in method_names():
        cs.store(group="method", name=name, node=MethodConfig(name=name))


def register() -> None:
    """Store the schema and the method group (call after plugins are imported), and the
    ``ergosense_job_dir`` resolver of the sweep folder names (:mod:`.naming`)."""
    cs = ConfigStore.instance()
    cs.store(name="schema", node=Config)
    register_methods(cs)
    OmegaConf.register_new_resolver("ergosense_job_dir", lambda o: job_dir_name(list(o)),
                                    replace=True)
