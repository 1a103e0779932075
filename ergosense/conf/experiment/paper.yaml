# @package _global_
# The paper's design (Sec. IV): 3 scenarios x 2 datasets x methods x budgets 10/25/50/85 %
# x 25 setups per cell; team scenarios spread the 25 setups over team sizes 3..10
# (set per_size=true for 25 setups per team size). The method varies slowest, so parallel jobs
# start on different cells and compute their shared combined maps concurrently.
name: paper
setups: 25
team_sizes: [3, 4, 5, 6, 7, 8, 9, 10]
budget: [0.1, 0.25, 0.5, 0.85]
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      method: uniform,heuristic,lawnmower,random,greedy,mosse_free,mosse_equal,mosse_systematic,mosse_systematic_polish
      dataset: synthetic,terrain
      scenario: single,homogeneous,heterogeneous
