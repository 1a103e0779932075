"""Typed config schema (Hydra ConfigStore): a wrong key or a wrong type fails at composition.

Every option of a config group shares its group's schema, and every key of the group is declared
in the schema, so any key can be overridden across a sweep of that group.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore


@dataclass
class MethodConfig:
    name: str = "mosse_equal_polish"
    polish_iterations: Any = None  # int, or None for the solver's iteration count


@dataclass
class DatasetConfig:
    name: str = "synthetic"
    grid: int = 64
    n_maps: int = 3
    # synthetic
    n_peaks: list[int] = field(default_factory=lambda: [1, 3])
    width: list[float] = field(default_factory=lambda: [0.05, 0.15])
    margin: float = 0.1
    # terrain
    window: float = 0.5
    sun_azimuth: list[float] = field(default_factory=lambda: [90.0, 270.0])
    sun_elevation: list[float] = field(default_factory=lambda: [15.0, 45.0])
    n_entropy_samples: int = 15
    # files
    paths: list[str] = field(default_factory=list)
    elevation_path: Any = None
    dx: Any = None
    dy: Any = None
    objective_names: Any = None


@dataclass
class ScenarioConfig:
    name: str = "single"
    team_sizes: list[int] = field(default_factory=lambda: [1])
    per_size: bool = False


@dataclass
class ProblemConfig:
    K: int = 10
    T: int = 100
    dt: float = 0.1
    u_max: float = 0.5
    domain: list[float] = field(default_factory=lambda: [1.0, 1.0])
    one_sensor_at_a_time: bool = True


@dataclass
class PriorConfig:
    noise: float = 0.0
    length: float = 4.0


@dataclass
class SolverConfig:
    lr: float = 0.05
    lr_sensing: float = 0.1
    init_scale: float = 0.5
    logit_noise: float = 0.1
    temperature: float = 1.0
    beta: float = 1e-3
    budget_weight: float = 10.0
    boundary_weight: float = 1e3
    control_weight: float = 0.0
    dynamics: str = "single_integrator"
    log_every: int = 0
    bucket_by_team_size: bool = True
    chunk_points: int = 50000


@dataclass
class CombineConfig:
    strategy: str = "topsis"
    candidates: str = "lattice"
    step: float = 0.25
    count: int = 15
    weights: Any = None
    criteria_weights: Any = None


@dataclass
class Config:
    method: MethodConfig = field(default_factory=MethodConfig)
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    problem: ProblemConfig = field(default_factory=ProblemConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    combine: CombineConfig = field(default_factory=CombineConfig)
    prior: PriorConfig = field(default_factory=PriorConfig)
    name: str = "default"
    budget: Any = field(default_factory=lambda: [0.1, 0.25, 0.5, 0.85])
    setups: int = 25
    team_sizes: list[int] = field(default_factory=lambda: [3, 4, 5, 6, 7, 8, 9, 10])
    per_size: bool = False
    seed: int = 0
    iterations: int = 300
    device: str = "cpu"
    dtype: str = "float32"
    threads: int = 1
    progress: bool = True
    save_plans: bool = True
    cache_dir: Any = None


def register() -> None:
    cs = ConfigStore.instance()
    cs.store(name="schema", node=Config)
