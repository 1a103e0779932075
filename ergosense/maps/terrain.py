"""Varied terrain setups: random DEM windows and sun positions, each giving entropy, shade and
slope maps (SPEC 9; conventions in :mod:`.dem`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ergosense.core.validation import check_maps
from ergosense.maps.dem import (
    DEM,
    TERRAIN_OBJECTIVES,
    check_cell,
    check_elevation,
    check_floor,
    check_sun,
    dem_window,
    draw_window_offset,
    load_dem,
    resample,
    window_cells,
)
from ergosense.maps.entropy import entropy_map
from ergosense.maps.shade import cast_shadow
from ergosense.maps.slope import slope_angle, slope_objective
from ergosense.maps.synthetic import grid_shape, range_pair, setup_id_list, setup_rng


@dataclass(frozen=True)
class TerrainInfo:
    """What was drawn for one terrain setup.

    Attributes:
        setup: setup id.
        window_offset: ``(i0, j0)`` first DEM cell of the window (ij convention).
        window_cells: ``(W1, W2)`` window size in DEM cells.
        window_size_m: ``(W1 dx, W2 dy)`` in metres (mapped onto the search domain).
        sun_azimuth, sun_elevation: degrees.
        entropy_samples: ``(n, 2)`` grid cells ``[i, j]`` of the in-situ samples.
        shadow_fraction: fraction of window cells in cast shadow (native resolution).
        source: DEM source.
    """

    setup: int
    window_offset: tuple[int, int]
    window_cells: tuple[int, int]
    window_size_m: tuple[float, float]
    sun_azimuth: float
    sun_elevation: float
    entropy_samples: np.ndarray
    shadow_fraction: float
    source: str


def _angle_range(value, name: str) -> tuple[float, float]:
    lo, hi = range_pair(value, name)
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"{name} must be a number or a range (lo, hi), lo <= hi, got {value!r}")
    return lo, hi


def terrain_maps(
    setups,
    grid=64,
    *,
    window=0.5,
    sun_azimuth=(90.0, 270.0),
    sun_elevation=(15.0, 45.0),
    n_entropy_samples: int = 15,
    seed: int = 0,
    shade_floor: float = 0.05,
    slope_floor: float = 0.05,
    critical_slope: float | None = None,
    entropy_outputs: int = 1,
    entropy_threshold: float = 0.75,
    entropy_length_scale=(0.15, 0.5),
    entropy_noise: float = 1e-2,
    elevation=None,
    dx: float | None = None,
    dy: float | None = None,
    return_info: bool = False,
    layers=TERRAIN_OBJECTIVES,
):
    """Real-world map sets ``("entropy", "shade", "slope")`` from random DEM windows (SPEC 9).

    For setup ``s`` (rng ``default_rng([seed, s])``, drawn in this order): a window of
    ``W_d = round(window_d * G_d^DEM)`` cells at a uniform random offset; sun azimuth and elevation
    uniform in their ranges; ``n_entropy_samples`` distinct grid cells for the in-situ samples.
    Then, on the window at the DEM's native resolution: the cast-shadow shade map
    (:func:`shade_map`) and the slope objective (:func:`slope_map`, ``theta_ref`` the window's
    steepest slope unless ``critical_slope``), both resampled to the grid by area averaging
    (:func:`resample`; a coarse cell's shade is ``floor + (1 - floor) * sunlit fraction`` of its
    footprint).
    The entropy map (:func:`entropy_map`) is computed on the grid with the resampled elevation and
    slope angle as remote features. The window (generally a few km, see ``TerrainInfo``) is
    mapped onto the search domain.

    Args:
        setups: a count ``S`` or an iterable of non-negative setup ids.
        grid: ``G`` or ``(G1, G2)``.
        window: window side as a fraction of the DEM extent, in ``(0, 1]`` (or a pair per axis).
        sun_azimuth: degrees clockwise from north, a range ``(lo, hi)`` or a fixed value.
        sun_elevation: degrees above the horizon, a range or a fixed value, within ``(0, 90)``.
        n_entropy_samples: in-situ samples conditioning the entropy GP.
        seed: non-negative base seed.
        shade_floor, slope_floor, critical_slope: see :func:`shade_map` and :func:`slope_map`.
        entropy_outputs, entropy_threshold, entropy_length_scale, entropy_noise: ``n_outputs``,
            ``threshold``, ``length_scale`` and ``noise_var`` of :func:`entropy_map`.
        elevation: a :class:`DEM`, or a ``(G1, G2)`` elevation array in metres in the ij
            convention (then ``dx`` and ``dy`` in metres are required); default :func:`load_dem`.
        return_info: also return one :class:`TerrainInfo` per setup.
        layers: the maps to return, in this order (names of :data:`TERRAIN_OBJECTIVES`); the
            others are not computed (the draws, and so the kept maps, are the same).

    Returns:
        ``(S, len(layers), G1, G2)`` float64 (default: all three in the order of
        :data:`TERRAIN_OBJECTIVES`); with ``return_info`` the pair ``(maps, infos)``.
    """
    layers = tuple(layers)
    unknown = [n for n in layers if n not in TERRAIN_OBJECTIVES]
    if unknown or not layers or len(set(layers)) != len(layers):
        raise ValueError(f"bad terrain layers {list(layers)}; expected distinct names among "
                         f"{list(TERRAIN_OBJECTIVES)}")
    ids = setup_id_list(setups)
    G1, G2 = grid_shape(grid)
    if elevation is None:
        dem = load_dem()
    elif isinstance(elevation, DEM):
        dem = elevation
    else:
        if dx is None or dy is None:
            raise ValueError("dx and dy (cell sizes in metres) are required with elevation=array")
        dem = DEM(
            check_elevation(elevation), check_cell(dx, "dx"), check_cell(dy, "dy"), "user array"
        )
    z, cdx, cdy = check_elevation(dem.elevation), float(dem.dx_m), float(dem.dy_m)
    w1, w2 = window_cells(z.shape, window)
    az_lo, az_hi = _angle_range(sun_azimuth, "sun_azimuth")
    el_lo, el_hi = _angle_range(sun_elevation, "sun_elevation")
    check_sun(az_lo, el_lo)
    check_sun(az_hi, el_hi)
    shade_floor = check_floor(shade_floor, "shade_floor")
    slope_floor = check_floor(slope_floor, "slope_floor")
    n_samp = int(n_entropy_samples)
    if n_samp != n_entropy_samples or not 0 <= n_samp <= G1 * G2:
        raise ValueError(
            f"n_entropy_samples must be an integer in [0, {G1 * G2}], got {n_entropy_samples!r}"
        )
    out = np.empty((len(ids), len(layers), G1, G2))
    channel = {name: layers.index(name) for name in layers}
    infos = []
    for k, s in enumerate(ids):
        rng = setup_rng(seed, s)
        i0, j0 = draw_window_offset(rng, z.shape, (w1, w2))
        az = float(rng.uniform(az_lo, az_hi))
        el = float(rng.uniform(el_lo, el_hi))
        cells = rng.choice(G1 * G2, size=n_samp, replace=False)
        samples = np.stack(np.divmod(cells, G2), axis=1).astype(np.int64)
        zw = dem_window(z, (i0, j0), (w1, w2))
        shadow = cast_shadow(zw, cdx, cdy, az, el)
        shade = np.where(shadow, shade_floor, 1.0)
        theta = slope_angle(zw, cdx, cdy)
        slope = slope_objective(theta, slope_floor, critical_slope)
        coarse = resample(np.stack([shade, slope, zw, theta]), (G1, G2))
        # averages of values in [floor, 1]; clip the last-bit rounding of the matrix products
        if "shade" in channel:
            out[k, channel["shade"]] = np.clip(coarse[0], shade_floor, 1.0)
        if "slope" in channel:
            out[k, channel["slope"]] = np.clip(coarse[1], slope_floor, 1.0)
        if "entropy" in channel:
            out[k, channel["entropy"]] = entropy_map(
                coarse[2:],
                samples,
                length_scale=entropy_length_scale,
                noise_var=entropy_noise,
                n_outputs=entropy_outputs,
                threshold=entropy_threshold,
            )
        infos.append(
            TerrainInfo(
                setup=s,
                window_offset=(i0, j0),
                window_cells=(w1, w2),
                window_size_m=(w1 * cdx, w2 * cdy),
                sun_azimuth=az,
                sun_elevation=el,
                entropy_samples=samples,
                shadow_fraction=float(shadow.mean()),
                source=dem.source,
            )
        )
    check_maps(out, name="terrain maps", ndim=4)
    return (out, infos) if return_info else out
