"""Randomised experiment setups: maps, teams and starts per setup id (SPEC 8).

Setup ``s`` of a cell is fully determined by the config's ``seed`` and ``s``: its maps come from the
dataset with setup id ``s``, its team from ``default_rng([seed, s, 2])`` and its starts from
``default_rng([seed, s, 1])`` (via :func:`ergosense.core.problem.random_starts`); the terrain and
files datasets draw each setup's window from ``default_rng([seed, s])``. Every method and budget
therefore sees the same setups.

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
from ..maps import TERRAIN_OBJECTIVES, load_elevation, synthetic_maps, terrain_maps
from ..maps.files import derived_layers, file_maps, file_priors
from ..maps.perturb import perturb_maps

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
        prior: ``(S, N, G1, G2)`` the user's prior maps (``files`` with ``prior_paths``), or
            ``None``: the prior is derived from ``maps`` (:func:`planning_prior`).
    """

    ids: np.ndarray
    maps: np.ndarray
    teams: list
    starts: list
    objective_names: tuple
    info: dict
    prior: np.ndarray | None = None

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


_TERRAIN_KEYS = ("sun_azimuth", "sun_elevation", "n_entropy_samples")


def _given(dataset, keys) -> dict:
    """The keys of ``dataset`` that are present and not ``None`` (the map builders' keyword
    defaults apply to the others)."""
    out = {}
    for key in keys:
        value = dataset.get(key)
        if value is not None:
            out[key] = tuple(value) if isinstance(value, list) else value
    return out


def dataset_maps(dataset, ids: np.ndarray, seed: int, domain) -> tuple[np.ndarray, tuple, dict]:
    """Maps ``(S, N, G1, G2)``, objective names and metadata for setup ``ids``
    (:func:`dataset_maps_and_prior` without the prior)."""
    return dataset_maps_and_prior(dataset, ids, seed, domain)[:3]


def dataset_maps_and_prior(dataset, ids: np.ndarray, seed: int, domain):
    """Maps ``(S, N, G1, G2)``, objective names, metadata and the user's prior maps (``None``
    without ``prior_paths``) for setup ``ids``.

    ``dataset`` is a mapping with ``name`` in ``synthetic``, ``terrain``, ``files`` and that
    dataset's keys (see ``conf/dataset/*.yaml``):

    * ``synthetic``: :func:`~ergosense.maps.synthetic_maps`.
    * ``terrain``: :func:`~ergosense.maps.terrain_maps` on the packaged DEM; ``derived`` (a list
      among ``entropy``, ``shade``, ``slope``; ``None``: all three) selects and orders the
      layers.
    * ``files``: :func:`~ergosense.maps.files.file_maps` with the user maps ``paths``, the
      elevation model ``elevation_path`` (read by :func:`~ergosense.maps.load_elevation` with
      ``dx``, ``dy``), ``derived``, ``grid`` and ``window`` (the ``files`` option sets
      ``window: 1.0``). Each setup cuts one random window (a fraction ``window`` of each side,
      offset drawn from ``default_rng([seed, setup])``) shared by all its layers and resamples it
      to ``grid``; the objectives are the user maps in order, then the ``derived`` layers (default:
      all three with ``elevation_path``, none without). With ``window = 1`` and no elevation model
      every setup gets the whole user maps exactly as read (no resampling, ``grid`` unused). With
      an elevation model the user maps must have the DEM's grid shape, and ``window`` applies to
      the DEM: with the ``files`` default 1.0 every setup uses the whole DEM. Changed behaviour:
      ``files`` with ``elevation_path`` formerly used the terrain default window 0.5; set
      ``dataset.window=0.5`` for those windows.

    User priors: ``prior_paths`` (``files`` only) gives one prior file per file of ``paths``, in
    the same order, co-registered with it (:func:`~ergosense.maps.files.file_priors`: the same
    formats, checks and windows); the derived layers are their own prior. Without it the prior
    is derived from the truth (:func:`planning_prior`).

    ``objective_names`` (optional) names every objective, or for ``files`` only the user maps
    (then followed by the derived names). Default names: ``objective_<n>`` for ``synthetic`` and
    for ``files`` without an elevation model, the terrain layer names for
    ``terrain``, and for ``files`` with an elevation model the user maps' file stems (see
    :func:`~ergosense.maps.load_maps`) followed by the derived names.

    Metadata (saved in ``plan.npz`` as ``info_<key>``, one row per setup): for ``terrain`` and for
    ``files`` with derived layers ``window_offset``, ``window_cells`` (DEM cells),
    ``sun_azimuth``, ``sun_elevation``, ``shadow_fraction``; for ``files`` without derived layers
    ``window_offset`` and ``window_cells`` (source cells; ``(0, 0)`` and the whole grid for whole
    maps).
    """
    name = check_choice(dataset["name"], DATASETS, name="dataset")
    prior_paths = list(dataset.get("prior_paths") or [])
    if prior_paths and name != "files":
        raise ValueError(
            f"dataset.prior_paths {prior_paths} needs dataset 'files' (a truth read from "
            f"dataset.paths), got dataset {name!r}"
        )
    for key in ("paths", "elevation_path"):  # a user's files would be silently left unused
        if dataset.get(key) and name != "files":
            raise ValueError(f"dataset.{key} {dataset[key]!r} is read by dataset 'files' only "
                             f"(add dataset=files), got dataset {name!r}")
    if name == "synthetic":
        maps = synthetic_maps(
            ids, n_maps=dataset["n_maps"], grid=dataset["grid"], n_peaks=tuple(dataset["n_peaks"]),
            width=tuple(dataset["width"]), margin=dataset["margin"], domain=tuple(domain),
            seed=seed,
        )
        names = tuple(f"objective_{i + 1}" for i in range(maps.shape[1]))
        return maps, _names(dataset, names), {}, None
    if name == "terrain":
        maps, info = terrain_maps(
            ids, grid=dataset["grid"], window=dataset["window"],
            sun_azimuth=tuple(dataset["sun_azimuth"]),
            sun_elevation=tuple(dataset["sun_elevation"]),
            n_entropy_samples=dataset["n_entropy_samples"], seed=seed, return_info=True,
        )
        names = TERRAIN_OBJECTIVES
        if dataset.get("derived") is not None:
            names = derived_layers(dataset["derived"])
            if not names:
                raise ValueError("dataset 'terrain' needs at least one derived layer, got []")
            maps = maps[:, [TERRAIN_OBJECTIVES.index(n) for n in names]]
        return maps, _names(dataset, names), _info_arrays(info), None
    paths = list(dataset.get("paths") or [])
    elevation_path = dataset.get("elevation_path")
    if not paths and not elevation_path:
        raise ValueError("dataset 'files' needs `paths` (map files) or `elevation_path` (a DEM)")
    dem = None
    if elevation_path:
        dem = load_elevation(elevation_path, dx=dataset.get("dx"), dy=dataset.get("dy"))
    given = dataset.get("objective_names")
    maps, names, infos = file_maps(
        ids, paths, elevation=dem, derived=dataset.get("derived"), seed=seed,
        names=list(given) if given else None, return_info=True,
        **_given(dataset, ("grid", "window", *_TERRAIN_KEYS)),
    )
    if not given and dem is None:
        names = tuple(f"objective_{i + 1}" for i in range(maps.shape[1]))
    prior = None
    if prior_paths:
        if not paths:
            raise ValueError(
                f"dataset.prior_paths {prior_paths} are priors of the map files dataset.paths, "
                "which is empty; expected one prior file per map file"
            )
        prior = file_priors(prior_paths, paths, maps, infos)
    return maps, names, _files_info_arrays(infos), prior


def _names(dataset, default: tuple) -> tuple:
    names = dataset.get("objective_names")
    if not names:
        return tuple(default)
    names = tuple(str(n) for n in names)
    if len(names) != len(default):
        raise ValueError(
            f"objective_names {list(names)} have {len(names)} entries; expected {len(default)} "
            f"(one per objective of dataset {dataset['name']!r})"
        )
    return names


_TERRAIN_INFO = ("window_offset", "window_cells", "sun_azimuth", "sun_elevation",
                 "shadow_fraction")


def _info_arrays(infos) -> dict:
    """Per-setup terrain metadata (a list of dataclasses) as numeric arrays, for the saved plan."""
    out = {}
    for key in _TERRAIN_INFO:
        out[key] = np.asarray([getattr(info, key) for info in infos], dtype=np.float64)
    return out


def _files_info_arrays(infos) -> dict:
    """Per-setup :class:`~ergosense.maps.files.FilesInfo` as numeric arrays: the windows, and the
    terrain metadata when layers were derived from a DEM."""
    if infos[0].terrain is not None:
        return _info_arrays([info.terrain for info in infos])
    return {key: np.asarray([getattr(info, key) for info in infos], dtype=np.float64)
            for key in ("window_offset", "window_cells")}


def make_setups(dataset, scenario, *, setups: int, seed: int, domain) -> Setups:
    """All setups of one (dataset, scenario) cell."""
    name = check_choice(scenario["name"], SCENARIOS, name="scenario")
    ids, sizes = setup_plan(setups, scenario["team_sizes"], bool(scenario.get("per_size", False)))
    maps, names, info, prior = dataset_maps_and_prior(dataset, ids, seed, domain)
    N = maps.shape[1]
    teams = [team_for(name, int(m), N, seed, int(s)) for s, m in zip(ids, sizes, strict=True)]
    starts = random_starts(sizes, [(seed, int(s)) for s in ids], Domain(*domain))
    return Setups(ids=ids, maps=maps, teams=teams, starts=starts, objective_names=names,
                  info=info, prior=prior)


def prior_strength(prior) -> float:
    """The size of the ``prior`` config's perturbation: ``shift`` for the ``shift`` model, else
    ``noise`` (0: the prior is not perturbed)."""
    return sum(applied_strengths(prior).values())  # the one strength the model applies


def exact_prior(setups: Setups, prior) -> bool:
    """Whether a planner with the ``prior`` config plans on the true maps of ``setups``."""
    return setups.prior is None and prior_strength(prior) == 0


def applied_strengths(prior) -> dict:
    """``{"noise": .., "shift": ..}``: the strengths ``prior.model`` applies, the one it does
    not use (``noise`` for ``shift``, ``shift`` for the others) 0 (what the rows record)."""
    used = "shift" if prior["model"] == "shift" else "noise"
    return {k: float(prior[k]) if k == used else 0.0 for k in ("noise", "shift")}


def planning_prior(setups: Setups, prior, seed: int) -> np.ndarray:
    """The prior maps ``(S, N, G1, G2)`` a planner plans on (SPEC 10).

    The base is the user's prior (``setups.prior``, from ``dataset.prior_paths``) if there is
    one, else the true maps; it is perturbed by :func:`~ergosense.maps.perturb_maps` with the
    ``prior`` config (``model``, ``noise``, ``length``, ``shift``; setup ``s`` seeded by ``seed``
    and its id) when the model's strength (:func:`prior_strength`) is above 0. The strengths
    default to 0, so a user's prior is used exactly as read unless ``prior.noise`` (or
    ``prior.shift`` for ``prior.model=shift``) is set above 0; a value set by a preset counts
    (``experiment=closed_loop`` sweeps ``prior.noise``). A strength the model does not use
    (``prior.noise`` with ``shift``, ``prior.shift`` with the others) changes nothing, so a
    sweep may cross models with each model's strength; the rows record it as 0
    (:func:`applied_strengths`).
    """
    base = setups.maps if setups.prior is None else setups.prior
    return perturb_maps(base, float(prior["noise"]), float(prior["length"]), seed,
                        setups.ids, model=prior["model"], shift=float(prior["shift"]))
