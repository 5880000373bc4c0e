"""Sensor noise: Gaussian and Redwood depth noise, and noisy pose readings (odometry drift).

All models are off unless the world config asks for them, and draw every random number from
the `numpy.random.Generator` they are given, so a seeded world is reproducible.

Depth maps are (H, W) float32 planar depth in metres with 0 = invalid; invalid pixels stay 0.

Noisy pose, as implemented here: the body moves with the (noisy) actuation model of
`navfusion.sim.motion`, but the pose readings the agent receives follow the *commanded*
motion: each step the reading advances by the displacement the command would have produced
without actuation noise (collisions included: a command that hits a wall reads as the blocked
or sliding motion it would have been), expressed in the body frame. Readings therefore
drift from the true pose by the accumulated actuation noise, like wheel odometry that cannot
see slip. Without actuation noise there is nothing to drift, so noisy pose needs it on.
(Habitat's own GPS + compass sensor reports the true pose; that is the `pose_noise=False`
setting.)
"""
from __future__ import annotations

from importlib import resources
import math

import numpy as np

from navfusion.sim.motion import compose_pose, relative_pose

# Habitat's GaussianNoiseModel default intensity, applied to depth normalised to the sensor
# range [min_depth, max_depth]: sigma = intensity * (max_depth - min_depth).
HABITAT_GAUSSIAN_INTENSITY = 0.2
# Redwood sensor constants: focal length x baseline (m·px) and the disparity noise std (px),
# on the 640 x 480 sensor whose distortion table we use, with disparities in 1/8 px steps.
_REDWOOD_FOCAL_BASELINE = 35.130
_REDWOOD_DISPARITY_STD = 0.027778
_REDWOOD_SUBPIXEL = 8.0
_REDWOOD_JITTER_STD_PX = 0.25
_REDWOOD_MAX_DEPTH_M = 10.0
_SENSOR_W, _SENSOR_H = 640, 480


def check_depth(depth: np.ndarray) -> np.ndarray:
    """Validate an (H, W) float depth map (metres, finite, >= 0); returns it as float32."""
    depth = np.asarray(depth)
    if depth.ndim != 2 or depth.shape[0] == 0 or depth.shape[1] == 0:
        raise ValueError(f"depth must be a non-empty (H, W) array, got shape {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise TypeError(f"depth must be a float array (metres), got {depth.dtype}")
    depth = depth.astype(np.float32, copy=False)
    if not np.all(np.isfinite(depth)) or (depth < 0).any():
        raise ValueError("depth must be finite and >= 0 (0 = invalid); got NaN, inf or negative values")
    return depth


def _check_range(min_depth, max_depth) -> None:
    if not (math.isfinite(min_depth) and math.isfinite(max_depth) and 0 <= min_depth < max_depth):
        raise ValueError(f"need 0 <= min_depth < max_depth, got {min_depth}, {max_depth}")


class GaussianDepthNoise:
    """Additive N(0, sigma²) per valid pixel, then clipped to [min_depth, max_depth].

    Give either sigma_m (metres) or Habitat's intensity (sigma = intensity · (max_depth −
    min_depth), Habitat's default 0.2); with neither, Habitat's default is used.
    """

    def __init__(self, sigma_m: float | None = None, *, intensity: float | None = None,
                 min_depth: float = 0.5, max_depth: float = 5.0):
        _check_range(min_depth, max_depth)
        if sigma_m is not None and intensity is not None:
            raise ValueError("give sigma_m or intensity, not both")
        if sigma_m is None:
            intensity = HABITAT_GAUSSIAN_INTENSITY if intensity is None else float(intensity)
            if not (math.isfinite(intensity) and intensity >= 0):
                raise ValueError(f"intensity must be >= 0, got {intensity}")
            sigma_m = intensity * (max_depth - min_depth)
        if not (math.isfinite(sigma_m) and sigma_m >= 0):
            raise ValueError(f"sigma_m must be >= 0 (metres), got {sigma_m}")
        self.sigma_m = float(sigma_m)
        self.min_depth, self.max_depth = float(min_depth), float(max_depth)

    def __call__(self, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Noisy copy of `depth` ((H, W) float32 metres, 0 = invalid)."""
        depth = check_depth(depth)
        noise = rng.standard_normal(depth.shape, dtype=np.float32)
        noisy = np.clip(depth + np.float32(self.sigma_m) * noise, self.min_depth, self.max_depth)
        return np.where(depth > 0, noisy, np.float32(0.0)).astype(np.float32)


def load_redwood_table() -> np.ndarray:
    """The Redwood distortion table as (80, 80, 5) float32 (see navfusion/data/README.md)."""
    path = resources.files("navfusion") / "data" / "redwood-depth-dist-model.npy"
    with resources.as_file(path) as p:
        table = np.load(p, allow_pickle=False)
    if table.shape != (80, 400) or not np.issubdtype(table.dtype, np.floating) or not np.all(np.isfinite(table)):
        raise ValueError(f"corrupt Redwood table {path}: expected finite float (80, 400), "
                         f"got {table.dtype} {table.shape}")
    return table.astype(np.float32).reshape(80, 80, 5)


class RedwoodDepthNoise:
    """Redwood depth noise (Choi et al. 2015) as Habitat applies it, vectorised.

    Per pixel: jitter the read position by N(0, (0.25 m)²) px, read the depth at the even
    pixel below it (the sensor's 2x2 blocks), undistort with the depth-dependent table, and
    quantise the disparity 35.130 / d (std 0.027778 m px noise) to 1/8 px. Noise grows with
    depth (quadratically, through the disparity). m = noise_multiplier scales the jitter and
    disparity noise. Results outside [min_depth, max_depth] become 0 when a range is given.
    """

    def __init__(self, noise_multiplier: float = 1.0, min_depth: float | None = None,
                 max_depth: float | None = None):
        if not (math.isfinite(noise_multiplier) and noise_multiplier >= 0):
            raise ValueError(f"noise_multiplier must be >= 0, got {noise_multiplier}")
        if (min_depth is None) != (max_depth is None):
            raise ValueError("give both min_depth and max_depth, or neither")
        if min_depth is not None:
            _check_range(min_depth, max_depth)
        self.noise_multiplier = float(noise_multiplier)
        self.min_depth, self.max_depth = min_depth, max_depth
        self._table = load_redwood_table().reshape(-1)
        self._shape = None

    def _prepare(self, H: int, W: int) -> None:
        # Table cell of every (jittered) row and column: scale to the 640 x 480 sensor, then
        # rows of 6 px and columns of 8 px.
        rows = np.arange(H)
        cols = np.arange(W)
        sy = np.floor(rows / max(H - 1, 1) * (_SENSOR_H - 1) + 0.5).astype(np.int32)
        sx = np.floor(cols / max(W - 1, 1) * (_SENSOR_W - 1) + 0.5).astype(np.int32)
        self._row_cell = (sy // 6) * 80 * 5
        self._col_cell = (sx // 8) * 5
        self._rows = rows.astype(np.float32)[:, None]
        self._cols = cols.astype(np.float32)[None, :]
        self._shape = (H, W)

    def __call__(self, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Noisy copy of `depth` ((H, W) float32 metres, 0 = invalid)."""
        depth = check_depth(depth)
        H, W = depth.shape
        if self._shape != (H, W):
            self._prepare(H, W)
        m = np.float32(self.noise_multiplier)
        n = rng.standard_normal((3, H, W), dtype=np.float32)
        jitter = np.float32(_REDWOOD_JITTER_STD_PX) * m
        y = np.floor(np.clip(self._rows + jitter * n[0], 0, H - 1) + 0.5).astype(np.int32)
        x = np.floor(np.clip(self._cols + jitter * n[1], 0, W - 1) + 0.5).astype(np.int32)
        d = depth[y & ~1, x & ~1]  # y - y mod 2 for y >= 0
        d[d >= _REDWOOD_MAX_DEPTH_M] = 0.0

        # Undistort: linear interpolation between the two 2 m depth bins around d.
        i2 = np.floor((d + 1.0) * 0.5).astype(np.int32)
        i1 = i2 - 1
        a = (d - (2 * i1 + 1).astype(np.float32)) * np.float32(0.5)
        base = self._row_cell.take(y) + self._col_cell.take(x)
        t = self._table
        f = (1 - a) * t.take(base + np.clip(i1, 0, 4)) + a * t.take(base + np.clip(i2, 0, 4))
        valid = (f >= 1e-5) & (d > 0)
        undistorted = np.where(valid, d / np.where(valid, f, 1), 0)

        # Disparity noise and 1/8 px quantisation.
        disparity = np.float32(_REDWOOD_FOCAL_BASELINE) / np.where(valid, undistorted, 1)
        k = np.rint((disparity + np.float32(_REDWOOD_DISPARITY_STD) * m * n[2]) * np.float32(_REDWOOD_SUBPIXEL))
        valid &= k > 1e-5
        out = np.where(valid, np.float32(_REDWOOD_FOCAL_BASELINE * _REDWOOD_SUBPIXEL) / np.where(valid, k, 1), 0)
        out = out.astype(np.float32)
        out[depth == 0] = 0.0
        if self.min_depth is not None:
            out[(out < self.min_depth) | (out > self.max_depth)] = 0.0
        return out


def make_depth_noise(name: str, level: float = 1.0, min_depth: float = 0.5, max_depth: float = 5.0):
    """Depth noise model by name: "none" (returns None), "gaussian" (Habitat intensity 0.2 ×
    level) or "redwood" (noise_multiplier = level)."""
    if not (math.isfinite(level) and level >= 0):
        raise ValueError(f"depth noise level must be >= 0, got {level}")
    if name == "none":
        return None
    if name == "gaussian":
        return GaussianDepthNoise(intensity=HABITAT_GAUSSIAN_INTENSITY * level,
                                  min_depth=min_depth, max_depth=max_depth)
    if name == "redwood":
        return RedwoodDepthNoise(level, min_depth, max_depth)
    raise ValueError(f"unknown depth noise {name!r}; expected 'none', 'gaussian' or 'redwood'")


class OdometryPose:
    """Noisy pose readings: integrates commanded (noise-free) motion while the body moves
    noisily (see the module docstring for the exact definition).

    reading: (3,) float64 world-frame (x, y, heading) the agent believes it has.
    """

    def __init__(self, start_pose: np.ndarray):
        start = np.asarray(start_pose, dtype=np.float64)
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise ValueError(f"start_pose must be a finite (3,) array, got {start_pose!r}")
        self.reading = start.copy()

    def update(self, true_before: np.ndarray, ideal_after: np.ndarray) -> np.ndarray:
        """Advance the reading by the ideal step (from `true_before` to `ideal_after`, both
        world poses) taken in the reading's own frame. Returns the new reading."""
        self.reading = compose_pose(self.reading, relative_pose(true_before, ideal_after))
        return self.reading
