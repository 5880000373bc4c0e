"""From a config to a world and an agent, and one episode played to its end.

Shared by `navfusion-eval` (many episodes in worker processes) and `navfusion-video` (one
episode with pictures). The config is the Hydra one of `conf/eval.yaml` as a plain mapping:
`sim` and `noise` hold `WorldConfig` fields, `agent` the agent's name, thresholds and
`AgentConfig` fields; `split` and `seed` sit at the top level.

Episode k is schedule entry k of the world (`world.reset(seed=k)`; with an episode list, its
k-th entry) and the agent is reset with seed k, so an episode's result depends only on the
config and k, not on which process plays it or what it played before.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, fields
import math
from pathlib import Path
import time

from navfusion.agent import AgentConfig, make_agent, parse_agent_name
from navfusion.sim.categories import get_category_set
from navfusion.sim.world import ObjectNavWorld, WorldConfig

LEARNED = "learned"
# AgentConfig fields that must agree with the world's camera; `agent.config` may not set them.
_CAMERA_FIELDS = ("num_categories", "width", "height", "hfov_deg", "camera_height_m")


def world_config(cfg: Mapping) -> WorldConfig:
    """The WorldConfig of an eval config: `sim` and `noise` fields, `split` and `seed`.
    Unknown or clashing keys raise ValueError naming them."""
    sim, noise = dict(cfg["sim"]), dict(cfg["noise"])
    clash = sorted(set(sim) & set(noise))
    if clash:
        raise ValueError(f"keys {clash} are set in both sim and noise; noise fields belong in noise/")
    for group, d in (("sim", sim), ("noise", noise)):
        if "split" in d or "seed" in d:
            raise ValueError(f"{group} must not set split or seed; they are top-level keys of the eval config")
    return WorldConfig.from_dict({**sim, **noise, "split": cfg["split"], "seed": cfg["seed"]})


def agent_config(agent: Mapping, world: WorldConfig) -> AgentConfig:
    """AgentConfig from `agent.config` plus the camera and category count of `world`."""
    extra = dict(agent.get("config") or {})
    known = {f.name for f in fields(AgentConfig)}
    unknown = sorted(set(extra) - known)
    if unknown:
        raise ValueError(f"unknown agent.config keys {unknown}; expected some of {sorted(known - set(_CAMERA_FIELDS))}")
    fixed = sorted(set(extra) & set(_CAMERA_FIELDS))
    if fixed:
        raise ValueError(f"agent.config must not set {fixed}: they follow the world (sim.*, sim.category_set)")
    if "link_radius_m" in extra:
        extra["link_radius_m"] = tuple(extra["link_radius_m"])
    map_kwargs = dict(extra.pop("map_kwargs", None) or {})
    map_kwargs.setdefault("max_depth_m", world.max_depth)  # "no return" readings clear the view
    return AgentConfig(num_categories=get_category_set(world.category_set).num_categories,
                       width=world.width, height=world.height, hfov_deg=world.hfov_deg,
                       camera_height_m=world.camera_height, map_kwargs=map_kwargs, **extra)


def check_agent_name(name) -> str:
    """`name` if it names an agent the evaluation can run; ValueError otherwise."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"agent.name must be a non-empty string, got {name!r}")
    if name == LEARNED:
        return name
    explorer, identifier = parse_agent_name(name)  # raises on unknown names
    if "policy" in (explorer, identifier):
        raise ValueError(f"agent {name!r} has policy-driven parts that need a trained policy to drive them; "
                         f"use agent=learned checkpoint=PATH")
    return name


def build_agent(agent: Mapping, world: WorldConfig, seed: int = 0, checkpoint=None):
    """The agent an evaluation runs: a baseline by name (`navfusion.agent.make_agent`) or,
    for agent.name == "learned", the trained policies from `checkpoint`.

    The returned object has `reset(obs, seed)`, `act(obs) -> action` and `timings` (seconds
    per stage, cumulative); pictures also use the `ObjectNavAgent` state (`point_map`, `map`,
    `goal_e`, `goal_f`), found as the agent itself or its `pipeline` attribute.
    """
    name = check_agent_name(agent.get("name"))
    config = agent_config(agent, world)
    if name == LEARNED:
        return build_learned_agent(checkpoint, world, seed)
    return make_agent(name, config, seed=int(seed), threshold=float(agent.get("threshold", 0.85)),
                      goal_set=str(agent.get("goal_set", "corners4")),
                      threshold_set=str(agent.get("threshold_set", "paper")))


def build_learned_agent(checkpoint, world: WorldConfig, seed: int = 0):
    """The trained policies of a `navfusion-train` checkpoint playing in `world`
    (`navfusion.rl.learned.make_learned_agent`; the agent's observation sizes, goal and
    threshold sets come from the checkpoint)."""
    if checkpoint is None or str(checkpoint) == "":
        raise ValueError("agent=learned needs checkpoint=PATH (a policy checkpoint written by the trainer)")
    path = Path(str(checkpoint))
    if not path.is_file():
        raise ValueError(f"checkpoint {str(path)!r} is not a file")
    from navfusion.rl.learned import make_learned_agent

    return make_learned_agent(path, seed=int(seed), world_config=world)


def make_world(cfg: Mapping, episodes=None) -> ObjectNavWorld:
    """The world of an eval config, playing `episodes` (a list of Episode) if given."""
    return ObjectNavWorld(world_config(cfg), episodes=episodes)


def pipeline_of(agent):
    """The ObjectNavAgent inside `agent` (the agent itself for the baselines)."""
    return getattr(agent, "pipeline", agent)


def run_episode(world: ObjectNavWorld, agent, index: int,
                on_act: Callable | None = None, on_end: Callable | None = None) -> dict:
    """Play episode `index` to its end (STOP or max_steps); return its record.

    on_act(step, obs, action): after the agent chose `action` for observation `obs` (the
    agent has fused it), before the world moves. on_end(obs, info): once, at the end.

    The record (JSON-ready): index, episode_id, house (seed), category (name),
    target_category, geodesic_distance (m), metrics (success, spl, soft_spl, dts,
    path_length, shortest_path), steps, wall_s, timings_s (agent seconds per stage in this
    episode), and episode (the Episode as a dict).
    """
    t0 = time.perf_counter()
    obs = world.reset(seed=int(index))
    agent.reset(obs, seed=int(index))
    before = dict(agent.timings)
    done, info, step = False, {}, 0
    while not done:
        action = int(agent.act(obs))
        if on_act is not None:
            on_act(step, obs, action)
        obs, done, info = world.step(action)
        step += 1
    if on_end is not None:
        on_end(obs, info)
    ep = world.episode
    timings = {k: float(v - before.get(k, 0.0)) for k, v in agent.timings.items()}
    metrics = {k: float(v) for k, v in info["metrics"].items()}
    for k, v in metrics.items():
        if not math.isfinite(v):
            raise RuntimeError(f"episode {index} ({ep.episode_id}) ended with non-finite {k} = {v}")
    return {"index": int(index), "episode_id": ep.episode_id, "house": int(ep.house_seed),
            "category": ep.target_name, "target_category": int(ep.target_category),
            "geodesic_distance": float(ep.geodesic_distance), "metrics": metrics, "steps": int(obs["step"]),
            "wall_s": time.perf_counter() - t0, "timings_s": timings, "episode": asdict(ep)}
