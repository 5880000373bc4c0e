# navfusion-train: PPO for the exploration and identification policies (navfusion/rl/train.py).
#   navfusion-train                                   the laptop default (2 worlds, ~15 min on 2 CPU cores)
#   navfusion-train preset=release env=full collector=process collector.num_collectors=16
#   navfusion-train resume=outputs/<date>/<time>/checkpoint.pt
# Groups: env (worlds, agent, observation sizes), model (network widths), ppo (loss and
# optimiser), collector (backend, batch, frame budget), logger, preset (paper | release: the
# method's goal set, thresholds, rewards and PPO settings; applied last).
defaults:
  - env: laptop
  - model: default
  - ppo: default
  - collector: direct
  - logger: csv
  - preset: paper
  - _self_

seed: 0
device: auto              # where the PPO updates run: auto = cuda when available, else cpu
output_dir: null          # null = hydra's run directory (outputs/<date>/<time>)
resume: null              # a checkpoint.pt of a killed run with the same env/model/ppo/seed
checkpoint:
  every: 5                # iterations between checkpoints (one is always written at the end)
eval:
  every: 0                # iterations between evaluations; 0 = only after training
  episodes: 2             # val episodes per evaluation (one world, greedy policy)
  split: val
  episodes_per_house: 1   # one episode per val house: every episode is a new house
