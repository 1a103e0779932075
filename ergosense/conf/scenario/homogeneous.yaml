# Every agent carries every sensor; team sizes from the top-level team_sizes.
name: homogeneous
team_sizes: ${team_sizes}
per_size: ${per_size}
