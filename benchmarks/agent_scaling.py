"""How the bare agent pipeline scales over processes: the peer of the collector scaling in
`bench_collect.py --scaling` (no TorchRL, no torch, no policy), so the two together separate
what the machine loses when all its cores are busy from what collection adds.

    OPENBLAS_NUM_THREADS=1 python benchmarks/agent_scaling.py --workers 1,8,16
    OPENBLAS_NUM_THREADS=1 python benchmarks/agent_scaling.py --workers 1,16 --peer 1500   # the collector's peer

Each of k processes plays the same `--episodes` val episodes with the `corners` agent
and the noisy predictor at 160x120, capped at 300 steps; steps/s counts agent.act +
world.step, not world.reset (house building). All processes start together (a barrier) and
the aggregate rate is the total steps over the slowest process's time. Each line is followed by
the mean milliseconds per step of each stage (the world's step, then the agent's stages), which
shows which stage slows down when all cores are busy.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time


def peer_worker(index: int, frames: int, barrier, out) -> None:
    """The collector scaling's own peer: `bench_collect.py`'s plain loop (the "policy+policy"
    agent with random goals and thresholds every 25 steps, the policy observation computed at
    every decision, laptop sizes, train houses), without TorchRL or torch."""
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    import sys

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_collect import env_config, peer_steps_per_s

    barrier.wait()
    r = peer_steps_per_s(env_config(1024, 60, split="train"), frames)
    out.put((r["frames"], r["seconds"], r["seconds"], {}))


def worker(index: int, episodes: int, barrier, out) -> None:
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    from navfusion.agent import AgentConfig, make_agent
    from navfusion.sim.world import ObjectNavWorld, WorldConfig

    world = ObjectNavWorld(WorldConfig(split="val", width=160, height=120, predictor="noisy", max_steps=300))
    agent = make_agent("corners", AgentConfig(num_categories=21, width=160, height=120))
    world.reset(seed=0)  # the first house outside the timing
    barrier.wait()
    steps, spent, world_s = 0, 0.0, 0.0
    agent.timings.clear()
    t_start = time.perf_counter()
    for ep in range(episodes):
        obs = world.reset(seed=ep)  # every process plays the same episodes
        t = time.perf_counter()
        agent.reset(obs, seed=ep)
        done = False
        while not done:
            action = agent.act(obs)
            t_world = time.perf_counter()
            obs, done, _ = world.step(action)
            world_s += time.perf_counter() - t_world
            steps += 1
        spent += time.perf_counter() - t
    stages = {"world": world_s, **agent.timings}
    out.put((steps, spent, time.perf_counter() - t_start, {k: v / steps * 1e3 for k, v in stages.items()}))
    world.close()


def run(k: int, episodes: int, peer_frames: int = 0) -> dict:
    ctx = mp.get_context("spawn")
    barrier, out = ctx.Barrier(k), ctx.Queue()
    target, arg = (peer_worker, peer_frames) if peer_frames else (worker, episodes)
    procs = [ctx.Process(target=target, args=(i, arg, barrier, out)) for i in range(k)]
    for p in procs:
        p.start()
    results = [out.get() for _ in procs]
    for p in procs:
        p.join()
    steps = sum(r[0] for r in results)
    per_worker = [r[0] / r[1] for r in results]
    stages = {name: sum(r[3].get(name, 0.0) for r in results) / k for name in results[0][3]}  # none for the peer
    return {"k": k, "steps": steps, "steps_per_s": steps / max(r[1] for r in results),
            "per_worker_mean": sum(per_worker) / k, "stage_ms": stages}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--workers", default="1,2", help="comma-separated process counts")
    p.add_argument("--episodes", type=int, default=3, help="episodes per process")
    p.add_argument("--peer", type=int, default=0, metavar="FRAMES",
                   help="instead: bench_collect.py's peer loop (random goals, laptop sizes) for FRAMES steps per process")
    args = p.parse_args()
    base = None
    for k in (int(v) for v in args.workers.split(",")):
        r = run(k, args.episodes, args.peer)
        base = base or r["per_worker_mean"]
        print(f"k={k:3d}  {r['steps_per_s']:8.1f} steps/s (over the slowest worker)  "
              f"{r['per_worker_mean']:6.1f} per worker  efficiency {r['per_worker_mean'] / base:5.2f}", flush=True)
        if r["stage_ms"]:
            print("       ms per step: " + "  ".join(f"{n} {v:.3f}" for n, v in r["stage_ms"].items()), flush=True)


if __name__ == "__main__":
    main()
