"""The TorchRL trainer: the macro-step env, the networks, PPO training and the learned agent.

Collector workers build their worlds (houses, navigation grids, episodes) before torchrl's
first weight sync, which can take longer than its 60-120 s default with many worlds per worker
on a busy machine; the timeouts are raised here, before torchrl is imported (workers inherit
the environment). Set them yourself to override.
"""
import os

os.environ.setdefault("TORCHRL_WEIGHT_SYNC_TIMEOUT", "900")
os.environ.setdefault("WEIGHT_SYNC_TIMEOUT", "900")
