#!/usr/bin/env bash
# Regenerate results/closed_loop/: the closed-loop sweep (the default configuration, with its
# controls), its collected tables and figures and the analysis (results/closed_loop/README.md),
# then the studies beside it: the other planning maps (closed_loop.map = ucb, explore) and the
# other prior models (prior.model = additive, shift), each a smaller sweep (uniform and
# mosse_systematic_polish, prior strength 1.0) in results/closed_loop/<study>/.
# Run from the repository root with the project installed (pip install -e .).
set -euo pipefail
launcher="hydra/launcher=local_parallel"   # 2 parallel jobs; hydra/launcher=slurm on a cluster
SECONDS=0
ergosense experiment=closed_loop "$launcher" progress=false
wall="$((SECONDS / 60)) min $((SECONDS % 60)) s"
ergosense-collect multirun/closed_loop --out results/closed_loop
python experiments/closed_loop_report.py --results results/closed_loop \
  --sweep multirun/closed_loop --wall "$wall" \
  --design "Design: \`experiment=closed_loop\` (the defaults: closed_loop.map=mean, residual=log)."

study() {  # study <name> <design line> <overrides...>
  local name=$1 design=$2
  shift 2
  ergosense experiment=closed_loop "$launcher" progress=false name="closed_loop_$name" \
    method=uniform,mosse_systematic_polish "$@"
  ergosense-collect "multirun/closed_loop_$name" --out "results/closed_loop/$name"
  python experiments/closed_loop_report.py --results "results/closed_loop/$name" \
    --sweep "multirun/closed_loop_$name" --title "Closed loop study: $name" --design "$design"
}
study map_ucb "Study: closed_loop.map=ucb (kappa 1), prior noise 1.0." \
  closed_loop.map=ucb prior.noise=1.0 "closed_loop.controls=[replan_prior]"
study map_explore "Study: closed_loop.map=explore (weight 0.5 falling to 0), prior noise 1.0." \
  closed_loop.map=explore prior.noise=1.0 "closed_loop.controls=[replan_prior]"
study prior_additive "Study: prior.model=additive, prior.noise=1.0." \
  prior.model=additive prior.noise=1.0
study prior_shift "Study: prior.model=shift, prior.shift=4 cells." \
  prior.model=shift prior.noise=0.0 prior.shift=4.0
