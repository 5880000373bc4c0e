# Appendix noise table row (2): noisy pose (actuation noise, odometry readings drift).
defaults: [none, _self_]
actuation_noise: 1.0
pose_noise: true
