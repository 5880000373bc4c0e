# navfusion-train: PPO for the exploration and identification policies (navfusion/rl/train.py).
#   navfusion-train                                   the laptop default: 2 worker processes x 1 world, 40k frames,
#                                                     ~8-12 min on 2 CPU cores
#   navfusion-train collector=direct env.num_worlds=2  everything in one process
#   navfusion-train preset=release env=full collector=process collector.num_collectors=16
#   navfusion-train resume=outputs/train/<date>_<time>/checkpoint.pt
# Groups: env (worlds, agent, observation sizes), model (network widths), ppo (loss and
# optimiser), collector (backend, batch, frame budget), logger, preset (paper | release: the
# method's goal set, thresholds, rewards and PPO settings; applied last).
defaults:
  - env: laptop
  - model: default
  - ppo: default
  - collector: process
  - logger: csv
  - preset: paper
  - _self_

seed: 0
device: auto              # where the PPO updates run: auto = cuda when available, else cpu
torch_threads: null       # torch threads of the training process (null = torch's default; 1 on a busy machine)
output_dir: null          # null = hydra's run directory (outputs/<date>/<time>)
resume: null              # a checkpoint.pt of a killed run with the same env/model/ppo/seed
checkpoint:
  every: 5                # iterations between checkpoints (one is always written at the end)
eval:
  every: 15               # iterations between evaluations; 0 = only after training
  episodes: 3             # val episodes per evaluation (one world, greedy policy); 0 = none
  split: val
  episodes_per_house: 1   # one episode per val house: every episode is a new house

hydra:
  job:
    name: train
    chdir: false
  run:
    dir: outputs/train/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/train/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
