# @package _global_
# Paper limitation 1: an inaccurate prior. Plan on smoothly perturbed maps (prior.noise = std of
# the log-multiplier), evaluate on the true ones. Single agent and homogeneous teams, 25 setups.
name: inaccurate_prior
setups: 25
team_sizes: [3, 4, 5, 6, 7, 8, 9, 10]
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      method: uniform,heuristic,mosse_systematic_polish
      dataset: synthetic,terrain
      scenario: single,homogeneous
      prior.noise: 0.0,0.5,1.0
