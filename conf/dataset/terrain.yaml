# Entropy, shade, slope maps from random windows of matplotlib's SRTM DEM (jacksboro_fault_dem).
name: terrain
grid: 64
n_maps: 3
window: 0.5              # window side, fraction of the DEM extent
sun_azimuth: [90.0, 270.0]    # degrees clockwise from north, drawn per setup
sun_elevation: [15.0, 45.0]   # degrees above the horizon, drawn per setup
n_entropy_samples: 15         # in-situ samples conditioning the entropy model
