"""Agent motion: Habitat's discrete ObjectNav actions on a navigation grid, optionally noisy.

The agent is a cylinder of radius 0.18 m. The NavGrid's navigable cells already have the
obstacles inflated by that radius, so the body is free wherever its centre is on a navigable
cell; a move is swept in sub-steps of at most half a cell so that it cannot jump a thin
obstacle. On collision the agent either stops at its last free position or, like Habitat's
navmesh (`sliding=True`), slides along the wall: the part of each blocked sub-step that goes
along the wall (grid walls are axis-aligned) is kept and the part into the wall is dropped.

Noisy actuation follows Habitat's PyRobot LoCoBot model: the body-frame displacement and the
rotation of each action get truncated Gaussian noise (means and variances below, scaled by a
multiplier). The pose is a (3,) float64 array (x, y, heading): metres, radians CCW from +x.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
import math

import numpy as np

AGENT_RADIUS_M = 0.18
FORWARD_STEP_M = 0.25
TURN_ANGLE_DEG = 30.0


class Action(IntEnum):
    """Habitat's ObjectNav action ids."""

    STOP = 0
    MOVE_FORWARD = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3


def check_action(action) -> Action:
    """The Action for `action` (an int 0..3 or an Action); ValueError/TypeError otherwise."""
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
        raise TypeError(f"action must be an int in 0..3, got {action!r} ({type(action).__name__})")
    try:
        return Action(int(action))
    except ValueError:
        raise ValueError(f"unknown action {action!r}; expected one of "
                         f"{[f'{a.value}={a.name}' for a in Action]}") from None


def wrap_angle(a: float) -> float:
    """Angle in radians wrapped to [-pi, pi) (returned unchanged if already inside)."""
    if -math.pi <= a < math.pi:
        return a
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def compose_pose(pose: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """pose ⊕ delta: apply a body-frame displacement delta = (forward, left, turn) to pose."""
    x, y, h = pose
    c, s = math.cos(h), math.sin(h)
    return np.array([x + c * delta[0] - s * delta[1], y + s * delta[0] + c * delta[1],
                     wrap_angle(h + delta[2])])


def relative_pose(reference: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """`pose` expressed in the body frame of `reference` (the inverse of compose_pose)."""
    dx, dy = pose[0] - reference[0], pose[1] - reference[1]
    c, s = math.cos(reference[2]), math.sin(reference[2])
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(pose[2] - reference[2])])


@dataclass(frozen=True)
class ActuationNoise:
    """Truncated Gaussian actuation noise of one controller (Habitat's PyRobot LoCoBot model).

    Means and variances (std = sqrt(variance)) of the body-frame translation noise
    (along, sideways) in metres and of the rotation noise in radians, for moves and turns.
    """

    name: str
    move_translation_mean: tuple[float, float]
    move_translation_var: tuple[float, float]
    move_rotation_mean: float
    move_rotation_var: float
    turn_translation_mean: tuple[float, float]
    turn_translation_var: tuple[float, float]
    turn_rotation_mean: float
    turn_rotation_var: float

    def sample(self, action: Action, forward_m: float, turn_rad: float, multiplier: float,
               rng: np.random.Generator) -> np.ndarray:
        """Body-frame displacement (forward m, left m, turn rad) of a noisy `action`.

        Noise is multiplier × N(mean, var); the along-motion noise of a move is truncated
        below at -0.95 × forward_m, the rotation noise of a turn at -0.95 × turn_rad (so a
        command never reverses), and the noise of a turn follows its direction.
        """
        if action == Action.MOVE_FORWARD:
            along = _truncated(rng, self.move_translation_mean[0], self.move_translation_var[0],
                               multiplier, -0.95 * forward_m)
            side = multiplier * rng.normal(self.move_translation_mean[1], math.sqrt(self.move_translation_var[1]))
            turn = multiplier * rng.normal(self.move_rotation_mean, math.sqrt(self.move_rotation_var))
            return np.array([forward_m + along, side, turn])
        if action in (Action.TURN_LEFT, Action.TURN_RIGHT):
            sign = 1.0 if action == Action.TURN_LEFT else -1.0
            along = multiplier * rng.normal(self.turn_translation_mean[0], math.sqrt(self.turn_translation_var[0]))
            side = multiplier * rng.normal(self.turn_translation_mean[1], math.sqrt(self.turn_translation_var[1]))
            turn = _truncated(rng, self.turn_rotation_mean, self.turn_rotation_var, multiplier, -0.95 * turn_rad)
            return np.array([along, sign * side, sign * (turn_rad + turn)])
        return np.zeros(3)


def _truncated(rng: np.random.Generator, mean: float, var: float, multiplier: float, lower: float) -> float:
    """multiplier × N(mean, var), resampled until it is >= lower (rejection is rare: the
    bounds lie more than 3 standard deviations below the mean)."""
    for _ in range(1000):
        value = multiplier * rng.normal(mean, math.sqrt(var))
        if value >= lower:
            return value
    return lower  # only reachable for absurd multipliers; the bound is the limit anyway


ACTUATION_NOISE = {
    "ilqr": ActuationNoise("ilqr", (0.014, 0.009), (0.006, 0.005), 0.008, 0.004,
                           (0.003, 0.003), (0.002, 0.003), 0.023, 0.012),
    "proportional": ActuationNoise("proportional", (0.017, 0.042), (0.007, 0.023), 0.031, 0.026,
                                   (0.001, 0.005), (0.001, 0.004), 0.043, 0.017),
}


@dataclass
class MotionResult:
    """Outcome of one action.

    pose: (3,) float64 new true pose. collided: the translation was blocked (fully or in
    part). ideal_pose: (3,) the pose the same command would have reached from the same start
    without actuation noise (equal to `pose` when noise is off) — what odometry reports.
    """

    pose: np.ndarray
    collided: bool
    ideal_pose: np.ndarray


class AgentMotion:
    """Moves the agent on a NavGrid.

    grid: a NavGrid (or any object with its `navigable` (R, C) bool, `origin` (2,) metres and
    `cell_size` metres, same conventions). forward_m, turn_deg: the action sizes (Habitat: 0.25 m, 30°).
    sliding: slide along walls on collision (Habitat) rather than stop. actuation_noise: the
    noise multiplier, 0 = exact motion. controller: "ilqr" (Habitat's default) or
    "proportional".
    """

    def __init__(self, grid, forward_m: float = FORWARD_STEP_M, turn_deg: float = TURN_ANGLE_DEG,
                 sliding: bool = True, actuation_noise: float = 0.0, controller: str = "ilqr"):
        for name, value in (("forward_m", forward_m), ("turn_deg", turn_deg)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value}")
        if not (math.isfinite(actuation_noise) and actuation_noise >= 0):
            raise ValueError(f"actuation_noise (a multiplier) must be >= 0, got {actuation_noise}")
        if controller not in ACTUATION_NOISE:
            raise ValueError(f"unknown controller {controller!r}; expected one of {sorted(ACTUATION_NOISE)}")
        cell = float(grid.cell_size)
        if not (math.isfinite(cell) and cell > 0):
            raise ValueError(f"grid.cell_size must be positive, got {cell}")
        self.grid = grid
        self._navigable = np.asarray(grid.navigable, dtype=bool)
        self._rows, self._cols = self._navigable.shape
        self._origin_x, self._origin_y = (float(v) for v in grid.origin)
        self._cell = cell
        self.forward_m = float(forward_m)
        self.turn_rad = math.radians(turn_deg)
        self.sliding = bool(sliding)
        self.actuation_noise = float(actuation_noise)
        self.noise_model = ACTUATION_NOISE[controller]
        self._max_substep = 0.5 * cell

    def commanded_delta(self, action: Action) -> np.ndarray:
        """Body-frame displacement (forward m, left m, turn rad) of an exact action."""
        if action == Action.MOVE_FORWARD:
            return np.array([self.forward_m, 0.0, 0.0])
        if action == Action.TURN_LEFT:
            return np.array([0.0, 0.0, self.turn_rad])
        if action == Action.TURN_RIGHT:
            return np.array([0.0, 0.0, -self.turn_rad])
        return np.zeros(3)

    def step(self, pose: np.ndarray, action, rng: np.random.Generator | None = None) -> MotionResult:
        """Apply `action` at `pose` ((3,) x, y, heading). rng draws the actuation noise; it
        is required when actuation_noise > 0 and ignored otherwise."""
        action = check_action(action)
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"pose must be a finite (3,) array (x, y, heading), got {pose!r}")
        ideal_delta = self.commanded_delta(action)
        ideal, ideal_collided = self._apply(pose, ideal_delta)
        if self.actuation_noise == 0.0 or action == Action.STOP:
            return MotionResult(ideal, ideal_collided, ideal.copy())
        if rng is None:
            raise ValueError("actuation noise is on: step() needs an rng")
        delta = self.noise_model.sample(action, self.forward_m, self.turn_rad, self.actuation_noise, rng)
        noisy, collided = self._apply(pose, delta)
        return MotionResult(noisy, collided, ideal)

    def _apply(self, pose: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, bool]:
        """Translate by the body-frame (delta[0], delta[1]) with collision, then turn."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        move = np.array([c * delta[0] - s * delta[1], s * delta[0] + c * delta[1]])
        xy, collided = self.sweep(pose[:2], move)
        return np.array([xy[0], xy[1], wrap_angle(pose[2] + delta[2])]), collided

    def is_free(self, x: float, y: float) -> bool:
        """Whether world point (x, y) lies in a navigable cell (False outside the grid).

        Scalar lookup with the NavGrid convention (row from y, column from x, `origin` the
        corner of cell (0, 0)): a sweep makes a handful of these per step, for which numpy's
        per-call overhead would cost more than the lookups."""
        col = math.floor((x - self._origin_x) / self._cell)
        row = math.floor((y - self._origin_y) / self._cell)
        return 0 <= row < self._rows and 0 <= col < self._cols and bool(self._navigable[row, col])

    def sweep(self, start: np.ndarray, move: np.ndarray) -> tuple[np.ndarray, bool]:
        """Move from `start` ((2,) metres) by `move` ((2,) metres) without leaving navigable
        cells. Returns the reached (2,) position and whether the move was blocked."""
        mx, my = float(move[0]), float(move[1])
        x, y = float(start[0]), float(start[1])
        length = math.hypot(mx, my)
        if length == 0.0:
            return np.array([x, y]), False
        n = max(1, math.ceil(length / self._max_substep))
        sx, sy = mx / n, my / n
        collided = False
        for k in range(1, n + 1):
            if not collided:
                # Positions from the start, not accumulated, so a free move ends exactly
                # at start + move.
                nx, ny = float(start[0]) + mx * k / n, float(start[1]) + my * k / n
                if self.is_free(nx, ny):
                    x, y = nx, ny
                    continue
                collided = True
                if not self.sliding:
                    break
            # Sliding: keep the full sub-step where free, else its larger axis component that
            # is free (the component along the wall; grid walls are axis-aligned), else stay.
            if self.is_free(x + sx, y + sy):
                x, y = x + sx, y + sy
            elif abs(sx) >= abs(sy):
                if sx != 0.0 and self.is_free(x + sx, y):
                    x += sx
                elif sy != 0.0 and self.is_free(x, y + sy):
                    y += sy
            else:
                if self.is_free(x, y + sy):
                    y += sy
                elif sx != 0.0 and self.is_free(x + sx, y):
                    x += sx
        return np.array([x, y]), collided
