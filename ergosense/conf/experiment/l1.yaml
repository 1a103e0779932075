# @package _global_
# The paper's L1 term switched off (objective.beta=0) on the paper's design; compared with the
# default beta cells of experiment=paper (results/paper/l1).
name: l1
setups: 25
team_sizes: [3, 4, 5, 6, 7, 8, 9, 10]
objective:
  beta: 0.0
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      method: mosse_free,mosse_systematic_polish
      dataset: synthetic,terrain
      scenario: single,homogeneous,heterogeneous
