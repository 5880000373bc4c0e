"""The opt-in start-up trace of a training run: NAVFUSION_TRACE_STARTUP=1 prints, with the
wall-clock time on stderr, how long each collector worker's start took in the trainer and when
each worker builds its env and does its first reset (`navfusion.rl.collect`)."""
from __future__ import annotations

import os
import sys
import time


def tracing() -> bool:
    return os.environ.get("NAVFUSION_TRACE_STARTUP") == "1"


def trace_startup(what: str) -> None:
    """Print `what` with the wall-clock time (seconds) to stderr when tracing."""
    if tracing():
        print(f"[navfusion start-up {time.time():.2f}] {what}", file=sys.stderr, flush=True)
