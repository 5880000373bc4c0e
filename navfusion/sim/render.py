"""Renderers of a house: RGB, planar depth, goal-category and instance masks from one camera pose.

Two back ends share one per-face description of the house (`FaceTables`) so that they agree
on depth and semantics and differ only in how they find the visible triangle:

- `EmbreeRenderer` casts one ray per pixel with Embree (through embreex) and looks every other
  quantity up by the id of the triangle each ray hit; the reference for the other two.
- `RasterRenderer` rasterises the triangles in C++ (`csrc/raster.cpp`) and shades every pixel
  there too: the same answer as the ray caster (which triangle the ray through each pixel
  centre hits first) at ~10x its speed. The default of the world.
- `PybulletRenderer` (in `render_pybullet.py`) rasterises the same triangles with pybullet's
  TinyRenderer, or its EGL plugin when asked; it serves as an independent check and a peer.

Conventions (see `navfusion.camera`): world metres, z up; camera x right, y down, z forward;
depth is planar z. Pixels whose depth lies outside [min_depth, max_depth], and pixels that hit
nothing, get depth 0; their semantics still say what was hit (Habitat's semantic sensor has no
range limit), so mask by `depth > 0` before back-projecting.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
import math

import numpy as np

from navfusion.camera import Intrinsics
from navfusion.sim.categories import CategorySet

# A fixed sun-like light, not straight overhead, so floor, walls and object sides get
# different brightness; two-sided because mesh normals may face either way.
_LIGHT_DIRECTION = np.array([0.35, 0.55, 0.76], dtype=np.float64)
_AMBIENT = 0.55
_DIFFUSE = 0.45
# World-space checker that keeps flat surfaces from being textureless: cells of 25 cm, the
# lattice shifted by a non-round 0.37 cell so that floors (z = 0) and walls on round
# coordinates do not sit on a cell boundary, where float error would speckle them.
_CHECKER_CELLS_PER_M = 4.0
_CHECKER_SHIFT = 0.37
_CHECKER_DARK = 0.82


@dataclass
class Frame:
    """One rendered view. H, W are the camera's height and width in pixels.

    rgb: (H, W, 3) uint8, or None when the renderer was asked for no colour. depth: (H, W) float32 planar depth in metres, 0 where nothing was
    hit or the depth lies outside [min_depth, max_depth]. category: (H, W) int16 goal category
    id, -1 for background or no hit. instance: (H, W) int32 object instance id, -1 for
    structure or no hit. cos_incidence: (H, W) float32 |cos| of the angle between the viewing
    ray and the surface normal, 0 where nothing was hit.
    """

    rgb: np.ndarray | None
    depth: np.ndarray
    category: np.ndarray
    instance: np.ndarray
    cos_incidence: np.ndarray


def check_pose(camera_to_world: np.ndarray) -> np.ndarray:
    """Validate a (4, 4) finite camera-to-world matrix; returns it as float64."""
    T = np.asarray(camera_to_world, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"camera_to_world must have shape (4, 4), got {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError("camera_to_world contains NaN or inf")
    return T


def check_camera(intrinsics: Intrinsics, min_depth: float, max_depth: float) -> None:
    """Raise ValueError/TypeError unless the camera and depth range are usable."""
    if not isinstance(intrinsics, Intrinsics):
        raise TypeError(f"intrinsics must be a navfusion.camera.Intrinsics, got {type(intrinsics).__name__}")
    if intrinsics.width <= 0 or intrinsics.height <= 0:
        raise ValueError(f"camera resolution must be positive, got {intrinsics.width}x{intrinsics.height}")
    if not (math.isfinite(intrinsics.fx) and math.isfinite(intrinsics.fy)
            and intrinsics.fx > 0 and intrinsics.fy > 0):
        raise ValueError(f"focal lengths must be positive and finite, got fx={intrinsics.fx}, fy={intrinsics.fy}")
    if not (math.isfinite(min_depth) and math.isfinite(max_depth) and 0.0 < min_depth < max_depth):
        raise ValueError(f"need 0 < min_depth < max_depth (finite), got {min_depth}, {max_depth}")


class FaceTables:
    """Per-triangle quantities of a house, each with one extra sentinel row at index F.

    A ray that hits nothing has triangle id -1, and numpy's `take` maps -1 to the last row, so
    every per-pixel lookup is a single `take` with no masking: the sentinel is background
    (category -1, instance -1), black, with a zero normal (cos_incidence 0).

    Attributes (F = number of triangles):
      vertices (V, 3) float32, faces (F, 3) int32;
      normals (F+1, 3) float64 unit face normals; plane_offset (F+1,) float64 = n · v0;
      category (F+1,) int16; instance (F+1,) int32;
      palette (2(F+1), 3) uint8: the shaded colour of each face, lit then dark checker tone
      (row 2f + tone).
    """

    def __init__(self, house, category_set: CategorySet):
        if not isinstance(category_set, CategorySet):
            raise TypeError(f"category_set must be a CategorySet, got {type(category_set).__name__}")
        mesh = house.mesh
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces)
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise ValueError(f"house mesh must have (F, 3) triangles with F > 0, got shape {faces.shape}")
        if not np.all(np.isfinite(vertices)):
            raise ValueError("house mesh vertices contain NaN or inf")
        F = len(faces)
        instance = np.asarray(house.face_instance)
        color = np.asarray(house.face_color)
        category = np.asarray(house.face_category(category_set))
        for name, arr, shape in (("face_instance", instance, (F,)), ("face_color", color, (F, 3)),
                                 ("face_category", category, (F,))):
            if arr.shape != shape:
                raise ValueError(f"house.{name} has shape {arr.shape}, expected {shape} for {F} faces")
        if color.dtype != np.uint8:
            raise TypeError(f"house.face_color must be uint8, got {color.dtype}")
        self.num_faces = F
        self.vertices = vertices.astype(np.float32)
        self.faces = faces.astype(np.int32)

        tri = vertices[faces]
        normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(normals, axis=1)
        # Degenerate triangles are never hit by a ray; give them any unit normal.
        normals = np.where(length[:, None] > 0, normals / np.maximum(length, 1e-300)[:, None], [0.0, 0.0, 1.0])
        self.normals = np.vstack([normals, np.zeros((1, 3))])
        self.plane_offset = np.append(np.einsum("ij,ij->i", normals, tri[:, 0]), 0.0)
        self.category = np.append(category.astype(np.int16), np.int16(-1))
        self.instance = np.append(instance.astype(np.int32), np.int32(-1))

        light = _LIGHT_DIRECTION / np.linalg.norm(_LIGHT_DIRECTION)
        shade = _AMBIENT + _DIFFUSE * np.abs(normals @ light)
        lit = color.astype(np.float64) * shade[:, None]
        palette = np.zeros((F + 1, 2, 3), dtype=np.float64)
        palette[:F, 0] = lit
        palette[:F, 1] = lit * _CHECKER_DARK
        self.palette = np.clip(np.rint(palette), 0, 255).astype(np.uint8).reshape(2 * (F + 1), 3)


def checker_tone(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(N,) int32 0/1 tone of the world-space checker at points (x, y, z) (each (N,) metres)."""
    s = np.float32(_CHECKER_CELLS_PER_M)
    c = np.float32(_CHECKER_SHIFT)
    # Sum the floors as floats and cast once: cheaper than three integer casts.
    total = np.floor(x * s + c)
    total += np.floor(y * s + c)
    total += np.floor(z * s + c)
    return total.astype(np.int32) & 1


class FaceIdRenderer(ABC):
    """Base of both renderers: a back end finds, per pixel, the id of the visible triangle (and
    optionally its depth); everything else is looked up in the shared `FaceTables`.

    Subclasses implement `render(camera_to_world, rgb=True) -> Frame` and `close()`.
    """

    def __init__(self, house, intrinsics: Intrinsics, category_set: CategorySet,
                 min_depth: float = 0.5, max_depth: float = 5.0):
        check_camera(intrinsics, min_depth, max_depth)
        self.intrinsics = intrinsics
        self.category_set = category_set
        self.min_depth = float(min_depth)
        self.max_depth = float(max_depth)
        self.tables = FaceTables(house, category_set)
        rays = intrinsics.rays().reshape(-1, 3)
        self._rays_cam = np.ascontiguousarray(rays, dtype=np.float32)
        self._inv_ray_length = (1.0 / np.linalg.norm(rays, axis=1)).astype(np.float32)
        # Columns of the face normals, contiguous so that the per-pixel gathers stay cheap.
        n = self.tables.normals
        self._nx, self._ny, self._nz = (np.ascontiguousarray(n[:, k], dtype=np.float32) for k in range(3))

    def world_directions(self, T: np.ndarray) -> np.ndarray:
        """(H*W, 3) float32 world-frame ray directions (camera z component 1) of pose T."""
        return self._rays_cam @ T[:3, :3].astype(np.float32).T

    def assemble(self, prim: np.ndarray, directions: np.ndarray, origin: np.ndarray,
                 depth: np.ndarray | None = None, rgb: bool = True) -> Frame:
        """Build the Frame from per-pixel triangle ids.

        prim: (H*W,) int32 triangle id, -1 = no hit. directions: (H*W, 3) float32 from
        `world_directions`. origin: (3,) camera centre, metres. depth: (H*W,) float32 planar
        depth measured by the back end, or None to intersect the ray with the hit triangle's
        plane (exact for a ray caster). rgb: False leaves the colour out (Frame.rgb None).
        """
        t = self.tables
        H, W = self.intrinsics.height, self.intrinsics.width
        hit = prim >= 0
        n_dot_d = (self._nx.take(prim) * directions[:, 0] + self._ny.take(prim) * directions[:, 1]
                   + self._nz.take(prim) * directions[:, 2])
        if depth is None:
            numerator = (t.plane_offset - t.normals @ origin).astype(np.float32).take(prim)
            depth = np.where(hit, numerator / np.where(hit, n_dot_d, np.float32(1.0)), np.float32(0.0))
        depth = depth.astype(np.float32, copy=False)
        cos_incidence = np.abs(n_dot_d) * self._inv_ray_length

        colour = None
        if rgb:
            ox, oy, oz = (float(v) for v in origin)
            tone = checker_tone(ox + depth * directions[:, 0], oy + depth * directions[:, 1],
                                oz + depth * directions[:, 2])
            # No-hit pixels index rows -2 / -1: both belong to the black sentinel face.
            colour = t.palette.take(2 * prim + tone, axis=0).reshape(H, W, 3)

        depth[(depth < self.min_depth) | (depth > self.max_depth)] = 0.0
        return Frame(
            rgb=colour,
            depth=depth.reshape(H, W),
            category=t.category.take(prim).reshape(H, W),
            instance=t.instance.take(prim).reshape(H, W),
            cos_incidence=cos_incidence.astype(np.float32, copy=False).reshape(H, W),
        )

    @abstractmethod
    def render(self, camera_to_world: np.ndarray, rgb: bool = True) -> Frame:
        """Render the view of a camera with pose `camera_to_world` ((4, 4), camera-to-world);
        rgb=False skips the colour image (Frame.rgb None; everything else is the same)."""

    def close(self) -> None:
        """Release back-end resources (idempotent)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class EmbreeRenderer(FaceIdRenderer):
    """Ray-casting renderer (Embree through embreex), one ray per pixel centre.

    The Embree scene is built once. Rays use camera-frame directions with z = 1 (so the ray
    parameter is planar depth). Embree is only asked for the hit triangle; depth comes from
    that triangle's plane, which is exact and cheaper than Embree's full hit record.
    """

    def __init__(self, house, intrinsics: Intrinsics, category_set: CategorySet,
                 min_depth: float = 0.5, max_depth: float = 5.0):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        super().__init__(house, intrinsics, category_set, min_depth, max_depth)
        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(scene=self._scene, vertices=self.tables.vertices, indices=self.tables.faces)
        self._origins = np.empty_like(self._rays_cam)

    def render(self, camera_to_world: np.ndarray, rgb: bool = True) -> Frame:
        """Render the view of a camera with pose `camera_to_world` ((4, 4), camera-to-world)."""
        T = check_pose(camera_to_world)
        directions = self.world_directions(T)
        origin = T[:3, 3]
        self._origins[:] = origin.astype(np.float32)
        prim = self._scene.run(self._origins, directions)
        return self.assemble(prim, directions, origin, rgb=rgb)


class RasterRenderer(FaceIdRenderer):
    """C++ rasteriser (`navfusion._render`): per pixel centre the nearest triangle, from the
    exact triangle planes, with crack-free shared edges and near-plane clipping; depth, colour,
    incidence and semantics are computed in the same pass with `assemble`'s arithmetic."""

    def __init__(self, house, intrinsics: Intrinsics, category_set: CategorySet,
                 min_depth: float = 0.5, max_depth: float = 5.0):
        from navfusion import _render

        super().__init__(house, intrinsics, category_set, min_depth, max_depth)
        t = self.tables
        self._raster = _render.Rasterizer(t.vertices, t.faces, t.normals, t.plane_offset, t.category,
                                          t.instance, t.palette, _CHECKER_CELLS_PER_M, _CHECKER_SHIFT)
        i = intrinsics
        self._camera = (i.width, i.height, i.fx, i.fy, i.cx, i.cy)

    def render(self, camera_to_world: np.ndarray, rgb: bool = True) -> Frame:
        """Render the view of a camera with pose `camera_to_world` ((4, 4), camera-to-world)."""
        T = np.ascontiguousarray(check_pose(camera_to_world))
        _, depth, cos_incidence, colour, category, instance = self._raster.render(
            T, *self._camera, self.min_depth, self.max_depth, bool(rgb))
        return Frame(rgb=colour, depth=depth, category=category, instance=instance, cos_incidence=cos_incidence)

    def visible_faces(self, camera_to_world: np.ndarray) -> np.ndarray:
        """(H, W) int32 id of the triangle seen at each pixel centre, -1 where none."""
        T = np.ascontiguousarray(check_pose(camera_to_world))
        return self._raster.visible_faces(T, *self._camera)


def make_renderer(name: str, house, intrinsics: Intrinsics, category_set: CategorySet, **kwargs):
    """Renderer called `name`: "raster" (RasterRenderer), "embree" (EmbreeRenderer) or
    "pybullet" (PybulletRenderer).

    kwargs go to the constructor (min_depth, max_depth, and use_egl for pybullet).
    """
    if name == "raster":
        return RasterRenderer(house, intrinsics, category_set, **kwargs)
    if name == "embree":
        return EmbreeRenderer(house, intrinsics, category_set, **kwargs)
    if name == "pybullet":
        from navfusion.sim.render_pybullet import PybulletRenderer

        return PybulletRenderer(house, intrinsics, category_set, **kwargs)
    raise ValueError(f"unknown renderer {name!r}; expected 'raster', 'embree' or 'pybullet'")


def __getattr__(name):
    # PybulletRenderer lives in its own module (it imports this one); expose it here lazily.
    if name == "PybulletRenderer":
        from navfusion.sim.render_pybullet import PybulletRenderer

        return PybulletRenderer
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
