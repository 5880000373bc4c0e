# Collection in the training process (TorchRL Collector, backend "direct").
backend: direct
num_collectors: 1
decisions_per_batch: 64   # decision steps per iteration, summed over all worlds (TorchRL frames_per_batch)
total_frames: 40000       # low-level frames (simulator steps) to train for
policy_device: cpu        # collection runs the policy on the CPU; updates follow `device`
