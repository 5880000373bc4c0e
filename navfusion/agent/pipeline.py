"""The paper's agent without learning in the loop (appendix, Algorithm 1).

Each low-level step: back-project `points_per_frame` random valid depth pixels with the
predictor's probabilities into the `PointMap`; project the frame into the 2D semantic map;
every `decision_interval` steps the exploration policy picks g_e and the identification policy
picks tau; the identified target points give g_f, which takes priority over g_e; the FMM
planner turns the goal into an action, and STOP comes when the planner reaches g_f.

Frames: everything lives in the episode frame of `navfusion.sim.world` (start = origin).
The point map has M + 1 classes (the M goal categories and background), so background points
count as explored space; the policy's point observation drops the background column.
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
import math
import time

import numpy as np

from navfusion.camera import Intrinsics
from navfusion.fusion import PointMap
from navfusion.mapping import MapConfig, SemanticMap2D
from navfusion.planning import STOP, FMMPlanner


@dataclass
class AgentConfig:
    """Parameters of the agent pipeline (defaults: the paper's).

    num_categories: M. decision_interval: low-level steps between policy decisions (25).
    points_per_frame: pixels fused per frame (512). identify_every: steps between
    identification checks inside a decision interval (the fused map changes every step, the
    policies only every 25). observation_points: points in the policy observation (4096).
    Camera: width/height/hfov_deg/camera_height_m as in the world. Fusion: block_size_m,
    merge_radius_m, link_radius_m, max_points, identify_rule ("two_ring" | "release").
    2D map: cell_size_m, full_size_m, local_size. Planner: goal_tolerance_m (how close to a
    target cell counts as reached; STOP follows), replan (the replanning rule; False = every step).
    """

    num_categories: int = 21
    decision_interval: int = 25
    points_per_frame: int = 512
    identify_every: int = 5
    observation_points: int = 4096
    width: int = 160
    height: int = 120
    hfov_deg: float = 79.0
    camera_height_m: float = 0.88
    block_size_m: float = 0.10
    merge_radius_m: float = 0.04
    link_radius_m: tuple[float, float] = (0.04, 0.15)
    max_points: int = 2_000_000
    identify_rule: str = "two_ring"
    cell_size_m: float = 0.05
    full_size_m: float = 48.0
    local_size: int = 240
    goal_tolerance_m: float = 0.5
    replan: bool = True
    map_kwargs: dict = field(default_factory=dict)
    planner_kwargs: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in ("num_categories", "decision_interval", "points_per_frame", "identify_every",
                     "observation_points", "width", "height", "local_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"AgentConfig.{name} must be a positive int, got {v!r}")
        if self.identify_rule not in ("two_ring", "release"):
            raise ValueError(f"AgentConfig.identify_rule must be 'two_ring' or 'release', got {self.identify_rule!r}")
        self.link_radius_m = tuple(float(r) for r in self.link_radius_m)


class ObjectNavAgent:
    """Algorithm 1 with pluggable exploration and identification policies.

    explorer: a `navfusion.agent.goals.Explorer`; identifier: a
    `navfusion.agent.identification.Identifier`. auto_decide: decide every
    `decision_interval` steps by itself (False: the caller calls `decide(...)`, as the
    TorchRL macro-step env does). `timings` holds seconds per stage, `counts` calls.
    """

    def __init__(self, config: AgentConfig, explorer, identifier, auto_decide: bool = True):
        self.config = config
        self.explorer, self.identifier = explorer, identifier
        self.auto_decide = bool(auto_decide)
        M = config.num_categories
        self.intrinsics = Intrinsics.from_hfov(config.width, config.height, config.hfov_deg)
        self.point_map = PointMap(M + 1, config.block_size_m, config.merge_radius_m,
                                  config.link_radius_m, config.max_points)
        self.map = SemanticMap2D(MapConfig(num_categories=M, cell_size_m=config.cell_size_m,
                                           full_size_m=config.full_size_m, local_size=config.local_size,
                                           camera_height_m=config.camera_height_m,
                                           hfov_deg=config.hfov_deg, **config.map_kwargs))
        self.planner = FMMPlanner(cell_size_m=config.cell_size_m, goal_tolerance_m=config.goal_tolerance_m,
                                  replan=config.replan, **config.planner_kwargs)
        self.local_size = config.local_size
        self.timings: dict[str, float] = defaultdict(float)
        self.counts: dict[str, int] = defaultdict(int)
        self.step = 0
        self.target_category = 0
        self._rng = np.random.default_rng(0)

    # ----------------------------------------------------------------- episode
    def reset(self, obs: dict, seed: int = 0) -> None:
        """Start an episode from its first observation."""
        self.point_map.clear()
        self.map.reset()
        self.planner.reset()
        self.explorer.reset(seed)
        self.identifier.reset()
        self.target_category = int(obs["target"])
        if not 0 <= self.target_category < self.config.num_categories:
            raise ValueError(f"target category {self.target_category} outside [0, {self.config.num_categories})")
        self._rng = np.random.default_rng([int(seed), 7])
        self.step = 0
        self.goal_e: np.ndarray | None = None
        self.goal_f = np.zeros((0, 2), np.int64)
        self.last_output = None
        self.inserted_points = 0       # since the last decision: the exploration reward
        self.explored_m2 = 0.0         # since the last decision: the release's reward
        self.stopped = False
        self._set_pose(obs["pose"])

    def _set_pose(self, pose) -> None:
        self.position_xy = np.asarray(pose[:2], np.float64)
        self.heading = float(pose[2])

    def local_origin(self) -> tuple[int, int]:
        return self.map.local_origin(self.position_xy)

    # ------------------------------------------------------------------ stages
    def observe(self, obs: dict) -> None:
        """Fuse one frame into the 3D point map and the 2D map."""
        self._set_pose(obs["pose"])
        t0 = time.perf_counter()
        stats = self.point_map.integrate_depth(obs["depth"], obs["semantic"], self.intrinsics,
                                               obs["camera_pose"], self.config.points_per_frame, self._rng)
        t1 = time.perf_counter()
        update = self.map.update(obs["depth"], obs["semantic"], obs["camera_pose"], obs["pose"])
        t2 = time.perf_counter()
        self.inserted_points += stats.inserted
        self.explored_m2 += update.new_explored_m2
        self.timings["fusion"] += t1 - t0
        self.timings["map"] += t2 - t1

    def decide(self, explore_action=None, identify_action=None) -> None:
        """A decision step: new g_e from the explorer and new tau from the identifier (actions
        from outside go to policy-driven explorers/identifiers), then identification."""
        t0 = time.perf_counter()
        if explore_action is not None:
            self.explorer.action = explore_action
        if identify_action is not None:
            self.identifier.action = identify_action
        self.goal_e = self.explorer.choose(self)
        self.identifier.choose(self)
        self.inserted_points = 0
        self.explored_m2 = 0.0
        self.timings["decide"] += time.perf_counter() - t0
        self.counts["decide"] += 1
        self.identify()

    def identify(self) -> None:
        t0 = time.perf_counter()
        self.goal_f = self.identifier.targets(self)
        self.timings["identify"] += time.perf_counter() - t0
        self.counts["identify"] += 1

    def act(self, obs: dict) -> int:
        """One low-level step: fuse the observation, decide / identify when due, plan."""
        self.observe(obs)
        interval = self.config.decision_interval
        if self.goal_e is None or (self.auto_decide and self.step % interval == 0):
            self.decide()
        elif self.step % self.config.identify_every == 0:
            self.identify()
        action = self._plan()
        self.step += 1
        self.counts["steps"] += 1
        self.stopped = action == STOP
        return action

    def _plan(self) -> int:
        t0 = time.perf_counter()
        trav = self.map.traversable()
        cell = self.map.world_to_cell(self.position_xy)
        if len(self.goal_f):
            out = self.planner.act(trav, cell, self.heading, self.goal_f, stop_at_goal=True)
        else:
            out = self.planner.act(trav, cell, self.heading, self.goal_e, stop_at_goal=False)
            if self.explorer.wants_new_goal(self, out):
                self.goal_e = self.explorer.choose(self)
                # The same step again: the first action was not executed.
                out = self.planner.act(trav, cell, self.heading, self.goal_e, stop_at_goal=False,
                                       new_step=False)
        self.last_output = out
        self.timings["plan"] += time.perf_counter() - t0
        return int(out.action)

    # ----------------------------------------------------------- observations
    def policy_observation(self, seed: int = 0, map_dtype=np.float32) -> dict:
        """What the policies see at a decision step.

        points: (K, 3 + M + 1) float32: xyz relative to the agent (x, y minus its position;
            z above the floor), the M category probabilities, consistency; zero rows pad.
        map: (2 + M, L, L) local window (obstacle, explored, categories), float32, or with
            map_dtype uint8 round(255 * value) (`SemanticMap2D.local_window`).
        extra: (5,) float32: x / 10, y / 10 (metres), sin and cos of the heading, step / 500.
        target: int, the goal category.
        """
        t0 = time.perf_counter()
        M = self.config.num_categories
        s = self.point_map.sample(self.config.observation_points, seed=seed)
        n = min(len(self.point_map), len(s))
        pts = np.empty((len(s), 3 + M + 1), np.float32)
        pts[:, :3] = s[:, :3]
        pts[:n, :2] -= self.position_xy.astype(np.float32)
        pts[:, 3:3 + M] = s[:, 3:3 + M]
        pts[:, -1] = s[:, -1]
        window = self.map.local_window(self.position_xy, dtype=map_dtype)
        extra = np.array([self.position_xy[0] / 10, self.position_xy[1] / 10, math.sin(self.heading),
                          math.cos(self.heading), self.step / 500.0], np.float32)
        self.timings["observation"] += time.perf_counter() - t0
        return {"points": pts, "map": window, "extra": extra, "target": self.target_category}
