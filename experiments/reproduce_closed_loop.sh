#!/usr/bin/env bash
# Regenerate results/closed_loop/: the closed-loop sweep (the default configuration, with its
# controls), its collected tables and figures and the analysis (results/closed_loop/README.md),
# then the studies beside it: the other planning maps (closed_loop.map = ucb, explore) and the
# other prior models (prior.model = additive, shift), each a smaller sweep (uniform and
# mosse_systematic_polish, 12 setups, one prior strength) in results/closed_loop/<study>/.
# Run from the repository root with the project installed (pip install -e .).
set -euo pipefail
launcher="hydra/launcher=local_parallel"   # 2 parallel jobs; hydra/launcher=slurm on a cluster
# Every sweep runs first, then the collects and reports write results/ (the rows' code_version
# names the commit: run from a committed tree).
declare -A wall
sweep() {  # sweep <name> <overrides...>: one sweep, its wall time kept for its report
  local name=$1
  shift
  SECONDS=0
  ergosense experiment=closed_loop "$launcher" progress=false "$@"
  wall[$name]="$((SECONDS / 60)) min $((SECONDS % 60)) s"
}
study_sweep() {  # study_sweep <name> <overrides...>: a smaller sweep beside the default one
  local name=$1
  shift
  sweep "$name" name="closed_loop_$name" method=uniform,mosse_systematic_polish setups=12 "$@"
}
sweep main
study_sweep map_ucb closed_loop.map=ucb prior.noise=1.0 "closed_loop.controls=[replan_prior]"
study_sweep map_explore closed_loop.map=explore prior.noise=1.0 \
  "closed_loop.controls=[replan_prior]"
study_sweep prior_additive prior.model=additive prior.noise=1.0
study_sweep prior_shift prior.model=shift prior.noise=0.0 prior.shift=4.0

ergosense-collect multirun/closed_loop --out results/closed_loop
python experiments/closed_loop_report.py --results results/closed_loop \
  --sweep multirun/closed_loop --wall "${wall[main]}" --notes experiments/closed_loop_notes.md \
  --design "Design: \`experiment=closed_loop\` - methods uniform, mosse_free, \
mosse_systematic_polish; prior.model=multiplicative with prior noise 0.5 and 1.0; R = 4 rounds (300 \
Adam steps, then 100 per round); synthetic and terrain maps; single, homogeneous and \
heterogeneous teams; budgets 10/25/50 %; 25 setups; sensor noise 5 % of the prior map's maximum; \
the defaults closed_loop.map=mean, residual=log with its trend (the slope 0.4 +- 0.3 before any \
sample), 0.9 of it shared by a mission's sensors (exact GP), evidence fit with a weak hyperprior; controls replan_prior and oracle. Every metric is the ergodic metric of each \
sensor's executed samples against its TRUE map (lower is better). Studies beside this folder: \
map_ucb, map_explore, prior_additive, prior_shift."

report_study() {  # report_study <name> <design line>
  local name=$1 design=$2
  ergosense-collect "multirun/closed_loop_$name" --out "results/closed_loop/$name"
  rm "results/closed_loop/$name/results.csv"  # the rows are in results.parquet
  python experiments/closed_loop_report.py --results "results/closed_loop/$name" \
    --sweep "multirun/closed_loop_$name" --title "Closed loop study: $name" --design "$design" \
    --wall "${wall[$name]}" --no-gif
}
report_study map_ucb "Study: closed_loop.map=ucb (kappa 1), prior noise 1.0."
report_study map_explore "Study: closed_loop.map=explore (weight 0.5 falling to 0), prior noise 1.0."
report_study prior_additive "Study: prior.model=additive, prior.noise=1.0."
report_study prior_shift "Study: prior.model=shift, prior.shift=4 cells."
