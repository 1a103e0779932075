# @package _global_
# MO-ES candidates searched by NSGA-II (combine.candidates=nsga2) instead of the 0.25 lattice, on
# the paper's design; compared with the lattice cells of experiment=paper (results/paper/nsga2).
name: nsga2
setups: 25
team_sizes: [3, 4, 5, 6, 7, 8, 9, 10]
combine:
  candidates: nsga2
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      method: uniform,mosse_systematic_polish
      dataset: synthetic,terrain
      scenario: single,homogeneous,heterogeneous
