"""Tests of navfusion.sim.motion: exact actions, collisions (stop and slide), noisy actuation
statistics, SE(2) helpers and validation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from navfusion.sim.motion import (ACTUATION_NOISE, Action, AgentMotion, check_action, compose_pose,
                                  relative_pose, wrap_angle)


class GridStub:
    """A NavGrid stand-in: cells of `cell_size` m from `origin`, rows along y, columns along x."""

    def __init__(self, navigable: np.ndarray, cell_size: float = 0.05, origin=(0.0, 0.0)):
        self.navigable = navigable
        self.cell_size = cell_size
        self.origin = np.asarray(origin, float)

    def is_navigable(self, xy):
        xy = np.atleast_2d(xy)
        col = np.floor((xy[:, 0] - self.origin[0]) / self.cell_size).astype(int)
        row = np.floor((xy[:, 1] - self.origin[1]) / self.cell_size).astype(int)
        inside = (row >= 0) & (row < self.navigable.shape[0]) & (col >= 0) & (col < self.navigable.shape[1])
        out = np.zeros(len(xy), bool)
        out[inside] = self.navigable[row[inside], col[inside]]
        return out


def room(width_m=4.0, depth_m=3.0, cell=0.05):
    """Free rectangle [0.2, width-0.2] x [0.2, depth-0.2] (walls inflated by 0.2 m)."""
    grid = np.zeros((int(round(depth_m / cell)), int(round(width_m / cell))), bool)
    m = int(round(0.2 / cell))
    grid[m:-m, m:-m] = True
    return GridStub(grid, cell)


def test_actions_are_habitat_ordered():
    assert [a.value for a in Action] == [0, 1, 2, 3]
    assert Action.STOP == 0 and Action.MOVE_FORWARD == 1 and Action.TURN_LEFT == 2 and Action.TURN_RIGHT == 3


def test_exact_actions():
    motion = AgentMotion(room())
    pose = np.array([1.0, 1.0, 0.3])
    r = motion.step(pose, Action.MOVE_FORWARD)
    np.testing.assert_allclose(r.pose, [1.0 + 0.25 * math.cos(0.3), 1.0 + 0.25 * math.sin(0.3), 0.3])
    assert not r.collided
    np.testing.assert_allclose(motion.step(pose, 2).pose, [1.0, 1.0, 0.3 + math.radians(30)])
    np.testing.assert_allclose(motion.step(pose, 3).pose, [1.0, 1.0, 0.3 - math.radians(30)])
    np.testing.assert_array_equal(motion.step(pose, Action.STOP).pose, pose)
    # twelve left turns come back to the start heading (wrapped)
    p = pose
    for _ in range(12):
        p = motion.step(p, Action.TURN_LEFT).pose
    assert wrap_angle(p[2] - pose[2]) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("heading", [0.0, 0.4, -1.2, 2.5])
def test_never_leaves_navigable_cells(heading):
    grid = room()
    rng = np.random.default_rng(1)
    for sliding in (True, False):
        motion = AgentMotion(grid, sliding=sliding, actuation_noise=1.0)
        pose = np.array([2.0, 1.5, heading])
        for _ in range(200):
            pose = motion.step(pose, rng.choice([1, 1, 1, 2, 3]), rng).pose
            assert grid.is_navigable(pose[None, :2])[0]


def test_collision_stop_versus_slide():
    grid = room()  # free x in [0.2, 3.8)
    pose = np.array([3.7, 1.5, math.radians(30)])  # heading into the right wall, 30° up
    stop = AgentMotion(grid, sliding=False).step(pose, Action.MOVE_FORWARD)
    slide = AgentMotion(grid, sliding=True).step(pose, Action.MOVE_FORWARD)
    assert stop.collided and slide.collided
    # stopping keeps the last free sub-step; sliding keeps moving along the wall (+y)
    assert stop.pose[0] < 3.8 and stop.pose[1] - 1.5 < 0.25 * math.sin(math.radians(30))
    assert slide.pose[1] == pytest.approx(1.5 + 0.25 * math.sin(math.radians(30)), abs=1e-9)
    assert slide.pose[1] > stop.pose[1]
    assert slide.pose[0] < 3.8
    # heading is unchanged by a collision
    assert stop.pose[2] == slide.pose[2] == pytest.approx(pose[2])
    # head-on into the wall: no sliding direction, no motion past the wall
    head_on = AgentMotion(grid, sliding=True).step(np.array([3.7, 1.5, 0.0]), Action.MOVE_FORWARD)
    assert head_on.collided and head_on.pose[0] < 3.8 and head_on.pose[1] == pytest.approx(1.5)


def test_thin_obstacle_is_not_jumped():
    nav = np.ones((40, 40), bool)
    nav[:, 20] = False  # a wall one cell (5 cm) thick at x in [1.0, 1.05)
    motion = AgentMotion(GridStub(nav), sliding=False)
    r = motion.step(np.array([0.9, 1.0, 0.0]), Action.MOVE_FORWARD)
    assert r.collided and r.pose[0] < 1.0


def test_noisy_actuation_statistics():
    motion = AgentMotion(room(20.0, 20.0), actuation_noise=1.0)
    rng = np.random.default_rng(0)
    start = np.array([10.0, 10.0, 0.0])
    fwd = np.array([relative_pose(start, motion.step(start, 1, rng).pose) for _ in range(4000)])
    model = ACTUATION_NOISE["ilqr"]
    assert fwd[:, 0].mean() - 0.25 == pytest.approx(model.move_translation_mean[0], abs=0.006)
    assert fwd[:, 0].std() == pytest.approx(math.sqrt(model.move_translation_var[0]), rel=0.1)
    assert fwd[:, 1].mean() == pytest.approx(model.move_translation_mean[1], abs=0.006)
    assert fwd[:, 2].std() == pytest.approx(math.sqrt(model.move_rotation_var), rel=0.1)
    assert fwd[:, 0].min() >= 0.05 * 0.25 - 1e-12  # truncated at -0.95 x the commanded 0.25 m
    right = np.array([relative_pose(start, motion.step(start, 3, rng).pose) for _ in range(4000)])
    left = np.array([relative_pose(start, motion.step(start, 2, rng).pose) for _ in range(4000)])
    turn = math.radians(30)
    # turn noise overshoots in the commanded direction, symmetric for left and right
    assert left[:, 2].mean() - turn == pytest.approx(model.turn_rotation_mean, abs=0.01)
    assert -right[:, 2].mean() - turn == pytest.approx(model.turn_rotation_mean, abs=0.01)
    assert left[:, 1].mean() == pytest.approx(-right[:, 1].mean(), abs=0.005)
    assert min(left[:, 2].min(), -right[:, 2].max()) >= 0.05 * turn - 1e-12


def test_noise_is_seeded_and_off_by_default():
    grid = room()
    pose = np.array([2.0, 1.5, 0.1])
    noisy = AgentMotion(grid, actuation_noise=2.0)
    a = [noisy.step(pose, 1, np.random.default_rng(7)).pose for _ in range(2)]
    np.testing.assert_array_equal(a[0], a[1])
    b = noisy.step(pose, 1, np.random.default_rng(8)).pose
    assert not np.allclose(a[0], b)
    exact = AgentMotion(grid)
    r = exact.step(pose, 1, np.random.default_rng(7))
    np.testing.assert_array_equal(r.pose, r.ideal_pose)
    # with noise, ideal_pose is the noise-free outcome of the same command
    r = noisy.step(pose, 1, np.random.default_rng(7))
    np.testing.assert_allclose(r.ideal_pose, exact.step(pose, 1).pose)
    with pytest.raises(ValueError, match="rng"):
        noisy.step(pose, 1)


def test_proportional_controller_is_noisier_sideways():
    grid = room(20.0, 20.0)
    start = np.array([10.0, 10.0, 0.0])
    spread = {}
    for controller in ("ilqr", "proportional"):
        motion = AgentMotion(grid, actuation_noise=1.0, controller=controller)
        rng = np.random.default_rng(3)
        spread[controller] = np.std([relative_pose(start, motion.step(start, 1, rng).pose)[1] for _ in range(2000)])
    assert spread["proportional"] > spread["ilqr"]


def test_se2_helpers_are_inverse():
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = np.array([*rng.normal(size=2), rng.uniform(-math.pi, math.pi)])
        b = np.array([*rng.normal(size=2), rng.uniform(-math.pi, math.pi)])
        np.testing.assert_allclose(compose_pose(a, relative_pose(a, b)), b, atol=1e-12)
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)


def test_invalid_actions_and_arguments():
    motion = AgentMotion(room())
    pose = np.array([1.0, 1.0, 0.0])
    for bad in (4, -1, 99):
        with pytest.raises(ValueError, match="unknown action"):
            motion.step(pose, bad)
    for bad in (1.0, "forward", None, True):
        with pytest.raises(TypeError, match="action"):
            check_action(bad)
    with pytest.raises(ValueError, match="pose"):
        motion.step(np.array([1.0, np.nan, 0.0]), 1)
    with pytest.raises(ValueError, match="pose"):
        motion.step(np.zeros(2), 1)
    with pytest.raises(ValueError, match="controller"):
        AgentMotion(room(), controller="pid")
    with pytest.raises(ValueError, match="actuation_noise"):
        AgentMotion(room(), actuation_noise=-1.0)
    with pytest.raises(ValueError, match="forward_m"):
        AgentMotion(room(), forward_m=0.0)
    assert check_action(np.int64(2)) is Action.TURN_LEFT
