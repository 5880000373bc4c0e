"""Fusion throughput on the generated indoor stream (one core), core vs the numpy + cKDTree peer.

    OPENBLAS_NUM_THREADS=1 python -m pytest benchmarks/bench_fusion.py --benchmark-only -s

Workload (issue: fusion core): 2000 frames x 512 points, M = 21, ~130k final points, through
`integrate`, with `consistency` and `sample(4096)` read every 25 frames. Reported: frames/s,
points/s, bytes per point; the same stream through the peer in the same run, and the ratio.
"""
from __future__ import annotations

import time

import pytest

from navfusion import PointMap
from navfusion.synthetic import StreamConfig, generate_frames
from peer_ckdtree import CKDTreePointMap

EVERY = 25
M = 21


@pytest.fixture(scope="module")
def frames():
    return generate_frames(StreamConfig(frames=2000, points_per_frame=512, num_classes=M))


def run_stream(m, frames, read_every=EVERY):
    for t, f in enumerate(frames):
        m.integrate(f.points, f.probs)
        if read_every and t % read_every == read_every - 1:
            m.consistency
            m.sample(4096, seed=t)
    return m


_times: dict[str, float] = {}


def _report(record, name, m, frames, seconds):
    n_pts = sum(len(f.points) for f in frames)
    _times[name] = seconds
    nums = dict(frames_per_s=len(frames) / seconds, points_per_s=n_pts / seconds,
                final_points=len(m), bytes_per_point=m.nbytes / len(m))
    if name != "peer_ckdtree" and "peer_ckdtree" in _times:
        nums["ratio_to_peer"] = _times["peer_ckdtree"] / seconds
    record("fusion", name, **nums)


def test_peer_ckdtree(benchmark, frames, record):
    """numpy + scipy cKDTree with the same semantics (run first so the ratios can be formed)."""
    benchmark.group = "fusion-stream"
    t0 = time.perf_counter()
    m = benchmark.pedantic(lambda: run_stream(CKDTreePointMap(M), frames), rounds=1, iterations=1)
    _report(record, "peer_ckdtree", m, frames, time.perf_counter() - t0)


def test_core_stream(benchmark, frames, record):
    """PointMap: integrate every frame, consistency + sample(4096) every 25 frames."""
    benchmark.group = "fusion-stream"
    m = benchmark.pedantic(lambda: run_stream(PointMap(M), frames), rounds=3, iterations=1)
    _report(record, "core_stream", m, frames, benchmark.stats.stats.min)


def test_core_integrate_only(benchmark, frames, record):
    benchmark.group = "fusion-integrate"
    m = benchmark.pedantic(lambda: run_stream(PointMap(M), frames, read_every=0), rounds=3, iterations=1)
    _report(record, "core_integrate_only", m, frames, benchmark.stats.stats.min)


def test_core_float_blocks_015(benchmark, frames, record):
    """The same workload with 15 cm blocks (the other exact layout the paper's text allows)."""
    benchmark.group = "fusion-stream"
    m = benchmark.pedantic(lambda: run_stream(PointMap(M, block_size=0.15), frames), rounds=3, iterations=1)
    _report(record, "core_stream_block15cm", m, frames, benchmark.stats.stats.min)


def test_refresh_and_sample(benchmark, frames, record):
    """One consistency refresh + sample(4096) after 25 new frames on a ~100k-point map."""
    benchmark.group = "fusion-read"
    m = run_stream(PointMap(M), frames[:1500], read_every=0)
    m.consistency
    chunks = iter(range(1500, 2000, EVERY))

    def setup():
        t = next(chunks)
        for f in frames[t:t + EVERY]:
            m.integrate(f.points, f.probs)
        return (), {}

    benchmark.pedantic(lambda: (m.consistency, m.sample(4096, seed=1)), setup=setup, rounds=20, iterations=1)
    record("fusion", "refresh_and_sample", ms=benchmark.stats.stats.median * 1e3, map_points=len(m))
