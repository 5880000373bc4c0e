"""Fusion throughput on the generated indoor stream (one core), core vs the numpy + cKDTree peer.

    OPENBLAS_NUM_THREADS=1 python -m pytest benchmarks/bench_fusion.py --benchmark-only -s

Workload (issue: fusion core): 2000 frames x 512 points, M = 21, ~130k final points, through
`integrate`, with `consistency` and `sample(4096)` read every 25 frames. Reported: frames/s,
points/s, bytes per point; the same stream through the peer in the same run, and the ratio.

Second workload (`-k agent`): the agent's own input, 300 frames of a random walk in a val house
rendered at 160 x 120 with the noisy predictor (M = 22, background included), 512 valid pixels
per frame drawn and back-projected as `integrate_depth` does; about 30 % of its rows are new
points (13 % in the synthetic stream), so the link search weighs more.
"""
from __future__ import annotations

from collections import namedtuple
import time

import numpy as np
import pytest

from navfusion import PointMap
from navfusion.synthetic import StreamConfig, generate_frames
from peer_ckdtree import CKDTreePointMap

EVERY = 25
M = 21


@pytest.fixture(scope="module")
def frames():
    return generate_frames(StreamConfig(frames=2000, points_per_frame=512, num_classes=M))


AgentFrame = namedtuple("AgentFrame", "points probs")


@pytest.fixture(scope="module")
def agent_frames():
    """512 back-projected valid pixels (depth > 0 and finite) per frame of a random walk."""
    from navfusion.sim.world import ObjectNavWorld, WorldConfig

    world = ObjectNavWorld(WorldConfig(split="val", width=160, height=120, predictor="noisy"))
    fx, fy, cx, cy = world.intrinsics.as_array()
    rng = np.random.default_rng(0)
    obs, episode, frames = world.reset(seed=0), 0, []
    while len(frames) < 300:
        d, sem, T = obs["depth"], obs["semantic"], obs["camera_pose"].astype(np.float64)
        valid = np.flatnonzero((d > 0) & np.isfinite(d))
        if len(valid) >= 512:
            pick = rng.choice(valid, 512, replace=False)
            v, u = np.divmod(pick, d.shape[1])
            z = d.reshape(-1)[pick].astype(np.float64)
            cam = np.stack([(u - cx) / fx * z, (v - cy) / fy * z, z])
            pts = (T[:3, :3] @ cam + T[:3, 3:]).T.astype(np.float32)
            frames.append(AgentFrame(pts, np.ascontiguousarray(sem.reshape(-1, sem.shape[2])[pick])))
        obs, done, _ = world.step(int(rng.choice([1, 1, 1, 2, 3])))
        if done:
            episode += 1
            obs = world.reset(seed=episode)
    world.close()
    return frames


def run_stream(m, frames, read_every=EVERY):
    for t, f in enumerate(frames):
        m.integrate(f.points, f.probs)
        if read_every and t % read_every == read_every - 1:
            m.consistency
            m.sample(4096, seed=t)
    return m


_times: dict[str, float] = {}


def _report(record, name, m, frames, seconds, peer="peer_ckdtree"):
    n_pts = sum(len(f.points) for f in frames)
    _times[name] = seconds
    nums = dict(frames_per_s=len(frames) / seconds, points_per_s=n_pts / seconds,
                final_points=len(m), bytes_per_point=m.nbytes / len(m))
    if name != peer and peer in _times:
        nums["ratio_to_peer"] = _times[peer] / seconds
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


def test_peer_agent_stream(benchmark, agent_frames, record):
    benchmark.group = "fusion-agent"
    t0 = time.perf_counter()
    m = benchmark.pedantic(lambda: run_stream(CKDTreePointMap(agent_frames[0].probs.shape[1]), agent_frames),
                           rounds=1, iterations=1)
    _report(record, "peer_agent_stream", m, agent_frames, time.perf_counter() - t0, peer="peer_agent_stream")


def test_core_agent_stream(benchmark, agent_frames, record):
    """PointMap on the agent's input: integrate every frame, consistency + sample every 25."""
    benchmark.group = "fusion-agent"
    m = benchmark.pedantic(lambda: run_stream(PointMap(agent_frames[0].probs.shape[1]), agent_frames),
                           rounds=3, iterations=1)
    _report(record, "core_agent_stream", m, agent_frames, benchmark.stats.stats.min, peer="peer_agent_stream")
