"""The low-level ObjectNav world: houses, episodes, rendering, motion, noise and metrics.

`ObjectNavWorld` plays one episode at a time with Habitat's action set (STOP, MOVE_FORWARD,
TURN_LEFT, TURN_RIGHT; see `navfusion.sim.motion`). Its episodes follow a fixed schedule:
episode k of the schedule is episode k mod E of house k div E (E = episodes_per_house), houses
being `generate_house(house_seed(split, i))` (i modulo the split's size). `reset(seed=k)`
plays schedule entry k, so a seed always gives the same house, episode and observations;
`reset()` plays the next entry. The current house, its NavGrid, episodes, renderer and goal
regions are cached until the schedule moves to another house.

Observations (dict): rgb (H, W, 3) uint8 (None with rgb=False); depth (H, W) float32 metres (0 = invalid);
semantic (H, W, M + 1) float32 probabilities from the predictor (with
semantic_format="indexed" the same values as a `navfusion.probabilities.IndexedProbabilities`,
which the agent's fusion and map read without the dense image); pose (3,) float32
(x, y, heading) relative to the episode start (start = origin, x along the start heading, y
to its left, heading CCW), from odometry readings when pose_noise is on; camera_pose (4, 4)
float32 camera-to-episode-frame transform (OpenCV camera axes, episode frame z up with the
floor at z = 0) from the same reported pose, for back-projection; target (int) goal category
id; step (int) actions taken so far.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
import math
import zlib

import numpy as np

from navfusion.camera import Intrinsics, camera_to_world
from navfusion.sim.categories import get_category_set
from navfusion.sim.motion import AGENT_RADIUS_M, ACTUATION_NOISE, Action, AgentMotion, check_action, relative_pose
from navfusion.sim.noise import OdometryPose, make_depth_noise

RENDERERS = ("raster", "embree", "pybullet")
PREDICTORS = ("oracle", "noisy")
DEPTH_NOISES = ("none", "gaussian", "redwood")
SUCCESS_MODES = ("paper", "habitat")
SPLITS = ("train", "val", "test")


@dataclass
class WorldConfig:
    """Parameters of the low-level world (Habitat ObjectNav defaults).

    split: house split ("train", "val", "test"). category_set: "mp3d21" or "gibson6".
    width, height: camera pixels; hfov_deg: horizontal field of view; camera_height: metres.
    min_depth, max_depth: depth sensor range, metres. renderer: "raster" (C++ rasteriser, the
    default), "embree" (ray casting, the reference) or "pybullet".
    predictor: "oracle" or "noisy" (predictor_kwargs go to its constructor).
    rgb: render the colour image (False: obs["rgb"] is None; the agent and the predictor do
    not read it). semantic_format: obs["semantic"] as a "dense" (H, W, M + 1) array or "indexed"
    (`IndexedProbabilities`: one row per predictor piece and the row of each pixel; same values).
    depth_noise: "none", "gaussian" (Habitat intensity 0.2 × level on the sensor range) or
    "redwood" (noise multiplier = level); depth_noise_level: that level.
    actuation_noise: PyRobot noise multiplier (0 = exact motion), controller "ilqr" or
    "proportional". pose_noise: report odometry instead of the true pose (needs actuation
    noise; see navfusion.sim.noise). sliding: slide along walls on collision.
    max_steps: actions per episode. success_mode: "paper" (STOP within success_distance of a
    goal object) or "habitat" (STOP within 0.1 m of a view point). episodes_per_house: E.
    seed: base seed of the episode schedule and every random stream.
    """

    split: str = "train"
    category_set: str = "mp3d21"
    width: int = 640
    height: int = 480
    hfov_deg: float = 79.0
    camera_height: float = 0.88
    min_depth: float = 0.5
    max_depth: float = 5.0
    renderer: str = "raster"
    predictor: str = "oracle"
    predictor_kwargs: dict = field(default_factory=dict)
    rgb: bool = True
    semantic_format: str = "dense"
    depth_noise: str = "none"
    depth_noise_level: float = 1.0
    actuation_noise: float = 0.0
    controller: str = "ilqr"
    pose_noise: bool = False
    sliding: bool = True
    max_steps: int = 500
    success_mode: str = "paper"
    success_distance: float = 1.0
    episodes_per_house: int = 50
    seed: int = 0

    def __post_init__(self):
        choices = {"split": SPLITS, "renderer": RENDERERS, "predictor": PREDICTORS,
                   "semantic_format": ("dense", "indexed"),
                   "depth_noise": DEPTH_NOISES, "success_mode": SUCCESS_MODES,
                   "controller": tuple(ACTUATION_NOISE)}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"WorldConfig.{name}={getattr(self, name)!r} is unknown; expected one of {list(allowed)}")
        get_category_set(self.category_set)  # raises on unknown names
        for name in ("width", "height", "max_steps", "episodes_per_house"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
                raise ValueError(f"WorldConfig.{name} must be a positive int, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"WorldConfig.seed must be a non-negative int, got {self.seed!r}")
        positive = ("camera_height", "success_distance", "max_depth")
        non_negative = ("min_depth", "depth_noise_level", "actuation_noise")
        for name in positive + non_negative:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
                raise ValueError(f"WorldConfig.{name} must be a finite number, got {v!r}")
            if v < 0 or (name in positive and v == 0):
                raise ValueError(f"WorldConfig.{name} must be {'> 0' if name in positive else '>= 0'}, got {v}")
        if not 0.0 < self.hfov_deg < 180.0:
            raise ValueError(f"WorldConfig.hfov_deg must lie in (0, 180), got {self.hfov_deg}")
        if not self.min_depth < self.max_depth:
            raise ValueError(f"WorldConfig needs min_depth < max_depth, got {self.min_depth}, {self.max_depth}")
        if not isinstance(self.rgb, (bool, np.bool_)):
            raise TypeError(f"WorldConfig.rgb must be a bool, got {self.rgb!r}")
        if self.pose_noise and self.actuation_noise == 0:
            raise ValueError("WorldConfig.pose_noise=True needs actuation_noise > 0: noisy pose readings "
                             "are the gap between commanded and actual (noisy) motion")
        if not isinstance(self.predictor_kwargs, dict):
            raise TypeError(f"WorldConfig.predictor_kwargs must be a dict, got {type(self.predictor_kwargs).__name__}")
        if self.predictor == "oracle" and self.predictor_kwargs:
            raise ValueError(f"the oracle predictor takes no predictor_kwargs, got {sorted(self.predictor_kwargs)}")

    @classmethod
    def from_dict(cls, d: dict) -> "WorldConfig":
        """WorldConfig from a mapping (e.g. a hydra config); unknown keys -> ValueError."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown WorldConfig keys {unknown}; expected some of {sorted(known)}")
        return cls(**dict(d))


def _goal_key(category, mode, success_distance) -> tuple:
    """The key of a house's goal region: its category, success mode and success distance."""
    return int(category), str(mode), float(success_distance)


class _HouseCache:
    """Everything that depends only on the house: grid, episodes, renderer, motion, goals."""

    def __init__(self, config: WorldConfig, house, intrinsics: Intrinsics, category_set, episodes=None):
        from navfusion.sim.episodes import generate_episodes
        from navfusion.sim.navgrid import build_navgrid
        from navfusion.sim.predictor import make_predictor
        from navfusion.sim.render import make_renderer

        self.house = house
        self.grid = build_navgrid(house, agent_radius=AGENT_RADIUS_M)
        self._goals = {}  # (category, success mode, success distance) -> GoalRegion
        if episodes is None:  # generate_episodes mixes the house seed into config.seed
            regions = {}  # it computes every category's region: kept for the episodes' goals
            episodes = generate_episodes(house, self.grid, config.episodes_per_house, category_set,
                                         config.split, config.seed, mode=config.success_mode,
                                         success_distance=config.success_distance, regions=regions)
            self._goals = {_goal_key(r.category, r.mode, r.success_distance): r for r in regions.values()}
            if not episodes:
                raise RuntimeError(f"house {house.seed} admits no {category_set.name} episode")
        self.episodes = episodes
        self.renderer = make_renderer(config.renderer, house, intrinsics, category_set,
                                      min_depth=config.min_depth, max_depth=config.max_depth)
        self.motion = AgentMotion(self.grid, sliding=config.sliding, actuation_noise=config.actuation_noise,
                                  controller=config.controller)
        # the noisy predictor's persistent traits are per house
        kwargs = dict(config.predictor_kwargs)
        if config.predictor == "noisy":
            # Non-goal objects are then mistaken for what they resemble (a stool for a chair).
            kwargs.setdefault("instance_kinds", [o.kind for o in house.objects])
        self.predictor = make_predictor(config.predictor, category_set, seed=house.seed, **kwargs)
        self._category_set = category_set

    def goal(self, episode):
        """The GoalRegion of `episode` (its category, success mode and distance), cached."""
        from navfusion.sim.episodes import goal_region

        key = _goal_key(episode.target_category, episode.success_mode, episode.success_distance)
        region = self._goals.get(key)
        if region is None:
            region = self._goals[key] = goal_region(self.house, self.grid, episode.target_category,
                                                    self._category_set, episode.success_mode,
                                                    success_distance=episode.success_distance)
        return region

    def close(self):
        self.renderer.close()


class ObjectNavWorld:
    """One ObjectNav agent in the simulated houses (see the module docstring).

    config: WorldConfig. episodes: play these episodes in order instead of the generated
    schedule (schedule entry k is episodes[k mod len]); their houses are generated from
    `episode.house_seed`. house_offset, house_stride: this world plays houses offset,
    offset + stride, ... of the split (BatchWorld gives each world its own share).
    """

    def __init__(self, config: WorldConfig, episodes: list | None = None,
                 house_offset: int = 0, house_stride: int = 1):
        if not isinstance(config, WorldConfig):
            raise TypeError(f"config must be a WorldConfig, got {type(config).__name__}")
        if episodes is not None and len(episodes) == 0:
            raise ValueError("episodes must be None or a non-empty list")
        if house_offset < 0 or house_stride < 1:
            raise ValueError(f"need house_offset >= 0 and house_stride >= 1, got {house_offset}, {house_stride}")
        self.config = config
        self.category_set = get_category_set(config.category_set)
        self.intrinsics = Intrinsics.from_hfov(config.width, config.height, config.hfov_deg)
        self._episode_list = list(episodes) if episodes is not None else None
        for e in self._episode_list or ():
            self._check_episode(e)
        self._house_offset, self._house_stride = int(house_offset), int(house_stride)
        self._depth_noise = make_depth_noise(config.depth_noise, config.depth_noise_level,
                                             config.min_depth, config.max_depth)
        self._cache: _HouseCache | None = None
        self._cache_key = None
        self._next_entry = 0
        self._episode = None
        self._done = True
        self._obs = None

    # ------------------------------------------------------------------ schedule
    def _entry(self, k: int):
        """(house seed, episode or None, episode index) of schedule entry k."""
        from navfusion.sim.houses import SPLITS, house_seed

        if self._episode_list is not None:
            episode = self._episode_list[k % len(self._episode_list)]
            return episode.house_seed, episode, k % len(self._episode_list)
        E = self.config.episodes_per_house
        # A schedule longer than the split starts over with its first house.
        index = (self._house_offset + self._house_stride * (k // E)) % len(SPLITS[self.config.split])
        return house_seed(self.config.split, index), None, k % E

    def _house_cache(self, seed: int) -> _HouseCache:
        from navfusion.sim.houses import generate_house

        if self._cache_key != seed:
            if self._cache is not None:
                self._cache.close()
                self._cache = None
            episodes = None
            if self._episode_list is not None:  # the given episodes, not generated ones
                episodes = [e for e in self._episode_list if e.house_seed == seed]
            self._cache = _HouseCache(self.config, generate_house(seed), self.intrinsics,
                                      self.category_set, episodes)
            self._cache_key = seed
        return self._cache

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None = None, episode=None) -> dict:
        """Start an episode: schedule entry `seed` (an int >= 0), the given `episode` (outside
        the schedule), or the next schedule entry. Returns the first observation."""
        if seed is not None and episode is not None:
            raise ValueError("give reset() a seed or an episode, not both")
        if episode is not None:
            self._check_episode(episode)
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"reset seed must be a non-negative int (a schedule entry), got {seed!r}")
            k = int(seed)
        else:
            k = self._next_entry
        if episode is not None:  # played outside the schedule, which stays where it is
            cache = self._house_cache(episode.house_seed)
        else:
            house_seed_, fixed, index = self._entry(k)
            cache = self._house_cache(house_seed_)
            episode = fixed if fixed is not None else cache.episodes[index % len(cache.episodes)]
            self._next_entry = k + 1
        self._episode = episode
        # Streams keyed by the episode itself (however it was chosen), independent of each
        # other so that switching one noise on leaves the others unchanged.
        key = zlib.crc32(str(episode.episode_id).encode())
        streams = np.random.SeedSequence([self.config.seed, int(episode.house_seed), key]).spawn(3)
        self._rng_motion, self._rng_depth, self._rng_predictor = (np.random.default_rng(s) for s in streams)
        self._start = np.array([episode.start_position[0], episode.start_position[1], episode.start_heading],
                               dtype=np.float64)
        self._true = self._start.copy()
        self._odometry = OdometryPose(self._start) if self.config.pose_noise else None
        self._goal = cache.goal(episode)
        self._steps = 0
        self._path_length = 0.0
        self._done = False
        self._obs = self._observe()
        return self._obs

    def _check_episode(self, episode) -> None:
        if episode.category_set != self.category_set.name:
            raise ValueError(f"episode {episode.episode_id!r} targets category set {episode.category_set!r}, "
                             f"but the world uses {self.category_set.name!r}")
        if not 0 <= int(episode.target_category) < self.category_set.num_categories:
            raise ValueError(f"episode {episode.episode_id!r} has target_category {episode.target_category}, "
                             f"expected 0..{self.category_set.num_categories - 1}")

    def step(self, action) -> tuple[dict, bool, dict]:
        """Apply one action. Returns (obs, done, info); info has "collided" and, when the
        episode ends (STOP or max_steps), "metrics" (success, spl, soft_spl, dts, ...)."""
        action = check_action(action)  # raises before any state changes
        if self._done:
            raise RuntimeError("the episode is over (or was never started); call reset() first")
        cache = self._cache
        self._steps += 1
        info = {"collided": False}
        if action == Action.STOP:
            self._obs = dict(self._obs, step=self._steps)  # nothing moved: same view
            return self._obs, self._finish(stopped=True, info=info), info
        result = cache.motion.step(self._true, action, self._rng_motion)
        self._path_length += math.hypot(result.pose[0] - self._true[0], result.pose[1] - self._true[1])
        if self._odometry is not None:
            self._odometry.update(self._true, result.ideal_pose)
        self._true = result.pose
        info["collided"] = bool(result.collided)
        self._obs = self._observe()
        done = self._steps >= self.config.max_steps
        if done:
            self._finish(stopped=False, info=info)
        return self._obs, done, info

    def _finish(self, stopped: bool, info: dict) -> bool:
        from navfusion.sim.metrics import episode_metrics

        xy = self._true[:2]
        success = bool(stopped and self._goal.is_success(xy))
        info["metrics"] = episode_metrics(
            success=success, shortest_path=self._episode.geodesic_distance, path_length=self._path_length,
            start_distance=self._episode.geodesic_distance, final_distance=float(self._goal.distance_at(xy)))
        self._done = True
        return True

    def _observe(self) -> dict:
        cache = self._cache
        frame = cache.renderer.render(camera_to_world(self._true[0], self._true[1], self._true[2],
                                                      self.config.camera_height), rgb=self.config.rgb)
        depth = frame.depth
        if self._depth_noise is not None:
            depth = self._depth_noise(depth, self._rng_depth)
        if self.config.semantic_format == "indexed":
            semantic = cache.predictor.predict_indexed(frame, self._rng_predictor)
        else:
            semantic = cache.predictor.predict(frame, self._rng_predictor)
        pose = self.pose
        return {
            "rgb": frame.rgb,
            "depth": depth,
            "semantic": semantic,
            "pose": pose.astype(np.float32),
            "camera_pose": self._camera_pose(pose),
            "target": int(self._episode.target_category),
            "step": self._steps,
        }

    def _camera_pose(self, pose: np.ndarray) -> np.ndarray:
        return camera_to_world(pose[0], pose[1], pose[2], self.config.camera_height).astype(np.float32)

    # ------------------------------------------------------------------ state
    def _require_episode(self):
        if self._episode is None:
            raise RuntimeError("no episode yet; call reset() first")

    @property
    def episode(self):
        """The current Episode."""
        self._require_episode()
        return self._episode

    @property
    def house(self):
        """The current House."""
        self._require_episode()
        return self._cache.house

    @property
    def grid(self):
        """The current house's NavGrid."""
        self._require_episode()
        return self._cache.grid

    @property
    def goal(self):
        """The GoalRegion of the current episode's target category."""
        self._require_episode()
        return self._goal

    @property
    def done(self) -> bool:
        return self._done

    @property
    def true_pose(self) -> np.ndarray:
        """(3,) float64 true world pose (x, y, heading)."""
        self._require_episode()
        return self._true.copy()

    @property
    def start_pose(self) -> np.ndarray:
        """(3,) float64 world pose of the episode start (the episode frame's origin)."""
        self._require_episode()
        return self._start.copy()

    @property
    def pose(self) -> np.ndarray:
        """(3,) float64 reported pose relative to the episode start (what obs["pose"] holds)."""
        self._require_episode()
        reported = self._odometry.reading if self._odometry is not None else self._true
        return relative_pose(self._start, reported)

    @property
    def camera_pose(self) -> np.ndarray:
        """(4, 4) float32 camera-to-episode-frame transform from the reported pose."""
        return self._camera_pose(self.pose)

    @property
    def episode_to_world(self) -> np.ndarray:
        """(4, 4) float64 transform from the episode frame to the world frame."""
        self._require_episode()
        x, y, h = self._start
        T = np.eye(4)
        T[:2, :2] = [[math.cos(h), -math.sin(h)], [math.sin(h), math.cos(h)]]
        T[:2, 3] = (x, y)
        return T

    def close(self) -> None:
        """Release the renderer (pybullet holds a client)."""
        if self._cache is not None:
            self._cache.close()
            self._cache = None
            self._cache_key = None


class BatchWorld:
    """N ObjectNavWorlds stepped together in one process.

    World i plays houses i, i + N, i + 2N, ... of the split, so the worlds never share a
    house. auto_reset: a world whose episode ended starts its next one inside `step`; its
    final observation and metrics are then in that world's info ("final_obs", "metrics").
    """

    def __init__(self, config: WorldConfig, num_worlds: int, auto_reset: bool = False):
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, (int, np.integer)) or num_worlds < 1:
            raise ValueError(f"num_worlds must be an int >= 1, got {num_worlds!r}")
        self.config = config
        self.auto_reset = bool(auto_reset)
        self.worlds = [ObjectNavWorld(config, house_offset=i, house_stride=int(num_worlds))
                       for i in range(int(num_worlds))]

    def __len__(self) -> int:
        return len(self.worlds)

    def reset(self, seeds: list[int] | None = None) -> list[dict]:
        """Reset every world (world i with seeds[i] when given). Returns the observations."""
        if seeds is not None and len(seeds) != len(self.worlds):
            raise ValueError(f"need one seed per world ({len(self.worlds)}), got {len(seeds)}")
        return [w.reset(seed=None if seeds is None else seeds[i]) for i, w in enumerate(self.worlds)]

    def step(self, actions) -> tuple[list[dict], list[bool], list[dict]]:
        """Step world i with actions[i]. Returns lists of obs, done flags and infos."""
        actions = list(actions)
        if len(actions) != len(self.worlds):
            raise ValueError(f"need one action per world ({len(self.worlds)}), got {len(actions)}")
        for a in actions:
            check_action(a)  # all valid before any world moves
        obs, dones, infos = [], [], []
        for w, a in zip(self.worlds, actions):
            o, d, info = w.step(a)
            if d and self.auto_reset:
                info["final_obs"] = o
                o = w.reset()
            obs.append(o)
            dones.append(d)
            infos.append(info)
        return obs, dones, infos

    def close(self) -> None:
        for w in self.worlds:
            w.close()
