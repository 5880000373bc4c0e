"""pybullet renderer: the house rasterised by TinyRenderer (CPU) or the EGL plugin (OpenGL).

pybullet colours a shape with one colour or a texture, and its segmentation mask only names
bodies, so per-triangle semantics need a trick. On TinyRenderer every triangle is textured
with one texel of a lookup texture whose 24-bit colour is the triangle id + 1, and rendered
with ambient-only light (ambient 1, diffuse 0, specular 0, no shadow), which TinyRenderer
passes through unchanged. Decoding the colour gives the visible triangle per pixel; the depth
buffer gives an independent planar depth, z = far·near / (far − (far − near)·zbuf). The frame
is then built from the same `FaceTables` as the Embree renderer, so the two back ends can
only disagree on what is visible and how far away it is, which is what the tests compare.

The EGL plugin shades colours (the lighting arguments are ignored there), so triangle ids
cannot travel as colours. With EGL the house is loaded as one body per (instance, category)
group: the segmentation mask gives instance and category, RGB is OpenGL's own shading of the
face colours, and cos_incidence is estimated from the depth map's normals (wrong on depth
edges).
"""
from __future__ import annotations

import os
import struct
import tempfile
import warnings
import zlib
from dataclasses import replace

import numpy as np

from navfusion.camera import Intrinsics
from navfusion.sim.categories import CategorySet
from navfusion.sim.render import FaceIdRenderer, Frame, check_pose

# Files keep bodies to this many triangles (pybullet limits in-memory shapes to 131072
# vertices, and each triangle has 3 unshared vertices because its texel is its own).
_TRIANGLES_PER_BODY = 40000
_TEXTURE_WIDTH = 1024
# OpenGL looks down -z with y up; the OpenCV camera looks down +z with y down.
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def _write_png(path: str, image: np.ndarray) -> None:
    """Write an (h, w, 3) uint8 image as an 8-bit RGB PNG (no filter), a format pybullet's
    texture loader reads (it rejects PPM); written by hand to need no image library."""
    h, w, _ = image.shape
    rows = np.ascontiguousarray(image, dtype=np.uint8).reshape(h, w * 3)
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rows], axis=1).tobytes()

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)))
        f.write(chunk(b"IDAT", zlib.compress(raw, 1)))
        f.write(chunk(b"IEND", b""))


def _write_obj(path: str, corners: np.ndarray, uv: np.ndarray) -> None:
    """Write triangles ((n, 3, 3) float, metres) with one texture coordinate each ((n, 2)) as
    an OBJ file whose vertices are not shared, so every triangle keeps its own texel. (Meshes
    go through files because the EGL plugin crashes on in-memory vertex lists.)"""
    lines = ["v %.7f %.7f %.7f" % tuple(v) for v in corners.reshape(-1, 3).tolist()]
    lines += ["vt %.8f %.8f" % tuple(c) for c in uv.tolist()]
    lines += [f"f {3 * i + 1}/{i + 1} {3 * i + 2}/{i + 1} {3 * i + 3}/{i + 1}" for i in range(len(corners))]
    with open(path, "w") as f:
        f.write("\n".join(lines))
        f.write("\n")


def face_texture(colors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Texture with one texel per triangle.

    colors: (F, 3) uint8, the texel of triangle f. Returns the image ((h, w, 3) uint8, row 0
    at the top of the file) and the (F, 2) float32 texel-centre (u, v) of each triangle; v
    counts from the bottom row, as OpenGL and pybullet's OBJ loader do.
    """
    F = len(colors)
    w = min(_TEXTURE_WIDTH, F)
    h = -(-F // w)
    image = np.zeros((h * w, 3), dtype=np.uint8)
    image[:F] = colors
    f = np.arange(F)
    uv = np.stack([(f % w + 0.5) / w, 1.0 - (f // w + 0.5) / h], axis=1).astype(np.float32)
    return image.reshape(h, w, 3), uv


def face_id_colors(num_faces: int) -> np.ndarray:
    """(F, 3) uint8: triangle f encoded as the 24-bit colour f + 1 (R low byte, B high)."""
    if num_faces >= (1 << 24) - 1:
        raise ValueError(f"triangle ids travel as 24-bit colours; {num_faces} triangles are too many")
    code = np.arange(1, num_faces + 1, dtype=np.int64)
    return np.stack([code & 255, (code >> 8) & 255, (code >> 16) & 255], axis=-1).astype(np.uint8)


def gl_projection(intrinsics: Intrinsics, near: float, far: float, shift_px: tuple[float, float]) -> np.ndarray:
    """(4, 4) OpenGL projection of a pinhole camera whose pixel centres sit at integer (u, v).

    OpenGL samples pixel i at i + 0.5, hence the + 0.5; `shift_px` moves the sample point
    further, in pixels (TinyRenderer samples half a pixel off the OpenGL convention).
    """
    W, H = intrinsics.width, intrinsics.height
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * intrinsics.fx / W
    P[0, 2] = 1.0 - 2.0 * (intrinsics.cx + 0.5 + shift_px[0]) / W
    P[1, 1] = 2.0 * intrinsics.fy / H
    P[1, 2] = 2.0 * (intrinsics.cy + 0.5 + shift_px[1]) / H - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return P


def cos_incidence_from_depth(depth: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """Estimate |cos| between viewing ray and surface normal from a depth map.

    depth: (H, W) float planar depth, metres (0 = no hit); rays: (H, W, 3) camera-frame rays
    with z = 1. Normals come from central differences of the back-projected points, so pixels
    on depth edges get wrong values. Returns (H, W) float32, 0 where depth is 0.
    """
    points = rays * depth[..., None]
    du = np.gradient(points, axis=1)
    dv = np.gradient(points, axis=0)
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=-1) * np.linalg.norm(rays, axis=-1)
    cos = np.abs(np.einsum("hwk,hwk->hw", n, rays)) / np.maximum(norm, 1e-12)
    return np.where(depth > 0, cos, 0.0).astype(np.float32)


class PybulletRenderer(FaceIdRenderer):
    """Rasterising renderer on pybullet (one private DIRECT client per renderer).

    use_egl: render with the EGL plugin (OpenGL; needs a GPU to be fast). When the plugin
    cannot be loaded the renderer warns and stays on TinyRenderer; `uses_egl` tells which.
    """

    # TinyRenderer's sample points, measured against the ray caster on slanted walls: half a
    # pixel left of and half a pixel below OpenGL's pixel centres.
    TINY_RENDERER_SHIFT_PX = (-0.5, 0.5)

    def __init__(self, house, intrinsics: Intrinsics, category_set: CategorySet,
                 min_depth: float = 0.5, max_depth: float = 5.0, use_egl: bool = False):
        import pybullet

        super().__init__(house, intrinsics, category_set, min_depth, max_depth)
        self._p = pybullet
        self._client = pybullet.connect(pybullet.DIRECT)
        self._egl_plugin = None
        self.uses_egl = False
        try:
            if use_egl:
                self._load_egl()
            if self.uses_egl:
                self._build_group_bodies()
            else:
                self._build_face_id_bodies()
        except Exception:
            self.close()
            raise
        lo, hi = self.tables.vertices.min(axis=0), self.tables.vertices.max(axis=0)
        diagonal = float(np.linalg.norm(hi - lo))
        # Near plane well inside min_depth, far plane beyond the whole house, so that far
        # pixels keep their semantics as with the ray caster.
        self._near = min(0.05, 0.5 * self.min_depth)
        self._far = max(2.0 * self.max_depth, 2.0 * diagonal + 1.0)
        shift = (0.0, 0.0) if self.uses_egl else self.TINY_RENDERER_SHIFT_PX
        P = gl_projection(intrinsics, self._near, self._far, shift)
        self._projection = P.T.reshape(-1).tolist()  # pybullet wants column-major

    def _load_egl(self) -> None:
        import pkgutil

        loader = pkgutil.get_loader("eglRenderer")
        plugin = -1
        if loader is not None:
            plugin = self._p.loadPlugin(loader.get_filename(), "_eglRendererPlugin",
                                        physicsClientId=self._client)
        if plugin < 0:
            warnings.warn("pybullet EGL plugin unavailable; rendering with TinyRenderer", RuntimeWarning)
            return
        self._egl_plugin = plugin
        self.uses_egl = True

    def _add_bodies(self, tmp: str, faces: np.ndarray, uv: np.ndarray, texture: int) -> list[int]:
        """Load triangles `faces` ((n,) ids) as static bodies textured with `texture`."""
        p, t = self._p, self.tables
        bodies = []
        for start in range(0, len(faces), _TRIANGLES_PER_BODY):
            chunk = faces[start:start + _TRIANGLES_PER_BODY]
            path = os.path.join(tmp, f"mesh_{len(os.listdir(tmp))}.obj")
            _write_obj(path, t.vertices[t.faces[chunk]], uv[chunk])
            shape = p.createVisualShape(p.GEOM_MESH, fileName=path, physicsClientId=self._client)
            if shape < 0:
                raise RuntimeError(f"pybullet could not load {len(chunk)} triangles of the house")
            body = p.createMultiBody(baseMass=0, baseVisualShapeIndex=shape, physicsClientId=self._client)
            p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1],
                                physicsClientId=self._client)
            bodies.append(body)
        return bodies

    def _load_texture(self, tmp: str, image: np.ndarray) -> int:
        path = os.path.join(tmp, "faces.png")
        _write_png(path, image)
        return self._p.loadTexture(path, physicsClientId=self._client)

    def _build_face_id_bodies(self) -> None:
        F = self.tables.num_faces
        image, uv = face_texture(face_id_colors(F))
        with tempfile.TemporaryDirectory() as tmp:
            self._add_bodies(tmp, np.arange(F), uv, self._load_texture(tmp, image))

    def _build_group_bodies(self) -> None:
        t = self.tables
        F = t.num_faces
        image, uv = face_texture(t.palette.reshape(F + 1, 2, 3)[:F, 0])
        groups = np.stack([t.instance[:F], t.category[:F].astype(np.int32)], axis=1)
        keys, group_of_face = np.unique(groups, axis=0, return_inverse=True)
        uid_instance, uid_category = {}, {}
        with tempfile.TemporaryDirectory() as tmp:
            texture = self._load_texture(tmp, image)
            for g, (instance, category) in enumerate(keys):
                for body in self._add_bodies(tmp, np.flatnonzero(group_of_face.ravel() == g), uv, texture):
                    uid_instance[body], uid_category[body] = int(instance), int(category)
        size = max(uid_instance) + 2  # index -1 (no body) reads the last, background entry
        self._uid_instance = np.full(size, -1, dtype=np.int32)
        self._uid_category = np.full(size, -1, dtype=np.int16)
        for body in uid_instance:
            self._uid_instance[body] = uid_instance[body]
            self._uid_category[body] = uid_category[body]

    def _capture(self, T: np.ndarray, flags: int):
        p = self._p
        W, H = self.intrinsics.width, self.intrinsics.height
        view = np.linalg.inv(T @ _CV_TO_GL).T.reshape(-1).tolist()
        renderer = p.ER_BULLET_HARDWARE_OPENGL if self.uses_egl else p.ER_TINY_RENDERER
        _, _, rgba, zbuf, seg = p.getCameraImage(
            W, H, viewMatrix=view, projectionMatrix=self._projection, shadow=0,
            lightAmbientCoeff=1.0, lightDiffuseCoeff=0.0, lightSpecularCoeff=0.0,
            renderer=renderer, flags=flags, physicsClientId=self._client)
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(H * W)
        hit = zbuf < 1.0
        near, far = self._near, self._far
        depth = np.where(hit, far * near / (far - (far - near) * zbuf), 0.0).astype(np.float32)
        return np.asarray(rgba, dtype=np.uint8).reshape(H * W, 4), depth, hit, seg

    def render(self, camera_to_world: np.ndarray, rgb: bool = True) -> Frame:
        """Render the view of a camera with pose `camera_to_world` ((4, 4), camera-to-world)."""
        if self._client is None:
            raise RuntimeError("render() on a closed PybulletRenderer")
        T = check_pose(camera_to_world)
        if self.uses_egl:
            frame = self._render_groups(T)
            return frame if rgb else replace(frame, rgb=None)
        rgba, depth, hit, _ = self._capture(T, self._p.ER_NO_SEGMENTATION_MASK)
        code = (rgba[:, 0].astype(np.int32) | (rgba[:, 1].astype(np.int32) << 8)
                | (rgba[:, 2].astype(np.int32) << 16))
        # The clear colour is no triangle: the depth buffer decides hit / no hit.
        prim = np.where(hit, code - 1, -1).astype(np.int32)
        prim[prim >= self.tables.num_faces] = -1
        depth[prim < 0] = 0.0
        return self.assemble(prim, self.world_directions(T), T[:3, 3], depth=depth, rgb=rgb)

    def _render_groups(self, T: np.ndarray) -> Frame:
        W, H = self.intrinsics.width, self.intrinsics.height
        rgba, depth, hit, seg = self._capture(T, 0)
        uid = np.asarray(seg, dtype=np.int64).reshape(H * W)
        uid = np.where(hit & (uid >= 0) & (uid < len(self._uid_instance) - 1), uid, -1)
        depth = depth.reshape(H, W)
        cos = cos_incidence_from_depth(depth, self._rays_cam.reshape(H, W, 3))
        depth[(depth < self.min_depth) | (depth > self.max_depth)] = 0.0
        rgb = np.where(hit[:, None], rgba[:, :3], 0).astype(np.uint8)
        return Frame(rgb=rgb.reshape(H, W, 3), depth=depth,
                     category=self._uid_category.take(uid).reshape(H, W),
                     instance=self._uid_instance.take(uid).reshape(H, W), cos_incidence=cos)

    def close(self) -> None:
        """Disconnect the private pybullet client (idempotent)."""
        if getattr(self, "_client", None) is not None:
            try:
                if self._egl_plugin is not None:
                    self._p.unloadPlugin(self._egl_plugin, physicsClientId=self._client)
                self._p.disconnect(physicsClientId=self._client)
            finally:
                self._client = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
