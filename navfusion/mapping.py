"""The 2D semantic map M_2D: depth + semantics projected to the ground (paper Sec. 3.3).

The full map covers `full_size_m` x `full_size_m` metres around the episode start with square
cells of `cell_size_m`; its channels are

    0        obstacle   1 where points in the obstacle height band were seen
    1        explored   1 where the floor, an obstacle or free space in the view was seen
    2 + c    category c the highest probability of category c seen at a point projected there

all float32 in [0, 1]. Every channel only grows during an episode (max-accumulation, as in
SemExp), which lets the inflated obstacle map for the planner be updated incrementally.

Cell frame: cell (row, col) of the full map covers x in [x0 + col*s, x0 + (col+1)*s) and
y in [y0 + row*s, y0 + (row+1)*s) with x0 = y0 = -full_size_m / 2, so rows grow with y and
columns with x (the array is `map[y, x]`; draw it with `origin="lower"` to see it as seen from
above). Continuous cell coordinates put cell centres at integers (like the camera's pixel
centres), so the episode start (0, 0) lies at (R/2 - 0.5, C/2 - 0.5) and a heading measured CCW
from +x is also measured from the +col axis towards the +row axis.

The policies' observation is `local_window`: a `local_size` square crop, world-aligned (not
rotated with the agent, like SemExp and the release), with the agent's cell at index
(local_size // 2, local_size // 2) and zeros outside the full map.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from navfusion import _mapping
from navfusion.camera import Intrinsics
from navfusion.probabilities import IndexedProbabilities

OBSTACLE, EXPLORED, FIRST_CATEGORY = 0, 1, 2
MAX_COORDINATE_M = 1e6  # poses beyond this are refused (far outside any map)


@dataclass(frozen=True)
class MapConfig:
    """Parameters of the 2D semantic map (defaults: the release's 5 cm, 48 m, 240-cell map).

    The paper's text says 20 cm cells for its 240-cell map; `cell_size_m=0.2` gives that.
    Obstacles are points between `obstacle_height_m[0]` and `obstacle_height_m[1]` metres above
    the floor, which lies `camera_height_m` below the camera. Depth readings of `max_depth_m` or
    more are "no return": they clear the view but project no point. Cells within
    `inflation_radius_m` of an obstacle are not traversable (None: agent radius + half a cell,
    so that the agent's disc never overlaps an obstacle cell).
    """

    num_categories: int
    cell_size_m: float = 0.05
    full_size_m: float = 48.0
    local_size: int = 240
    camera_height_m: float = 0.88
    hfov_deg: float = 79.0
    obstacle_height_m: tuple[float, float] = (0.1, 1.5)
    max_depth_m: float = 5.0
    pixel_stride: int = 2
    agent_radius_m: float = 0.18
    inflation_radius_m: float | None = None
    category_min_prob: float = 0.0

    def __post_init__(self):
        if int(self.num_categories) != self.num_categories or self.num_categories < 1:
            raise ValueError(f"num_categories must be a positive integer, "
                             f"got {self.num_categories!r}")
        for name in ("cell_size_m", "full_size_m", "camera_height_m", "max_depth_m",
                     "agent_radius_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        cells = self.full_size_m / self.cell_size_m
        if abs(cells - round(cells)) > 1e-6 or round(cells) < 2:
            raise ValueError(f"full_size_m / cell_size_m must be an integer >= 2, got "
                             f"{self.full_size_m} / {self.cell_size_m} = {cells}")
        if int(self.local_size) != self.local_size or self.local_size < 2:
            raise ValueError(f"local_size must be an integer >= 2 cells, got {self.local_size!r}")
        lo, hi = self.obstacle_height_m
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"obstacle_height_m must be (low, high) with low < high, "
                             f"got {self.obstacle_height_m!r}")
        if not 0.0 < self.hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must lie in (0, 180), got {self.hfov_deg!r}")
        if int(self.pixel_stride) != self.pixel_stride or self.pixel_stride < 1:
            raise ValueError(f"pixel_stride must be a positive integer, got {self.pixel_stride!r}")
        if self.inflation_radius_m is not None and not (
                math.isfinite(self.inflation_radius_m) and self.inflation_radius_m >= 0):
            raise ValueError(f"inflation_radius_m must be None or >= 0, "
                             f"got {self.inflation_radius_m!r}")
        if not 0.0 <= self.category_min_prob <= 1.0:
            raise ValueError(f"category_min_prob must lie in [0, 1], "
                             f"got {self.category_min_prob!r}")

    @property
    def map_cells(self) -> int:
        """R = C, the full map's side in cells (960 for 48 m of 5 cm cells)."""
        return int(round(self.full_size_m / self.cell_size_m))

    @property
    def inflation_m(self) -> float:
        """The obstacle inflation radius actually used, metres."""
        if self.inflation_radius_m is None:
            return self.agent_radius_m + 0.5 * self.cell_size_m
        return float(self.inflation_radius_m)


@dataclass(frozen=True)
class MapUpdate:
    """What one `SemanticMap2D.update` added: newly explored area (m^2, the release's reward
    term), newly marked obstacle cells, and the number of depth points projected."""

    new_explored_m2: float
    new_obstacle_cells: int
    num_points: int


def disk_offsets(radius_cells: float) -> np.ndarray:
    """(K, 2) int64 (drow, dcol) offsets of the cells whose centres lie within `radius_cells`."""
    r = int(math.floor(radius_cells))
    d = np.arange(-r, r + 1)
    dr, dc = np.meshgrid(d, d, indexing="ij")
    keep = dr * dr + dc * dc <= radius_cells * radius_cells + 1e-9
    return np.stack([dr[keep], dc[keep]], axis=1).astype(np.int64)


@dataclass(frozen=True)
class _ViewGeometry:
    """Per image size: the subsampled pixels' normalised coordinates (a ray is (u, v, 1))."""

    u: np.ndarray            # (w,) float32, one per used column
    v: np.ndarray            # (h,) float32, one per used row
    column_rays: np.ndarray  # (w, 3) float64: each column's ray at the principal row


class SemanticMap2D:
    """The 2D semantic map of one episode; see the module docstring for frames and channels.

    Memory: (2 + M) x R x C float32 (85 MB for 21 categories on a 960^2 map) plus an R x C bool
    traversability map. `reset` clears only the part an episode touched.
    """

    def __init__(self, config: MapConfig):
        if not isinstance(config, MapConfig):
            raise TypeError(f"config must be a MapConfig, got {type(config).__name__}")
        self.config = config
        n = config.map_cells
        self._n = n
        self._full = np.zeros((2 + config.num_categories, n, n), dtype=np.float32)
        # Touch every page now: first writes to fresh pages fault, which otherwise doubles
        # the cost of the first episode's updates.
        self._full.fill(0.0)
        self._flat = self._full.reshape(-1)
        self._traversable = np.ones((n, n), dtype=bool)
        self._inflation = disk_offsets(config.inflation_m / config.cell_size_m)
        self._footprint = disk_offsets(config.agent_radius_m / config.cell_size_m)
        self._foot_r = int(np.abs(self._footprint).max())
        self._geometry: dict[tuple[int, int], _ViewGeometry] = {}
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything (start of an episode)."""
        if getattr(self, "_bounds", None) is not None:
            r0, r1, c0, c1 = self._bounds
            self._full[:, r0:r1, c0:c1] = 0.0
            m = int(np.abs(self._inflation).max()) + 1  # inflation stamps reach past the bounds
            self._traversable[max(0, r0 - m):r1 + m, max(0, c0 - m):c1 + m] = True
        self._bounds: tuple[int, int, int, int] | None = None
        self._explored_cells = 0
        self._category_max = np.zeros(self.config.num_categories, dtype=np.float32)

    @property
    def full(self) -> np.ndarray:
        """(2 + M, R, C) float32 read-only view of the full map (channels in the module doc)."""
        view = self._full.view()
        view.flags.writeable = False
        return view

    @property
    def shape(self) -> tuple[int, int]:
        """(R, C), the full map's size in cells."""
        return (self._n, self._n)

    @property
    def explored_area_m2(self) -> float:
        """Explored area so far, square metres."""
        return self._explored_cells * self.config.cell_size_m ** 2

    def known_bounds(self) -> tuple[int, int, int, int] | None:
        """(row0, row1, col0, col1), half-open, of the cells any update wrote; None if none.
        Outside it every channel is 0 and every cell traversable."""
        return self._bounds

    def traversable(self) -> np.ndarray:
        """(R, C) bool read-only: True where the agent's centre may go, i.e. farther than the
        inflation radius from every obstacle cell; unknown cells count as free."""
        view = self._traversable.view()
        view.flags.writeable = False
        return view

    # ------------------------------------------------------------- conversions
    def world_to_cell(self, xy) -> np.ndarray:
        """(..., 2) world (x, y) metres -> (..., 2) float64 continuous (row, col), centres at
        integers."""
        xy = _as_points(xy, "xy")
        s, half = self.config.cell_size_m, self._n / 2.0
        if xy.shape == (2,):  # the agent's position, every step: the same arithmetic on scalars
            x, y = float(xy[0]), float(xy[1])
            return np.array([y / s + half - 0.5, x / s + half - 0.5])
        return np.stack([xy[..., 1] / s + half - 0.5, xy[..., 0] / s + half - 0.5], axis=-1)

    def cell_to_world(self, rc) -> np.ndarray:
        """(..., 2) continuous or integer (row, col) -> (..., 2) float64 world (x, y) metres of
        the point (for integers: the cell centre)."""
        rc = _as_points(rc, "rc")
        s, half = self.config.cell_size_m, self._n / 2.0
        return np.stack([(rc[..., 1] - half + 0.5) * s, (rc[..., 0] - half + 0.5) * s], axis=-1)

    def cell_index(self, xy) -> np.ndarray:
        """(..., 2) world (x, y) -> (..., 2) int64 (row, col) of the cell containing the point
        (may lie outside the map; check with `in_bounds`)."""
        return np.floor(self.world_to_cell(xy) + 0.5).astype(np.int64)

    def in_bounds(self, rc) -> np.ndarray:
        """(...,) bool: whether integer cells (..., 2) lie inside the full map."""
        rc = np.asarray(rc)
        return np.all((rc >= 0) & (rc < self._n), axis=-1)

    def local_origin(self, agent_xy) -> tuple[int, int]:
        """Full-map (row, col) of local cell (0, 0) for an agent at world `agent_xy`; the agent's
        cell is local (local_size // 2, local_size // 2). May be negative near the map edge."""
        r, c = self.cell_index(np.asarray(agent_xy, dtype=np.float64).reshape(2))
        half = self.config.local_size // 2
        return int(r) - half, int(c) - half

    @staticmethod
    def full_to_local(rc, origin: tuple[int, int]) -> np.ndarray:
        """(..., 2) full-map (row, col) -> local-window (row, col) for a window at `origin`."""
        return np.asarray(rc) - np.asarray(origin)

    @staticmethod
    def local_to_full(rc, origin: tuple[int, int]) -> np.ndarray:
        """(..., 2) local-window (row, col) -> full-map (row, col) for a window at `origin`."""
        return np.asarray(rc) + np.asarray(origin)

    # ------------------------------------------------------------------ views
    def local_window(self, agent_xy, out: np.ndarray | None = None, dtype=np.float32) -> np.ndarray:
        """(2 + M, L, L) world-aligned crop of the full map around the agent (L = local_size,
        origin `local_origin(agent_xy)`), zeros outside the full map and where nothing was seen.

        dtype: float32 (the values) or uint8 (round(255 * value), every channel lies in [0, 1]:
        the policies' map at a quarter of the bytes). `out`, if given, must be a C-contiguous
        array of that shape and dtype and is filled and returned."""
        dtype = np.dtype(dtype)
        if dtype not in (np.float32, np.uint8):
            raise ValueError(f"dtype must be float32 or uint8, got {dtype}")
        L = self.config.local_size
        shape = (self._full.shape[0], L, L)
        if out is None:
            out = np.zeros(shape, dtype=dtype)
        else:
            if (not isinstance(out, np.ndarray) or out.shape != shape or out.dtype != dtype
                    or not out.flags.c_contiguous):
                raise ValueError(f"out must be a C-contiguous {dtype} array of shape {shape}, got "
                                 f"{getattr(out, 'dtype', type(out))} {getattr(out, 'shape', '')}")
            out.fill(0)
        if self._bounds is None:  # nothing seen yet
            return out
        # Only the cells ever updated (`_bounds`) can be non-zero.
        r0, c0 = self.local_origin(agent_xy)
        b0, b1, b2, b3 = self._bounds
        fr0, fr1 = max(r0, b0), min(r0 + L, b1)
        fc0, fc1 = max(c0, b2), min(c0 + L, b3)
        if fr0 < fr1 and fc0 < fc1:
            src = self._full[:, fr0:fr1, fc0:fc1]
            dst = out[:, fr0 - r0:fr1 - r0, fc0 - c0:fc1 - c0]
            if dtype == np.uint8:
                _mapping.to_bytes(src, dst)  # = np.rint(src * np.float32(255)), in one pass
            else:
                dst[...] = src
        return out

    def category_cells(self, category: int, threshold: float) -> np.ndarray:
        """(K, 2) int64 full-map (row, col) of the cells whose category-`category` value (the
        highest probability seen there) exceeds `threshold`: the 2D-only target test of the
        `fixed2d` baseline. Empty (0, 2) when there is none."""
        M = self.config.num_categories
        if isinstance(category, bool) or int(category) != category or not 0 <= category < M:
            raise ValueError(f"category must be an integer in [0, {M}), got {category!r}")
        if not (isinstance(threshold, (int, float, np.floating)) and 0.0 <= threshold < 1.0):
            raise ValueError(f"threshold must lie in [0, 1), got {threshold!r}")
        if self._bounds is None or self._category_max[category] <= threshold:
            return np.zeros((0, 2), dtype=np.int64)
        r0, r1, c0, c1 = self._bounds
        hits = np.argwhere(self._full[FIRST_CATEGORY + int(category), r0:r1, c0:c1] > threshold)
        return hits + np.array([r0, c0], dtype=np.int64)

    # ----------------------------------------------------------------- update
    def update(self, depth: np.ndarray, semantic: np.ndarray | None, camera_to_world: np.ndarray,
               agent_pose) -> MapUpdate:
        """Project one frame into the map.

        depth: (H, W) float planar depth, metres; 0 = invalid, >= max_depth_m = no return.
        semantic: (H, W, M + 1) float probabilities, background last, or None (no categories),
            or the same as `IndexedProbabilities` (read without the dense image).
        camera_to_world: (4, 4) camera (OpenCV axes) to episode frame, e.g.
            `camera_to_world(x, y, heading, camera_height_m)`.
        agent_pose: (x, y, heading) in the episode frame (metres, radians); its disc is marked
            explored, since the agent stands there.
        Every `pixel_stride`-th pixel in both directions is used; depth and semantics are read
        as float32. Bad input raises before anything changes. The projection runs in C++
        (`csrc/map_update.cpp`), bit for bit `update_numpy`.
        """
        cfg = self.config
        d, semantic, T, pose, geo = self._check_frame(depth, semantic, camera_to_world, agent_pose)
        k, s = cfg.pixel_stride, cfg.cell_size_m
        index = None
        if isinstance(semantic, IndexedProbabilities):
            semantic, index = semantic.table, semantic.index[::k, ::k]
        elif semantic is not None:
            semantic = semantic[::k, ::k]
            if semantic.dtype != np.float32:
                semantic = semantic.astype(np.float32)  # read as float32, like the depth
        lo, hi = cfg.obstacle_height_m
        touched, new_explored, new_obstacles, num_points, r0, r1, c0, c1 = _mapping.update_map(
            d, semantic, index, geo.u, geo.v, T, self._directions(geo, T), float(pose[0]), float(pose[1]),
            self._full, self._traversable, self._category_max, s, cfg.max_depth_m, lo, hi,
            cfg.camera_height_m, cfg.category_min_prob, self._inflation, self._footprint, self._foot_r)
        if not touched:  # the whole view lies outside the map
            return MapUpdate(0.0, 0, num_points)
        self._explored_cells += new_explored
        self._grow_bounds(r0, r1, c0, c1)
        return MapUpdate(new_explored * s * s, new_obstacles, num_points)

    def update_numpy(self, depth: np.ndarray, semantic: np.ndarray | None, camera_to_world: np.ndarray,
                     agent_pose) -> MapUpdate:
        """`update` in numpy: the reference the C++ update (`navfusion._mapping.update_map`) is
        tested against, bit for bit for float32 input (2-3x slower; `bench_planning.py`).
        Unlike `update`, a bad semantic value is found only after the explored and obstacle
        channels have changed."""
        cfg = self.config
        if isinstance(semantic, IndexedProbabilities):
            semantic = semantic.dense()
        d, semantic, T, pose, geo = self._check_frame(depth, semantic, camera_to_world, agent_pose)
        k, s, n = cfg.pixel_stride, cfg.cell_size_m, self._n
        max_depth = np.float32(cfg.max_depth_m)
        hit = (d > 0) & (d < max_depth)
        ranged = np.minimum(d, max_depth)  # invalid pixels stay 0, so they reach nowhere

        # Offsets of the points from the camera in world axes. A ray is (u, v, 1), so each
        # component is depth * (a column term + a row term): three broadcasts, no matmul.
        R = T[:3, :3].astype(np.float32)
        col_term = geo.u[:, None] * R[:, 0] + R[:, 2]  # (w, 3)
        row_term = geo.v[:, None] * R[:, 1]            # (h, 3)
        dx = ranged * (col_term[None, :, 0] + row_term[:, None, 0])
        dy = ranged * (col_term[None, :, 1] + row_term[:, None, 1])
        dz = ranged * (col_term[None, :, 2] + row_term[:, None, 2])
        h_dist = np.sqrt(dx * dx + dy * dy)
        lo, hi = cfg.obstacle_height_m
        ch = cfg.camera_height_m
        obstacle = hit & (dz >= np.float32(lo - ch)) & (dz <= np.float32(hi - ch))
        free_range = self._free_range(obstacle, dz, h_dist) / s  # (w,) cells

        # Continuous cell coordinates (centres at integers) of the camera; cells of the points.
        cam_r = float(T[1, 3]) / s + n / 2.0 - 0.5
        cam_c = float(T[0, 3]) / s + n / 2.0 - 0.5
        inv_s = np.float32(1.0 / s)
        fr = dy * inv_s + np.float32(cam_r + 0.5)
        fc = dx * inv_s + np.float32(cam_c + 0.5)
        inside = hit & (fr >= 0) & (fr < n) & (fc >= 0) & (fc < n)
        directions = self._directions(geo, T)
        fan = np.array([cam_r, cam_c]) + free_range[:, None] * directions  # (w, 2) (row, col)
        # The fan covers the points in front of each column's free range; the others (the
        # obstacles themselves, anything seen beyond or above them) are marked one by one.
        beyond = np.flatnonzero(inside & (h_dist * inv_s > free_range.astype(np.float32) - 1.0))
        pr = fr.ravel()[beyond].astype(np.intp)  # floor, since >= 0
        pc = fc.ravel()[beyond].astype(np.intp)
        ar = int(math.floor(pose[1] / s + n / 2.0))
        ac = int(math.floor(pose[0] / s + n / 2.0))
        foot = self._footprint + (ar, ac)
        if not (self._foot_r <= ar < n - self._foot_r and self._foot_r <= ac < n - self._foot_r):
            foot = foot[np.all((foot >= 0) & (foot < n), axis=1)]

        # One crop holds the fan, the points and the footprint.
        lo_r = min(fan[:, 0].min(), cam_r, ar - self._foot_r)
        hi_r = max(fan[:, 0].max(), cam_r, ar + self._foot_r)
        lo_c = min(fan[:, 1].min(), cam_c, ac - self._foot_r)
        hi_c = max(fan[:, 1].max(), cam_c, ac + self._foot_r)
        if pr.size:
            lo_r, hi_r = min(lo_r, pr.min()), max(hi_r, pr.max())
            lo_c, hi_c = min(lo_c, pc.min()), max(hi_c, pc.max())
        r0, c0 = max(0, int(math.floor(lo_r)) - 1), max(0, int(math.floor(lo_c)) - 1)
        r1, c1 = min(n, int(math.ceil(hi_r)) + 2), min(n, int(math.ceil(hi_c)) + 2)
        num_points = int(np.count_nonzero(hit))
        if r0 >= r1 or c0 >= c1:  # the whole view lies outside the map
            return MapUpdate(0.0, 0, num_points)
        seen = np.zeros((r1 - r0, c1 - c0), dtype=np.uint8)
        fill_fan(seen, (cam_r - r0, cam_c - c0), directions, free_range)
        seen.ravel()[(pr - r0) * (c1 - c0) + (pc - c0)] = 1
        seen[foot[:, 0] - r0, foot[:, 1] - c0] = 1
        explored = self._full[EXPLORED, r0:r1, c0:c1]
        new_explored = int(np.count_nonzero(seen > explored))
        np.maximum(explored, seen, out=explored)
        self._explored_cells += new_explored

        hits = np.flatnonzero(obstacle & inside)
        cells = fr.ravel()[hits].astype(np.intp) * n + fc.ravel()[hits].astype(np.intp)
        new_obstacles = self._add_obstacles(cells)
        if semantic is not None:
            self._add_categories(semantic[::k, ::k], inside, fr, fc)
        self._grow_bounds(r0, r1, c0, c1)
        return MapUpdate(new_explored * s * s, new_obstacles, num_points)

    # ---------------------------------------------------------------- helpers
    def _check_frame(self, depth, semantic, camera_to_world, agent_pose):
        """The checked frame of `update`: the used pixels' depth (h, w) float32, the semantic
        image (H, W, M + 1), an IndexedProbabilities or None, T (4, 4) float64, the pose (3,)
        float64, the geometry."""
        cfg = self.config
        depth = _check_image(depth, "depth", 2)
        H, W = depth.shape
        if semantic is not None:
            if not isinstance(semantic, IndexedProbabilities):  # (its table is float32 by construction)
                semantic = _check_image(semantic, "semantic", 3)
            if semantic.shape != (H, W, cfg.num_categories + 1):
                raise ValueError(f"semantic must have shape {(H, W, cfg.num_categories + 1)} "
                                 f"(H, W, M + 1), got {semantic.shape}")
        T = np.asarray(camera_to_world, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"camera_to_world must be a finite (4, 4) matrix, got shape {T.shape}")
        if np.abs(T[:3, :3]).max() > 1.0 + 1e-3:
            raise ValueError("camera_to_world's upper-left 3x3 block must be a rotation (entries in [-1, 1])")
        pose = np.asarray(agent_pose, dtype=np.float64)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"agent_pose must be finite (x, y, heading), got {agent_pose!r}")
        if max(np.abs(T[:3, 3]).max(), np.abs(pose[:2]).max()) > MAX_COORDINATE_M:
            raise ValueError(f"camera_to_world's translation and agent_pose must lie within "
                             f"+-{MAX_COORDINATE_M:g} m of the episode start")
        k = cfg.pixel_stride
        d = np.ascontiguousarray(depth[::k, ::k], dtype=np.float32)  # (h, w)
        lowest = d.min()
        if not lowest >= 0:  # also catches NaN
            raise ValueError(f"depth must be >= 0 and not NaN, got minimum {lowest}")
        return d, semantic, np.ascontiguousarray(T), pose, self._view_geometry(H, W)

    @staticmethod
    def _directions(geo: _ViewGeometry, T: np.ndarray) -> np.ndarray:
        """(w, 2) float64 unit (row, col) direction of each used column's ray in the map."""
        bearing = geo.column_rays @ T[:3, :3].T[:, :2]  # (w, 2) world xy of each column's ray
        return np.ascontiguousarray(bearing[:, ::-1] / np.maximum(np.hypot(bearing[:, :1], bearing[:, 1:]), 1e-12))

    def _view_geometry(self, H: int, W: int) -> _ViewGeometry:
        geo = self._geometry.get((H, W))
        if geo is None:
            intr = Intrinsics.from_hfov(W, H, self.config.hfov_deg)
            k = self.config.pixel_stride
            u = ((np.arange(0, W, k) - intr.cx) / intr.fx).astype(np.float32)
            v = ((np.arange(0, H, k) - intr.cy) / intr.fy).astype(np.float32)
            # Each column's ray at the principal row: horizontal when the camera is untilted.
            column_rays = np.stack([u, np.zeros_like(u), np.ones_like(u)], axis=1)
            column_rays = column_rays.astype(np.float64)
            geo = self._geometry[(H, W)] = _ViewGeometry(u, v, column_rays)
        return geo

    def _free_range(self, obstacle, dz, h_dist) -> np.ndarray:
        """(w,) float64 horizontal distance, metres, up to which each image column saw the
        obstacle band empty: the nearest obstacle point if any, else the farthest distance a
        ray of the column travelled inside (or below) the band. A ray that climbs above the
        band only clears it up to where it leaves it; invalid rays (depth 0) clear nothing."""
        climb = np.float32(self.config.obstacle_height_m[1] - self.config.camera_height_m)
        dz, h_dist = dz.reshape(obstacle.shape), h_dist.reshape(obstacle.shape)
        if climb > 0:
            clear = h_dist * np.minimum(np.float32(1.0), climb / np.maximum(dz, climb))
        else:  # camera above the band: only rays that end at or below its top clear it
            clear = np.where(dz <= climb, h_dist, np.float32(0.0))
        nearest_obstacle = np.where(obstacle, h_dist, np.float32(np.inf)).min(axis=0)
        return np.minimum(nearest_obstacle, clear.max(axis=0)).astype(np.float64)

    def _add_obstacles(self, cells: np.ndarray) -> int:
        """Mark obstacle cells (flat indices into one channel); inflate the new ones into the
        traversability map. Returns the number of new obstacle cells."""
        obstacle = self._flat[:self._n * self._n]
        new = np.unique(cells[obstacle[cells] == 0])
        if new.size == 0:
            return 0
        obstacle[new] = 1.0
        n = self._n
        rr = (new // n)[:, None] + self._inflation[:, 0]
        cc = (new % n)[:, None] + self._inflation[:, 1]
        ok = (rr >= 0) & (rr < n) & (cc >= 0) & (cc < n)
        self._traversable[rr[ok], cc[ok]] = False
        return int(new.size)

    def _add_categories(self, semantic: np.ndarray, inside: np.ndarray, fr: np.ndarray,
                        fc: np.ndarray) -> None:
        """Max-accumulate, per cell, the probability of each point's argmax category.

        semantic: (h, w, M + 1) the used pixels' probabilities; inside: (h, w) which points
        landed in the map; fr, fc: (h, w) their cell coordinates (floor = cell). Pixels whose
        background probability exceeds 1/2 cannot have another argmax (probabilities sum to at
        most 1), so only the others are gathered: usually a small part of the frame.
        """
        M = self.config.num_categories
        background = semantic[..., M]
        lowest = background.min()
        if not lowest >= 0.0:  # also catches NaN
            raise ValueError(f"semantic probabilities must lie in [0, 1], got {lowest}")
        picked = np.flatnonzero(inside & (background <= 0.5))
        if picked.size == 0:
            return
        rows, cols = np.divmod(picked, inside.shape[1])
        probs = semantic[rows, cols]  # (K, M + 1)
        lowest, highest = probs.min(), probs.max()
        if not (lowest >= 0.0 and highest <= 1.0 + 1e-4):  # also catches NaN
            raise ValueError(f"semantic probabilities must lie in [0, 1], got range "
                             f"[{lowest}, {highest}]")
        label = probs.argmax(axis=1)
        p = probs[np.arange(len(label)), label]
        good = (label != M) & (p > 0.0) & (p >= self.config.category_min_prob)
        if not good.any():
            return
        label, p = label[good], p[good].astype(np.float32)
        rows, cols = rows[good], cols[good]
        cells = fr[rows, cols].astype(np.int64) * self._n + fc[rows, cols].astype(np.int64)
        np.maximum.at(self._flat, (FIRST_CATEGORY + label) * (self._n * self._n) + cells, p)
        np.maximum.at(self._category_max, label, p)

    def _grow_bounds(self, r0: int, r1: int, c0: int, c1: int) -> None:
        if self._bounds is None:
            self._bounds = (r0, r1, c0, c1)
        else:
            b = self._bounds
            self._bounds = (min(b[0], r0), max(b[1], r1), min(b[2], c0), max(b[3], c1))


def fill_fan(mask: np.ndarray, apex, directions: np.ndarray, ranges: np.ndarray) -> None:
    """Set to 1 the cells of `mask` ((h, w) C-contiguous uint8) whose centres lie inside the fan
    polygon apex, p_0, ..., p_{k-1} with p_j = apex + ranges[j] * directions[j] (continuous
    (row, col), cell centres at integers; directions (k, 2) unit vectors ordered by bearing and
    spanning < 180 degrees; ranges (k,) >= 0 in cells), or within half a cell of the apex.

    A C++ scanline fill (`csrc/fan_fill.cpp`; ~20 us for an 80-ray fan over 160^2 cells, half
    of it these checks); it sets the same cells as `fill_fan_numpy`, the readable reference (a
    cell centre exactly on an edge may go either way). Needs no OpenCV, so every machine maps
    the same cells."""
    if not (isinstance(mask, np.ndarray) and mask.dtype == np.uint8 and mask.ndim == 2
            and mask.flags.c_contiguous and mask.flags.writeable):
        raise ValueError(f"mask must be a writeable C-contiguous (h, w) uint8 array, got "
                         f"{getattr(mask, 'dtype', type(mask))} {getattr(mask, 'shape', '')}")
    apex = np.asarray(apex, dtype=np.float64).reshape(2)
    directions = np.ascontiguousarray(directions, dtype=np.float64)
    ranges = np.ascontiguousarray(ranges, dtype=np.float64)
    if not (np.all(np.isfinite(apex)) and np.all(np.isfinite(directions))
            and np.all(np.isfinite(ranges))):
        raise ValueError("apex, directions and ranges must be finite")
    _mapping.fill_fan(mask, float(apex[0]), float(apex[1]), directions, ranges)


def fill_fan_numpy(mask: np.ndarray, apex, directions: np.ndarray, ranges: np.ndarray) -> None:
    """Exact cell-centre version of `fill_fan` (the reference for its C++ path): a cell is
    inside when its bearing from the apex lies between two consecutive directions and it is no
    farther than the chord joining their end points (or within half a cell of the apex)."""
    apex = np.asarray(apex, dtype=np.float64)
    directions = np.asarray(directions, dtype=np.float64)
    ranges = np.asarray(ranges, dtype=np.float64)
    h, w = mask.shape
    rows, cols = np.mgrid[0:h, 0:w]
    q = np.stack([rows - apex[0], cols - apex[1]], axis=-1)
    dist = np.hypot(q[..., 0], q[..., 1])
    # Bearings about the fan's middle direction, so that they never wrap around +-pi.
    mid = directions[len(directions) // 2]
    axis = math.atan2(mid[0], mid[1])
    wrap = lambda a: (a + math.pi) % (2 * math.pi) - math.pi  # noqa: E731
    ang_d = wrap(np.arctan2(directions[:, 0], directions[:, 1]) - axis)
    order = np.argsort(ang_d, kind="stable")
    ang_d, ends = ang_d[order], (ranges[:, None] * directions)[order]
    ang_q = wrap(np.arctan2(q[..., 0], q[..., 1]) - axis)
    inside = dist <= 0.5
    if len(ang_d) >= 2:
        j = np.clip(np.searchsorted(ang_d, ang_q) - 1, 0, len(ang_d) - 2)
        a, b = ends[j], ends[j + 1]
        e = q / np.maximum(dist, 1e-12)[..., None]
        chord = b - a
        den = e[..., 0] * chord[..., 1] - e[..., 1] * chord[..., 0]
        num = a[..., 0] * chord[..., 1] - a[..., 1] * chord[..., 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            reach = np.where(np.abs(den) > 1e-12, num / den, 0.0)
        inside |= (ang_q >= ang_d[0]) & (ang_q <= ang_d[-1]) & (dist <= reach)
    mask[inside] = 1


def _as_points(a, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.shape[-1:] != (2,):
        raise ValueError(f"{name} must have shape (..., 2), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a}")
    return a


def _check_image(a, name: str, ndim: int) -> np.ndarray:
    if not isinstance(a, np.ndarray):
        raise TypeError(f"{name} must be a numpy array, got {type(a).__name__}")
    if a.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions, got shape {a.shape}")
    if not np.issubdtype(a.dtype, np.floating):
        raise TypeError(f"{name} must be a floating-point array, got dtype {a.dtype}")
    return a
