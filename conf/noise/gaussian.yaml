# Appendix noise table row (3): Gaussian depth noise.
defaults: [none, _self_]
depth_noise: gaussian
