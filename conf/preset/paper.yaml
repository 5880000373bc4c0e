# @package _global_
# The paper: 4 corner goals, 10 thresholds tau = 0.5 + 0.05 s, exploration reward
# 2.5 success - 0.01 per decision + 1e-3 per newly fused point; identification 2.5 success - 0.01.
env:
  goal_set: corners4
  threshold_set: paper
  reward: paper
  agent:
    identify_rule: two_ring
