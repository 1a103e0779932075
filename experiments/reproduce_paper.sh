#!/usr/bin/env bash
# Regenerate everything under results/paper/: the paper's design, the extra studies, the
# collected tables and figures, the comparison with the paper (results/paper/analysis.md) and the
# studies' READMEs. Run from the repository root with the project installed (pip install -e .).
set -euo pipefail
launcher="hydra/launcher=local_parallel"   # 2 parallel jobs; hydra/launcher=slurm on a cluster
for experiment in paper inaccurate_prior simultaneous normalisation l1 nsga2; do
  ergosense experiment=$experiment "$launcher" progress=false
done
ergosense-collect multirun/paper --out results/paper
ergosense-collect multirun/inaccurate_prior --out results/paper/inaccurate_prior --no-figures
ergosense-collect multirun/simultaneous --out results/paper/simultaneous --no-figures
# each study beside the matching cells of the paper's design
for study in normalisation l1; do
  ergosense-collect multirun/$study multirun/paper/*method=mosse_free,* \
    multirun/paper/*method=mosse_systematic_polish,* --out results/paper/$study --no-figures
done
ergosense-collect multirun/nsga2 multirun/paper/*method=uniform,* \
  multirun/paper/*method=mosse_systematic_polish,* --out results/paper/nsga2 --no-figures
python experiments/paper_report.py --results results/paper
python experiments/studies_report.py --paper results/paper --sweeps multirun/paper multirun/nsga2
