# @package _global_
# Closed loop under an inaccurate prior (SPEC 10): plan on the prior, measure, update the
# belief, replan. Every job runs, on the same elements and measurement noise, the R = 4
# closed loop, the offline plan on the prior (R = 1), the replan_prior control (R = 4 on the
# prior, no learning), the oracle (R = 4 on the true maps) and the offline plan on the true maps.
# Prior noise 0.5 and 1.0, 25 setups, budgets 10/25/50 %; uniform sampling, the paper's MO-SS-E
# and its systematic-polish variant. Collected into results/closed_loop/.
name: closed_loop
setups: 25
team_sizes: [3, 4, 5, 6, 7, 8, 9, 10]
budget: [0.1, 0.25, 0.5]
closed_loop:
  enabled: true
  rounds: 4
  noise: [0.05]
  replan_iterations: 100
  controls: [replan_prior, oracle]
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      method: uniform,mosse_free,mosse_systematic_polish
      prior.noise: 0.5,1.0
      dataset: synthetic,terrain
      scenario: single,homogeneous,heterogeneous
