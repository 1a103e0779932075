# ergosense primary config. Groups: method, dataset, scenario; presets: experiment=quick|paper.
defaults:
  - schema
  - method: mosse_equal_polish
  - dataset: synthetic
  - scenario: single
  - _self_
  - experiment: null

name: default            # names the sweep folder: multirun/<name>/<cell>
budget: [0.1, 0.25, 0.5, 0.85]   # one fraction or a list; a job batches all of them
setups: 25               # randomised setups per cell (per team size if per_size)
team_sizes: [3, 4, 5, 6, 7, 8, 9, 10]   # team scenarios' sizes
per_size: false          # false: setups cycle over team_sizes; true: `setups` per size
seed: 0
iterations: 300          # Adam steps, identical for every method
device: cpu
dtype: float32
threads: 1               # torch intra-op threads per job (parallelism: batch + parallel jobs)
progress: true
save_plans: true         # write plan.npz (trajectories, samples, maps) per job
cache_dir: null          # shared MO-ES/trajectory cache; null: <sweep or run dir>/../cache

problem:
  K: 10                  # wave numbers per axis
  T: 100                 # time steps per agent
  dt: 0.1
  u_max: 0.5
  domain: [1.0, 1.0]
  one_sensor_at_a_time: true   # false: an agent may measure with several sensors at once

prior:                   # inaccurate prior: plan on perturbed maps, evaluate on the true ones
  noise: 0.0             # std of the smooth log-multiplier (0: exact prior)
  length: 4.0            # smoothing length of the perturbation, in grid cells

solver:
  lr: 0.05
  lr_sensing: 0.1
  init_scale: 0.5
  logit_noise: 0.1
  temperature: 1.0
  beta: 0.001            # L1 sparsity weight (per agent-step)
  budget_weight: 10.0    # pulls sum(lambda) towards n = round(b M T)
  boundary_weight: 1000.0
  control_weight: 0.0
  dynamics: single_integrator
  log_every: 0
  bucket_by_team_size: true   # one batch per team size (no padding cost; same results)
  chunk_points: 50000    # at most this many agent-steps per batch (cache-friendly; same results)

combine:
  strategy: topsis       # topsis | equal | given
  candidates: lattice    # lattice | dirichlet
  step: 0.25             # lattice spacing
  count: 15              # dirichlet sample size
  weights: null          # for strategy=given
  criteria_weights: null # TOPSIS criteria weights (null: equal)

hydra:
  run:
    dir: outputs/${name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${name}
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        kv_sep: "="
        item_sep: ","
        exclude_keys: [experiment, progress, threads, name, hydra.launcher, hydra/launcher]
