# TensorBoard event files under <output_dir>/logs/<exp_name> (needs the tensorboard package).
backend: tensorboard
exp_name: ppo
