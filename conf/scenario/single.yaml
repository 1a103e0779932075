# One agent carrying every sensor.
name: single
team_sizes: [1]
per_size: false
