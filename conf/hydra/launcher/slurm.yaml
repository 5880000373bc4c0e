# Optional: run sweeps as Slurm jobs (pip install "navfusion[slurm]", i.e. hydra-submitit-launcher).
#   navfusion-eval -m hydra/launcher=slurm noise=none,gaussian,redwood workers=8
# Each sweep job is one Slurm job; `workers` processes share its CPUs.
defaults:
  - submitit_slurm
  - _self_
timeout_min: 240
cpus_per_task: 8
mem_gb: 32
nodes: 1
tasks_per_node: 1
gpus_per_node: 0
partition: null
setup:
  - export OPENBLAS_NUM_THREADS=1
