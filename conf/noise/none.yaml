# Sensor and actuation noise (WorldConfig fields). none: the paper's noiseless setting (1).
depth_noise: none        # none | gaussian (Habitat intensity 0.2 x level) | redwood (noise multiplier = level)
depth_noise_level: 1.0
actuation_noise: 0.0     # PyRobot LoCoBot noise multiplier (0 = exact motion)
controller: ilqr         # ilqr | proportional
pose_noise: false        # report odometry that drifts with the actuation noise (needs actuation_noise > 0)
