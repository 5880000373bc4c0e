"""Tests of navfusion.sim.noise: Gaussian and Redwood depth noise against their definitions,
odometry drift, seeding and validation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from navfusion.sim.motion import AgentMotion, compose_pose
from navfusion.sim.noise import (GaussianDepthNoise, OdometryPose, RedwoodDepthNoise, load_redwood_table,
                                 make_depth_noise)


def redwood_reference(depth: np.ndarray, n: np.ndarray, m: float, table: np.ndarray) -> np.ndarray:
    """Per-pixel loops written straight from the model's description (the spec)."""
    H, W = depth.shape
    out = np.zeros_like(depth)
    for j in range(H):
        for i in range(W):
            y = int(math.floor(min(max(j + 0.25 * m * n[0, j, i], 0), H - 1) + 0.5))
            x = int(math.floor(min(max(i + 0.25 * m * n[1, j, i], 0), W - 1) + 0.5))
            d = float(depth[y - y % 2, x - x % 2])
            if d >= 10.0:
                d = 0.0
            xs = int(math.floor(x / (W - 1) * 639 + 0.5))
            ys = int(math.floor(y / (H - 1) * 479 + 0.5))
            cell = table[ys // 6, xs // 8]
            i2 = int((d + 1) / 2)
            i1 = i2 - 1
            a = (d - (2 * i1 + 1)) / 2
            f = (1 - a) * cell[min(max(i1, 0), 4)] + a * cell[min(max(i2, 0), 4)]
            if f < 1e-5 or d == 0:
                continue
            d_undistorted = d / f
            k = round((35.130 / d_undistorted + 0.027778 * m * n[2, j, i]) * 8)
            if k > 1e-5 and depth[j, i] > 0:
                out[j, i] = 35.130 * 8 / k
    return out


class FixedNormals:
    """A stand-in Generator that returns prescribed standard normals."""

    def __init__(self, n):
        self.n = n

    def standard_normal(self, shape, dtype=np.float64):
        assert tuple(shape) == self.n.shape
        return self.n.astype(dtype)


def test_redwood_matches_reference_loops():
    rng = np.random.default_rng(0)
    H, W = 24, 32
    depth = rng.uniform(0.3, 9.0, (H, W)).astype(np.float32)
    depth[3:6, 4:9] = 0.0
    n = rng.standard_normal((3, H, W)).astype(np.float32)
    table = load_redwood_table()
    for m in (1.0, 3.0):
        fast = RedwoodDepthNoise(m)(depth, FixedNormals(n))
        ref = redwood_reference(depth, n.astype(np.float64), m, table.astype(np.float64))
        # float32 vs float64 may flip a rounding at a half-way disparity: allow a handful
        close = np.isclose(fast, ref, rtol=1e-4, atol=1e-5)
        assert close.mean() > 0.99, m


def test_redwood_noise_grows_with_depth_and_keeps_invalid_pixels():
    noise = RedwoodDepthNoise()
    rng = np.random.default_rng(1)
    spreads = []
    for z in (1.0, 2.0, 3.0, 4.0, 5.0):
        depth = np.full((120, 160), z, np.float32)
        depth[:, :8] = 0.0
        out = noise(depth, rng)
        assert np.all(out[:, :8] == 0)
        valid = out > 0
        assert valid.mean() > 0.8  # the table's dead corners drop some pixels
        spreads.append(np.std(out[valid] - z))
        assert abs(np.mean(out[valid]) - z) < 0.03 * z
    assert all(a < b for a, b in zip(spreads, spreads[1:]))
    assert spreads[-1] > 10 * spreads[0]
    # multiplier 0: only the table's distortion and the 1/8 px quantisation remain
    exact = RedwoodDepthNoise(0.0)(np.full((120, 160), 2.0, np.float32), rng)
    np.testing.assert_array_equal(exact, RedwoodDepthNoise(0.0)(np.full((120, 160), 2.0, np.float32), rng))


def test_redwood_range_and_speed_shape_changes():
    noise = RedwoodDepthNoise(1.0, min_depth=0.5, max_depth=5.0)
    rng = np.random.default_rng(2)
    out = noise(np.full((30, 40), 4.99, np.float32), rng)
    assert out.max() <= 5.0 and np.all((out == 0) | (out >= 0.5))
    assert noise(np.full((12, 16), 2.0, np.float32), rng).shape == (12, 16)  # re-prepared tables


def test_gaussian_noise_statistics():
    rng = np.random.default_rng(0)
    noise = GaussianDepthNoise(sigma_m=0.05)
    depth = np.full((200, 200), 2.5, np.float32)
    depth[:20] = 0
    out = noise(depth, rng)
    err = out[20:] - 2.5
    assert abs(err.mean()) < 0.002 and err.std() == pytest.approx(0.05, rel=0.05)
    assert np.all(out[:20] == 0)
    # clipped to the valid range
    near = noise(np.full((50, 50), 0.52, np.float32), rng)
    assert near.min() >= 0.5 and (near == 0.5).any()
    # Habitat's intensity is relative to the sensor range
    assert GaussianDepthNoise().sigma_m == pytest.approx(0.2 * 4.5)
    assert GaussianDepthNoise(intensity=0.1, min_depth=0.0, max_depth=10.0).sigma_m == pytest.approx(1.0)


def test_depth_noise_is_seeded():
    depth = np.random.default_rng(0).uniform(0.5, 5, (60, 80)).astype(np.float32)
    for noise in (GaussianDepthNoise(0.02), RedwoodDepthNoise()):
        a = noise(depth, np.random.default_rng(5))
        b = noise(depth, np.random.default_rng(5))
        c = noise(depth, np.random.default_rng(6))
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, c)
        assert a.dtype == np.float32


def test_make_depth_noise():
    assert make_depth_noise("none") is None
    g = make_depth_noise("gaussian", 0.5)
    assert isinstance(g, GaussianDepthNoise) and g.sigma_m == pytest.approx(0.1 * 4.5)
    r = make_depth_noise("redwood", 2.0)
    assert isinstance(r, RedwoodDepthNoise) and r.noise_multiplier == 2.0
    with pytest.raises(ValueError, match="unknown depth noise 'kinect'"):
        make_depth_noise("kinect")
    with pytest.raises(ValueError, match="level"):
        make_depth_noise("redwood", -1.0)


def test_invalid_depth_inputs():
    rng = np.random.default_rng(0)
    for noise in (GaussianDepthNoise(0.01), RedwoodDepthNoise()):
        with pytest.raises(ValueError, match="shape"):
            noise(np.zeros((3, 4, 1), np.float32), rng)
        with pytest.raises(TypeError, match="float"):
            noise(np.zeros((3, 4), np.int32), rng)
        with pytest.raises(ValueError, match="NaN"):
            noise(np.full((3, 4), np.nan, np.float32), rng)
        with pytest.raises(ValueError, match="negative"):
            noise(np.full((3, 4), -1.0, np.float32), rng)
    with pytest.raises(ValueError, match="not both"):
        GaussianDepthNoise(0.1, intensity=0.2)
    with pytest.raises(ValueError, match="sigma_m"):
        GaussianDepthNoise(-0.1)
    with pytest.raises(ValueError, match="noise_multiplier"):
        RedwoodDepthNoise(float("nan"))
    with pytest.raises(ValueError, match="min_depth"):
        RedwoodDepthNoise(1.0, min_depth=2.0, max_depth=1.0)


class OpenFloor:
    """A NavGrid stand-in: 30 x 30 m, all navigable (5 cm cells from the origin)."""

    cell_size = 0.05
    origin = np.zeros(2)
    navigable = np.ones((600, 600), bool)


def test_odometry_follows_commands_and_drifts():
    motion = AgentMotion(OpenFloor(), actuation_noise=1.0)
    rng = np.random.default_rng(0)
    start = np.array([5.0, 15.0, 0.0])
    true = start.copy()
    odo = OdometryPose(start)
    for _ in range(40):
        r = motion.step(true, 1, rng)
        odo.update(true, r.ideal_pose)
        true = r.pose
    # readings integrate exactly the commanded 40 x 0.25 m straight ahead ...
    np.testing.assert_allclose(odo.reading, compose_pose(start, np.array([10.0, 0.0, 0.0])), atol=1e-9)
    # ... while the body overshoots and veers (means 0.014 m along, 0.009 m sideways per step)
    assert np.hypot(*(true[:2] - odo.reading[:2])) > 0.2
    # no actuation noise: readings are the true pose
    exact = AgentMotion(OpenFloor())
    true = start.copy()
    odo = OdometryPose(start)
    for a in (1, 2, 1, 1, 3, 1):
        r = exact.step(true, a)
        odo.update(true, r.ideal_pose)
        true = r.pose
    np.testing.assert_allclose(odo.reading, true, atol=1e-12)
    with pytest.raises(ValueError, match="start_pose"):
        OdometryPose(np.zeros(2))


def test_redwood_table_is_packaged():
    table = load_redwood_table()
    assert table.shape == (80, 80, 5) and table.dtype == np.float32
    assert 0.0 <= table.min() and table.max() < 1.5
