# SLURM through Hydra's submitit launcher: `ergosense experiment=paper hydra/launcher=slurm`.
# Adjust partition/account to your cluster. Each job is one (dataset, scenario, method) cell and
# batches all its setups, team sizes and budgets on one CPU.
defaults:
  - submitit_slurm

timeout_min: 60
cpus_per_task: 1
tasks_per_node: 1
mem_gb: 4
nodes: 1
partition: null
array_parallelism: 64
setup:
  - export OMP_NUM_THREADS=1
