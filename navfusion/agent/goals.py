"""Exploration goals (paper Sec. 3.3) and the explorers that choose them.

A goal is a set of full-map cells for the planner. The policy's action space is a small set of
points of the egocentric local window (world-aligned, agent at its centre):

    corners4   the 4 corners of the local map (the paper): 0 TL, 1 TR, 2 BL, 3 BR
    release8   the 4 corners and the 4 edge midpoints (the public release)
    continuous any point (u, v) in [0, 1]^2 of the local map (SemExp-style)

"Top" is local row 0 (smallest y); `inset` keeps goals a fraction away from the window edge.
Explorers without learning: `RandomExplorer` (a uniformly random goal of the set at every
decision), `CornerRotation` (Stubborn: (0.1,0.1)->(0.9,0.1)->(0.9,0.9)->(0.1,0.9), switched
when reached or stuck) and `FrontierExplorer` (FBE: the nearest frontier by geodesic distance).
"""
from __future__ import annotations

import math

import numpy as np

GOAL_SETS = {
    "corners4": ((0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0)),
    "release8": ((0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0),
                 (0.0, 0.5), (0.5, 1.0), (1.0, 0.5), (0.5, 0.0)),
}
STUBBORN_ROTATION = ((0.1, 0.1), (0.1, 0.9), (0.9, 0.9), (0.9, 0.1))  # (row, col) fractions


def num_goals(goal_set: str) -> int:
    """Size of a discrete goal set (the exploration policy's action count)."""
    if goal_set not in GOAL_SETS:
        raise ValueError(f"unknown goal set {goal_set!r}; expected one of {list(GOAL_SETS)} or 'continuous'")
    return len(GOAL_SETS[goal_set])


def local_goal_cell(fraction, origin: tuple[int, int], local_size: int, inset: float = 0.0,
                    map_cells: int | None = None) -> np.ndarray:
    """(1, 2) int64 full-map cell of the local-window point at (row, col) `fraction` in [0, 1]^2,
    clipped into a full map of `map_cells` cells per side when given."""
    f = np.clip(np.asarray(fraction, dtype=np.float64), 0.0, 1.0)
    if f.shape != (2,):
        raise ValueError(f"a goal fraction is (row, col), got {fraction!r}")
    f = inset + (1.0 - 2.0 * inset) * f
    rc = np.rint(f * (local_size - 1)).astype(np.int64) + np.asarray(origin, dtype=np.int64)
    if map_cells is not None:
        rc = np.clip(rc, 0, map_cells - 1)
    return rc[None]


def goal_of_action(goal_set: str, action, origin, local_size: int, inset: float = 0.0,
                   map_cells: int | None = None) -> np.ndarray:
    """Full-map goal cell of exploration action `action` (an index, or (u, v) for continuous)."""
    if goal_set == "continuous":
        return local_goal_cell(action, origin, local_size, inset, map_cells)
    goals = GOAL_SETS.get(goal_set)
    if goals is None:
        raise ValueError(f"unknown goal set {goal_set!r}")
    if isinstance(action, bool) or int(action) != action or not 0 <= int(action) < len(goals):
        raise ValueError(f"exploration action must be an int in [0, {len(goals)}), got {action!r}")
    return local_goal_cell(goals[int(action)], origin, local_size, inset, map_cells)


class Explorer:
    """Chooses the exploration goal g_e. `choose(agent)` is called at every decision step and
    returns full-map goal cells; `wants_new_goal(agent, out)` may ask for an early decision
    (after the planner's output `out`); `reset(seed)` starts an episode (`seed`: the episode's,
    for explorers that draw at random)."""

    name = "explorer"

    def reset(self, seed: int | None = None) -> None:
        pass

    def choose(self, agent) -> np.ndarray:
        raise NotImplementedError

    def wants_new_goal(self, agent, out) -> bool:
        return False


class PolicyExplorer(Explorer):
    """Takes the goal from an exploration action set from outside (a learned policy or an env
    step): `agent.decide(explore_action=a)`."""

    name = "policy"

    def __init__(self, goal_set: str = "corners4", inset: float = 0.0):
        if goal_set != "continuous":
            num_goals(goal_set)
        self.goal_set, self.inset = goal_set, float(inset)
        self.action = 0

    def choose(self, agent) -> np.ndarray:
        return goal_of_action(self.goal_set, self.action, agent.local_origin(), agent.local_size, self.inset,
                              agent.map.shape[0])


class RandomExplorer(Explorer):
    """A uniformly random goal of the set at every decision (the untrained policy)."""

    name = "random"

    def __init__(self, goal_set: str = "corners4", inset: float = 0.0, seed: int = 0):
        self.goal_set, self.inset = goal_set, float(inset)
        self.n = num_goals(goal_set) if goal_set != "continuous" else None
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng([self.seed, int(seed)])

    def choose(self, agent) -> np.ndarray:
        a = self.rng.random(2) if self.n is None else int(self.rng.integers(self.n))
        return goal_of_action(self.goal_set, a, agent.local_origin(), agent.local_size, self.inset,
                              agent.map.shape[0])


class CornerRotation(Explorer):
    """Stubborn's fixed rotation through four corners of the map, switched when the corner is
    reached, unreachable or when the agent makes no progress for `patience` steps. The corners
    are fixed in the full map when chosen (fractions of the local window at that time)."""

    name = "corners"

    def __init__(self, patience: int = 25, rotation=STUBBORN_ROTATION):
        self.patience = int(patience)
        self.rotation = tuple(rotation)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.index = -1
        self.best = math.inf
        self.since_progress = 0

    def choose(self, agent) -> np.ndarray:
        self.index = (self.index + 1) % len(self.rotation)
        self.best, self.since_progress = math.inf, 0
        return local_goal_cell(self.rotation[self.index], agent.local_origin(), agent.local_size,
                               map_cells=agent.map.shape[0])

    def wants_new_goal(self, agent, out) -> bool:
        if out is None:
            return False
        if out.reached or out.unreachable:
            return True
        if out.distance_m < self.best - 0.1:
            self.best, self.since_progress = out.distance_m, 0
        else:
            self.since_progress += 1
        return self.since_progress >= self.patience


class FrontierExplorer(Explorer):
    """FBE: the nearest frontier (explored, traversable cells next to unexplored ones) at
    least `min_distance_m` away, by geodesic distance on the traversability map; a new one
    when reached or unreachable (at most every `min_steps_between` steps). Frontier groups
    smaller than `min_cells` are ignored (sensor speckle)."""

    name = "fbe"

    def __init__(self, min_cells: int = 8, search_m: float = 12.0, min_steps_between: int = 10,
                 min_distance_m: float = 1.5):
        self.min_cells, self.search_m = int(min_cells), float(search_m)
        # Frontiers right next to the agent are the edge of its current view, which it sees
        # past by turning: a goal there would be "reached" at once and the agent never walks.
        self.min_distance_m = float(min_distance_m)
        # A goal found unreachable right away would otherwise trigger a frontier search (an
        # FMM over the known map) every step.
        self.min_steps_between = int(min_steps_between)
        self._last_choice = -10**9

    def reset(self, seed: int | None = None) -> None:
        self._last_choice = -10**9

    def choose(self, agent) -> np.ndarray:
        from scipy import ndimage

        from navfusion import fmm

        self._last_choice = agent.step
        m = agent.map
        full, trav = m.full, m.traversable()
        r_a, c_a = m.cell_index(agent.position_xy)
        half = int(self.search_m / m.config.cell_size_m)
        r0, r1 = max(0, r_a - half), min(m.shape[0], r_a + half + 1)
        c0, c1 = max(0, c_a - half), min(m.shape[1], c_a + half + 1)
        bounds = m.known_bounds()
        if bounds is not None:  # frontiers lie in the known part (plus a ring of unknown cells)
            r0, r1 = max(r0, bounds[0] - 2), min(r1, bounds[1] + 2)
            c0, c1 = max(c0, bounds[2] - 2), min(c1, bounds[3] + 2)
            r0, r1 = min(r0, r_a), max(r1, r_a + 1)
            c0, c1 = min(c0, c_a), max(c1, c_a + 1)
        explored = full[1, r0:r1, c0:c1] > 0
        free = trav[r0:r1, c0:c1] & (full[0, r0:r1, c0:c1] == 0)
        unknown = ~explored
        near_unknown = ndimage.binary_dilation(unknown, structure=np.ones((3, 3), bool))
        frontier = explored & free & near_unknown
        labels, n = ndimage.label(frontier, structure=np.ones((3, 3), bool))
        if n:
            sizes = np.bincount(labels.ravel())
            frontier &= sizes[labels] >= self.min_cells
        if not frontier.any():
            return self._fallback(agent)
        ar, ac = r_a - r0, c_a - c0
        domain = free.copy()
        domain[ar, ac] = True
        source = np.zeros_like(domain)
        source[ar, ac] = True
        d = fmm.distance(domain, source)  # geodesic cells from the agent, inf = unreachable
        d[~frontier] = np.inf
        d[d < self.min_distance_m / m.config.cell_size_m] = np.inf
        if not np.isfinite(d).any():
            return self._fallback(agent)
        best = np.unravel_index(np.argmin(d), d.shape)
        return np.array([[best[0] + r0, best[1] + c0]], dtype=np.int64)

    def _fallback(self, agent) -> np.ndarray:
        # Nothing to explore nearby: head for a far corner, which opens up new space.
        return local_goal_cell((0.0, 1.0), agent.local_origin(), agent.local_size,
                               map_cells=agent.map.shape[0])

    def wants_new_goal(self, agent, out) -> bool:
        if agent.step - self._last_choice < self.min_steps_between:
            return False
        return out is not None and (out.reached or out.unreachable)
