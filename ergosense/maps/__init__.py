"""Objective maps: synthetic Gaussian peaks, real terrain (DEM-derived), user files, figures.

Every map follows the project's grid convention (SPEC 1): ``(G1, G2)`` float64, ``map[i, j]`` at
the cell centre ``((i + 0.5) L1 / G1, (j + 0.5) L2 / G2)``; a set of maps is ``(N, G1, G2)`` and a
batch ``(S, N, G1, G2)``.
"""

from ergosense.maps.dem import (
    DEM,
    METRES_PER_DEGREE,
    TERRAIN_OBJECTIVES,
    dem_window,
    load_dem,
    resample,
)
from ergosense.maps.entropy import (
    entropy_map,
    gp_posterior_variance,
    predictive_entropy,
    threshold_entropy,
)
from ergosense.maps.figure import plot_maps
from ergosense.maps.perturb import perturb_maps
from ergosense.maps.readers import load_elevation, load_maps
from ergosense.maps.shade import cast_shadow, shade_map
from ergosense.maps.slope import slope_angle, slope_map, terrain_gradient
from ergosense.maps.synthetic import (
    SyntheticInfo,
    cell_centres,
    gaussian_peaks,
    setup_rng,
    synthetic_maps,
)
from ergosense.maps.terrain import TerrainInfo, terrain_maps

__all__ = [
    "DEM",
    "METRES_PER_DEGREE",
    "TERRAIN_OBJECTIVES",
    "SyntheticInfo",
    "TerrainInfo",
    "cast_shadow",
    "cell_centres",
    "dem_window",
    "entropy_map",
    "gaussian_peaks",
    "gp_posterior_variance",
    "load_dem",
    "load_elevation",
    "load_maps",
    "perturb_maps",
    "plot_maps",
    "predictive_entropy",
    "resample",
    "setup_rng",
    "shade_map",
    "slope_angle",
    "slope_map",
    "synthetic_maps",
    "terrain_gradient",
    "terrain_maps",
    "threshold_entropy",
]
