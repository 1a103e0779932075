# @package _global_
# The paper's eq. 8: every sensor's statistic normalised by the decisions of all sensors
# (objective.normalisation=pooled), on the paper's design, for the paper's method and the best
# variant. Compared with the per-sensor cells of experiment=paper (results/paper/normalisation).
name: normalisation
setups: 25
team_sizes: [3, 4, 5, 6, 7, 8, 9, 10]
objective:
  normalisation: pooled
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      method: mosse_free,mosse_systematic_polish
      dataset: synthetic,terrain
      scenario: single,homogeneous,heterogeneous
