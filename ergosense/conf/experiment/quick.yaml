# @package _global_
# The paper's grid, small: every dataset x scenario, 4 methods, 4 budgets, few setups and steps.
# `ergosense experiment=quick` runs it as a multirun sweep into multirun/quick/.
name: quick
setups: 6
team_sizes: [3, 4, 5]
iterations: 150
problem:
  T: 60
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      method: uniform,heuristic,mosse_free,mosse_systematic_polish
      dataset: synthetic,terrain
      scenario: single,homogeneous,heterogeneous
