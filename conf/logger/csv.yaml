# TorchRL's CSV logger: <output_dir>/logs/<exp_name>/scalars/<name>.csv, beside one
# metrics.csv with a row per iteration.
backend: csv
exp_name: ppo
