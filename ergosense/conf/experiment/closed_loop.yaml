# @package _global_
# Closed loop under an inaccurate prior (SPEC 10): plan on the prior, measure, update the
# belief, replan; R = 1 (offline plan on the prior) vs R = 4 rounds, prior noise 0.5 and 1.0,
# 25 setups, budgets 10/25/50 %. Collected into results/closed_loop/.
name: closed_loop
setups: 25
team_sizes: [3, 4, 5, 6, 7, 8, 9, 10]
budget: [0.1, 0.25, 0.5]
closed_loop:
  enabled: true
  noise: [0.05]
  replan_iterations: 100
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      method: uniform,heuristic,mosse_free,mosse_systematic_polish
      prior.noise: 0.5,1.0
      closed_loop.rounds: 1,4
      dataset: synthetic,terrain
      scenario: single,homogeneous,heterogeneous
