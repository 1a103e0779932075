# Your own maps: `paths` (npy/npz/csv/txt grids, stacked in order) and/or an elevation model
# `elevation_path` (npy/npz/txt with dx, dy in metres, or GeoTIFF) from which the `derived`
# layers (entropy/shade/slope, default all three with a DEM, none without) are computed as for
# `terrain` (same keys as `terrain`). Objectives: the user maps, then the derived layers.
# window < 1: each setup cuts a random window (that fraction of each side, seeded by seed and
# setup id) shared by all its layers and resamples it to `grid`. window = 1: the whole maps
# (user maps alone: as read, `grid` unused; with a DEM: the whole DEM, resampled to `grid`).
# A user's prior: `prior_paths`, one file per file of `paths` (same order, maps and grid), cut
# from the same windows; the planner plans on it (the derived layers are their own prior), and
# prior.noise / prior.shift perturb it only when set above their default 0.
# Keys: paths, prior_paths, elevation_path, dx, dy, derived, objective_names, grid, window
# (defaults: ergosense.experiment.schema.DatasetConfig, ergosense.maps.files.file_maps).
name: files
window: 1.0
