"""Full agent speed on one core at 160x120: world (render + motion + predictor) + fusion +
2D map + identification + planner, with a breakdown per stage.

    OPENBLAS_NUM_THREADS=1 pytest benchmarks/bench_agent.py --benchmark-only -s

Target (issue: agent): >= 250 low-level steps/s per core. `steps_per_s` counts the steps
(agent.act + world.step, and the agent's reset) but not `world.reset`, whose cost is mostly
building a new house (each of the EPISODES episodes here is in a new house, while an evaluation
plays 10 episodes per house); it is reported separately as `world_reset_s`, and
`steps_per_s_with_resets` includes it. The peer is the world alone (the same episodes, a fixed
action script), which bounds what the agent can reach.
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
    world_s = steps = reset_s = 0.0
    t0 = time.perf_counter()
    for ep in range(EPISODES):
        t = time.perf_counter()
        obs = world.reset(seed=ep)
        reset_s += time.perf_counter() - t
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
    return dict(steps=int(steps), steps_per_s=steps / (total - reset_s),
                steps_per_s_with_resets=steps / total, world_reset_s=reset_s / EPISODES,
                world_ms=world_s / steps * 1e3, **stages)


def run_world_only(predictor: str):
    world = ObjectNavWorld(WorldConfig(split="val", width=160, height=120, predictor=predictor,
                                       max_steps=MAX_STEPS))
    steps = reset_s = 0
    t0 = time.perf_counter()
    for ep in range(EPISODES):
        t = time.perf_counter()
        world.reset(seed=ep)
        reset_s += time.perf_counter() - t
        done = False
        while not done:
            _, done, _ = world.step(1 + steps % 3)  # forward, left, right: no STOP
            steps += 1
    total = time.perf_counter() - t0
    world.close()
    return dict(steps=steps, steps_per_s=steps / (total - reset_s), steps_per_s_with_resets=steps / total,
                world_reset_s=reset_s / EPISODES)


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
