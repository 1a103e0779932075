# ergosense primary config. Every key and default comes from the typed schema
# (ergosense/experiment/schema.py, derived from the library's settings); this file only picks the
# default option of each group. Groups: method, dataset, scenario; presets: experiment=...
defaults:
  - schema
  - method: mosse_systematic_polish
  - dataset: synthetic
  - scenario: single
  - _self_
  - experiment: null
  - override hydra/help: ergosense

hydra:
  run:
    dir: outputs/${name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${name}
    # override values that are paths or long are named by a short hash (see job.json)
    subdir: ${ergosense_job_dir:${hydra.overrides.task}}
  job:
    name: ergosense
    chdir: false
