#!/usr/bin/env bash
# Regenerate everything under results/paper/: the paper's design, the two extra studies, the
# collected tables and figures, and the comparison with the paper (results/paper/analysis.md).
# Run from the repository root with the project installed (pip install -e .).
set -euo pipefail
launcher="hydra/launcher=local_parallel"   # 2 parallel jobs; hydra/launcher=slurm on a cluster
ergosense experiment=paper "$launcher" progress=false
ergosense experiment=inaccurate_prior "$launcher" progress=false
ergosense experiment=simultaneous "$launcher" progress=false
ergosense-collect multirun/paper --out results/paper
ergosense-collect multirun/inaccurate_prior --out results/paper/inaccurate_prior --no-figures
ergosense-collect multirun/simultaneous --out results/paper/simultaneous --no-figures
python experiments/paper_report.py --results results/paper
