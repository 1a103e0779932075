# Per setup, n_maps maps, each a sum of Gaussian peaks at random places (seeded by setup id).
# Keys: grid, n_maps, n_peaks, width, margin (defaults: ergosense.maps.synthetic_maps).
name: synthetic
