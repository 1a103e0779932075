# Each agent a non-empty random subset of sensors, every sensor on some agent.
name: heterogeneous
team_sizes: ${team_sizes}
per_size: ${per_size}
