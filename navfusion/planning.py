"""The local planner: Fast Marching on the 2D traversability map, deterministic path following.

Each step `FMMPlanner.act` turns a goal (a set of map cells) into one discrete action. The
distance field to the goal comes from Fast Marching (`navfusion.fmm`: a C++ solver by default,
scikit-fmm on request) on a crop of the map around the agent and the goal; the agent follows
its steepest descent: it looks one step (0.25 m) ahead along the path, turns towards that point
when the heading error exceeds half a turn, and moves forward otherwise. Cells and headings
use `navfusion.mapping`'s frame: cell (row, col) = (y, x), cell centres at integers, heading
CCW from the +col axis towards the +row axis.

Replanning rule. An FMM solve on a 240^2 crop costs ~10 ms, far more than the rest of a step,
so the field is kept while it stays valid and is recomputed only when
  - the goal cells change (except when cells are only added within `goal_tolerance_m` of the
    planned goal, as when an object is seen from more sides),
  - a cell on (or next to) the remaining path changed in the traversability map, or a
    collision mark was added or expired,
  - the agent left the crop, or reached a cell the field does not cover,
  - `replan_every` steps passed (if set).
Since the 2D map only ever gains obstacles, distances can only grow; a path none of whose cells
changed is then still a shortest path, so the rule loses nothing against replanning every step
(which `replan=False` does, like the release). `stats["replan_reasons"]` counts the triggers.

Goals. A goal is reached when the agent's cell lies within `goal_tolerance_m` (Euclidean) of a
goal cell; the field is the geodesic distance to that approach region, which needs no goal cell
to be traversable (object goals sit on obstacle cells). A goal whose approach region cannot be
reached is replaced by the reachable cell nearest to it (`unreachable=True`); standing there
within `unreachable_tolerance_m` of a goal cell counts as reached. The planner returns STOP
only for a reached goal with `stop_at_goal=True`; with nothing to do it turns left (looking
around maps more).

Collisions. A MOVE_FORWARD that moved the agent less than `collision_threshold_m` blocks the
centre positions around the presumed contact point just ahead (an obstacle the map does not
show) and replans; after `untrap_after` blocked moves in a row the agent turns 90 degrees
(alternating sides) and steps forward before planning again. When the marks leave the agent
no way towards the goal they are forgotten. The planner assumes each returned action was
executed before the next call; call `reset` at the start of an episode.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
import time

import numpy as np

from navfusion import fmm

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3
ACTION_NAMES = ("STOP", "MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT")

# How much longer (cells) a replanned path may get before the cheap bounded solve gives up.
_DETOUR_CELLS = 60.0


@dataclass(frozen=True)
class PlannerOutput:
    """One planner decision.

    action: STOP, MOVE_FORWARD, TURN_LEFT or TURN_RIGHT.
    reached: the agent is within `goal_tolerance_m` of a goal cell, or (the goal being
        unreachable) as close as it can get and within `unreachable_tolerance_m` of one.
    unreachable: no goal cell's approach region can be reached (the agent heads for the
        reachable cell nearest to the goal), or the goal set is empty / off the map.
    distance_m: geodesic distance, metres, from the agent to the goal's approach region (or to
        the stand-in cell when unreachable); inf when unknown.
    replanned: the distance field was recomputed this step.
    collided: the previous MOVE_FORWARD was blocked.
    subgoal: (row, col) of the point the agent steers to, or None.
    """

    action: int
    reached: bool
    unreachable: bool
    distance_m: float
    replanned: bool
    collided: bool
    subgoal: tuple[float, float] | None


@dataclass
class _Plan:
    """A distance field on a crop, valid until the replanning rule says otherwise."""

    r0: int
    c0: int
    dist: np.ndarray        # (h, w) float64 cells to the approach region, inf = not reached
    domain: np.ndarray      # (h, w) bool cells the field could use
    traversable: np.ndarray  # (h, w) bool the map's traversability when planned
    goals: np.ndarray       # (K, 2) int64 the goal cells planned for
    goal_zone: np.ndarray   # (h, w) bool cells within the tolerance of those goal cells
    fallback: bool          # the goal is unreachable: the field leads to a stand-in cell
    step: int
    marks_version: int
    marks_removed: int      # how many times marks had been removed when planned

    @property
    def shape(self) -> tuple[int, int]:
        return self.dist.shape


class FMMPlanner:
    """Fast Marching local planner with deterministic path following (see the module doc).

    step_size_m, turn_angle_deg: the agent's MOVE_FORWARD distance and turn angle.
    cell_size_m: the map's cell size. goal_tolerance_m: how close (Euclidean, from the agent's
    cell to a goal cell) counts as reached. replan: False recomputes the field every step.
    replan_every: also recompute after this many steps (None: never just for age). The field
    is solved on the smallest crop that holds the agent, the goal and every blocked cell,
    which is exact (outside it all cells are free). collision_threshold_m: a forward move
    shorter than this is a collision (None: half a step). collision_memory_steps: how long a collision mark lasts
    (None: until `reset`). untrap_after: blocked forward moves in a row before the escape turn.
    agent_radius_m: the agent's radius, for the region a collision blocks.
    unreachable_tolerance_m: when no cell within `goal_tolerance_m` of the goal can be
    reached, standing at the reachable cell nearest to it counts as reached if that is within
    this distance (Euclidean) of a goal cell: an object seen only on its far or top side, deep
    in an obstacle blob, is still reached within the 1 m success radius.
    fmm_backend: "native" (the C++ solver of `navfusion.fmm`) or "skfmm" (scikit-fmm).
    """

    def __init__(self, step_size_m: float = 0.25, turn_angle_deg: float = 30.0,
                 cell_size_m: float = 0.05, goal_tolerance_m: float = 0.5, replan: bool = True,
                 replan_every: int | None = None,
                 collision_threshold_m: float | None = None,
                 collision_memory_steps: int | None = None, untrap_after: int = 3,
                 agent_radius_m: float = 0.18, unreachable_tolerance_m: float = 0.9,
                 fmm_backend: str = "native"):
        for name, value in (("step_size_m", step_size_m), ("turn_angle_deg", turn_angle_deg),
                            ("cell_size_m", cell_size_m)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not turn_angle_deg < 180:
            raise ValueError(f"turn_angle_deg must be below 180, got {turn_angle_deg!r}")
        for name, value in (("goal_tolerance_m", goal_tolerance_m),
                            ("unreachable_tolerance_m", unreachable_tolerance_m)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        for name, value in (("replan_every", replan_every),
                            ("collision_memory_steps", collision_memory_steps)):
            if value is not None and (isinstance(value, bool) or int(value) != value or value < 1):
                raise ValueError(f"{name} must be None or a positive integer, got {value!r}")
        if not (isinstance(agent_radius_m, (int, float)) and math.isfinite(agent_radius_m)
                and agent_radius_m >= 0):
            raise ValueError(f"agent_radius_m must be a finite number >= 0, got {agent_radius_m!r}")
        if isinstance(untrap_after, bool) or int(untrap_after) != untrap_after or untrap_after < 1:
            raise ValueError(f"untrap_after must be a positive integer, got {untrap_after!r}")
        if fmm_backend not in fmm.BACKENDS:
            raise ValueError(f"fmm_backend must be one of {fmm.BACKENDS}, got {fmm_backend!r}")
        if collision_threshold_m is None:
            collision_threshold_m = 0.5 * step_size_m
        if not (math.isfinite(collision_threshold_m) and 0 <= collision_threshold_m <= step_size_m):
            raise ValueError(f"collision_threshold_m must lie in [0, step_size_m], got "
                             f"{collision_threshold_m!r}")
        self.step_size_m = float(step_size_m)
        self.turn_angle = math.radians(turn_angle_deg)
        self.cell_size_m = float(cell_size_m)
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.unreachable_tolerance_m = float(unreachable_tolerance_m)
        self.replan = bool(replan)
        self.replan_every = replan_every
        self.collision_threshold_m = float(collision_threshold_m)
        self.collision_memory_steps = collision_memory_steps
        self.untrap_after = int(untrap_after)
        self.agent_radius_m = float(agent_radius_m)
        self.fmm_backend = fmm_backend
        self._step_cells = self.step_size_m / self.cell_size_m
        self._tol_cells = self.goal_tolerance_m / self.cell_size_m
        # Counters over the planner's life (not cleared by reset), for benchmarks and logs.
        self.stats = {"steps": 0, "replans": 0, "fmm_solves": 0, "fmm_retries": 0,
                      "fmm_seconds": 0.0,
                      "collisions": 0, "untraps": 0, "replan_reasons": {}}
        self.reset()

    def reset(self) -> None:
        """Forget the plan, the collision marks and the motion history (new episode); `stats`
        keeps counting."""
        self._plan: _Plan | None = None
        self._marks: list[tuple[np.ndarray, int]] = []
        self._marks_version = 0
        self._marks_removed = 0
        self._previous: tuple[float, float, float, int] | None = None
        self._blocked_in_a_row = 0
        self._script: deque[int] = deque()
        self._untrap_left = True
        self._step = 0
        self._last_distance = math.inf
        self.path_cells = np.zeros((0, 2), dtype=np.int64)

    # ------------------------------------------------------------------- act
    def act(self, traversable: np.ndarray, agent_cell, agent_heading: float, goal_cells,
            stop_at_goal: bool, new_step: bool = True) -> PlannerOutput:
        """One action towards the goal.

        traversable: (R, C) bool, True where the agent's centre may go (obstacles already
            inflated, unknown = free), e.g. `SemanticMap2D.traversable()`.
        agent_cell: continuous (row, col) of the agent in that map (`world_to_cell`).
        agent_heading: radians, CCW from +col (= +x) towards +row (= +y).
        goal_cells: (K, 2) integer (row, col) cells, a single (2,) cell, or an (R, C) bool
            mask; cells off the map are ignored.
        stop_at_goal: return STOP once the goal is reached (object goals), else keep turning
            (exploration goals: the policy picks a new one).
        new_step: False re-decides the current step (e.g. for a new goal) instead of starting
            the next one: the earlier decision of this step was not executed, so the motion
            since then is not checked for a collision.
        """
        trav = _check_traversable(traversable)
        agent = np.asarray(agent_cell, dtype=np.float64)
        if agent.shape != (2,) or not np.all(np.isfinite(agent)):
            raise ValueError(f"agent_cell must be a finite (row, col), got {agent_cell!r}")
        if not (isinstance(agent_heading, (int, float, np.floating))
                and math.isfinite(agent_heading)):
            raise ValueError(f"agent_heading must be a finite angle in radians, "
                             f"got {agent_heading!r}")
        ai = (int(math.floor(agent[0] + 0.5)), int(math.floor(agent[1] + 0.5)))
        if not (0 <= ai[0] < trav.shape[0] and 0 <= ai[1] < trav.shape[1]):
            raise ValueError(f"agent_cell {tuple(agent)} lies outside the {trav.shape} map")
        goals = _goal_cells(goal_cells, trav.shape)
        heading = float(agent_heading)
        collided = False
        if new_step:
            self._step += 1
            self.stats["steps"] += 1
            collided = self._detect_collision(agent, heading, trav.shape)
            self._expire_marks()
        if self._blocked_in_a_row >= self.untrap_after and not self._script:
            turn = TURN_LEFT if self._untrap_left else TURN_RIGHT
            self._untrap_left = not self._untrap_left
            turns = max(1, int(round(math.radians(90.0) / self.turn_angle)))
            self._script.extend([turn] * turns + [MOVE_FORWARD])
            self._blocked_in_a_row = 0
            self.stats["untraps"] += 1
        if self._script:
            return self._emit(self._script.popleft(), agent, heading, False, False,
                              self._last_distance, False, collided, None)
        if len(goals) == 0:
            self._plan = None
            return self._emit(TURN_LEFT, agent, heading, False, True, math.inf, False,
                              collided, None)

        replanned = False
        reason = self._replan_reason(trav, goals, ai)
        if reason is not None:
            self._plan = self._make_plan(trav, goals, ai, reason)
            replanned = True
        plan = self._plan
        path = self._trace(plan, ai)
        if not replanned:
            reason = "off the field" if path is None else (
                "path changed" if self._path_changed(plan, trav, path) else None)
            if reason is not None:
                self._plan = plan = self._make_plan(trav, goals, ai, reason)
                replanned = True
                path = self._trace(plan, ai)
        if path is None:  # the agent is boxed in: no cell of its own component leads anywhere
            return self._emit(TURN_LEFT, agent, heading, False, True, math.inf, replanned,
                              collided, None)

        distance = float(plan.dist.flat[path[0]])
        arrived = distance <= (min(self._tol_cells, self._step_cells) if plan.fallback else 0.0)
        if arrived and plan.fallback and self._marks and not self._close_enough(agent, goals):
            # Stuck short of the goal: the collision marks may be what walls it off (they
            # only guess where the obstacle was), so forget them and plan once more.
            self._marks = []
            self._marks_version += 1
            self._marks_removed += 1
            self._plan = plan = self._make_plan(trav, goals, ai, "boxed in")
            replanned = True
            path = self._trace(plan, ai)
            distance = float(plan.dist.flat[path[0]])
            arrived = distance <= (min(self._tol_cells, self._step_cells) if plan.fallback else 0.0)
        h, w = plan.shape
        self.path_cells = np.stack([path // w + plan.r0, path % w + plan.c0], axis=1)
        distance_m = distance * self.cell_size_m
        if arrived:
            reached = not plan.fallback or self._close_enough(agent, goals)
            action = STOP if (reached and stop_at_goal) else TURN_LEFT
            return self._emit(action, agent, heading, reached, plan.fallback, distance_m,
                              replanned, collided, None)
        sub = self._subgoal(plan, agent, self.path_cells)
        bearing = math.atan2(sub[0] - agent[0], sub[1] - agent[1])
        error = (bearing - heading + math.pi) % (2 * math.pi) - math.pi
        if abs(error) <= 0.5 * self.turn_angle + 1e-9 or (
                abs(error) < self.turn_angle and self._forward_progress(plan, agent, heading)):
            action = MOVE_FORWARD
        else:
            action = TURN_LEFT if error > 0 else TURN_RIGHT
        return self._emit(action, agent, heading, False, plan.fallback, distance_m, replanned,
                          collided, (float(sub[0]), float(sub[1])))

    def _close_enough(self, agent, goals) -> bool:
        """Whether the agent is within `unreachable_tolerance_m` (Euclidean) of a goal cell."""
        nearest = np.min(np.hypot(goals[:, 0] - agent[0], goals[:, 1] - agent[1]))
        return bool(nearest * self.cell_size_m <= self.unreachable_tolerance_m + 1e-9)

    def _emit(self, action, agent, heading, reached, unreachable, distance_m, replanned,
              collided, subgoal) -> PlannerOutput:
        self._previous = (float(agent[0]), float(agent[1]), heading, action)
        self._last_distance = distance_m
        return PlannerOutput(action, reached, unreachable, distance_m, replanned, collided, subgoal)

    # ------------------------------------------------------------ collisions
    def _detect_collision(self, agent, heading, shape) -> bool:
        prev = self._previous
        if prev is None or prev[3] != MOVE_FORWARD:
            return False
        moved_m = math.hypot(agent[0] - prev[0], agent[1] - prev[1]) * self.cell_size_m
        if moved_m >= self.collision_threshold_m:
            self._blocked_in_a_row = 0
            return False
        self._blocked_in_a_row += 1
        self.stats["collisions"] += 1
        # Something the map does not show stopped the body: assume it touches the front of
        # the body and block the centre positions within the agent's radius (plus half a
        # cell) of it, as the map's own inflation would.
        radius = self.agent_radius_m / self.cell_size_m + 0.5
        e = np.array([math.sin(heading), math.cos(heading)])
        contact = np.asarray(agent) + e * (self.agent_radius_m / self.cell_size_m + 1.0)
        offsets = np.arange(-math.ceil(radius), math.ceil(radius) + 1)
        cells = np.floor(contact + 0.5).astype(np.int64) + np.stack(
            np.meshgrid(offsets, offsets, indexing="ij"), axis=-1).reshape(-1, 2)
        near = np.hypot(cells[:, 0] - contact[0], cells[:, 1] - contact[1]) <= radius
        own = np.hypot(cells[:, 0] - agent[0], cells[:, 1] - agent[1]) < 1.0
        cells = cells[near & ~own]
        ok = np.all((cells >= 0) & (cells < shape), axis=1)
        flat = np.unique(cells[ok, 0] * shape[1] + cells[ok, 1])
        self._marks.append((flat, self._step))
        self._marks_version += 1
        return True

    def _expire_marks(self) -> None:
        if self.collision_memory_steps is None or not self._marks:
            return
        keep = [m for m in self._marks if self._step - m[1] < self.collision_memory_steps]
        if len(keep) != len(self._marks):
            self._marks = keep
            self._marks_version += 1
            self._marks_removed += 1

    # -------------------------------------------------------------- planning
    def _replan_reason(self, trav, goals, ai) -> str | None:
        """Why the current field cannot be used this step (None: it can)."""
        plan = self._plan
        if plan is None:
            return "no plan"
        if not self.replan:
            return "every step"
        if plan.marks_version != self._marks_version:
            return "collision marks"
        if not (plan.goals.shape == goals.shape and np.array_equal(plan.goals, goals)) and \
                not self._goal_grew_nearby(plan, goals, trav.shape):
            return "goal"
        if self.replan_every is not None and self._step - plan.step >= self.replan_every:
            return "age"
        h, w = plan.shape
        margin = int(math.ceil(self._step_cells)) + 2
        r, c = ai[0] - plan.r0, ai[1] - plan.c0
        R, C = trav.shape
        inner = ((r >= margin or plan.r0 == 0) and (r < h - margin or plan.r0 + h == R) and
                 (c >= margin or plan.c0 == 0) and (c < w - margin or plan.c0 + w == C))
        if not (0 <= r < h and 0 <= c < w and inner):
            return "left crop"
        return None

    @staticmethod
    def _goal_grew_nearby(plan: _Plan, goals, shape) -> bool:
        """Whether the goal only gained cells within the tolerance of the planned goal (an
        object seen from more of its sides): the planned approach region still lies within
        the tolerance of the goal, so the field stays usable."""
        if plan.fallback or len(goals) < len(plan.goals):
            return False
        h, w = plan.shape
        r, c = goals[:, 0] - plan.r0, goals[:, 1] - plan.c0
        if r.min() < 0 or c.min() < 0 or r.max() >= h or c.max() >= w:
            return False
        if not plan.goal_zone[r, c].all():
            return False
        new = np.sort(goals[:, 0] * shape[1] + goals[:, 1])
        old = plan.goals[:, 0] * shape[1] + plan.goals[:, 1]
        at = np.minimum(np.searchsorted(new, old), len(new) - 1)
        return bool(np.all(new[at] == old))

    def _make_plan(self, trav, goals, ai, reason: str) -> _Plan:
        self.stats["replans"] += 1
        reasons = self.stats["replan_reasons"]
        reasons[reason] = reasons.get(reason, 0) + 1
        prev = self._plan
        same_goal = prev is not None and prev.goals.shape == goals.shape and \
            np.array_equal(prev.goals, goals)
        crop = self._exact_crop(trav, goals, ai)
        if same_goal and prev.fallback and prev.marks_removed == self._marks_removed:
            # The map only gains obstacles and marks only accumulate (until one is removed),
            # so a goal found unreachable stays unreachable: go straight to the stand-in.
            return self._solve(trav, goals, ai, crop, known_unreachable=True)
        if same_goal and not prev.fallback:
            r, c = ai[0] - prev.r0, ai[1] - prev.c0
            if 0 <= r < prev.shape[0] and 0 <= c < prev.shape[1] and math.isfinite(prev.dist[r, c]):
                # Replanning for the same goal (the path got blocked): guess that the new
                # distance exceeds the old one by at most _DETOUR_CELLS. Every path that short
                # lies in an ellipse around the agent and the goal, so the march may stop at
                # that distance on that ellipse's crop and still be exact; if the guess was
                # short, solve again on the full crop.
                bound = float(prev.dist[r, c]) + _DETOUR_CELLS
                small = _ellipse_box(ai, goals, bound + self._tol_cells + 2.0, crop)
                plan = self._solve(trav, goals, ai, small, band=bound)
                if not plan.fallback:
                    return plan
                self.stats["fmm_retries"] += 1
        return self._solve(trav, goals, ai, crop)

    def _exact_crop(self, trav, goals, ai) -> tuple[int, int, int, int]:
        """(row0, row1, col0, col1): the agent, the goal's approach region and every blocked
        cell (map or collision mark), plus a ring of free cells. Outside the blocked cells'
        bounding box every cell is free, so any path leaving the crop can be rerouted along
        its free ring at no extra length: the field on the crop is the field on the map."""
        R, C = trav.shape
        pad = int(math.ceil(self._tol_cells)) + 2
        lo = np.minimum(goals.min(axis=0) - pad, np.array(ai) - pad)
        hi = np.maximum(goals.max(axis=0) + pad + 1, np.array(ai) + pad + 1)
        box = [lo[0], hi[0], lo[1], hi[1]]
        rows = np.flatnonzero(~trav.all(axis=1))
        if rows.size:
            cols = np.flatnonzero(~trav.all(axis=0))
            box = [min(box[0], rows[0] - 2), max(box[1], rows[-1] + 3),
                   min(box[2], cols[0] - 2), max(box[3], cols[-1] + 3)]
        for flat, _ in self._marks:
            if flat.size:
                rr, cc = flat // C, flat % C
                box = [min(box[0], rr.min() - 2), max(box[1], rr.max() + 3),
                       min(box[2], cc.min() - 2), max(box[3], cc.max() + 3)]
        return (max(0, int(box[0])), min(R, int(box[1])), max(0, int(box[2])), min(C, int(box[3])))

    def _solve(self, trav, goals, ai, crop, known_unreachable: bool = False,
               band: float | None = None) -> _Plan:
        """Distance field to the goal's approach region on one crop (or, when that cannot be
        reached, to the reachable cell nearest to the goal). With `band`, the march stops at
        that distance and a goal farther away counts as unreachable (no stand-in is sought:
        the caller solves again)."""
        r0, r1, c0, c1 = crop
        h, w = r1 - r0, c1 - c0
        trav_crop = trav[r0:r1, c0:c1].copy()
        domain = trav_crop.copy()
        for flat, _ in self._marks:
            rr, cc = flat // trav.shape[1] - r0, flat % trav.shape[1] - c0
            ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            domain[rr[ok], cc[ok]] = False
        a = (ai[0] - r0, ai[1] - c0)
        _free_around(domain, a)
        g = goals - (r0, c0)
        g = g[(g[:, 0] >= 0) & (g[:, 0] < h) & (g[:, 1] >= 0) & (g[:, 1] < w)]
        zone = _near(g, (h, w), self._tol_cells)
        dist = None if known_unreachable else self._fmm(domain, domain & zone, band, stop_at=a)
        fallback = dist is None or not math.isfinite(dist[a])
        if fallback and band is None:
            target = _nearest_reachable(domain, a, g)
            approach = np.zeros_like(domain)
            approach[target] = True
            dist = self._fmm(domain, approach, stop_at=a)
        return _Plan(r0, c0, dist, domain, trav_crop, goals.copy(), zone, fallback,
                     self._step, self._marks_version, self._marks_removed)

    def _fmm(self, domain: np.ndarray, approach: np.ndarray,
             band: float | None = None, stop_at=None) -> np.ndarray:
        """(h, w) float64 geodesic distance in cells from `approach` through `domain`; inf
        where it cannot be reached (and everywhere when `approach` is empty), or lies farther
        than `band` cells when that is given. With `stop_at` (the agent's crop cell) the
        native solver stops a step and a few cells beyond the agent's distance: following
        the field only ever reads cells nearer to the goal than the agent, and their
        neighbours (`fmm.descent_path`, `_forward_progress`); a cell left out reads as unreachable,
        which makes the agent replan if it ever stands there."""
        t = time.perf_counter()
        stop = stop_at if self.fmm_backend == "native" else None  # scikit-fmm marches on
        out = fmm.distance(domain, approach, band, backend=self.fmm_backend, stop_at=stop,
                           stop_margin=self._step_cells + 4.0)
        self.stats["fmm_solves"] += 1
        self.stats["fmm_seconds"] += time.perf_counter() - t
        out[approach] = 0.0
        return out

    # ---------------------------------------------------------- following
    def _trace(self, plan: _Plan, ai) -> np.ndarray | None:
        """(L,) intp flat crop indices of the descent path from the agent's cell to the
        approach region (first = the agent's cell; `fmm.descent_path`); None if the field does
        not cover it."""
        h, w = plan.shape
        r, c = ai[0] - plan.r0, ai[1] - plan.c0
        if not (0 <= r < h and 0 <= c < w):
            return None
        path = fmm.descent_path(plan.dist, r * w + c)
        return path if len(path) else None

    def _path_changed(self, plan: _Plan, trav, path) -> bool:
        """Whether a cell on or next to the remaining path changed in the map since planning.
        (Checking only the next 2 m of the path halves the replans but, measured in the
        planning benchmark's loop over 3 x 2500 steps, lowers SPL by ~15 %: blocked far
        segments are then found too late.)"""
        from navfusion import _fmm  # one C++ pass; `_path_changed_numpy` is the tests' reference

        return bool(_fmm.path_cells_changed(path, trav, plan.r0, plan.c0, plan.traversable))

    @staticmethod
    def _path_changed_numpy(plan: _Plan, trav, path) -> bool:
        """`_path_changed` in numpy (the reference `tests/test_planning.py` compares it with)."""
        h, w = plan.shape
        rr = (path // w)[:, None] + np.array([0, -1, 1, 0, 0])
        cc = (path % w)[:, None] + np.array([0, 0, 0, -1, 1])
        ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        rr, cc = rr[ok], cc[ok]
        now = trav[rr + plan.r0, cc + plan.c0]
        return not np.array_equal(now, plan.traversable[rr, cc])

    def _forward_progress(self, plan: _Plan, agent, heading) -> bool:
        """Whether a step straight ahead stays in the domain and gains at least 80 % of a step
        along the field: then it beats turning first (a turn gains nothing), which keeps the
        agent from zig-zagging along paths between two of its headings."""
        ahead = np.array([math.sin(heading), math.cos(heading)])
        end = np.asarray(agent) + self._step_cells * ahead
        if not _line_free(plan, agent, end):
            return False
        h, w = plan.shape
        r, c = int(math.floor(end[0] + 0.5)) - plan.r0, int(math.floor(end[1] + 0.5)) - plan.c0
        a = (int(math.floor(agent[0] + 0.5)) - plan.r0, int(math.floor(agent[1] + 0.5)) - plan.c0)
        return plan.dist[r, c] <= plan.dist[a] - 0.8 * self._step_cells

    def _subgoal(self, plan: _Plan, agent, path_cells: np.ndarray) -> np.ndarray:
        """The farthest path point within one step of the agent that it can see in a straight
        line through the field's domain (full-map (row, col)); path_cells: (L, 2) the path's
        full-map cells, the agent's first."""
        cells = path_cells.astype(np.float64)
        far = np.hypot(cells[:, 0] - agent[0], cells[:, 1] - agent[1])
        beyond = np.flatnonzero(far >= self._step_cells)
        k = int(beyond[0]) if beyond.size else len(cells) - 1
        for j in range(k, 0, -1):
            if _line_free(plan, agent, cells[j]):
                return cells[j]
        return cells[min(1, len(cells) - 1)]


# --------------------------------------------------------------- grid helpers
def _check_traversable(a) -> np.ndarray:
    if not isinstance(a, np.ndarray):
        raise TypeError(f"traversable must be a numpy bool array, got {type(a).__name__}")
    if a.dtype != np.bool_:
        raise TypeError(f"traversable must have dtype bool, got {a.dtype}")
    if a.ndim != 2 or min(a.shape) < 1:
        raise ValueError(f"traversable must be a non-empty (R, C) array, got shape {a.shape}")
    return a


def _goal_cells(goal, shape) -> np.ndarray:
    """(K, 2) int64 goal cells inside the map, from (K, 2) / (2,) integers or an (R, C) mask."""
    g = np.asarray(goal)
    if g.dtype == np.bool_:
        if g.shape != tuple(shape):
            raise ValueError(f"a goal mask must have the map's shape {tuple(shape)}, got {g.shape}")
        return np.argwhere(g).astype(np.int64)
    if not np.issubdtype(g.dtype, np.integer):
        raise TypeError(f"goal_cells must be integer (row, col) cells or a bool mask, "
                        f"got dtype {g.dtype}")
    if g.shape == (2,):
        g = g[None]
    if g.ndim != 2 or g.shape[1] != 2:
        raise ValueError(f"goal_cells must have shape (K, 2), got {g.shape}")
    g = g.astype(np.int64)
    inside = (g[:, 0] >= 0) & (g[:, 0] < shape[0]) & (g[:, 1] >= 0) & (g[:, 1] < shape[1])
    return g[inside]


def _near(cells: np.ndarray, shape, radius: float) -> np.ndarray:
    """(h, w) bool: cells within `radius` (Euclidean, in cells) of any of `cells` (K, 2)."""
    from scipy.ndimage import distance_transform_edt

    out = np.zeros(shape, dtype=bool)
    if len(cells) == 0:
        return out
    pad = int(math.ceil(radius)) + 1
    lo = np.maximum(cells.min(axis=0) - pad, 0)
    hi = np.minimum(cells.max(axis=0) + pad + 1, shape)
    box = np.ones((hi[0] - lo[0], hi[1] - lo[1]), dtype=bool)
    box[cells[:, 0] - lo[0], cells[:, 1] - lo[1]] = False
    out[lo[0]:hi[0], lo[1]:hi[1]] = distance_transform_edt(box) <= radius + 1e-9
    return out


def _ellipse_box(a, goals: np.ndarray, length: float, crop) -> tuple[int, int, int, int]:
    """The part of `crop` (row0, row1, col0, col1) holding every point x with
    |x - a| + |x - g| <= `length` for some goal cell g: the bounding boxes of those ellipses
    (foci a and g), clipped to the crop."""
    f = goals.astype(np.float64)
    d = f - np.asarray(a, dtype=np.float64)
    focal = np.hypot(d[:, 0], d[:, 1])
    major = 0.5 * length
    ok = major > 0.5 * focal
    if not ok.any():
        return crop
    f, d, focal = f[ok], d[ok], focal[ok]
    minor = np.sqrt(major ** 2 - (0.5 * focal) ** 2)
    u = d / np.maximum(focal, 1e-12)[:, None]
    u[focal == 0] = (1.0, 0.0)
    half_r = np.sqrt((major * u[:, 0]) ** 2 + (minor * u[:, 1]) ** 2)
    half_c = np.sqrt((major * u[:, 1]) ** 2 + (minor * u[:, 0]) ** 2)
    centre = 0.5 * (f + np.asarray(a, dtype=np.float64))
    r0 = max(crop[0], int(math.floor((centre[:, 0] - half_r).min())))
    r1 = min(crop[1], int(math.ceil((centre[:, 0] + half_r).max())) + 1)
    c0 = max(crop[2], int(math.floor((centre[:, 1] - half_c).min())))
    c1 = min(crop[3], int(math.ceil((centre[:, 1] + half_c).max())) + 1)
    return (r0, r1, c0, c1)


def _free_around(domain: np.ndarray, a) -> None:
    """Open the smallest disc around the agent's cell that touches the domain: the agent stands
    there, so its cell is free even when noise or a collision mark says otherwise."""
    h, w = domain.shape
    if domain[a]:
        return
    for radius in range(1, 6):
        r0, r1 = max(0, a[0] - radius), min(h, a[0] + radius + 1)
        c0, c1 = max(0, a[1] - radius), min(w, a[1] + radius + 1)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        disc = (rr - a[0]) ** 2 + (cc - a[1]) ** 2 <= radius * radius
        if domain[r0:r1, c0:c1][disc].any() or radius == 5:
            domain[r0:r1, c0:c1][disc] = True
            return


def _nearest_reachable(domain: np.ndarray, a, goals: np.ndarray) -> tuple[int, int]:
    """The cell of the agent's 4-connected component of `domain` nearest (Euclidean) to the
    goal cells; ties go to the lowest flat index."""
    from scipy.ndimage import distance_transform_edt, label

    labels, _ = label(domain)
    reachable = labels == labels[a]
    if len(goals) == 0:
        return a
    not_goal = np.ones(domain.shape, dtype=bool)
    not_goal[goals[:, 0], goals[:, 1]] = False
    d = np.where(reachable, distance_transform_edt(not_goal), np.inf)
    k = int(np.argmin(d))
    return (k // domain.shape[1], k % domain.shape[1])


def _line_free(plan: _Plan, start, end) -> bool:
    """Whether the straight segment between two full-map points stays in the plan's domain."""
    length = math.hypot(end[0] - start[0], end[1] - start[1])
    n = max(2, int(math.ceil(length * 2)) + 1)
    t = np.arange(n) * (1.0 / (n - 1))  # np.linspace(0, 1, n), bit for bit, without its overhead
    t[-1] = 1.0
    rr = np.floor(start[0] + t * (end[0] - start[0]) + 0.5).astype(np.intp) - plan.r0
    cc = np.floor(start[1] + t * (end[1] - start[1]) + 0.5).astype(np.intp) - plan.c0
    h, w = plan.shape
    if rr.min() < 0 or cc.min() < 0 or rr.max() >= h or cc.max() >= w:
        return False
    return bool(plan.domain[rr, cc].all())
