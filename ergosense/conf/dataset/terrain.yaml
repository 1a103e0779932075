# Entropy, shade, slope maps from random windows of matplotlib's SRTM DEM (jacksboro_fault_dem).
# Keys: grid, window, sun_azimuth, sun_elevation, n_entropy_samples
# (defaults: ergosense.maps.terrain_maps).
name: terrain
