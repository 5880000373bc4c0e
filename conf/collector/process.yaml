# num_collectors worker processes, each with env.num_worlds worlds (TorchRL Collector,
# backend "process"); every worker plays its own houses.
backend: process
num_collectors: 2
sync: true                # wait for every worker: batches are on-policy
decisions_per_batch: 64
total_frames: 20000
policy_device: cpu
