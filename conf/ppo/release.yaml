# The public release's PPO settings.
lr: 2.5e-5
eps: 1.0e-5
anneal_lr: false
clip_epsilon: 0.2
entropy_coeff:
  explore: 1.0e-3
  identify: 1.0e-3
critic_coeff: 0.5
loss_critic_type: l2
normalize_advantage: false
max_grad_norm: 0.5
gamma: 0.99
lmbda: 0.95
epochs: 4
minibatch_size: 32
