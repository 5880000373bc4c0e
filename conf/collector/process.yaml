# num_collectors worker processes, each with env.num_worlds worlds (TorchRL Collector,
# backend "process"); every worker plays its own houses. The laptop default: on 2 cores two
# workers collect ~1.5-2x faster than one process, and they sit idle during the update.
backend: process
num_collectors: 2
sync: true                # true: wait for every worker, batches on-policy (workers x worlds x T);
                          # false: each batch is one worker's decisions_per_batch (worlds x T),
                          # collected while the trainer updates (one update behind)
decisions_per_batch: 64
total_frames: 40000
policy_device: cpu
