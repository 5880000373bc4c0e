"""Camera and frame conventions shared by the renderers, the fusion core and the 2D map.

World frame: metres, z up, the floor at z = 0, x/y span the ground plane.
Agent pose: (x, y, heading) with heading in radians, counter-clockwise from +x.
Camera frame (OpenCV): x right, y down, z forward; depth is planar z (not ray length).
Pixel (u, v) = (column, row) has its centre at integer coordinates, so the principal point of
an untilted pinhole camera is ((W - 1) / 2, (H - 1) / 2).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera with square pixels.

    Attributes: width, height in pixels; fx, fy, cx, cy in pixels.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float = 79.0) -> "Intrinsics":
        """Intrinsics of a camera with horizontal field of view `hfov_deg` (Habitat: 79°)."""
        if int(width) <= 0 or int(height) <= 0:
            raise ValueError(f"camera resolution must be positive, got {width}x{height}")
        if not 0.0 < float(hfov_deg) < 180.0:
            raise ValueError(f"hfov_deg must lie in (0, 180), got {hfov_deg}")
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(int(width), int(height), f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    def as_array(self) -> np.ndarray:
        """(4,) float64: fx, fy, cx, cy."""
        return np.array([self.fx, self.fy, self.cx, self.cy], dtype=np.float64)

    def rays(self) -> np.ndarray:
        """(H, W, 3) float32 camera-frame ray directions with z = 1 (so t along a ray = depth)."""
        u = (np.arange(self.width, dtype=np.float32) - self.cx) / self.fx
        v = (np.arange(self.height, dtype=np.float32) - self.cy) / self.fy
        d = np.empty((self.height, self.width, 3), dtype=np.float32)
        d[..., 0] = u[None, :]
        d[..., 1] = v[:, None]
        d[..., 2] = 1.0
        return d


def camera_to_world(x: float, y: float, heading: float, height: float, tilt: float = 0.0) -> np.ndarray:
    """(4, 4) float64 camera-to-world transform of a camera at (x, y, height) looking along
    `heading` (radians, CCW from +x), pitched down by `tilt` radians (0 = horizontal)."""
    ch, sh = math.cos(heading), math.sin(heading)
    ct, st = math.cos(tilt), math.sin(tilt)
    # Columns: right = (sin h, -cos h, 0), down = forward x right, forward = (cos h cos t,
    # sin h cos t, -sin t); written out because np.cross costs ~20 us per call.
    return np.array([[sh, -ch * st, ch * ct, x],
                     [-ch, -sh * st, sh * ct, y],
                     [0.0, -ct, -st, height],
                     [0.0, 0.0, 0.0, 1.0]])


def backproject(depth: np.ndarray, intrinsics: Intrinsics, pose: np.ndarray) -> np.ndarray:
    """World points of every pixel.

    depth: (H, W) float32 planar depth in metres (0 = invalid, still back-projected to the camera
    centre; mask it yourself). pose: (4, 4) camera-to-world. Returns (H, W, 3) float32 metres.
    """
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(f"depth shape {depth.shape} does not match the camera "
                         f"({intrinsics.height}, {intrinsics.width})")
    cam = intrinsics.rays() * depth[..., None].astype(np.float32)
    R = pose[:3, :3].astype(np.float32)
    t = pose[:3, 3].astype(np.float32)
    return cam @ R.T + t
