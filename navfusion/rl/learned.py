"""The trained policies as an agent for evaluation: `make_learned_agent(checkpoint)`.

`LearnedAgent` plays exactly what `NavMacroEnv` trained: every `decision_interval` low-level
steps (from step 0) both heads act on the policy observation of the maps fused so far, the
actions go to `ObjectNavAgent.decide`, and the pipeline (Algorithm 1) plans the low-level
actions in between. The agent, the observation sizes and the goal and threshold sets come from
the checkpoint's config, so a policy always sees inputs shaped as in training.
"""
from __future__ import annotations

import os
from pathlib import Path
import time
import warnings

import torch
from tensordict import TensorDict

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from torchrl.envs.utils import ExplorationType, set_exploration_type

from navfusion.agent import make_agent
from navfusion.agent.goals import num_goals
from navfusion.agent.identification import THRESHOLD_SETS
from navfusion.rl.checkpoint import load_checkpoint
from navfusion.rl.env import agent_config_for, decision_seed, policy_inputs
from navfusion.rl.networks import ModelConfig, make_heads, make_policy
from navfusion.sim.categories import get_category_set
from navfusion.sim.world import WorldConfig

# AgentConfig fields that follow the world it plays in, not the training config.
_CAMERA_FIELDS = ("width", "height", "hfov_deg", "camera_height_m")


class LearnedAgent:
    """The learned exploration and identification policies driving an `ObjectNavAgent`.

    reset(obs, seed) starts an episode; act(obs) -> int is one low-level action. `pipeline` is
    the ObjectNavAgent (point map, 2D map, goals), `world_config` the WorldConfig the agent
    expects (the training world, or the one given), `config` its AgentConfig, `timings` the
    pipeline's seconds per stage plus "policy" (network inference).
    deterministic: act with each head's most likely action (True) or sample (False).
    """

    def __init__(self, heads, env_cfg: dict, world_config: WorldConfig, seed: int = 0,
                 device: str | torch.device = "cpu", deterministic: bool = True):
        self.world_config = world_config
        agent = {k: v for k, v in dict(env_cfg.get("agent", {})).items() if k not in _CAMERA_FIELDS}
        self.config = agent_config_for(world_config, agent)
        self.goal_set = env_cfg.get("goal_set", "corners4")
        self.threshold_set = env_cfg.get("threshold_set", "paper")
        self.map_size = int(env_cfg.get("map_size") or self.config.local_size)
        self.map_dtype = env_cfg.get("map_dtype", "uint8")  # as the env the heads were trained in
        self.pipeline = make_agent("policy+policy", self.config, seed=int(seed), goal_set=self.goal_set,
                                   threshold_set=self.threshold_set)
        self.device = torch.device(device)
        self.heads = heads.to(self.device).eval()
        self.policy = make_policy(self.heads)
        self.exploration = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
        self._seed, self._decisions = 0, 0

    @property
    def timings(self) -> dict:
        return self.pipeline.timings

    @property
    def counts(self) -> dict:
        return self.pipeline.counts

    def reset(self, obs: dict, seed: int = 0) -> None:
        """Start an episode from its first observation; `seed` seeds the point sampling (use
        the schedule entry, as NavMacroEnv does, to see the observations of training)."""
        self.pipeline.reset(obs, seed=int(seed))
        self._seed, self._decisions = int(seed), 0

    def act(self, obs: dict) -> int:
        """One low-level action for observation `obs` (a world observation dict)."""
        if self.pipeline.step % self.config.decision_interval == 0:
            t0 = time.perf_counter()
            po = policy_inputs(self.pipeline, self.map_size, decision_seed(self._seed, self._decisions),
                               self.map_dtype)
            td = TensorDict({"points": torch.from_numpy(po["points"])[None], "map": torch.from_numpy(po["map"])[None],
                             "extra": torch.from_numpy(po["extra"])[None],
                             "target": torch.tensor([po["target"]], dtype=torch.int64)}, batch_size=[1])
            with set_exploration_type(self.exploration), torch.no_grad():
                td = self.policy(td.to(self.device))
            self.pipeline.decide(explore_action=int(td.get(("explore", "action"))[0]),
                                 identify_action=int(td.get(("identify", "action"))[0]))
            self._decisions += 1
            self.pipeline.timings["policy"] += time.perf_counter() - t0
        return self.pipeline.act(obs)


def make_learned_agent(checkpoint_path: str | os.PathLike, seed: int = 0, device: str | torch.device = "cpu",
                       world_config: WorldConfig | None = None, deterministic: bool = True,
                       torch_threads: int | None = 1) -> LearnedAgent:
    """The agent of a `navfusion-train` checkpoint.

    world_config: the world it will play in; None = the training world of the checkpoint
    (`agent.world_config`). Its camera may differ from training (the agent follows it), its
    category set may not (the networks' inputs depend on it). torch_threads: sets
    `torch.set_num_threads` for this process (None leaves it): one decision is a batch of one,
    which one thread runs fastest, and with every core busy (one agent per core) two threads
    made it ~50x slower on a 2-core machine. A corrupt checkpoint raises ValueError (see
    `load_checkpoint`).
    """
    if torch_threads is not None:
        if isinstance(torch_threads, bool) or not isinstance(torch_threads, int) or torch_threads < 1:
            raise ValueError(f"torch_threads must be a positive int or None, got {torch_threads!r}")
        torch.set_num_threads(torch_threads)
    path = Path(checkpoint_path)
    state = load_checkpoint(path, map_location="cpu", resumable=False)
    cfg = state["config"]
    try:
        env_cfg, model_cfg = dict(cfg["env"]), dict(cfg["model"])
        trained_world = WorldConfig.from_dict(dict(env_cfg["world"]))
    except (KeyError, TypeError) as e:
        raise ValueError(f"{path}: checkpoint config lacks env.world / model ({e})") from None
    if world_config is None:
        world_config = trained_world
    elif not isinstance(world_config, WorldConfig):
        raise TypeError(f"world_config must be a WorldConfig or None, got {type(world_config).__name__}")
    elif world_config.category_set != trained_world.category_set:
        raise ValueError(f"{path}: the policies were trained on category set {trained_world.category_set!r}, "
                         f"the world uses {world_config.category_set!r}")
    M = get_category_set(trained_world.category_set).num_categories
    heads = make_heads(M, num_goals(env_cfg.get("goal_set", "corners4")),
                       len(THRESHOLD_SETS[env_cfg.get("threshold_set", "paper")]), ModelConfig(**model_cfg))
    try:
        heads.load_state_dict(state["model"])
    except (RuntimeError, KeyError) as e:
        raise ValueError(f"{path}: model weights do not fit the networks of its config ({str(e).splitlines()[0]})") from None
    return LearnedAgent(heads, env_cfg, world_config, seed=seed, device=device, deterministic=deterministic)
