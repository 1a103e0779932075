# Your own maps: `paths` (npy/npz/csv/txt grids, stacked in order) shared by all setups, or an
# elevation model `elevation_path` (npy/npz/txt with dx, dy in metres, or GeoTIFF) from which
# entropy/shade/slope maps are derived exactly as for `terrain` (same keys as `terrain`).
name: files
