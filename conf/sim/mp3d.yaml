# The low-level world: navfusion.sim.world.WorldConfig without split, seed (top level) and the
# noise fields (noise/). MP3D's 21 goal categories, the training resolution 160 x 120.
category_set: mp3d21
width: 160               # camera pixels (Habitat's sensor is 640 x 480; the agent trains at 160 x 120)
height: 120
hfov_deg: 79.0
camera_height: 0.88      # metres
min_depth: 0.5           # depth sensor range, metres
max_depth: 5.0
renderer: raster         # raster (C++, fast) | embree (ray casting) | pybullet
predictor: noisy         # noisy (a segmenter's errors, docs/predictor.md) | oracle (ground truth)
predictor_kwargs: {}
semantic_format: indexed  # obs["semantic"] as rows + per-pixel index (same values, no 1.7 MB image a frame) | dense
sliding: true            # slide along walls on collision (Habitat)
max_steps: 500
success_mode: paper      # paper: STOP within success_distance of a goal object | habitat: within 0.1 m of a view point
success_distance: 1.0
episodes_per_house: 50   # schedule entry k plays episode k mod E of house k div E
