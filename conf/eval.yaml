# navfusion-eval: run an agent on ObjectNav episodes; report SPL, Success, SoftSPL and DTS.
#
#   navfusion-eval agent=corners split=val episodes=200 seed=0 workers=2 noise=redwood
#   navfusion-eval -m noise=none,pose,gaussian,redwood,gaussian_pose,redwood_pose   # appendix noise table
#   navfusion-eval -m agent=random,fbe,corners,fixed2d                                # baselines
#   navfusion-eval episodes_file=outputs/eval/.../episodes.json                       # repeat an evaluation
#
# Writes into `out` (default: the Hydra run dir): episodes.jsonl, episodes.json (the episode
# list played, for episodes_file=), summary.json and summary.md.
defaults:
  - sim: mp3d
  - agent: corners
  - noise: none
  - _self_

split: val            # house split of the schedule: train | val | test
episodes: 200         # play schedule entries 0 .. episodes-1 (with episodes_file: its first ones; null = all)
episodes_file: null   # an episode list (episodes.json of an earlier run) to play instead of the schedule
seed: 0               # base seed of the schedule and every random stream; episode k is seeded by k
workers: 2            # worker processes, each with its own world and agent (results do not depend on it)
checkpoint: null      # agent=learned: the policy checkpoint
bootstrap: 0          # 95 % intervals: 0 = normal approximation, else this many bootstrap resamples
progress: true        # tqdm bar with the running Success / SPL
out: ${hydra:runtime.output_dir}

hydra:
  job:
    name: eval
    chdir: false
    config:
      override_dirname:
        exclude_keys: [workers, out, progress]
  run:
    dir: outputs/eval/${now:%Y-%m-%d_%H-%M-%S}_${agent.name}
  sweep:
    dir: multirun/eval/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
