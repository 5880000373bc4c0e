"""The macro-step ObjectNav environment the two policies are trained in (paper Sec. 3.3-3.5).

One `NavMacroEnv.step` is one *decision step*: the exploration action picks the goal g_e, the
identification action picks the threshold tau, and the agent of Algorithm 1 then runs up to
`decision_interval` (25) low-level steps with both held, stopping early when the episode ends.
GAE and PPO therefore see decision points only, and TorchRL's per-step overhead is paid once per
25 simulator steps.

Each of the N worlds (`batch_size=[N]`) is an `ObjectNavWorld` driven by an `ObjectNavAgent`
("policy+policy"). World i of worker w (of W workers with N worlds each) plays houses
w*N + i, w*N + i + W*N, ... of the split, so no two worlds share a house.

Keys (all leading dims (N,)):
    points        (N, K, 3 + M + 1) float32  fused points: xyz relative to the agent, M category
                                              probabilities, consistency; zero rows pad
    map           (N, 2 + M, S, S) uint8     egocentric 2D map, max-pooled from 240 to S, as
                                              round(255 * value) (map_dtype "float32": the values)
    extra         (N, 5) float32             x / 10, y / 10, sin, cos heading, step / 500
    target        (N,) int64                 goal category
    ("explore", "action")  (N,) int64 in [0, num_goals)
    ("identify", "action") (N,) int64 in [0, num_thresholds)
    ("explore", "reward"), ("identify", "reward")  (N, 1) float32
    done, terminated, truncated  (N, 1) bool: terminated = the agent called STOP,
                                  truncated = the 500-step limit
    low_level_steps  (N, 1) int64        simulator steps taken by this decision step
    ("episode", k)   (N, 1) float32      k in success, spl, soft_spl, dts of the episode that
                                          ended here; only meaningful where done

Decisions see the maps as fused before the current frame: the agent fuses a frame inside
`act`, after the decision of that step (so the first decision of an episode sees empty maps).
"""
from __future__ import annotations

from dataclasses import dataclass, fields
import math

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from navfusion.agent import AgentConfig, make_agent
from navfusion.agent.goals import num_goals
from navfusion.agent.identification import THRESHOLD_SETS
from navfusion.planning import STOP
from navfusion.rl import profiling
from navfusion.rl.startup import trace_startup
from navfusion.sim.categories import get_category_set
from navfusion.sim.world import ObjectNavWorld, WorldConfig

HEADS = ("explore", "identify")
EPISODE_METRICS = ("success", "spl", "soft_spl", "dts")


@dataclass
class RewardConfig:
    """Per-decision-step rewards of the two heads.

    Rewards are positive for what is wanted, so the slack is *negative*: the paper's
    "slack reward 1e-2" is read as -0.01 per decision step (a cost of time, as in Habitat's
    ObjectNav reward), the release's as -1e-4 per low-level step.

        explore  = success * 1[success] + slack_per_decision + slack_per_step * steps
                   + per_inserted_point * (new points fused) + per_explored_m2 * (new m^2)
        identify = success * 1[success] + slack_per_decision + slack_per_step * steps
                   [+ the two exploration terms when identify_gets_exploration]

    The paper: success 2.5, slack_per_decision -1e-2, per_inserted_point 1e-3. The release:
    one reward for both heads, success 2.5, slack_per_step -1e-4, per_explored_m2 0.02.
    """

    success: float = 2.5
    slack_per_decision: float = -1e-2
    slack_per_step: float = 0.0
    per_inserted_point: float = 1e-3
    per_explored_m2: float = 0.0
    identify_gets_exploration: bool = False

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "identify_gets_exploration":
                if not isinstance(v, bool):
                    raise TypeError(f"RewardConfig.identify_gets_exploration must be a bool, got {v!r}")
            elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"RewardConfig.{f.name} must be a finite number, got {v!r}")

    @classmethod
    def paper(cls) -> "RewardConfig":
        return cls()

    @classmethod
    def release(cls) -> "RewardConfig":
        return cls(success=2.5, slack_per_decision=0.0, slack_per_step=-1e-4, per_inserted_point=0.0,
                   per_explored_m2=0.02, identify_gets_exploration=True)

    def rewards(self, success: bool, steps: int, inserted_points: int, explored_m2: float) -> tuple[float, float]:
        """(explore, identify) rewards of one decision step."""
        common = self.success * float(success) + self.slack_per_decision + self.slack_per_step * steps
        exploration = self.per_inserted_point * inserted_points + self.per_explored_m2 * explored_m2
        return common + exploration, common + (exploration if self.identify_gets_exploration else 0.0)


def downsample_map(window: np.ndarray, size: int) -> np.ndarray:
    """(C, L, L) -> (C, size, size) by max-pooling over (L / size)^2 cells, so that an obstacle
    or an object of one cell stays visible. size must divide L."""
    if window.ndim != 3 or window.shape[1] != window.shape[2]:
        raise ValueError(f"window must be (C, L, L), got shape {window.shape}")
    c, L, _ = window.shape
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1 or L % size:
        raise ValueError(f"size must be a positive int dividing L={L}, got {size!r}")
    if size == L:
        return window
    f = L // size
    # The max over each f x f block as 2 (f - 1) elementwise maxima of strided views: ~12x
    # faster than window.reshape(c, size, f, size, f).max(axis=(2, 4)) for (23, 240, 240) -> 60
    # (1.1 against 13.6 ms), with the same values.
    rows = window.reshape(c, L, size, f)
    cols = rows[..., 0].copy()  # (c, L, size): the max over each row's f cells
    for k in range(1, f):
        np.maximum(cols, rows[..., k], out=cols)
    blocks = cols.reshape(c, size, f, size)
    out = blocks[:, :, 0].copy()  # (c, size, size): the max over each block's f rows
    for k in range(1, f):
        np.maximum(out, blocks[:, :, k], out=out)
    return out


MAP_DTYPES = {"uint8": np.uint8, "float32": np.float32}


def map_numpy_dtype(map_dtype: str):
    """The numpy dtype of a policy-map dtype name ("uint8" or "float32"); ValueError otherwise."""
    if map_dtype not in MAP_DTYPES:
        raise ValueError(f"map_dtype must be one of {list(MAP_DTYPES)}, got {map_dtype!r}")
    return MAP_DTYPES[map_dtype]


def policy_inputs(agent, map_size: int, seed: int, map_dtype: str = "uint8") -> dict:
    """The agent's policy observation with its map max-pooled to map_size (see the keys above).
    map_dtype "uint8" quantises the map to round(255 * value) before pooling (the same as
    pooling first: rounding is monotone): a quarter of the bytes to copy, send and store."""
    po = agent.policy_observation(seed=seed, map_dtype=map_numpy_dtype(map_dtype))
    po["map"] = downsample_map(po["map"], map_size)
    return po


def decision_seed(episode_seed: int, decision: int) -> int:
    """Seed of the point sample of one decision, so that observations are reproducible."""
    return int(episode_seed) * 1024 + int(decision) % 1024


class NavMacroEnv(EnvBase):
    """N ObjectNav episodes stepped one decision at a time (see the module docstring).

    world_config: the low-level world (width/height must match agent_config's camera).
    agent_config: the agent pipeline (num_categories must match the world's category set).
    num_worlds: N. goal_set: exploration goals ("corners4": 4 actions, "release8": 8).
    threshold_set: identification thresholds ("paper": 10 actions, "release": 11).
    reward: RewardConfig. map_size: side S of the policy's 2D map (divides local_size;
    None = local_size). map_dtype: "uint8" (default) or "float32", see the keys above.
    worker, num_workers: this env's share of the houses when several
    envs run side by side (collector workers). seed: first schedule entry of every world.
    """

    def __init__(self, world_config: WorldConfig, agent_config: AgentConfig, num_worlds: int = 1, *,
                 goal_set: str = "corners4", threshold_set: str = "paper", reward: RewardConfig | None = None,
                 map_size: int | None = None, map_dtype: str = "uint8", worker: int = 0, num_workers: int = 1,
                 seed: int = 0):
        if not isinstance(world_config, WorldConfig):
            raise TypeError(f"world_config must be a WorldConfig, got {type(world_config).__name__}")
        if not isinstance(agent_config, AgentConfig):
            raise TypeError(f"agent_config must be an AgentConfig, got {type(agent_config).__name__}")
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, int) or num_worlds < 1:
            raise ValueError(f"num_worlds must be an int >= 1, got {num_worlds!r}")
        if not (isinstance(num_workers, int) and num_workers >= 1 and isinstance(worker, int)
                and 0 <= worker < num_workers):
            raise ValueError(f"need 0 <= worker < num_workers, got worker={worker!r}, num_workers={num_workers!r}")
        categories = get_category_set(world_config.category_set)
        M = categories.num_categories
        if agent_config.num_categories != M:
            raise ValueError(f"agent_config.num_categories={agent_config.num_categories} but the world's "
                             f"category set {world_config.category_set!r} has {M}")
        agent_camera = (agent_config.width, agent_config.height, agent_config.hfov_deg)
        world_camera = (world_config.width, world_config.height, world_config.hfov_deg)
        if agent_camera != world_camera:
            raise ValueError(f"agent camera (width, height, hfov_deg) {agent_camera} differs from the world's "
                             f"{world_camera}")
        if threshold_set not in THRESHOLD_SETS:
            raise ValueError(f"unknown threshold set {threshold_set!r}; expected one of {list(THRESHOLD_SETS)}")
        L = agent_config.local_size
        map_size = L if map_size is None else map_size
        if isinstance(map_size, bool) or not isinstance(map_size, int) or map_size < 1 or L % map_size:
            raise ValueError(f"map_size must be a positive int dividing local_size={L}, got {map_size!r}")
        map_numpy_dtype(map_dtype)  # refuses an unknown name before anything is built
        super().__init__(device="cpu", batch_size=torch.Size([num_worlds]))

        self.world_config, self.agent_config = world_config, agent_config
        self.num_worlds, self.num_categories = num_worlds, M
        self.goal_set, self.threshold_set = goal_set, threshold_set
        self.num_explore_actions = num_goals(goal_set)
        self.num_identify_actions = len(THRESHOLD_SETS[threshold_set])
        self.reward_config = reward if reward is not None else RewardConfig.paper()
        if not isinstance(self.reward_config, RewardConfig):
            raise TypeError(f"reward must be a RewardConfig, got {type(self.reward_config).__name__}")
        self.map_size, self.map_dtype = map_size, map_dtype
        stride = num_workers * num_worlds
        self.worlds = [ObjectNavWorld(world_config, house_offset=worker * num_worlds + i, house_stride=stride)
                       for i in range(num_worlds)]
        self.agents = [make_agent("policy+policy", agent_config, seed=worker * num_worlds + i,
                                  goal_set=goal_set, threshold_set=threshold_set) for i in range(num_worlds)]
        self._obs = [None] * num_worlds            # the world's latest (not yet fused) observation
        self._policy_obs = [None] * num_worlds     # what the policies saw last, per world
        self._entry = np.zeros(num_worlds, np.int64)      # schedule entry being played
        self._decisions = np.zeros(num_worlds, np.int64)  # decision steps in this episode
        self._next_entry = np.zeros(num_worlds, np.int64)
        self._houses = [worker * num_worlds + i for i in range(num_worlds)]  # first house offsets
        self._reset_once = False
        self._make_specs()
        self._set_seed(seed)

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        N, M = self.num_worlds, self.num_categories
        K, S = self.agent_config.observation_points, self.map_size
        f32 = torch.float32
        self.observation_spec = Composite(
            points=Unbounded((N, K, 3 + M + 1), dtype=f32),
            map=(Bounded(0, 255, (N, 2 + M, S, S), dtype=torch.uint8) if self.map_dtype == "uint8"
                 else Unbounded((N, 2 + M, S, S), dtype=f32)),
            extra=Unbounded((N, 5), dtype=f32),
            target=Categorical(M, shape=(N,), dtype=torch.int64),
            low_level_steps=Unbounded((N, 1), dtype=torch.int64),
            episode=Composite({k: Unbounded((N, 1), dtype=f32) for k in EPISODE_METRICS}, shape=(N,)),
            shape=(N,))
        self.action_spec = Composite(
            explore=Composite(action=Categorical(self.num_explore_actions, shape=(N,), dtype=torch.int64), shape=(N,)),
            identify=Composite(action=Categorical(self.num_identify_actions, shape=(N,), dtype=torch.int64), shape=(N,)),
            shape=(N,))
        self.reward_spec = Composite({h: Composite(reward=Unbounded((N, 1), dtype=f32), shape=(N,)) for h in HEADS},
                                     shape=(N,))
        self.done_spec = Composite({k: Categorical(2, shape=(N, 1), dtype=torch.bool)
                                    for k in ("done", "terminated", "truncated")}, shape=(N,))

    # ------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        """World i's next episodes are schedule entries seed, seed + 1, ... of its houses."""
        seed = 0 if seed is None else int(seed)
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        self._next_entry[:] = seed % (2 ** 40)  # seed_generator's seeds are huge; entries wrap anyway

    # ------------------------------------------------------------------ episodes
    def _start_episode(self, i: int) -> None:
        entry = int(self._next_entry[i])
        self._next_entry[i] += 1
        obs = self.worlds[i].reset(seed=entry)
        self.agents[i].reset(obs, seed=entry)
        self._obs[i], self._entry[i], self._decisions[i] = obs, entry, 0

    def _observe(self, i: int) -> dict:
        po = policy_inputs(self.agents[i], self.map_size, decision_seed(self._entry[i], self._decisions[i]),
                           self.map_dtype)
        self._policy_obs[i] = po
        return po

    def _observation_td(self) -> dict:
        po = self._policy_obs
        return {
            "points": torch.from_numpy(np.stack([p["points"] for p in po])),
            "map": torch.from_numpy(np.stack([p["map"] for p in po])),
            "extra": torch.from_numpy(np.stack([p["extra"] for p in po])),
            "target": torch.tensor([p["target"] for p in po], dtype=torch.int64),
        }

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        N = self.num_worlds
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(N).cpu().numpy()
        else:
            mask = np.ones(N, bool)
        for i in np.flatnonzero(mask):
            self._start_episode(int(i))
            self._observe(int(i))
        if not self._reset_once:
            self._reset_once = True
            trace_startup(f"env of houses {self._houses}: first reset done")
        out = self._observation_td()
        zeros = torch.zeros((N, 1))
        out.update({"low_level_steps": torch.zeros((N, 1), dtype=torch.int64),
                    "episode": TensorDict({k: zeros.clone() for k in EPISODE_METRICS}, batch_size=[N]),
                    **{k: torch.zeros((N, 1), dtype=torch.bool) for k in ("done", "terminated", "truncated")}})
        return TensorDict(out, batch_size=[N])

    def _macro_step(self, i: int, explore_action: int, identify_action: int) -> tuple:
        """Up to decision_interval low-level steps of world i with the goals held."""
        world, agent = self.worlds[i], self.agents[i]
        if world.done:
            raise RuntimeError(f"world {i} stepped after its episode ended; reset it first (td['_reset'])")
        agent.decide(explore_action=explore_action, identify_action=identify_action)
        obs, done, info, steps, action = self._obs[i], False, {}, 0, None
        while steps < self.agent_config.decision_interval and not done:
            action = agent.act(obs)
            obs, done, info = world.step(action)
            steps += 1
        self._obs[i] = obs
        self._decisions[i] += 1
        metrics = info.get("metrics", {}) if done else {}
        success = bool(metrics.get("success", 0.0))
        r_e, r_i = self.reward_config.rewards(success, steps, agent.inserted_points, agent.explored_m2)
        terminated = done and action == STOP
        return r_e, r_i, done, terminated, steps, metrics

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        with profiling.section():  # an opt-in worker profile (navfusion.rl.profiling)
            return self._step_worlds(tensordict)

    def _step_worlds(self, tensordict: TensorDictBase) -> TensorDictBase:
        N = self.num_worlds
        a_e = tensordict.get(("explore", "action")).reshape(N).tolist()
        a_i = tensordict.get(("identify", "action")).reshape(N).tolist()
        rewards = np.zeros((2, N, 1), np.float32)
        flags = np.zeros((3, N, 1), bool)  # done, terminated, truncated
        steps = np.zeros((N, 1), np.int64)
        episode = np.zeros((len(EPISODE_METRICS), N, 1), np.float32)
        for i in range(N):
            r_e, r_i, done, terminated, n, metrics = self._macro_step(i, int(a_e[i]), int(a_i[i]))
            rewards[:, i, 0] = (r_e, r_i)
            flags[:, i, 0] = (done, terminated, done and not terminated)
            steps[i, 0] = n
            for j, k in enumerate(EPISODE_METRICS):
                episode[j, i, 0] = metrics.get(k, 0.0)
            self._observe(i)
        out = self._observation_td()
        out.update({
            "explore": {"reward": torch.from_numpy(rewards[0])},
            "identify": {"reward": torch.from_numpy(rewards[1])},
            "done": torch.from_numpy(flags[0]), "terminated": torch.from_numpy(flags[1]),
            "truncated": torch.from_numpy(flags[2]),
            "low_level_steps": torch.from_numpy(steps),
            "episode": TensorDict({k: torch.from_numpy(episode[j]) for j, k in enumerate(EPISODE_METRICS)},
                                  batch_size=[N]),
        })
        return TensorDict(out, batch_size=[N])

    def close(self, *, raise_if_closed: bool = True) -> None:
        for w in getattr(self, "worlds", ()):
            w.close()
        super().close(raise_if_closed=raise_if_closed)


# ---------------------------------------------------------------------- from a config
PRESETS = {
    "paper": {"goal_set": "corners4", "threshold_set": "paper", "reward": "paper"},
    "release": {"goal_set": "release8", "threshold_set": "release", "reward": "release"},
}


def reward_from_config(reward) -> RewardConfig:
    """A RewardConfig from a preset name ("paper", "release") or a mapping of its fields."""
    if isinstance(reward, RewardConfig):
        return reward
    if isinstance(reward, str):
        if reward not in PRESETS:
            raise ValueError(f"unknown reward preset {reward!r}; expected one of {list(PRESETS)} or a mapping")
        return getattr(RewardConfig, reward)()
    known = {f.name for f in fields(RewardConfig)}
    unknown = sorted(set(reward) - known)
    if unknown:
        raise ValueError(f"unknown reward keys {unknown}; expected some of {sorted(known)}")
    return RewardConfig(**dict(reward))


def agent_config_for(world: WorldConfig, agent: dict) -> AgentConfig:
    """AgentConfig from `agent` (AgentConfig fields) with the camera, the category count and
    the 2D map's depth range taken from `world` unless given."""
    kwargs = dict(agent)
    known = {f.name for f in fields(AgentConfig)}
    bad = sorted(set(kwargs) - known)
    if bad:
        raise ValueError(f"unknown AgentConfig keys {bad}; expected some of {sorted(known)}")
    kwargs.setdefault("num_categories", get_category_set(world.category_set).num_categories)
    for key, value in (("width", world.width), ("height", world.height), ("hfov_deg", world.hfov_deg),
                       ("camera_height_m", world.camera_height)):
        kwargs.setdefault(key, value)
    # Depth readings at the sensor's range are "no return": they clear the view in the 2D map.
    kwargs["map_kwargs"] = {"max_depth_m": world.max_depth, **dict(kwargs.get("map_kwargs") or {})}
    if "link_radius_m" in kwargs:
        kwargs["link_radius_m"] = tuple(kwargs["link_radius_m"])
    return AgentConfig(**kwargs)


def make_env(env_cfg: dict, worker: int = 0, num_workers: int = 1) -> NavMacroEnv:
    """A NavMacroEnv from plain dicts (a resolved hydra `env` group):

        world: WorldConfig fields; agent: AgentConfig fields; num_worlds; goal_set;
        threshold_set; reward (preset name or RewardConfig fields); map_size; map_dtype; seed.

    Module-level and fed plain data so that collector worker processes can build it. The
    category count and camera size of the agent follow the world unless given."""
    cfg = dict(env_cfg)
    known = {"world", "agent", "num_worlds", "goal_set", "threshold_set", "reward", "map_size", "map_dtype", "seed"}
    unknown = sorted(set(cfg) - known)
    if unknown:
        raise ValueError(f"unknown env config keys {unknown}; expected some of {sorted(known)}")
    world = WorldConfig.from_dict(dict(cfg.get("world", {})))
    return NavMacroEnv(world, agent_config_for(world, cfg.get("agent", {})), int(cfg.get("num_worlds", 1)),
                       goal_set=cfg.get("goal_set", "corners4"), threshold_set=cfg.get("threshold_set", "paper"),
                       reward=reward_from_config(cfg.get("reward", "paper")), map_size=cfg.get("map_size"),
                       map_dtype=cfg.get("map_dtype", "uint8"), worker=worker, num_workers=num_workers, seed=int(cfg.get("seed", 0)))


def run_episodes(env: NavMacroEnv, policy, num_episodes: int, device: str | torch.device = "cpu") -> list[dict]:
    """Play `num_episodes` episodes with `policy` acting greedily (the mode of each head) and
    return their metrics (dicts of EPISODE_METRICS plus "frames", the low-level steps).
    Episodes are counted in the order they end; with one world that is the schedule order."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    if isinstance(num_episodes, bool) or not isinstance(num_episodes, int) or num_episodes < 1:
        raise ValueError(f"num_episodes must be a positive int, got {num_episodes!r}")
    results: list[dict] = []
    frames = torch.zeros(env.num_worlds, dtype=torch.int64)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        td = env.reset()
        while len(results) < num_episodes:
            td = policy(td.to(device)).to("cpu")
            td, td_next = env.step_and_maybe_reset(td)
            nxt = td.get("next")
            frames += nxt.get("low_level_steps").reshape(-1)
            for i in nxt.get("done").reshape(-1).nonzero().reshape(-1).tolist():
                results.append({**{k: float(nxt.get(("episode", k))[i]) for k in EPISODE_METRICS},
                                "frames": int(frames[i])})
                frames[i] = 0
            td = td_next
    return results[:num_episodes]
