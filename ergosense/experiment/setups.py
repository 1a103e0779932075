"""Randomised experiment setups: maps, teams and starts per setup id (SPEC 8).

Setup ``s`` of a cell is fully determined by the config's ``seed`` and ``s``: its maps come from the
dataset with setup id ``s``, its team from ``default_rng([seed, s, 2])`` and its starts from
``default_rng([seed, s, 1])`` (via :func:`ergosense.core.problem.random_starts`). Every method and
budget therefore sees the same setups.

Scenarios (paper Sec. III-B):

- ``single``: one agent carrying every sensor.
- ``homogeneous``: a team in which every agent carries every sensor.
- ``heterogeneous``: a team in which each agent carries a non-empty random subset of the sensors
  and every sensor is on some agent (each agent's subset is drawn uniformly among the non-empty
  subsets; a sensor left uncarried is then given to a random agent).

Team sizes: with ``per_size = False`` the ``setups`` setups cycle through ``team_sizes`` (setup
``s`` has size ``team_sizes[s mod len]``; 25 setups over sizes 3..10 give every size at least 3
times); with ``per_size = True`` every size gets ``setups`` setups of its own (ids continue
across sizes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.basis import Domain
from ..core.problem import random_starts
from ..core.validation import check_choice, check_positive_int
from ..maps import TERRAIN_OBJECTIVES, load_elevation, load_maps, synthetic_maps, terrain_maps

SCENARIOS = ("single", "homogeneous", "heterogeneous")
DATASETS = ("synthetic", "terrain", "files")


@dataclass
class Setups:
    """Everything random about a cell's setups.

    Attributes:
        ids: ``(S,)`` setup ids.
        maps: ``(S, N, G1, G2)`` objective maps.
        teams: list of ``S`` bool ``(M_s, N)`` sensor suites.
        starts: list of ``S`` ``(M_s, 2)`` start positions.
        objective_names: ``N`` names.
        info: per-setup dataset metadata (e.g. terrain windows and sun angles), may be empty.
    """

    ids: np.ndarray
    maps: np.ndarray
    teams: list
    starts: list
    objective_names: tuple
    info: dict

    @property
    def team_sizes(self) -> np.ndarray:
        return np.array([t.shape[0] for t in self.teams])


def team_for(scenario: str, size: int, n_sensors: int, seed: int, setup: int) -> np.ndarray:
    """Sensor suite ``(M, N)`` bool of one setup (module docstring)."""
    check_choice(scenario, SCENARIOS, name="scenario")
    size = check_positive_int(size, name="team size")
    if scenario == "single":
        if size != 1:
            raise ValueError(f"scenario 'single' has one agent, got team size {size}")
        return np.ones((1, n_sensors), dtype=bool)
    if scenario == "homogeneous":
        return np.ones((size, n_sensors), dtype=bool)
    rng = np.random.default_rng([seed, setup, 2])
    # uniform over the 2^N - 1 non-empty subsets
    codes = rng.integers(1, 2**n_sensors, size=size)
    team = ((codes[:, None] >> np.arange(n_sensors)) & 1).astype(bool)
    for i in np.flatnonzero(~team.any(axis=0)):
        team[rng.integers(size), i] = True
    return team


def setup_plan(setups: int, team_sizes, per_size: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(ids, sizes)`` of a cell's setups (module docstring)."""
    setups = check_positive_int(setups, name="setups")
    sizes = [check_positive_int(m, name="team size") for m in team_sizes]
    if not sizes:
        raise ValueError("team_sizes is empty; expected at least one team size")
    if per_size:
        ids = np.arange(setups * len(sizes))
        return ids, np.repeat(sizes, setups)
    ids = np.arange(setups)
    return ids, np.array([sizes[s % len(sizes)] for s in ids])


def dataset_maps(dataset, ids: np.ndarray, seed: int, domain) -> tuple[np.ndarray, tuple, dict]:
    """Maps ``(S, N, G1, G2)``, objective names and metadata for setup ``ids``.

    ``dataset`` is a mapping with ``name`` in ``synthetic``, ``terrain``, ``files`` and that
    dataset's keys (see ``conf/dataset/*.yaml``).
    """
    name = check_choice(dataset["name"], DATASETS, name="dataset")
    if name == "synthetic":
        maps = synthetic_maps(
            ids, n_maps=dataset["n_maps"], grid=dataset["grid"], n_peaks=tuple(dataset["n_peaks"]),
            width=tuple(dataset["width"]), margin=dataset["margin"], domain=tuple(domain),
            seed=seed,
        )
        names = tuple(f"objective_{i + 1}" for i in range(maps.shape[1]))
        return maps, _names(dataset, names), {}
    if name == "terrain" or (name == "files" and dataset.get("elevation_path")):
        kwargs = {}
        if name == "files":
            dem = load_elevation(dataset["elevation_path"], dx=dataset.get("dx"),
                                 dy=dataset.get("dy"))
            kwargs = {"elevation": dem.elevation, "dx": dem.dx_m, "dy": dem.dy_m}
        maps, info = terrain_maps(
            ids, grid=dataset["grid"], window=dataset["window"],
            sun_azimuth=tuple(dataset["sun_azimuth"]),
            sun_elevation=tuple(dataset["sun_elevation"]),
            n_entropy_samples=dataset["n_entropy_samples"], seed=seed, return_info=True, **kwargs,
        )
        return maps, _names(dataset, TERRAIN_OBJECTIVES), _info_arrays(info)
    paths = list(dataset.get("paths") or [])
    if not paths:
        raise ValueError("dataset 'files' needs `paths` (map files) or `elevation_path` (a DEM)")
    stack = load_maps(paths)
    maps = np.broadcast_to(stack, (len(ids), *stack.shape)).copy()
    names = tuple(f"objective_{i + 1}" for i in range(stack.shape[0]))
    return maps, _names(dataset, names), {}


def _names(dataset, default: tuple) -> tuple:
    names = dataset.get("objective_names")
    return tuple(names) if names else tuple(default)


def _info_arrays(infos) -> dict:
    """Per-setup terrain metadata (a list of dataclasses) as numeric arrays, for the saved plan."""
    out = {}
    for key in ("window_offset", "window_cells", "sun_azimuth", "sun_elevation",
                "shadow_fraction"):
        out[key] = np.asarray([getattr(info, key) for info in infos], dtype=np.float64)
    return out


def make_setups(dataset, scenario, *, setups: int, seed: int, domain) -> Setups:
    """All setups of one (dataset, scenario) cell."""
    name = check_choice(scenario["name"], SCENARIOS, name="scenario")
    ids, sizes = setup_plan(setups, scenario["team_sizes"], bool(scenario.get("per_size", False)))
    maps, names, info = dataset_maps(dataset, ids, seed, domain)
    N = maps.shape[1]
    teams = [team_for(name, int(m), N, seed, int(s)) for s, m in zip(ids, sizes, strict=True)]
    starts = random_starts(sizes, [(seed, int(s)) for s in ids], Domain(*domain))
    return Setups(ids=ids, maps=maps, teams=teams, starts=starts, objective_names=names,
                  info=info)
