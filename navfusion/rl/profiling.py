"""Opt-in cProfile of collector workers' env steps, for finding where a worker's time goes in
a real run.

    NAVFUSION_PROFILE_WORKERS=/tmp/prof NAVFUSION_PROFILE_IDS=0,8 navfusion-train ...

makes workers 0 and 8 (default: 0) profile every macro step of their env (`section()`, around
`NavMacroEnv._step`: the agent pipeline, the world and the policy observation; not the
policy's forward or TorchRL's own work between steps) and write `/tmp/prof/worker<k>.prof`
(pstats format) every NAVFUSION_PROFILE_EVERY seconds (default 20), between two steps, so a run
that is killed keeps its last dump. Without the variable `section()` does nothing.
"""
from __future__ import annotations

import cProfile
import contextlib
import os
from pathlib import Path
import time

_active: dict = {}


def start_worker_profile(worker: int) -> None:
    """Profile this process's env steps (collector worker `worker`) if the environment asks."""
    folder = os.environ.get("NAVFUSION_PROFILE_WORKERS")
    if not folder or _active:
        return
    ids = {int(k) for k in os.environ.get("NAVFUSION_PROFILE_IDS", "0").split(",") if k.strip()}
    if worker not in ids:
        return
    Path(folder).mkdir(parents=True, exist_ok=True)
    every = float(os.environ.get("NAVFUSION_PROFILE_EVERY", "20"))
    _active.update(profile=cProfile.Profile(), path=Path(folder) / f"worker{worker}.prof", every=every,
                   next=time.perf_counter() + every)


@contextlib.contextmanager
def section():
    """Profile the enclosed code when this worker profiles; dump when the interval has passed
    (the profile is then disabled, so every recorded call is complete)."""
    if not _active:
        yield
        return
    profile = _active["profile"]
    profile.enable()
    try:
        yield
    finally:
        profile.disable()
        if time.perf_counter() >= _active["next"]:
            profile.dump_stats(str(_active["path"]))
            _active["next"] = time.perf_counter() + _active["every"]
