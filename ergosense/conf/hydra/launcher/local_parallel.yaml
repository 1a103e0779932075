# Parallel jobs on this machine through Hydra's joblib launcher (one process per job).
defaults:
  - joblib

n_jobs: 2
