# The paper's observation sizes (4096 points, the full 240x240 map) with 2 worlds per
# collector; for a GPU machine with many cores (collector=process). 2 worlds a worker collected
# faster than 4 on 16 workers there (benchmarks/README.md, "Collection", 2026-12-12 23:58).
num_worlds: 2
map_size: 240
map_dtype: uint8     # the policy map as round(255 * value); float32: the values
seed: ${seed}
goal_set: corners4
threshold_set: paper
reward: paper
world:
  split: train
  category_set: mp3d21
  width: 160
  height: 120
  max_steps: 500
  predictor: noisy
  semantic_format: indexed  # the predictor's rows + per-pixel index: same values, no dense image
  rgb: false               # no colour image: the agent and the predictor do not read it
  episodes_per_house: 50  # a new house (~0.6 s to build here, ~1.2 s on the GPU machine) every 50 episodes per world
agent:
  decision_interval: 25
  points_per_frame: 512
  observation_points: 4096
