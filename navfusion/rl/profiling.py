"""Opt-in cProfile of collector workers, for finding where a worker's time goes in a real run.

    NAVFUSION_PROFILE_WORKERS=/tmp/prof NAVFUSION_PROFILE_IDS=0,8 navfusion-train ...

makes workers 0 and 8 (default: 0) profile their main thread from before their env is built
and write `/tmp/prof/worker<k>.prof` (pstats format) every NAVFUSION_PROFILE_EVERY seconds
(default 20), so a run that is killed keeps its last dump. The env calls `tick()` once per
macro step; without the variable both functions return at once.
"""
from __future__ import annotations

import cProfile
import os
from pathlib import Path
import time

_active: dict = {}


def start_worker_profile(worker: int) -> None:
    """Start profiling this process (collector worker `worker`) if the environment asks for it."""
    folder = os.environ.get("NAVFUSION_PROFILE_WORKERS")
    if not folder or _active:
        return
    ids = {int(k) for k in os.environ.get("NAVFUSION_PROFILE_IDS", "0").split(",") if k.strip()}
    if worker not in ids:
        return
    Path(folder).mkdir(parents=True, exist_ok=True)
    profile = cProfile.Profile()
    _active.update(profile=profile, path=Path(folder) / f"worker{worker}.prof",
                   every=float(os.environ.get("NAVFUSION_PROFILE_EVERY", "20")))
    _active["next"] = time.perf_counter() + _active["every"]
    profile.enable()


def tick() -> None:
    """Write the profile so far when its interval has passed (called by the env's step)."""
    if not _active or time.perf_counter() < _active["next"]:
        return
    profile = _active["profile"]
    profile.disable()
    profile.dump_stats(str(_active["path"]))
    _active["next"] = time.perf_counter() + _active["every"]
    profile.enable()
