# num_collectors worker processes, each with env.num_worlds worlds (TorchRL Collector,
# backend "process"); every worker plays its own houses. The laptop default: on 2 cores two
# workers collect ~1.5-2x faster than one process, and they sit idle during the update.
backend: process
num_collectors: 2
sync: true                # wait for every worker: batches are on-policy
decisions_per_batch: 64
total_frames: 40000
policy_device: cpu
