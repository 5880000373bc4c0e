"""The TorchRL trainer of the two policies (paper Sec. 3.5): `navfusion-train`.

    env.py         NavMacroEnv: one step = one decision (up to 25 low-level steps), two heads
    networks.py    PointNet, the map FCN, the extra embedding; the two actor-critics
    train.py       the training script (collector -> GAE -> ClipPPOLoss per head -> Adam)
    checkpoint.py  save / load of a run (model, optimiser, config, counters, RNG states)
    learned.py     make_learned_agent(checkpoint): the trained policies as an evaluation agent

Names import lazily, so `import navfusion.rl` does not pull in torchrl.
"""
_EXPORTS = {
    "NavMacroEnv": "navfusion.rl.env", "RewardConfig": "navfusion.rl.env", "make_env": "navfusion.rl.env",
    "ModelConfig": "navfusion.rl.networks", "make_heads": "navfusion.rl.networks",
    "make_policy": "navfusion.rl.networks", "train": "navfusion.rl.train",
    "save_checkpoint": "navfusion.rl.checkpoint", "load_checkpoint": "navfusion.rl.checkpoint",
    "LearnedAgent": "navfusion.rl.learned", "make_learned_agent": "navfusion.rl.learned",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'navfusion.rl' has no attribute {name!r}")
