"""Full agent speed on one core at 160x120: world (render + motion + predictor) + fusion +
2D map + identification + planner, with a breakdown per stage.

    OPENBLAS_NUM_THREADS=1 pytest benchmarks/bench_agent.py --benchmark-only -s

Target (issue: agent): >= 250 low-level steps/s per core. The peer is the world alone (the
same episodes, a fixed action script), which bounds what the agent can reach.
"""
from __future__ import annotations

import time

import pytest

from navfusion.agent import AgentConfig, make_agent
from navfusion.sim.world import ObjectNavWorld, WorldConfig

EPISODES = 4
MAX_STEPS = 300


def run_agent(name: str, predictor: str):
    world = ObjectNavWorld(WorldConfig(split="val", width=160, height=120, predictor=predictor,
                                       max_steps=MAX_STEPS))
    agent = make_agent(name, AgentConfig(num_categories=21, width=160, height=120))
    world_s = steps = 0.0
    t0 = time.perf_counter()
    for ep in range(EPISODES):
        obs = world.reset(seed=ep)
        agent.reset(obs, seed=ep)
        done = False
        while not done:
            a = agent.act(obs)
            t = time.perf_counter()
            obs, done, _ = world.step(a)
            world_s += time.perf_counter() - t
            steps += 1
    total = time.perf_counter() - t0
    world.close()
    stages = {f"{k}_ms": v / steps * 1e3 for k, v in agent.timings.items()}
    return dict(steps=int(steps), steps_per_s=steps / total, world_ms=world_s / steps * 1e3, **stages)


def run_world_only(predictor: str):
    world = ObjectNavWorld(WorldConfig(split="val", width=160, height=120, predictor=predictor,
                                       max_steps=MAX_STEPS))
    steps = 0
    t0 = time.perf_counter()
    for ep in range(EPISODES):
        world.reset(seed=ep)
        done = False
        while not done:
            _, done, _ = world.step(1 + steps % 3)  # forward, left, right: no STOP
            steps += 1
    total = time.perf_counter() - t0
    world.close()
    return dict(steps=steps, steps_per_s=steps / total)


@pytest.mark.parametrize("predictor", ["oracle", "noisy"])
def test_world_only(benchmark, record, predictor):
    benchmark.group = f"agent-{predictor}"
    r = benchmark.pedantic(run_world_only, args=(predictor,), rounds=1, iterations=1)
    record("agent", f"world_only_{predictor}", **r)


@pytest.mark.parametrize("predictor", ["oracle", "noisy"])
@pytest.mark.parametrize("name", ["corners", "fbe", "corners+fixed2d"])
def test_agent_steps(benchmark, record, name, predictor):
    benchmark.group = f"agent-{predictor}"
    r = benchmark.pedantic(run_agent, args=(name, predictor), rounds=1, iterations=1)
    record("agent", f"{name}_{predictor}", **r)
