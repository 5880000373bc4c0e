"""navfusion: 3D-aware object-goal navigation (Zhang et al., CVPR 2023).

Public entry points: `navfusion.PointMap` (the C++ point-fusion core), `navfusion.sim` (the
simulated ObjectNav world), `navfusion.agent` (the pipeline and baselines), `navfusion.rl`
(the TorchRL trainer). Subpackages import lazily so that the world runs without the trainer's
dependencies and vice versa.
"""
__version__ = "0.1.0"
__all__ = ["PointMap", "IntegrateStats"]


def __getattr__(name):
    if name in __all__:
        from navfusion import fusion

        return getattr(fusion, name)
    raise AttributeError(f"module 'navfusion' has no attribute {name!r}")
