# Appendix noise table row (6): Redwood depth noise and noisy pose.
defaults: [none, _self_]
depth_noise: redwood
actuation_noise: 1.0
pose_noise: true
