#!/usr/bin/env bash
# Regenerate results/closed_loop/: the closed-loop sweep, its collected tables and figures, and
# the analysis (results/closed_loop/README.md). Run from the repository root with the project
# installed (pip install -e .).
set -euo pipefail
launcher="hydra/launcher=local_parallel"   # 2 parallel jobs; hydra/launcher=slurm on a cluster
SECONDS=0
ergosense experiment=closed_loop "$launcher" progress=false
wall="$((SECONDS / 60)) min $((SECONDS % 60)) s"
ergosense-collect multirun/closed_loop --out results/closed_loop
python experiments/closed_loop_report.py --results results/closed_loop \
  --sweep multirun/closed_loop --wall "$wall"
