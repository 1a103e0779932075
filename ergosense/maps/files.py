"""Per-setup maps and priors from user files (SPEC 9: "users can bring their own"); the files
are read by :mod:`ergosense.maps.readers` (formats, orientation, NaN cells).

Per-setup maps (:func:`file_maps`): each setup cuts one random window of the user maps (or of a
co-registered elevation model) shared by all its layers and resamples it to the output grid;
DEM-derived layers (``entropy``, ``shade``, ``slope``, as in
:func:`~ergosense.maps.terrain.terrain_maps`) can follow the user maps.

User priors (:func:`file_priors`): one prior file per map file, co-registered with it (the same
number of maps on the same grid), read and checked like the map files and cut from the same
windows, so a setup's truth and prior cover the same ground cell for cell.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ergosense.core.validation import check_maps
from ergosense.maps.dem import (
    DEM,
    TERRAIN_OBJECTIVES,
    dem_window,
    draw_window_offset,
    resample,
    window_cells,
    window_fraction,
)
from ergosense.maps.readers import as_paths, load_maps
from ergosense.maps.synthetic import grid_shape, setup_id_list, setup_rng
from ergosense.maps.terrain import TerrainInfo, terrain_maps

__all__ = [
    "FilesInfo",
    "derived_layers",
    "file_maps",
    "file_priors",
    "random_window",
]

# ------------------------------------------------------------------------------------------
# Per-setup windows of user maps, mixed with DEM-derived layers
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FilesInfo:
    """The window of one setup of :func:`file_maps`.

    Attributes:
        setup: setup id.
        window_offset: ``(i0, j0)`` first cell of the window in the source grid (ij convention).
        window_cells: ``(W1, W2)`` window size in source cells.
        source_shape: ``(H1, H2)`` the grid the window is cut from (the user maps' or the DEM's).
        terrain: the :class:`~ergosense.maps.terrain.TerrainInfo` of the DEM-derived layers (same
            window; sun angles, entropy sample sites), or ``None`` when none are derived.
    """

    setup: int
    window_offset: tuple[int, int]
    window_cells: tuple[int, int]
    source_shape: tuple[int, int]
    terrain: TerrainInfo | None = None


def random_window(shape, window, seed: int, setup: int):
    """The window of setup ``setup`` in a ``(H1, H2)`` grid: ``((i0, j0), (W1, W2))``.

    ``W_d = max(2, round(window_d * H_d))`` cells at a uniform random offset, ``i0`` then ``j0``
    drawn first from ``setup_rng(seed, setup)`` (``default_rng([seed, setup])``). This is the rule
    and the stream of :func:`~ergosense.maps.terrain.terrain_maps`, so a setup's window is the
    same whether it is cut from user maps or from a DEM of the same grid shape.

    Args:
        shape: ``(H1, H2)`` source grid, each at least 2 cells.
        window: side fraction in ``(0, 1]``, or a pair per axis.
        seed, setup: non-negative ints.
    """
    cells = window_cells(shape, window)
    return draw_window_offset(setup_rng(seed, setup), shape, cells), cells


def derived_layers(derived, *, elevation: bool = True) -> tuple[str, ...]:
    """The DEM-derived layers to keep, in the requested order.

    Args:
        derived: ``None`` (every layer of :data:`TERRAIN_OBJECTIVES` when there is an elevation
            model, none otherwise), a name, or a list of distinct names among
            :data:`TERRAIN_OBJECTIVES` (``entropy``, ``shade``, ``slope``).
        elevation: whether an elevation model is given.

    Raises:
        ValueError: an unknown or repeated name, or a non-empty list without an elevation model.
    """
    if derived is None:
        return tuple(TERRAIN_OBJECTIVES) if elevation else ()
    names = (derived,) if isinstance(derived, str) else tuple(derived)
    for name in names:
        if name not in TERRAIN_OBJECTIVES:
            raise ValueError(
                f"unknown derived layer {name!r} in derived={list(names)}; expected names among "
                f"{list(TERRAIN_OBJECTIVES)}"
            )
    _check_distinct(names, f"derived={list(names)}", "each layer at most once")
    if names and not elevation:
        raise ValueError(
            f"derived layers {list(names)} need an elevation model to derive them from; "
            "expected an elevation model or derived=[]"
        )
    return names


def _check_distinct(names: tuple, what: str, expected: str) -> None:
    """Raise ``ValueError`` naming the repeated entries of ``names``."""
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"{what} repeats {repeated}; expected {expected}")


def _unique(names) -> tuple[str, ...]:
    """``names`` with repeats suffixed in order (``a, a`` -> ``a, a_2``)."""
    out: list[str] = []
    for name in names:
        new, k = name, 1
        while new in out:
            k += 1
            new = f"{name}_{k}"
        out.append(new)
    return tuple(out)


def _objective_names(names, user: tuple, derived: tuple) -> tuple[str, ...]:
    if names is None:
        return _unique((*user, *derived))
    names = tuple(str(n) for n in names)
    if len(names) == len(user):
        names = (*names, *derived)
    elif len(names) != len(user) + len(derived):
        expected = (f"{len(user)} (one per user map)" if not derived else
                    f"{len(user)} (one per user map) or {len(user) + len(derived)} (one per "
                    f"objective: the {len(user)} user maps, then the derived layers "
                    f"{list(derived)})")
        raise ValueError(f"objective names {list(names)} have {len(names)} entries; expected "
                         f"{expected}")
    _check_distinct(names, f"objective names {list(names)}", "distinct names")
    return names


def file_maps(
    setups,
    paths=None,
    *,
    elevation: DEM | None = None,
    derived=None,
    grid=64,
    window=1.0,
    seed: int = 0,
    names=None,
    return_info: bool = False,
    **terrain_kwargs,
):
    """Per-setup objective maps from user map files and/or an elevation model (SPEC 9).

    The objectives are the user maps of ``paths`` (:func:`load_maps`, in order) followed by the
    layers of ``derived`` computed from ``elevation`` by
    :func:`~ergosense.maps.terrain.terrain_maps` (in ``derived`` order).

    Windows: setup ``s`` cuts one window (:func:`random_window`: a fraction ``window`` of each side
    of the source grid, offset drawn from ``setup_rng(seed, s)``) shared by all its layers; every
    user map is cropped to it (:func:`~ergosense.maps.dem.dem_window`) and resampled to ``grid``
    (:func:`~ergosense.maps.dem.resample`: area averages when shrinking, linear interpolation
    when growing; the window's extent is mapped onto the search domain). With derived layers the
    window is the one :func:`terrain_maps` draws from the DEM (the same rule and stream, so it is
    also the window :func:`random_window` gives), and the derived layers come from that window
    exactly as for the ``terrain`` dataset (sun angles and entropy sample sites drawn next from
    the same stream).

    * Only ``paths`` and ``window == 1`` (the default): every setup gets the whole user maps as
      read, with no resampling; ``grid`` is not used.
    * Only ``paths`` and ``window < 1``: per-setup windows of the user maps, resampled to ``grid``.
    * ``elevation`` (with or without ``paths``): the source grid is the DEM's; user maps must be
      co-registered with it (same ``(H1, H2)`` shape: cell ``[i, j]`` of a map covers cell
      ``[i, j]`` of the DEM) and are always resampled to ``grid``. With ``window == 1`` the window
      is the whole DEM (the ``terrain`` dataset's default is 0.5).

    Args:
        setups: a count ``S`` or an iterable of non-negative setup ids.
        paths: map files (see :func:`load_maps`), or ``None`` / empty for none.
        elevation: a :class:`~ergosense.maps.dem.DEM` (see :func:`load_elevation`), or ``None``.
        derived: DEM-derived layers, see :func:`derived_layers` (default: all three with an
            elevation model, none without).
        grid: ``G`` or ``(G1, G2)`` output grid (unused for whole user maps without a DEM).
        window: window side as a fraction of the source extent, in ``(0, 1]`` (or a pair).
        seed: non-negative base seed.
        names: objective names, either one per user map (the derived layers keep their names)
            or one per objective; default the user maps' names from :func:`load_maps` followed by
            the derived names, a repeated name suffixed ``_2``, ``_3``, ...
        return_info: also return one :class:`FilesInfo` per setup.
        **terrain_kwargs: further keywords of :func:`terrain_maps` for the derived layers
            (``sun_azimuth``, ``sun_elevation``, ``n_entropy_samples``, ...).

    Returns:
        ``(maps, names)``: ``(S, N, G1, G2)`` float64 maps (``G1, G2`` the user maps' own grid for
        whole user maps) and ``N`` names; with ``return_info`` ``(maps, names, infos)``.

    Raises:
        ValueError: no layers at all, a bad ``window``/``derived``/``names``, user maps whose shape
            differs from the DEM's, or a user map that is zero everywhere in a setup's window.
    """
    ids = setup_id_list(setups)
    frac = window_fraction(window)
    if elevation is not None and not isinstance(elevation, DEM):
        raise TypeError(
            f"elevation must be a DEM (see load_elevation) or None, got {type(elevation).__name__}"
        )
    derived = derived_layers(derived, elevation=elevation is not None)
    if paths is None:
        paths = []
    elif isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    else:
        paths = list(paths)
    user, user_names = load_maps(paths, return_names=True) if paths else (None, ())
    if user is None and not derived:
        raise ValueError(
            "no objective maps: expected map files (paths) and/or an elevation model with at "
            "least one derived layer"
        )
    if elevation is not None:
        source = tuple(elevation.shape)
        if user is not None and tuple(user.shape[1:]) != source:
            raise ValueError(
                f"user maps of shape {tuple(user.shape[1:])} are not co-registered with the "
                f"elevation model {elevation.source} of shape {source}; expected the same grid "
                "shape (resample them first, e.g. with ergosense.maps.resample)"
            )
    else:
        source = tuple(user.shape[1:])
    names = _objective_names(names, user_names, derived)
    whole = elevation is None and bool(np.all(frac == 1.0))
    out_grid = source if whole else grid_shape(grid)
    n_user = 0 if user is None else user.shape[0]

    terrain_infos: list = [None] * len(ids)
    if derived:
        tmaps, terrain_infos = terrain_maps(
            ids, grid=out_grid, window=window, seed=seed, elevation=elevation, return_info=True,
            layers=derived, **terrain_kwargs,
        )
    out = np.empty((len(ids), n_user + len(derived), *out_grid))
    infos = []
    for k, s in enumerate(ids):
        tinfo = terrain_infos[k]
        if tinfo is not None:
            offset, cells = tuple(tinfo.window_offset), tuple(tinfo.window_cells)
        else:
            offset, cells = random_window(source, frac, seed, s)
        if user is not None and whole:
            out[k, :n_user] = user
        elif user is not None:
            cut = np.stack([dem_window(m, offset, cells) for m in user])
            empty = [names[n] for n in range(n_user) if not np.any(cut[n] > 0)]
            if empty:
                raise ValueError(
                    f"user map(s) {empty} are zero everywhere in the window of setup {s} (offset "
                    f"{offset}, {cells} cells of {source}); expected some positive value in every "
                    "window (use a larger window)"
                )
            out[k, :n_user] = resample(cut, out_grid)
        if derived:
            out[k, n_user:] = tmaps[k]
        infos.append(FilesInfo(setup=s, window_offset=offset, window_cells=cells,
                               source_shape=source, terrain=tinfo))
    check_maps(out, name="file maps", ndim=4)
    return (out, names, infos) if return_info else (out, names)


def file_priors(prior_paths, paths, maps, infos) -> np.ndarray:
    """A user's prior maps ``(S, N, G1, G2)``, co-registered with the truth of :func:`file_maps`.

    File ``k`` of ``prior_paths`` is the prior of file ``k`` of ``paths``: it must hold as many
    maps, on the same grid (cell ``[i, j]`` of a prior covers cell ``[i, j]`` of its map). Prior
    files are read and checked like map files (:func:`load_maps`: the same formats, NaN cells set
    to 0 with a warning naming the file, negative, inf or all-zero maps an error naming it). Each
    setup's prior is cut from the setup's window and resampled to the maps' grid exactly as its
    truth (:func:`~ergosense.maps.dem.dem_window`, :func:`~ergosense.maps.dem.resample`; the whole
    maps as read for whole windows). The DEM-derived layers after the user maps are their own
    prior (the planner knows the elevation model).

    Args:
        prior_paths: one prior file per file of ``paths``, in the same order.
        paths: the map files the truth ``maps`` were read from.
        maps: ``(S, N, G1, G2)`` the truth, :func:`file_maps` of ``paths``.
        infos: its ``S`` :class:`FilesInfo` (``return_info=True``): the windows.

    Raises:
        ValueError: a different number of files, a prior file with a different number of maps or
            grid shape than its map file, a bad prior file, or a prior map zero everywhere in a
            setup's window.
    """
    prior_paths = as_paths(prior_paths)
    paths = as_paths(paths)
    if len(prior_paths) != len(paths):
        raise ValueError(
            f"prior_paths has {len(prior_paths)} file(s) {[str(p) for p in prior_paths]} but paths "
            f"has {len(paths)} {[str(p) for p in paths]}; expected one prior file per map file, in "
            "the same order"
        )
    arr = check_maps(maps, name="maps", ndim=4)
    if len(infos) != arr.shape[0]:
        raise ValueError(f"infos has {len(infos)} entries; expected one per setup ({arr.shape[0]})")
    layers = []
    for prior_path, path in zip(prior_paths, paths, strict=True):
        truth, prior = load_maps(path), load_maps(prior_path)
        if prior.shape != truth.shape:
            raise ValueError(
                f"prior file {prior_path} holds {prior.shape[0]} map(s) of grid {prior.shape[1:]}, "
                f"its map file {path} {truth.shape[0]} of grid {truth.shape[1:]}; expected the "
                "same number of maps on the same grid (co-registered)"
            )
        layers.extend((str(prior_path), m) for m in prior)
    if len(layers) > arr.shape[1]:
        raise ValueError(
            f"the prior files hold {len(layers)} maps but maps has {arr.shape[1]} objectives; "
            "expected maps from file_maps of the same paths"
        )
    out = arr.copy()  # the derived layers are their own prior
    for k, info in enumerate(infos):
        for n, (label, m) in enumerate(layers):
            cut = dem_window(m, info.window_offset, info.window_cells)
            if not np.any(cut > 0):
                raise ValueError(
                    f"prior map {n} from {label} is zero everywhere in the window of setup "
                    f"{info.setup} (offset {info.window_offset}, {info.window_cells} cells of "
                    f"{info.source_shape}); expected some positive value in every window"
                )
            out[k, n] = resample(cut, arr.shape[-2:])
    return check_maps(out, name="prior maps", ndim=4)
