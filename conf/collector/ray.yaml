# num_collectors Ray actors (TorchRL Collector, backend "ray"); without a cluster address
# Ray starts locally.
backend: ray
num_collectors: 2
sync: true                # as in process.yaml: false = each batch is one actor's decisions_per_batch
decisions_per_batch: 64
total_frames: 40000
policy_device: cpu
ray:
  address: null           # null = start a local Ray instance
  num_cpus: null          # local instance: null = all cores
  actor_cpus: 1
  actor_memory_gb: 1.0    # per actor (Ray's default asks for 2 GiB)
