# Your own maps: `paths` (npy/npz/csv/txt grids, stacked in order) shared by all setups, or an
# elevation model `elevation_path` (npy/npz/txt with dx, dy in metres, or GeoTIFF) from which
# entropy/shade/slope maps are derived exactly as for `terrain`.
name: files
grid: 64
n_maps: 3
paths: []
elevation_path: null
dx: null
dy: null
objective_names: null
window: 0.5
sun_azimuth: [90.0, 270.0]
sun_elevation: [15.0, 45.0]
n_entropy_samples: 15
