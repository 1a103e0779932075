# `ergosense --help`
app_name: ergosense
header: |
  ergosense: multi-objective sparse-sensing ergodic search (MO-SS-E), batched in PyTorch.

  One job is one cell, (dataset, scenario, method): it draws the cell's randomised setups
  (maps, teams, starts), computes the combined map (MO-ES + TOPSIS), plans every setup at every
  budget in one batch and writes results.parquet/csv (one row per setup, budget and objective),
  plan.npz (everything needed to recompute each number) and job.json into its folder. A sweep
  (-m, or a preset) runs many cells; re-running it skips the cells that already finished.

  Examples:
    ergosense                                        one cell, default method, 4 budgets
    ergosense method=heuristic dataset=terrain scenario=heterogeneous setups=10
    ergosense experiment=quick                       a small sweep of the paper's grid
    ergosense experiment=paper hydra/launcher=local_parallel    the paper's design, 2 jobs
    ergosense -m method=uniform,mosse_free budget=0.1,0.25       your own sweep
    ergosense problem.dynamics=unicycle problem.omega_max=2.0    a differential-drive rover
    ergosense-collect multirun/quick --out results/quick         tables and figures
    ergosense warmup experiment=quick    build its compiled packages (then solver.compile_cache=true)
footer: |
  Methods come from the registry (ergosense.method_names()); plugins named in ERGOSENSE_PLUGINS
  (comma-separated modules) or in the `ergosense.plugins` entry-point group add their own.
  Set HYDRA_FULL_ERROR=1 for a full traceback of an error. Hydra's own flags: --hydra-help.
template: |
  ${hydra.help.header}
  == Groups (group=option) ==
  $APP_CONFIG_GROUPS

  == Config (any key: key=value) ==
  $CONFIG

  ${hydra.help.footer}
