# Appendix noise table row (5): Gaussian depth noise and noisy pose.
defaults: [none, _self_]
depth_noise: gaussian
actuation_noise: 1.0
pose_noise: true
