# @package _global_
# Paper limitation 2: measuring with several sensors at once. The same methods with the
# one-sensor-at-a-time constraint held (paper) and relaxed; the budget counts sensor samples.
name: simultaneous
setups: 25
team_sizes: [3, 4, 5, 6, 7, 8, 9, 10]
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      method: uniform,heuristic,mosse_systematic_polish
      dataset: synthetic,terrain
      scenario: single,homogeneous
      problem.one_sensor_at_a_time: true,false
