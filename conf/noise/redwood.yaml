# Appendix noise table row (4): Redwood depth noise.
defaults: [none, _self_]
depth_noise: redwood
