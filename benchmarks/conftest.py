"""Shared benchmark plumbing: `record(suite, name, **numbers)` collects headline numbers that
are printed at the end of the run and written to benchmarks/results/<suite>.json together with
the machine and date (benchmarks/README.md is written from those files)."""
from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).parent))

_RESULTS: dict[str, dict] = {}


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}


@pytest.fixture(scope="session")
def record():
    def _record(suite: str, name: str, **numbers):
        _RESULTS.setdefault(suite, {})[name] = numbers
    return _record


def pytest_sessionfinish(session, exitstatus):
    if not _RESULTS:
        return
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    for suite, rows in _RESULTS.items():
        (out / f"{suite}.json").write_text(json.dumps({"machine": machine(), "results": rows}, indent=2))
    lines = ["", "benchmark headline numbers:"]
    for suite, rows in _RESULTS.items():
        for name, nums in rows.items():
            lines.append(f"  {suite}/{name}: " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                                          for k, v in nums.items()))
    print("\n".join(lines))
