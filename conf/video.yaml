# navfusion-video: one episode as a GIF / mp4 with the RGB view, the 2D map (goals g_e, g_f,
# trajectory) and the fused 3D point map coloured by class and by consistency.
#
#   navfusion-video agent=corners episode=3 out=docs/episode_3.gif
#   navfusion-video agent=fbe noise=redwood episode=0 out=episode_0.mp4 sim.max_steps=200
#
# Also writes <out>.png (the last frame) and <out>.ply (the final point map by class).
defaults:
  - sim: mp3d
  - agent: corners
  - noise: none
  - _self_
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled

split: val
episode: 0            # schedule entry k (or index into episodes_file)
episodes_file: null
seed: 0
checkpoint: null
out: episode_${episode}.gif   # .gif (Pillow) or .mp4 (OpenCV; GIF when cv2 is missing)
every: 2              # keep a frame every `every` steps (plus the first and the last)
fps: 8
scale: 1.0            # frame size factor (1.0: 680 x 418 px)
fit: explored          # panels frame what the episode explores (played twice) | house
ply: true             # also export the final point map as PLY

hydra:
  job:
    name: video
    chdir: false
  run:
    dir: .
  output_subdir: null
