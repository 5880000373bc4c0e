# Small enough to train on a 2-core CPU: one world per collector worker (two workers by
# default) at 160x120, 1024 observation points, the 240x240 local map max-pooled to 60x60.
num_worlds: 1
map_size: 60
map_dtype: uint8     # the policy map as round(255 * value); float32: the values
seed: ${seed}
goal_set: corners4        # set by the preset
threshold_set: paper      # set by the preset
reward: paper             # set by the preset: a preset name or RewardConfig fields
world:
  split: train
  category_set: mp3d21
  width: 160
  height: 120
  max_steps: 500
  predictor: noisy        # a segmenter's errors (docs/predictor.md), as in evaluation
  semantic_format: indexed  # the predictor's rows + per-pixel index: same values, no dense image
  rgb: false               # no colour image: the agent and the predictor do not read it
  episodes_per_house: 10  # a new house every 10 episodes per world
agent:
  decision_interval: 25
  points_per_frame: 512
  observation_points: 1024
