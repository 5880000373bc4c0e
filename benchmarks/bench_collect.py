"""Speed of TorchRL collection in the macro-step env against the plain agent loop.

    OPENBLAS_NUM_THREADS=1 pytest benchmarks/bench_collect.py --benchmark-only -s
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_collect.py                 # one core: collector vs peer
    ... --split train --process                  # the same on train houses, and a 1-worker process collector
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_collect.py --scaling 1,2,4,8,16   # many cores
    ... --scaling 15 --points 4096 --map-size 240 --worlds 2 --policy-device cuda   # paper sizes, GPU policy
    ... --points 4096 --map-size 240 --split train --process --policy-device cuda   # one core, paper sizes, GPU policy

collect   low-level steps/s of `Collector(backend="direct")` over `NavMacroEnv` (one world,
          one thread, the untrained networks choosing both actions every 25 steps) next to
          the peer: the same agent pipeline ("policy+policy") and world in a plain Python
          loop with random actions and the same policy observation at every decision, on the
          same episodes. Target: the collector within 1.3x of the peer's steps/s.
scaling   steps/s of `Collector(backend="process", num_collectors=k)`, one world and one
          thread per worker, for each k (run it on a machine with >= k free cores); synchronous
          batches of 8 decisions per world (each waits for the slowest worker), or with
          --async each worker's batch as soon as it is ready.
Both use 160 x 120 frames, the noisy predictor and the laptop training config's observation
sizes (1024 points, 60 x 60 map) unless --points/--map-size say otherwise.
"""
from __future__ import annotations

import argparse
import os
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
warnings.filterwarnings("ignore", category=DeprecationWarning)

import numpy as np  # noqa: E402
import torch  # noqa: E402

from navfusion.agent import make_agent  # noqa: E402
from navfusion.rl.env import decision_seed, make_env, policy_inputs  # noqa: E402
from navfusion.rl.networks import make_heads, make_policy  # noqa: E402
from navfusion.rl.collect import make_collector  # noqa: E402
from navfusion.sim.world import ObjectNavWorld  # noqa: E402


def env_config(points: int = 1024, map_size: int = 60, num_worlds: int = 1, split: str = "val",
               map_dtype: str = "uint8") -> dict:
    return {"world": {"split": split, "width": 160, "height": 120, "predictor": "noisy", "max_steps": 500,
                      "episodes_per_house": 50, "semantic_format": "indexed", "rgb": False},
            "agent": {"observation_points": points}, "num_worlds": num_worlds, "map_size": map_size,
            "map_dtype": map_dtype, "seed": 0}


def peer_steps_per_s(env_cfg: dict, frames: int) -> dict:
    """The agent pipeline and world without TorchRL: random goals and thresholds every
    decision_interval steps, the policy observation computed as the env does."""
    env = make_env(env_cfg)  # for its configs only
    world, cfg = ObjectNavWorld(env.world_config), env.agent_config
    agent = make_agent("policy+policy", cfg, seed=0, goal_set=env.goal_set, threshold_set=env.threshold_set)
    rng = np.random.default_rng(0)
    world.reset(seed=0)  # builds the house cache outside the timing
    steps, entry, t0 = 0, 0, time.perf_counter()
    while steps < frames:
        obs = world.reset(seed=entry)
        agent.reset(obs, seed=entry)
        done, decision = False, 0
        while not done:
            if agent.step % cfg.decision_interval == 0:
                policy_inputs(agent, env.map_size, decision_seed(entry, decision), env.map_dtype)
                agent.decide(explore_action=int(rng.integers(env.num_explore_actions)),
                             identify_action=int(rng.integers(env.num_identify_actions)))
                decision += 1
            obs, done, _ = world.step(agent.act(obs))
            steps += 1
        entry += 1
    elapsed = time.perf_counter() - t0
    world.close()
    return {"frames": steps, "seconds": elapsed, "steps_per_s": steps / elapsed}


def collector_steps_per_s(env_cfg: dict, frames: int, backend: str = "direct", num_collectors: int = 1,
                          decisions_per_batch: int | None = None, policy_device: str = "cpu",
                          sync: bool = True) -> dict:
    """Low-level steps/s of a TorchRL Collector; the first batch (house generation, worker
    start-up) is not timed. sync=False: each batch is one worker's 8 decisions per world, as
    soon as it is ready (no waiting for the slowest worker)."""
    env = make_env(env_cfg)
    heads = make_heads(env.num_categories, env.num_explore_actions, env.num_identify_actions)
    env.close()
    per_batch = decisions_per_batch or 8 * (num_collectors if sync else 1) * env_cfg["num_worlds"]
    t_start = time.perf_counter()
    collector = make_collector({"backend": backend, "num_collectors": num_collectors, "sync": sync,
                                "decisions_per_batch": per_batch, "policy_device": policy_device},
                               env_cfg, make_policy(heads))
    steps, t0 = 0, None
    try:
        for data in collector:
            if t0 is None:
                t0 = time.perf_counter()  # the workers' start-up and first batch end here
                continue
            steps += int(data["next", "low_level_steps"].sum())
            if steps >= frames:
                break
    finally:
        collector.shutdown()
    elapsed = time.perf_counter() - t0
    return {"frames": steps, "seconds": elapsed, "steps_per_s": steps / elapsed, "startup_s": t0 - t_start}


def compare(frames: int = 1500, points: int = 1024, map_size: int = 60, split: str = "val",
            process: bool = False, map_dtype: str = "uint8", policy_device: str = "cpu") -> dict:
    """The direct collector against the peer on one core; with `process`, also a process
    collector with one worker (the same env in a worker process, the policy there too). Both
    run the policy on `policy_device` (cuda: the GPU machine's setting)."""
    torch.set_num_threads(1)  # per core: the policy's forward passes on the same core
    cfg = env_config(points, map_size, split=split, map_dtype=map_dtype)
    peer = peer_steps_per_s(cfg, frames)
    coll = collector_steps_per_s(cfg, frames, policy_device=policy_device)
    out = {"collector_steps_per_s": coll["steps_per_s"], "peer_steps_per_s": peer["steps_per_s"],
           "slowdown": peer["steps_per_s"] / coll["steps_per_s"], "frames": coll["frames"]}
    if process:
        out["process_steps_per_s"] = collector_steps_per_s(cfg, frames, backend="process",
                                                           policy_device=policy_device)["steps_per_s"]
        out["process_slowdown"] = peer["steps_per_s"] / out["process_steps_per_s"]
    return out


def scaling(ks, frames_per_worker: int = 600, points: int = 1024, map_size: int = 60,
            policy_device: str = "cpu", num_worlds: int = 1, sync: bool = True, map_dtype: str = "uint8") -> list[dict]:
    rows = []
    for k in ks:
        cfg = env_config(points, map_size, num_worlds=num_worlds, split="train", map_dtype=map_dtype)
        r = collector_steps_per_s(cfg, frames_per_worker * k, backend="process", num_collectors=k,
                                  policy_device=policy_device, sync=sync)
        rows.append({"k": k, "steps_per_s": r["steps_per_s"], "per_worker": r["steps_per_s"] / k,
                     "startup_s": r["startup_s"]})
        base = rows[0]["per_worker"]
        print(f"k={k:3d}  {r['steps_per_s']:8.1f} steps/s  {r['steps_per_s'] / k:6.1f} per worker  "
              f"efficiency {r['steps_per_s'] / k / base:5.2f}  ({'sync' if sync else 'async'}; "
              f"start-up and first batch {r['startup_s']:.1f} s)", flush=True)
    return rows


def test_collect_vs_agent_loop(benchmark, record):
    benchmark.group = "collect"
    r = benchmark.pedantic(compare, rounds=1, iterations=1)
    record("collect", "direct_vs_peer", **r)
    print(f"\ncollector {r['collector_steps_per_s']:.1f} steps/s, peer {r['peer_steps_per_s']:.1f} steps/s, "
          f"slowdown {r['slowdown']:.2f}x (target <= 1.3x)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int, default=1500, help="low-level steps timed per measurement")
    p.add_argument("--points", type=int, default=1024, help="observation points")
    p.add_argument("--map-size", type=int, default=60, help="side of the policy's map")
    p.add_argument("--map-dtype", default="uint8", choices=("uint8", "float32"), help="the policy map's dtype")
    p.add_argument("--scaling", type=str, default=None, help="comma-separated worker counts, e.g. 1,2,4,8,16")
    p.add_argument("--policy-device", default="cpu", help="where the collectors run the policy")
    p.add_argument("--worlds", type=int, default=1, help="worlds per worker (scaling only)")
    p.add_argument("--split", default="val", help="houses of the one-core comparison (scaling: train)")
    p.add_argument("--process", action="store_true", help="one-core comparison: also a 1-worker process collector")
    p.add_argument("--async", dest="sync", action="store_false",
                   help="scaling: asynchronous collection (each batch one worker's, no waiting for the slowest)")
    args = p.parse_args()
    if args.scaling:
        scaling([int(k) for k in args.scaling.split(",")], max(args.frames // 2, 200), args.points, args.map_size,
                args.policy_device, args.worlds, args.sync, args.map_dtype)
        return
    r = compare(args.frames, args.points, args.map_size, args.split, args.process, args.map_dtype, args.policy_device)
    if args.process:
        print(f"collector (process, 1 worker): {r['process_steps_per_s']:.1f} low-level steps/s, "
              f"slowdown {r['process_slowdown']:.2f}x")
    print(f"collector (direct, 1 thread): {r['collector_steps_per_s']:.1f} low-level steps/s\n"
          f"peer (agent + world loop):    {r['peer_steps_per_s']:.1f} low-level steps/s\n"
          f"slowdown {r['slowdown']:.2f}x (target <= 1.3x) over {r['frames']} frames")


if __name__ == "__main__":
    main()
