# @package _global_
# The public release: 8 goals (corners and edge midpoints), 11 thresholds, one reward for
# both heads (2.5 success - 1e-4 per low-level step + 0.02 per newly explored m^2), 20 cm
# blocks, the majority identification rule and its PPO settings.
defaults:
  - override /ppo: release
env:
  goal_set: release8
  threshold_set: release
  reward: release
  agent:
    identify_rule: release
    block_size_m: 0.2
model:
  hidden: 256
