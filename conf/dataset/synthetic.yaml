# Per setup, n_maps maps, each a sum of Gaussian peaks at random places (seeded by setup id).
name: synthetic
grid: 64
n_maps: 3
n_peaks: [1, 3]          # inclusive range of peaks per map
width: [0.05, 0.15]      # peak std range, fraction of the domain side
margin: 0.1              # peak centres at least this fraction from the border
