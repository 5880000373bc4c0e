"""Target identification (paper Sec. 3.4): which points, or cells, are the goal object.

The identification policy's action s in {0..9} sets a category-aware threshold
tau = 0.5 + 0.05 s on the fused probabilities (paper); the release uses 11 actions,
tau = 0.75 + (a - 5) / 5 * 0.25. Points above tau are kept only if they pass the 2-ring
consistency check of `PointMap.identify` (or the release's majority rule). The accepted points,
projected to the ground, are the target goal g_f, which takes priority over the exploration goal.

Identifiers without learning: `FixedThreshold3D` (the fused 3D map, tau fixed, e.g. 0.85) and
`FixedThreshold2D` (SemExp-style: the 2D semantic map's per-cell maximum of the per-frame
predictions, tau fixed).
"""
from __future__ import annotations

import numpy as np

THRESHOLD_SETS = {
    "paper": tuple(0.5 + 0.05 * s for s in range(10)),
    "release": tuple(0.75 + (a - 5) / 5 * 0.25 for a in range(11)),
}


def threshold_of_action(threshold_set: str, action) -> float:
    """tau for identification action `action` of a threshold set ("paper": 10, "release": 11)."""
    taus = THRESHOLD_SETS.get(threshold_set)
    if taus is None:
        raise ValueError(f"unknown threshold set {threshold_set!r}; expected one of {list(THRESHOLD_SETS)}")
    if isinstance(action, bool) or int(action) != action or not 0 <= int(action) < len(taus):
        raise ValueError(f"identification action must be an int in [0, {len(taus)}), got {action!r}")
    return float(taus[int(action)])


def points_to_cells(xy: np.ndarray, semantic_map) -> np.ndarray:
    """(K, 2) int64 unique full-map cells of world points xy (N, 2) that lie on the map."""
    if len(xy) == 0:
        return np.zeros((0, 2), np.int64)
    cells = semantic_map.cell_index(np.asarray(xy, np.float64))
    cells = cells[semantic_map.in_bounds(cells)]
    return np.unique(cells, axis=0) if len(cells) else np.zeros((0, 2), np.int64)


class Identifier:
    """Finds the target goal. `choose(agent)` is called at every decision step (it may set
    `threshold`); `targets(agent)` returns the current goal cells (K, 2), empty if none."""

    name = "identifier"
    uses_3d = True

    def __init__(self, threshold: float = 0.85, rule: str = "two_ring"):
        self.threshold = float(threshold)
        self.rule = rule

    def reset(self) -> None:
        pass

    def choose(self, agent) -> None:
        pass

    def targets(self, agent) -> np.ndarray:
        idx = agent.point_map.identify(agent.target_category, self.threshold, rule=self.rule)
        return points_to_cells(agent.point_map.positions[idx, :2], agent.map) if len(idx) else np.zeros((0, 2), np.int64)


class FixedThreshold3D(Identifier):
    """fixed3d: the fused 3D map with a fixed threshold (default 0.85) and the 2-ring check."""

    name = "fixed3d"


class FixedThreshold2D(Identifier):
    """fixed2d: cells of the 2D semantic map whose category value (the highest per-frame
    probability projected there) exceeds a fixed threshold (SemExp-style, no 3D fusion)."""

    name = "fixed2d"
    uses_3d = False

    def targets(self, agent) -> np.ndarray:
        return agent.map.category_cells(agent.target_category, self.threshold)


class PolicyIdentifier(Identifier):
    """Takes the threshold from an identification action set from outside (a learned policy
    or an env step): `agent.decide(identify_action=s)`."""

    name = "policy"

    def __init__(self, threshold_set: str = "paper", rule: str = "two_ring"):
        super().__init__(threshold_of_action(threshold_set, 0), rule)
        self.threshold_set = threshold_set
        self.action = 0

    def choose(self, agent) -> None:
        self.threshold = threshold_of_action(self.threshold_set, self.action)
