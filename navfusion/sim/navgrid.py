"""The navigability grid: where the agent's centre may stand, and geodesic distances.

A cell is navigable when its centre lies over floor and every piece of geometry between
`min_height` (0.05 m: rugs and thresholds do not block) and `agent_height` (0.88 m, Habitat's
agent) is farther than `agent_radius` (horizontally) from that centre.

How it is computed, exactly and conservatively: every triangle in the height band is tested
against the prism "cell square x band" of every cell under its bounding box with a
separating-axis test (see `rasterize_band`); cells it touches are *occupied*, and so are cells
whose centre lies inside a closed volume at mid-band height (`solid_cells`). A cell is then
blocked if any occupied cell's square comes within agent_radius of its centre (a dilation
with the exact "point to square" kernel), so no navigable centre is within agent_radius of
geometry. Only the largest 4-connected navigable component is kept
(pockets behind furniture cannot be reached from anywhere else), so any two navigable cells
are connected.

Grid conventions: row index follows y, column index follows x, cell (0, 0) has its corner at
`origin`; cell (r, c) has its centre at origin + ((c + 0.5) * cell_size, (r + 0.5) * cell_size).
The origin is offset half a cell from the 5 cm lattice house walls are built on, so wall faces
cross cell centres instead of lying on cell borders.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage


@dataclass
class NavGrid:
    """navigable: (R, C) bool; origin: (2,) float64 world (x, y) of cell (0, 0)'s corner;
    cell_size: metres. occupied / structure: (R, C) bool cells touched by any / by structural
    (wall) geometry in the agent's height band, before inflation (None if unknown)."""

    navigable: np.ndarray
    origin: np.ndarray
    cell_size: float = 0.05
    agent_radius: float = 0.18
    occupied: np.ndarray | None = None
    structure: np.ndarray | None = None

    def __post_init__(self):
        nav = np.asarray(self.navigable)
        if nav.ndim != 2 or nav.dtype != np.bool_:
            raise TypeError(f"NavGrid.navigable must be a 2-D bool array, got {nav.dtype} {nav.shape}")
        self.navigable = nav
        origin = np.asarray(self.origin, dtype=np.float64)
        if origin.shape != (2,) or not np.isfinite(origin).all():
            raise ValueError(f"NavGrid.origin must be 2 finite numbers, got {self.origin!r}")
        self.origin = origin
        if not (np.isfinite(self.cell_size) and self.cell_size > 0):
            raise ValueError(f"NavGrid.cell_size must be > 0 metres, got {self.cell_size}")
        for name in ("occupied", "structure"):
            m = getattr(self, name)
            if m is not None and (np.shape(m) != nav.shape or np.asarray(m).dtype != np.bool_):
                raise ValueError(f"NavGrid.{name} must be a bool array of shape {nav.shape}")

    @property
    def shape(self) -> tuple[int, int]:
        return self.navigable.shape

    def world_to_cell(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """Cell (rows, cols) int64 arrays of world points xy (..., 2); may lie outside the grid."""
        xy = _as_points(xy)
        cols = np.floor((xy[..., 0] - self.origin[0]) / self.cell_size).astype(np.int64)
        rows = np.floor((xy[..., 1] - self.origin[1]) / self.cell_size).astype(np.int64)
        return rows, cols

    def cell_to_world(self, rows, cols) -> np.ndarray:
        """(N, 2) float64 world (x, y) of the centres of cells (rows, cols)."""
        rows = np.atleast_1d(np.asarray(rows, dtype=np.float64))
        cols = np.atleast_1d(np.asarray(cols, dtype=np.float64))
        return np.stack([self.origin[0] + (cols + 0.5) * self.cell_size,
                         self.origin[1] + (rows + 0.5) * self.cell_size], axis=-1)

    def in_bounds(self, rows, cols) -> np.ndarray:
        R, C = self.shape
        return (rows >= 0) & (rows < R) & (cols >= 0) & (cols < C)

    def is_navigable(self, xy) -> np.ndarray:
        """bool array (...) for world points xy (..., 2): inside a navigable cell (False outside)."""
        rows, cols = self.world_to_cell(xy)
        inside = self.in_bounds(rows, cols)
        out = np.zeros(rows.shape, dtype=bool)
        out[inside] = self.navigable[rows[inside], cols[inside]]
        return out

    def geodesic(self, target_mask: np.ndarray, passable: np.ndarray | None = None) -> np.ndarray:
        """(R, C) float64 geodesic distance in metres from every cell to the nearest target cell
        (Fast Marching, scikit-fmm), moving through `passable` cells (default: navigable) and
        target cells. Targets are 0, unreachable or impassable cells np.inf. An empty target
        set gives all np.inf."""
        target = np.asarray(target_mask)
        if target.shape != self.shape or target.dtype != np.bool_:
            raise ValueError(f"target_mask must be a bool array of shape {self.shape}, got "
                             f"{target.dtype} {target.shape}")
        domain = self.navigable if passable is None else np.asarray(passable, dtype=bool)
        if domain.shape != self.shape:
            raise ValueError(f"passable must have shape {self.shape}, got {domain.shape}")
        return fmm_distance(target, domain | target, self.cell_size)


def fmm_distance(target: np.ndarray, domain: np.ndarray, cell_size: float) -> np.ndarray:
    """Geodesic distance (metres) to `target` inside `domain` (both (R, C) bool, target within
    domain); np.inf outside the domain or unreachable. Works on the domain's bounding box."""
    import skfmm

    out = np.full(target.shape, np.inf)
    if not target.any():
        return out
    rows, cols = np.nonzero(domain.any(axis=1))[0], np.nonzero(domain.any(axis=0))[0]
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    t, d = target[r0:r1, c0:c1], domain[r0:r1, c0:c1]
    if t[d].all():  # nothing but targets: no contour to march from
        out[r0:r1, c0:c1][t] = 0.0
        return out
    # phi = 0 on targets puts the zero contour through their centres, so a target cell reads 0
    # and its neighbour one cell (SemExp's convention).
    phi = np.ma.MaskedArray(np.where(t, 0.0, 1.0), mask=~d)
    dist = skfmm.distance(phi, dx=float(cell_size))
    crop = np.ma.filled(dist, np.inf).astype(np.float64)
    crop[~d] = np.inf
    crop[t] = 0.0
    out[r0:r1, c0:c1] = crop
    return out


def _as_points(xy) -> np.ndarray:
    xy = np.asarray(xy, dtype=np.float64)
    if xy.shape[-1:] != (2,):
        raise ValueError(f"expected world points of shape (..., 2), got {xy.shape}")
    if not np.isfinite(xy).all():
        raise ValueError("world points must be finite (got NaN or inf)")
    return xy


# ----------------------------------------------------------------------------- rasterisation
def _bbox_pairs(lo_xy: np.ndarray, hi_xy: np.ndarray, origin, cell_size, shape):
    """(item index, row, col) for every cell under each item's xy box lo_xy..hi_xy (N, 2)."""
    R, C = shape
    lo = np.floor((lo_xy - origin) / cell_size).astype(np.int64)
    hi = np.floor((hi_xy - origin) / cell_size).astype(np.int64)
    c0, r0 = np.clip(lo[:, 0], 0, C - 1), np.clip(lo[:, 1], 0, R - 1)
    c1, r1 = np.clip(hi[:, 0], 0, C - 1), np.clip(hi[:, 1], 0, R - 1)
    nc, nr = np.maximum(c1 - c0 + 1, 0), np.maximum(r1 - r0 + 1, 0)
    counts = nc * nr
    item = np.repeat(np.arange(len(lo_xy)), counts)
    local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    nc_p = nc[item]
    return item, r0[item] + local // nc_p, c0[item] + local % nc_p


def _band_polygons(tris: np.ndarray, z_lo: float, z_hi: float):
    """The xy shadow of each triangle's part between z_lo and z_hi, as candidate points:
    (T, 9, 2) points (3 vertices, 6 edge/plane crossings) and (T, 9) validity. The shadow is
    the convex hull of the valid points."""
    z = tris[:, :, 2]
    pts, valid = [tris[:, :, :2]], [(z >= z_lo) & (z <= z_hi)]
    for i, j in ((0, 1), (1, 2), (2, 0)):
        zi, zj = z[:, i], z[:, j]
        for level in (z_lo, z_hi):
            crosses = (zi - level) * (zj - level) < 0
            t = np.where(crosses, (level - zi) / np.where(crosses, zj - zi, 1.0), 0.0)
            pts.append((tris[:, i, :2] + t[:, None] * (tris[:, j, :2] - tris[:, i, :2]))[:, None])
            valid.append(crosses[:, None])
    return np.concatenate(pts, axis=1), np.concatenate(valid, axis=1)


def rasterize_band(tris: np.ndarray, origin, cell_size: float, shape, z_lo: float, z_hi: float,
                   chunk: int = 500_000) -> np.ndarray:
    """(R, C) bool: cells whose prism [cell square] x [z_lo, z_hi] touches any triangle of
    `tris` (T, 3, 3), exactly (touching counts).

    The part of a triangle inside the slab is a convex polygon; the prism test equals a 2-D
    separating-axis test of its xy shadow against the square. The shadow's edges lie along the
    projected triangle edges or the triangle's level lines, so the candidate axes are x, y
    (settled by the bounding-box pairing), the three projected edge normals and the triangle
    normal's xy part; the shadow's extent along each axis is computed once per triangle."""
    out = np.zeros(shape, dtype=bool)
    z = tris[:, :, 2]
    tris = tris[(z.max(axis=1) >= z_lo) & (z.min(axis=1) <= z_hi)]
    if len(tris) == 0:
        return out
    origin = np.asarray(origin, dtype=np.float64)
    pts, valid = _band_polygons(tris, z_lo, z_hi)
    xy = tris[:, :, :2]
    edges = np.roll(xy, -1, axis=1) - xy
    normal = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    edge_normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    axes = np.concatenate([edge_normals, normal[:, None, :2]], axis=1)  # (T, 4, 2)
    proj = np.einsum("tpk,tak->tpa", pts, axes)                       # (T, 9, 4)
    pmin = np.where(valid[..., None], proj, np.inf).min(axis=1)
    pmax = np.where(valid[..., None], proj, -np.inf).max(axis=1)
    radius = 0.5 * cell_size * np.abs(axes).sum(axis=2)               # square's half extent per axis
    tol = 1e-9 * (1.0 + np.abs(axes).sum(axis=2))
    lo_xy = np.where(valid[..., None], pts, np.inf).min(axis=1)
    hi_xy = np.where(valid[..., None], pts, -np.inf).max(axis=1)
    tri, rows, cols = _bbox_pairs(lo_xy, hi_xy, origin, cell_size, shape)
    for s in range(0, len(tri), chunk):
        t, r, c = tri[s:s + chunk], rows[s:s + chunk], cols[s:s + chunk]
        cx = origin[0] + (c + 0.5) * cell_size
        cy = origin[1] + (r + 0.5) * cell_size
        centre = cx[:, None] * axes[t, :, 0] + cy[:, None] * axes[t, :, 1]
        rad, tl = radius[t], tol[t]
        hit = ((centre - rad <= pmax[t] + tl) & (centre + rad >= pmin[t] - tl)).all(axis=1)
        out[r[hit], c[hit]] = True
    return out


def rasterize_floor(tris: np.ndarray, origin, cell_size: float, shape) -> np.ndarray:
    """(R, C) bool: cells whose centre lies (in xy) on one of the upward triangles `tris`."""
    out = np.zeros(shape, dtype=bool)
    if len(tris) == 0:
        return out
    origin = np.asarray(origin, dtype=np.float64)
    xy = tris[:, :, :2]
    tri, rows, cols = _bbox_pairs(xy.min(axis=1), xy.max(axis=1), origin, cell_size, shape)
    p = np.stack([origin[0] + (cols + 0.5) * cell_size, origin[1] + (rows + 0.5) * cell_size], axis=1)
    a, b, c = (tris[tri, k, :2] for k in range(3))

    def edge(u, v):  # sign of the cross product (v - u) x (p - u)
        return (v[:, 0] - u[:, 0]) * (p[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (p[:, 0] - u[:, 0])

    e0, e1, e2 = edge(a, b), edge(b, c), edge(c, a)
    inside = ((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) | ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))
    out[rows[inside], cols[inside]] = True
    return out


def solid_cells(tris: np.ndarray, origin, cell_size: float, shape, z: float) -> np.ndarray:
    """(R, C) int64: for each cell, the index of the triangle that encloses its centre at
    height z (the first triangle straight above, hit from its back, i.e. from inside a closed
    volume), or -1. Catches the inside of tall closed objects and walls whose faces are all
    far from the cell (surfaces alone leave them hollow). Embree ray casting."""
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    R, C = shape
    out = np.full(shape, -1, dtype=np.int64)
    if len(tris) == 0:
        return out
    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene=scene, vertices=tris.reshape(-1, 3).astype(np.float32),
                 indices=np.arange(3 * len(tris), dtype=np.int32).reshape(-1, 3))
    rr, cc = np.mgrid[0:R, 0:C]
    origins = np.stack([origin[0] + (cc.ravel() + 0.5) * cell_size,
                        origin[1] + (rr.ravel() + 0.5) * cell_size,
                        np.full(R * C, z)], axis=1).astype(np.float32)
    directions = np.zeros_like(origins)
    directions[:, 2] = 1.0
    prim = np.asarray(scene.run(origins, directions)).astype(np.int64)
    normal_z = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])[:, 2]
    inside = prim >= 0
    inside[inside] = normal_z[prim[inside]] > 0
    out.ravel()[inside] = prim[inside]
    return out


def inflation_kernel(radius: float, cell_size: float) -> np.ndarray:
    """(2k+1, 2k+1) uint8: offsets whose cell square comes within `radius` of a cell centre."""
    k = int(np.floor(radius / cell_size + 0.5))
    d = np.abs(np.arange(-k, k + 1))
    gap = np.maximum(d - 0.5, 0.0) * cell_size
    return (gap[:, None] ** 2 + gap[None, :] ** 2 <= radius ** 2).astype(np.uint8)


def dilate(mask: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    try:
        import cv2
    except ImportError:
        return ndimage.binary_dilation(mask, structure=kernel.astype(bool))
    out = cv2.dilate(mask.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return out.astype(bool)


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 4-connected component of `mask` (all False if mask is empty)."""
    labels, n = ndimage.label(mask)
    if n == 0:
        return mask.copy()
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return labels == int(sizes.argmax())


def grid_frame(bounds_xy: np.ndarray, cell_size: float, margin_cells: int = 3):
    """Origin (2,) and shape (R, C) of a grid covering bounds_xy (2, 2), offset half a cell from
    the cell_size lattice."""
    origin = (np.floor(bounds_xy[0] / cell_size) - margin_cells - 0.5) * cell_size
    C, R = (np.ceil((bounds_xy[1] - origin) / cell_size).astype(int) + margin_cells)
    return origin, (int(R), int(C))


def build_navgrid(house, agent_radius: float = 0.18, agent_height: float = 0.88,
                  cell_size: float = 0.05, min_height: float = 0.05,
                  keep_largest: bool = True) -> NavGrid:
    """The NavGrid of `house` for an agent cylinder of `agent_radius` (m) whose body spans
    [min_height, agent_height] above the floor (see the module docstring)."""
    for name, v in (("agent_radius", agent_radius), ("agent_height", agent_height), ("cell_size", cell_size)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"build_navgrid: {name} must be > 0, got {v}")
    if not 0 <= min_height < agent_height:
        raise ValueError(f"build_navgrid: need 0 <= min_height < agent_height, "
                         f"got {min_height}, {agent_height}")
    if cell_size > agent_radius:
        raise ValueError(f"build_navgrid: cell_size {cell_size} must not exceed agent_radius {agent_radius}")
    vertices = np.asarray(house.mesh.vertices, dtype=np.float64)
    tris = vertices[np.asarray(house.mesh.faces)]
    bounds_xy = np.stack([vertices[:, :2].min(axis=0), vertices[:, :2].max(axis=0)])
    origin, shape = grid_frame(bounds_xy, cell_size)
    if shape[0] * shape[1] > 50_000_000:
        raise ValueError(f"build_navgrid: a {shape} grid is too large; raise cell_size ({cell_size})")
    is_structure = np.asarray(house.face_instance) < 0
    occupied = rasterize_band(tris[~is_structure], origin, cell_size, shape, min_height, agent_height)
    structure = rasterize_band(tris[is_structure], origin, cell_size, shape, min_height, agent_height)
    enclosing = solid_cells(tris, origin, cell_size, shape, 0.5 * (min_height + agent_height))
    inside = enclosing >= 0
    structure[inside] |= is_structure[enclosing[inside]]
    occupied |= structure | inside
    normal_z = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])[:, 2]
    flat_low = (tris[:, :, 2].max(axis=1) < min_height) & (normal_z > 0)
    floor = rasterize_floor(tris[flat_low], origin, cell_size, shape)
    navigable = floor & ~dilate(occupied, inflation_kernel(agent_radius, cell_size))
    if keep_largest:
        navigable = largest_component(navigable)
    return NavGrid(navigable, origin, float(cell_size), float(agent_radius), occupied, structure)


def footprint_cells(house, grid: NavGrid, instance_ids) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each instance id: (rows, cols) int arrays of the cells its geometry covers in xy
    (all heights), the object's footprint on `grid`."""
    vertices = np.asarray(house.mesh.vertices, dtype=np.float64)
    faces = np.asarray(house.mesh.faces)
    fi = np.asarray(house.face_instance)
    out = []
    big = 1e9
    for iid in instance_ids:
        tris = vertices[faces[fi == int(iid)]]
        if len(tris) == 0:
            raise ValueError(f"instance {iid} has no faces in house {house.seed}")
        b = np.stack([tris[:, :, :2].min(axis=(0, 1)), tris[:, :, :2].max(axis=(0, 1))])
        r0, c0 = grid.world_to_cell(b[0])
        r1, c1 = grid.world_to_cell(b[1])
        r0, c0 = max(int(r0) - 1, 0), max(int(c0) - 1, 0)
        r1, c1 = min(int(r1) + 2, grid.shape[0]), min(int(c1) + 2, grid.shape[1])
        local_origin = grid.origin + (c0 * grid.cell_size, r0 * grid.cell_size)
        mask = rasterize_band(tris, local_origin, grid.cell_size, (r1 - r0, c1 - c0), -big, big)
        rr, cc = np.nonzero(mask)
        out.append((rr + r0, cc + c0))
    return out
