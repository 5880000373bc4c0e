# PPO for both heads (one ClipPPOLoss and one GAE per head, one Adam over both). A faster
# learning rate than the release's so that a short CPU run moves; preset=release sets its own.
lr: 2.5e-4
eps: 1.0e-5
anneal_lr: true           # linear decay to 0 over collector.total_frames
clip_epsilon: 0.2
entropy_coeff:            # per head
  explore: 0.01
  identify: 0.01
critic_coeff: 0.5
loss_critic_type: smooth_l1  # the paper's point reward gives returns of ~100: keep value gradients bounded
normalize_advantage: true
max_grad_norm: 0.5
gamma: 0.99               # per decision step
lmbda: 0.95
epochs: 4
minibatch_size: 32
