"""Part-based object builders for the procedural houses.

Every object is a handful of primitive parts (boxes, cylinders, frustums, ellipsoids) with
randomised dimensions and colours: a chair has four legs, a seat and a back; a plant a pot, soil
and foliage; a table a top and legs. Parts keep triangle counts small (a box is 12 triangles,
a cylinder 4 x sections) so that a furnished house stays around 10-20k triangles.

Local frame of an `ObjectModel`: metres, z up, the object stands on z = 0 (wall-mounted kinds
carry their real mounting height), its *back* faces +y (the side put against a wall) and its
*front* faces -y. `houses.py` rotates models by multiples of 90 degrees, so world AABBs of
placed objects stay tight.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
import math

import numpy as np

from navfusion.sim.categories import CLUTTER_KINDS, MP3D21

# Base colours (RGB); every use is jittered so that no two objects look the same.
WOOD = ((150, 111, 74), (120, 85, 55), (181, 140, 95), (95, 66, 45), (200, 170, 130), (140, 100, 60))
FABRIC = ((120, 130, 150), (160, 60, 60), (90, 110, 90), (200, 190, 170), (70, 70, 80),
          (150, 120, 160), (60, 90, 140), (180, 150, 90), (110, 80, 70))
WHITE = ((235, 235, 230), (245, 245, 245), (225, 228, 232))
METAL = ((160, 160, 165), (90, 90, 95), (200, 200, 205))
DARK = ((30, 30, 32), (22, 22, 28), (45, 40, 40))
GREEN = ((60, 120, 50), (40, 100, 40), (80, 140, 60), (50, 90, 45), (95, 130, 55))
POT = ((170, 90, 60), (190, 110, 70), (90, 90, 95), (230, 230, 225), (60, 60, 70))
BRIGHT = ((200, 60, 50), (50, 110, 190), (230, 190, 60), (70, 160, 90), (220, 130, 50),
          (140, 70, 160), (230, 230, 220), (40, 40, 60))


@dataclass
class Part:
    """A piece of geometry: vertices (V, 3) float64 metres, faces (F, 3) int32 indices into
    vertices, colors (F, 3) uint8 per-face base colour."""

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray


@dataclass
class ObjectModel:
    """An object in its local frame (see the module docstring).

    `surfaces` lists local rectangles things may rest on: (xmin, ymin, xmax, ymax, z), metres.
    """

    kind: str
    parts: list[Part]
    surfaces: list[tuple[float, float, float, float, float]] = field(default_factory=list)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64 local AABB min/max of all parts."""
        v = np.concatenate([p.vertices for p in self.parts])
        return np.stack([v.min(axis=0), v.max(axis=0)])

    @property
    def num_faces(self) -> int:
        return sum(len(p.faces) for p in self.parts)


# ----------------------------------------------------------------------------- primitives
_BOX_FACES = np.array([[0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5], [0, 1, 5], [0, 5, 4],
                       [2, 6, 7], [2, 7, 3], [0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6]],
                      dtype=np.int32)
_BOX_CORNERS = np.array([[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], dtype=np.float64)
# Face pairs of _BOX_FACES by side, so callers can colour sides differently.
BOX_SIDES = {"-x": slice(0, 2), "+x": slice(2, 4), "-y": slice(4, 6), "+y": slice(6, 8),
             "-z": slice(8, 10), "+z": slice(10, 12)}


def _color(rng: np.random.Generator, palette, jitter: int = 14) -> np.ndarray:
    base = np.asarray(palette[int(rng.integers(len(palette)))], dtype=np.int16)
    return np.clip(base + rng.integers(-jitter, jitter + 1, size=3), 0, 255).astype(np.uint8)


def box(lo, hi, color) -> Part:
    """An axis-aligned box from corner `lo` to corner `hi` (3,), outward-facing triangles."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    if np.any(hi <= lo):
        raise ValueError(f"box needs hi > lo on every axis, got lo={lo.tolist()} hi={hi.tolist()}")
    colors = np.empty((12, 3), dtype=np.uint8)
    colors[:] = color
    return Part(lo + (hi - lo) * _BOX_CORNERS, _BOX_FACES.copy(), colors)


@lru_cache(maxsize=8)
def _revolve_template(sections: int) -> tuple[np.ndarray, np.ndarray]:
    """Faces of a capped surface of revolution: ring 0 (bottom), ring 1 (top), 2 centres."""
    n = sections
    i = np.arange(n)
    j = (i + 1) % n
    bottom_c, top_c = 2 * n, 2 * n + 1
    side = np.concatenate([np.stack([i, j, n + j], 1), np.stack([i, n + j, n + i], 1)])
    caps = np.concatenate([np.stack([np.full(n, bottom_c), j, i], 1),
                           np.stack([np.full(n, top_c), n + i, n + j], 1)])
    angles = 2.0 * math.pi * i / n
    return np.concatenate([side, caps]).astype(np.int32), np.stack([np.cos(angles), np.sin(angles)], 1)


def frustum(cx, cy, z0, z1, r0, r1, color, sections: int = 10, ry_scale: float = 1.0) -> Part:
    """A vertical capped frustum (a cylinder when r0 == r1, a cone when r1 == 0) centred on
    (cx, cy) from height z0 to z1; `ry_scale` squashes it along y into an elliptic one."""
    scale = np.array([1.0, ry_scale])
    if r1 == 0.0:  # a cone: one apex, no degenerate triangles
        faces, ring = _cone_template(sections)
        v = np.empty((sections + 2, 3))
        v[:sections, :2] = ring * r0 * scale + (cx, cy)
        v[:sections, 2] = z0
        v[sections] = (cx, cy, z1)
        v[sections + 1] = (cx, cy, z0)
        colors = np.empty((len(faces), 3), dtype=np.uint8)
        colors[:] = color
        return Part(v, faces.copy(), colors)
    faces, ring = _revolve_template(sections)
    v = np.empty((2 * sections + 2, 3))
    v[:sections, :2] = ring * r0 * scale + (cx, cy)
    v[:sections, 2] = z0
    v[sections:2 * sections, :2] = ring * r1 * scale + (cx, cy)
    v[sections:2 * sections, 2] = z1
    v[2 * sections] = (cx, cy, z0)
    v[2 * sections + 1] = (cx, cy, z1)
    colors = np.empty((len(faces), 3), dtype=np.uint8)
    colors[:] = color
    return Part(v, faces.copy(), colors)


def horizontal_cylinder(p0, p1, radius, color, sections: int = 8) -> Part:
    """A capped cylinder whose axis runs from p0 to p1 along x or y (a rail, a bar, a log)."""
    p0 = np.asarray(p0, dtype=np.float64)
    p1 = np.asarray(p1, dtype=np.float64)
    length = float(np.linalg.norm(p1 - p0))
    part = frustum(0.0, 0.0, 0.0, length, radius, radius, color, sections)
    axis = (p1 - p0) / length
    # Rotate local z onto `axis`: build an orthonormal frame with z -> axis.
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(helper, axis)
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    R = np.stack([u, w, axis], axis=1)
    part.vertices = part.vertices @ R.T + p0
    return part


@lru_cache(maxsize=8)
def _cone_template(sections: int) -> tuple[np.ndarray, np.ndarray]:
    """Faces of a capped cone: ring (bottom), apex, bottom centre."""
    n = sections
    i = np.arange(n)
    j = (i + 1) % n
    faces = np.concatenate([np.stack([i, j, np.full(n, n)], 1), np.stack([np.full(n, n + 1), j, i], 1)])
    angles = 2.0 * math.pi * i / n
    return faces.astype(np.int32), np.stack([np.cos(angles), np.sin(angles)], 1)


@lru_cache(maxsize=1)
def _icosphere() -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=1)
    return np.asarray(s.vertices, dtype=np.float64), np.asarray(s.faces, dtype=np.int32)


def ellipsoid(center, radii, color) -> Part:
    """An ellipsoid (80 triangles) with semi-axes `radii` (3,) around `center` (3,)."""
    v, f = _icosphere()
    colors = np.empty((len(f), 3), dtype=np.uint8)
    colors[:] = color
    return Part(v * np.asarray(radii, dtype=np.float64) + np.asarray(center, dtype=np.float64),
                f.copy(), colors)


def _legs(w, d, h, t, color, inset=0.0, z0=0.0) -> list[Part]:
    """Four square legs of side t under a w x d top, from z0 to h."""
    xs = (-w / 2 + inset, w / 2 - inset - t)
    ys = (-d / 2 + inset, d / 2 - inset - t)
    return [box((x, y, z0), (x + t, y + t, h), color) for x in xs for y in ys]


def _u(rng, lo, hi) -> float:
    return float(rng.uniform(lo, hi))


def yaw_matrix(yaw: int) -> np.ndarray:
    """(3, 3) rotation by yaw * 90 degrees counter-clockwise about z."""
    c, s = ((1, 0), (0, 1), (-1, 0), (0, -1))[int(yaw) % 4]
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotated_bounds(bounds: np.ndarray, yaw: int) -> np.ndarray:
    """(2, 3) AABB of a (2, 3) AABB rotated by yaw * 90 degrees about z (exact for these)."""
    corners = bounds @ yaw_matrix(yaw).T
    return np.stack([corners.min(axis=0), corners.max(axis=0)])


# ----------------------------------------------------------------------------- MP3D kinds
def chair(rng, seat_height=None) -> ObjectModel:
    w, d = _u(rng, 0.40, 0.50), _u(rng, 0.40, 0.48)
    sh = seat_height if seat_height is not None else _u(rng, 0.42, 0.48)
    st, lt, bh, bt = _u(rng, 0.03, 0.06), _u(rng, 0.03, 0.045), _u(rng, 0.35, 0.5), _u(rng, 0.03, 0.05)
    frame = _color(rng, WOOD + METAL + DARK)
    seat_c = _color(rng, FABRIC + WOOD)
    parts = _legs(w, d, sh - st, lt, frame)
    parts.append(box((-w / 2, -d / 2, sh - st), (w / 2, d / 2, sh), seat_c))
    if rng.random() < 0.5:  # solid back
        parts.append(box((-w / 2, d / 2 - bt, sh), (w / 2, d / 2, sh + bh), seat_c))
    else:  # two posts and a top rail
        for x in (-w / 2, w / 2 - lt):
            parts.append(box((x, d / 2 - lt, sh), (x + lt, d / 2, sh + bh - 0.1), frame))
        parts.append(box((-w / 2, d / 2 - bt, sh + bh - 0.1), (w / 2, d / 2, sh + bh), frame))
    return ObjectModel("chair", parts, [(-w / 2, -d / 2, w / 2, d / 2 - bt, sh)])


def table(rng, width=None, depth=None, height=None) -> ObjectModel:
    w = width if width is not None else _u(rng, 0.9, 1.6)
    d = depth if depth is not None else _u(rng, 0.7, 1.0)
    h = height if height is not None else _u(rng, 0.72, 0.78)
    tt = _u(rng, 0.03, 0.05)
    wood, legc = _color(rng, WOOD + WHITE), _color(rng, WOOD + METAL + DARK)
    parts = [box((-w / 2, -d / 2, h - tt), (w / 2, d / 2, h), wood)]
    if rng.random() < 0.25 and w < 1.2:  # pedestal table
        parts.append(frustum(0, 0, 0.02, h - tt, 0.05, 0.05, legc, 8))
        parts.append(frustum(0, 0, 0.0, 0.02, min(w, d) * 0.35, min(w, d) * 0.35, legc, 10))
    else:
        parts += _legs(w, d, h - tt, _u(rng, 0.04, 0.07), legc, inset=_u(rng, 0.0, 0.06))
        if rng.random() < 0.5:  # apron under the top
            parts.append(box((-w / 2 + 0.05, -d / 2 + 0.05, h - tt - 0.08),
                             (w / 2 - 0.05, d / 2 - 0.05, h - tt), legc))
    return ObjectModel("table", parts, [(-w / 2, -d / 2, w / 2, d / 2, h)])


def picture(rng, width=None, height=None, bottom=None) -> ObjectModel:
    w = width if width is not None else _u(rng, 0.35, 1.1)
    h = height if height is not None else _u(rng, 0.3, 0.8)
    z0 = bottom if bottom is not None else _u(rng, 1.75, 1.95) - h
    depth, border = _u(rng, 0.02, 0.04), _u(rng, 0.02, 0.06)
    parts = [box((-w / 2, -depth, z0), (w / 2, 0.0, z0 + h), _color(rng, WOOD + DARK + METAL + WHITE))]
    cw, ch = w - 2 * border, h - 2 * border
    parts.append(box((-cw / 2, -depth - 0.004, z0 + border), (cw / 2, -depth, z0 + border + ch),
                     _color(rng, BRIGHT + FABRIC, 30)))
    for _ in range(int(rng.integers(1, 4))):  # blobs of paint so pictures are not flat
        bw, bh = cw * _u(rng, 0.2, 0.6), ch * _u(rng, 0.2, 0.6)
        x, z = _u(rng, -cw / 2, cw / 2 - bw), _u(rng, z0 + border, z0 + border + ch - bh)
        parts.append(box((x, -depth - 0.008, z), (x + bw, -depth - 0.004, z + bh), _color(rng, BRIGHT, 40)))
    return ObjectModel("picture", parts)


def cabinet(rng, width=None, depth=None, height=None, bottom=0.0) -> ObjectModel:
    w = width if width is not None else _u(rng, 0.6, 1.2)
    d = depth if depth is not None else _u(rng, 0.4, 0.6)
    h = height if height is not None else _u(rng, 0.5, 2.0)
    body, front = _color(rng, WOOD + WHITE + DARK), _color(rng, WOOD + WHITE + FABRIC)
    handle = _color(rng, METAL)
    plinth = 0.0 if bottom > 0 else 0.06
    parts = [box((-w / 2, -d / 2 + 0.02, bottom), (w / 2, d / 2, bottom + h), body)]
    doors = 1 if w < 0.55 else 2
    dw = (w - 0.02 * (doors + 1)) / doors
    for k in range(doors):
        x = -w / 2 + 0.02 + k * (dw + 0.02)
        parts.append(box((x, -d / 2, bottom + plinth + 0.02),
                         (x + dw, -d / 2 + 0.02, bottom + h - 0.02), front))
        hx = x + dw - 0.05 if k == 0 and doors == 2 else x + 0.03
        hz = bottom + h * (0.5 if h > 1.2 else 0.75)
        parts.append(box((hx, -d / 2 - 0.02, hz - 0.06), (hx + 0.02, -d / 2, hz + 0.06), handle))
    return ObjectModel("cabinet", parts, [(-w / 2, -d / 2, w / 2, d / 2, bottom + h)])


def cushion(rng) -> ObjectModel:
    s, t = _u(rng, 0.32, 0.5), _u(rng, 0.1, 0.16)
    return ObjectModel("cushion", [ellipsoid((0, 0, s / 2), (s / 2, t / 2, s / 2 * _u(rng, 0.8, 1.0)),
                                             _color(rng, FABRIC + BRIGHT, 25))])


def sofa(rng, width=None) -> ObjectModel:
    w = width if width is not None else _u(rng, 1.6, 2.4)
    d, sh, bh, ah = _u(rng, 0.8, 0.95), _u(rng, 0.40, 0.46), _u(rng, 0.75, 0.9), _u(rng, 0.55, 0.68)
    aw, bt = _u(rng, 0.12, 0.22), _u(rng, 0.15, 0.22)
    fabric, legc = _color(rng, FABRIC), _color(rng, WOOD + DARK)
    cushion_c = np.clip(fabric.astype(int) + 12, 0, 255).astype(np.uint8)
    parts = _legs(w - 0.1, d - 0.1, 0.08, 0.05, legc)
    parts.append(box((-w / 2, -d / 2, 0.08), (w / 2, d / 2, sh - 0.12), fabric))
    parts.append(box((-w / 2, d / 2 - bt, sh - 0.12), (w / 2, d / 2, bh), fabric))
    for x in (-w / 2, w / 2 - aw):
        parts.append(box((x, -d / 2, sh - 0.12), (x + aw, d / 2 - bt, ah), fabric))
    seats = 2 if w < 1.9 else 3
    sw = (w - 2 * aw) / seats
    for k in range(seats):
        x = -w / 2 + aw + k * sw
        parts.append(box((x + 0.005, -d / 2 + 0.01, sh - 0.12), (x + sw - 0.005, d / 2 - bt, sh), cushion_c))
    return ObjectModel("sofa", parts, [(-w / 2 + aw, -d / 2 + 0.1, w / 2 - aw, d / 2 - bt, sh)])


def bed(rng, width=None) -> ObjectModel:
    w = width if width is not None else float(rng.choice([0.95, 1.4, 1.6, 1.8]))
    L = _u(rng, 2.0, 2.15)
    frame_top, mat_top = _u(rng, 0.25, 0.35), _u(rng, 0.5, 0.6)
    hb_h, hb_t = _u(rng, 0.85, 1.2), _u(rng, 0.05, 0.1)
    framec, sheet, blanket = _color(rng, WOOD + DARK + FABRIC), _color(rng, WHITE), _color(rng, FABRIC + BRIGHT)
    parts = _legs(w, L, 0.08, 0.06, framec)
    parts.append(box((-w / 2, -L / 2, 0.08), (w / 2, L / 2 - hb_t, frame_top), framec))
    parts.append(box((-w / 2, L / 2 - hb_t, 0.0), (w / 2, L / 2, hb_h), framec))
    parts.append(box((-w / 2 + 0.02, -L / 2 + 0.02, frame_top), (w / 2 - 0.02, L / 2 - hb_t, mat_top), sheet))
    parts.append(box((-w / 2, -L / 2, mat_top - 0.15), (w / 2, L / 2 - hb_t - 0.7, mat_top + 0.02), blanket))
    pillows = 1 if w < 1.2 else 2
    pw = (w - 0.1) / pillows
    for k in range(pillows):  # pillows belong to the bed; cushions are separate objects
        x = -w / 2 + 0.05 + k * pw
        parts.append(box((x + 0.02, L / 2 - hb_t - 0.45, mat_top),
                         (x + pw - 0.02, L / 2 - hb_t - 0.05, mat_top + 0.12), sheet))
    mattress_top = (-w / 2 + 0.05, -L / 2 + 0.05, w / 2 - 0.05, L / 2 - hb_t - 0.5, mat_top + 0.02)
    return ObjectModel("bed", parts, [mattress_top])


def chest_of_drawers(rng, width=None, height=None) -> ObjectModel:
    w = width if width is not None else _u(rng, 0.6, 1.3)
    h = height if height is not None else _u(rng, 0.7, 1.2)
    d = _u(rng, 0.4, 0.5) if w > 0.55 else _u(rng, 0.35, 0.45)
    body, front, knob = _color(rng, WOOD + WHITE + DARK), _color(rng, WOOD + WHITE), _color(rng, METAL + DARK)
    parts = [box((-w / 2, -d / 2 + 0.02, 0.0), (w / 2, d / 2, h), body)]
    n = max(2, min(5, int(round(h / 0.22))))
    dh = (h - 0.08 - 0.02 * n) / n
    for k in range(n):
        z = 0.06 + k * (dh + 0.02)
        parts.append(box((-w / 2 + 0.02, -d / 2, z), (w / 2 - 0.02, -d / 2 + 0.02, z + dh), front))
        parts.append(box((-0.04, -d / 2 - 0.02, z + dh / 2 - 0.015), (0.04, -d / 2, z + dh / 2 + 0.015), knob))
    return ObjectModel("chest_of_drawers", parts, [(-w / 2, -d / 2, w / 2, d / 2, h)])


def plant(rng, height=None) -> ObjectModel:
    h = height if height is not None else _u(rng, 0.5, 1.6)
    pot_r = _u(rng, 0.1, 0.2) * (0.6 + 0.4 * h)
    pot_h = _u(rng, 0.18, 0.35) * (0.6 + 0.4 * h)
    leaf = _color(rng, GREEN, 20)
    parts = [frustum(0, 0, 0, pot_h, pot_r * 0.75, pot_r, _color(rng, POT), 10),
             frustum(0, 0, pot_h - 0.03, pot_h - 0.01, pot_r * 0.95, pot_r * 0.95, (70, 50, 35), 10)]
    style = rng.random()
    top = h - pot_h
    if style < 0.4:  # bush: a few blobs
        for _ in range(int(rng.integers(1, 4))):
            r = top * _u(rng, 0.3, 0.45)
            off = rng.uniform(-0.3, 0.3, size=2) * r
            parts.append(ellipsoid((off[0], off[1], h - r), (r, r, r * _u(rng, 0.8, 1.0)),
                                   _color(rng, GREEN, 20)))
    elif style < 0.7:  # tree: trunk and stacked cones
        parts.append(frustum(0, 0, pot_h, pot_h + top * 0.4, 0.02, 0.015, (90, 60, 40), 6))
        for k in range(3):
            z0 = pot_h + top * (0.25 + 0.22 * k)
            parts.append(frustum(0, 0, z0, min(h, z0 + top * 0.45), top * (0.35 - 0.08 * k), 0.0, leaf, 8))
    else:  # leafy: a ring of tilted blades around a core
        parts.append(ellipsoid((0, 0, pot_h + top * 0.35), (pot_r * 1.1, pot_r * 1.1, top * 0.35), leaf))
        for k in range(5):
            a = 2 * math.pi * k / 5 + _u(rng, 0, 0.5)
            r = pot_r * 0.9
            parts.append(frustum(r * math.cos(a), r * math.sin(a), pot_h + top * 0.2, h,
                                 0.05, 0.0, _color(rng, GREEN, 20), 6))
    return ObjectModel("plant", parts)


def sink(rng, on_counter: bool = False) -> ObjectModel:
    w, d = _u(rng, 0.45, 0.65), _u(rng, 0.38, 0.5)
    ceramic, tap = _color(rng, WHITE + METAL, 8), _color(rng, METAL)
    rim, depth = 0.03, 0.16
    z0 = 0.0 if on_counter else _u(rng, 0.68, 0.74)
    parts = []
    if not on_counter:  # pedestal
        parts.append(frustum(0, d * 0.1, 0.0, z0, 0.1, 0.08, ceramic, 10))
    # Basin: a floor and four walls, open at the top so it reads as a basin from above.
    bz = z0 - depth + 0.1 if not on_counter else 0.0
    top = z0 + 0.1 if not on_counter else 0.06
    parts.append(box((-w / 2, -d / 2, bz), (w / 2, d / 2, bz + 0.03), ceramic))
    parts.append(box((-w / 2, -d / 2, bz), (w / 2, -d / 2 + rim, top), ceramic))
    parts.append(box((-w / 2, d / 2 - rim - 0.06, bz), (w / 2, d / 2, top), ceramic))
    parts.append(box((-w / 2, -d / 2 + rim, bz), (-w / 2 + rim, d / 2 - rim - 0.06, top), ceramic))
    parts.append(box((w / 2 - rim, -d / 2 + rim, bz), (w / 2, d / 2 - rim - 0.06, top), ceramic))
    parts.append(box((-0.015, d / 2 - 0.05, top), (0.015, d / 2 - 0.02, top + 0.18), tap))
    parts.append(box((-0.015, d / 2 - 0.18, top + 0.15), (0.015, d / 2 - 0.05, top + 0.18), tap))
    return ObjectModel("sink", parts)


def toilet(rng) -> ObjectModel:
    ceramic = _color(rng, WHITE, 6)
    bw, bl, sh = _u(rng, 0.34, 0.4), _u(rng, 0.45, 0.55), _u(rng, 0.38, 0.42)
    tw, td, th = _u(rng, 0.36, 0.44), _u(rng, 0.15, 0.2), _u(rng, 0.35, 0.45)
    L = bl + td
    seat = _color(rng, WHITE + WOOD, 6)
    by = -L / 2 + bl / 2  # bowl centre
    parts = [box((-0.12, -L / 2 + 0.1, 0.0), (0.12, L / 2 - td, sh - 0.12), ceramic),
             frustum(0, by, sh - 0.16, sh - 0.02, bw / 2 * 0.8, bw / 2, ceramic, 12, bl / bw),
             frustum(0, by, sh - 0.02, sh, bw / 2, bw / 2, seat, 12, bl / bw),
             box((-tw / 2, L / 2 - td, 0.2), (tw / 2, L / 2, sh + th), ceramic),
             box((-tw / 2 - 0.01, L / 2 - td - 0.01, sh + th), (tw / 2 + 0.01, L / 2, sh + th + 0.03), ceramic)]
    return ObjectModel("toilet", parts)


def stool(rng, seat_height=None) -> ObjectModel:
    sh = seat_height if seat_height is not None else _u(rng, 0.45, 0.75)
    r = _u(rng, 0.15, 0.2)
    seat_c, legc = _color(rng, WOOD + FABRIC + DARK), _color(rng, METAL + WOOD)
    parts = [frustum(0, 0, sh - 0.04, sh, r, r, seat_c, 12)]
    if rng.random() < 0.5:
        lt = 0.03
        for a in (0.25, 0.75, 1.25, 1.75):  # legs splayed on a square
            x, y = 0.75 * r * math.cos(a * math.pi), 0.75 * r * math.sin(a * math.pi)
            parts.append(box((x - lt / 2, y - lt / 2, 0.0), (x + lt / 2, y + lt / 2, sh - 0.04), legc))
    else:
        parts.append(frustum(0, 0, 0.02, sh - 0.04, 0.03, 0.03, legc, 8))
        parts.append(frustum(0, 0, 0.0, 0.02, r * 0.9, r * 0.9, legc, 12))
    return ObjectModel("stool", parts)


def towel(rng, folded: bool = False) -> ObjectModel:
    c = _color(rng, BRIGHT + WHITE + FABRIC, 25)
    if folded:  # a small stack on a shelf, counter or cabinet
        w, d = _u(rng, 0.25, 0.4), _u(rng, 0.2, 0.3)
        parts = []
        for k in range(int(rng.integers(1, 4))):
            tone = c if k % 2 == 0 else _color(rng, BRIGHT + WHITE, 25)
            parts.append(box((-w / 2, -d / 2, 0.05 * k), (w / 2, d / 2, 0.05 * k + 0.045), tone))
        return ObjectModel("towel", parts)
    w, L, rail_z = _u(rng, 0.4, 0.7), _u(rng, 0.45, 0.7), _u(rng, 1.0, 1.3)
    metal = _color(rng, METAL)
    parts = [horizontal_cylinder((-w / 2 - 0.05, -0.06, rail_z), (w / 2 + 0.05, -0.06, rail_z), 0.012, metal),
             box((-w / 2 - 0.07, -0.07, rail_z - 0.03), (-w / 2 - 0.04, 0.0, rail_z + 0.03), metal),
             box((w / 2 + 0.04, -0.07, rail_z - 0.03), (w / 2 + 0.07, 0.0, rail_z + 0.03), metal),
             # The towel folds over the rail: a front and a back sheet.
             box((-w / 2, -0.095, rail_z - L / 2), (w / 2, -0.08, rail_z + 0.015), c),
             box((-w / 2, -0.045, rail_z - L / 2 + 0.05), (w / 2, -0.03, rail_z + 0.015), c)]
    return ObjectModel("towel", parts)


def tv_monitor(rng, mount: str = "stand") -> ObjectModel:
    """mount: "stand" (a TV standing on furniture), "wall" (wall-mounted), "desk" (a monitor)."""
    if mount not in ("stand", "wall", "desk"):
        raise ValueError(f"tv_monitor mount must be 'stand', 'wall' or 'desk', got {mount!r}")
    w = _u(rng, 0.45, 0.65) if mount == "desk" else _u(rng, 0.8, 1.4)
    h, t = w * _u(rng, 0.56, 0.62), _u(rng, 0.03, 0.06)
    bezel, screen = _color(rng, DARK, 6), _color(rng, ((15, 18, 30), (25, 30, 45)), 8)
    if mount == "wall":
        z0 = _u(rng, 1.0, 1.3)
        parts = [box((-w / 2, -t, z0), (w / 2, 0.0, z0 + h), bezel),
                 box((-w / 2 + 0.02, -t - 0.004, z0 + 0.02), (w / 2 - 0.02, -t, z0 + h - 0.02), screen)]
        return ObjectModel("tv_monitor", parts)
    neck = _u(rng, 0.05, 0.15)
    parts = [box((-w * 0.2, -0.1, 0.0), (w * 0.2, 0.1, 0.02), bezel),
             box((-0.03, 0.0, 0.02), (0.03, 0.03, neck + 0.04), bezel),
             box((-w / 2, -t / 2, neck), (w / 2, t / 2, neck + h), bezel),
             box((-w / 2 + 0.02, -t / 2 - 0.004, neck + 0.02), (w / 2 - 0.02, -t / 2, neck + h - 0.02), screen)]
    return ObjectModel("tv_monitor", parts)


def shower(rng, ceiling_height: float = 2.6) -> ObjectModel:
    w, d = _u(rng, 0.8, 1.0), _u(rng, 0.8, 1.0)
    tray, metal = _color(rng, WHITE, 6), _color(rng, METAL)
    glass = _color(rng, ((150, 200, 210), (165, 210, 200), (140, 185, 205)), 8)  # tinted, unlike wall paint
    gh = min(1.95, ceiling_height - 0.2)
    fw = w * 0.55  # the front screen covers half the opening; the rest is the way in
    parts = [box((-w / 2, -d / 2, 0.0), (w / 2, d / 2, 0.08), tray),
             box((-w / 2, -d / 2, 0.08), (-w / 2 + 0.01, d / 2, gh), glass),                      # side screen
             box((-w / 2 + 0.01, -d / 2, 0.08), (-w / 2 + fw, -d / 2 + 0.01, gh), glass),         # front screen
             box((-w / 2 - 0.005, -d / 2 - 0.005, gh), (-w / 2 + 0.02, d / 2, gh + 0.03), metal),  # frame rails
             box((-w / 2 + 0.02, -d / 2 - 0.005, gh), (-w / 2 + fw, -d / 2 + 0.02, gh + 0.03), metal),
             box((-w / 2 + fw - 0.02, -d / 2 - 0.005, 0.08), (-w / 2 + fw, -d / 2 + 0.02, gh), metal),
             box((w / 4 - 0.015, d / 2 - 0.04, 0.9), (w / 4 + 0.015, d / 2 - 0.01, gh), metal),    # riser
             box((w / 4 - 0.015, d / 2 - 0.25, gh - 0.03), (w / 4 + 0.015, d / 2 - 0.04, gh), metal),
             frustum(w / 4, d / 2 - 0.25, gh - 0.07, gh - 0.03, 0.09, 0.06, metal, 10),
             box((w / 4 - 0.06, d / 2 - 0.03, 1.0), (w / 4 + 0.06, d / 2 - 0.01, 1.1), metal)]    # mixer
    return ObjectModel("shower", parts)


def bathtub(rng, length=None) -> ObjectModel:
    L = length if length is not None else _u(rng, 1.5, 1.8)
    d, h, t = _u(rng, 0.7, 0.8), _u(rng, 0.5, 0.6), _u(rng, 0.06, 0.09)
    ceramic, panel, tap = _color(rng, WHITE, 6), _color(rng, WHITE + WOOD, 8), _color(rng, METAL)
    parts = [box((-L / 2, -d / 2, 0.0), (L / 2, d / 2, 0.18), panel),
             box((-L / 2, -d / 2, 0.18), (L / 2, -d / 2 + t, h), panel),
             box((-L / 2, d / 2 - t, 0.18), (L / 2, d / 2, h), ceramic),
             box((-L / 2, -d / 2 + t, 0.18), (-L / 2 + t, d / 2 - t, h), ceramic),
             box((L / 2 - t, -d / 2 + t, 0.18), (L / 2, d / 2 - t, h), ceramic),
             box((-L / 2 + t, -d / 2 + t, 0.18), (L / 2 - t, d / 2 - t, 0.2), ceramic),
             box((L / 2 - t - 0.03, -0.02, h), (L / 2 - t, 0.02, h + 0.2), tap),
             box((L / 2 - t - 0.15, -0.02, h + 0.17), (L / 2 - t - 0.03, 0.02, h + 0.2), tap)]
    return ObjectModel("bathtub", parts)


def counter(rng, width=None, island: bool = False) -> ObjectModel:
    w = width if width is not None else _u(rng, 1.2, 3.0)
    d = _u(rng, 0.85, 1.0) if island else 0.6
    h, top_t, kick = _u(rng, 0.88, 0.92), 0.04, 0.1
    over = 0.25 if island else 0.03  # islands overhang on the stool side
    body, front = _color(rng, WOOD + WHITE + DARK), _color(rng, WOOD + WHITE + FABRIC)
    top = _color(rng, WHITE + DARK + METAL)
    handle = _color(rng, METAL)
    parts = [box((-w / 2 + 0.04, -d / 2 + over + 0.05, 0.0), (w / 2 - 0.04, d / 2, kick), _color(rng, DARK)),
             box((-w / 2, -d / 2 + over + 0.02, kick), (w / 2, d / 2, h - top_t), body),
             box((-w / 2, -d / 2, h - top_t), (w / 2, d / 2, h), top)]
    n = max(1, int(round(w / 0.6)))
    fw = (w - 0.02 * (n + 1)) / n
    for k in range(n):
        x = -w / 2 + 0.02 + k * (fw + 0.02)
        y = -d / 2 + over
        parts.append(box((x, y, kick + 0.02), (x + fw, y + 0.02, h - top_t - 0.02), front))
        parts.append(box((x + fw / 2 - 0.06, y - 0.02, h - top_t - 0.1),
                         (x + fw / 2 + 0.06, y, h - top_t - 0.08), handle))
    return ObjectModel("counter", parts, [(-w / 2 + 0.02, -d / 2 + 0.02, w / 2 - 0.02, d / 2 - 0.02, h)])


def fireplace(rng, ceiling_height: float = 2.6) -> ObjectModel:
    w, d, h = _u(rng, 1.2, 1.6), _u(rng, 0.4, 0.5), _u(rng, 1.0, 1.2)
    stone = _color(rng, ((200, 195, 185), (150, 90, 70), (120, 120, 125), (230, 225, 215)))
    mantel, inside = _color(rng, WOOD + WHITE), _color(rng, DARK, 5)
    ow, oh = w * _u(rng, 0.45, 0.6), h * _u(rng, 0.5, 0.65)
    parts = [box((-w / 2 - 0.1, -d / 2 - 0.15, 0.0), (w / 2 + 0.1, d / 2, 0.06), stone),        # hearth
             box((-w / 2, -d / 2, 0.06), (-ow / 2, d / 2, h), stone),
             box((ow / 2, -d / 2, 0.06), (w / 2, d / 2, h), stone),
             box((-ow / 2, -d / 2, 0.06 + oh), (ow / 2, d / 2, h), stone),
             box((-ow / 2, d / 2 - 0.1, 0.06), (ow / 2, d / 2, 0.06 + oh), inside),               # fire box
             box((-w / 2 - 0.06, -d / 2 - 0.06, h), (w / 2 + 0.06, d / 2, h + 0.06), mantel),
             horizontal_cylinder((-ow / 3, -0.05, 0.12), (ow / 3, -0.05, 0.12), 0.05, (100, 65, 40), 6),
             horizontal_cylinder((-ow / 4, 0.02, 0.2), (ow / 4, 0.02, 0.2), 0.045, (90, 60, 35), 6),
             box((-ow / 4, -0.1, 0.06), (ow / 4, 0.08, 0.08), (230, 120, 40))]                  # embers
    back = d / 2
    if rng.random() < 0.5:  # chimney breast up to the ceiling; leaves a shelf in front of it
        parts.append(box((-w / 2 + 0.1, -d / 2 + 0.1, h + 0.06),
                         (w / 2 - 0.1, d / 2, ceiling_height - 0.005), stone))
        back = -d / 2 + 0.1
    return ObjectModel("fireplace", parts, [(-w / 2, -d / 2 - 0.06, w / 2, back, h + 0.06)])


def gym_equipment(rng) -> ObjectModel:
    metal, dark, pad = _color(rng, METAL), _color(rng, DARK, 6), _color(rng, FABRIC + BRIGHT)
    style = int(rng.integers(3))
    if style == 0:  # treadmill, front (console) at +y
        L, w = _u(rng, 1.5, 1.8), _u(rng, 0.65, 0.8)
        parts = [box((-w / 2, -L / 2, 0.0), (w / 2, L / 2, 0.18), dark),
                 box((-w / 2 + 0.06, -L / 2 + 0.05, 0.18), (w / 2 - 0.06, L / 2 - 0.2, 0.2), (50, 50, 55)),
                 box((-w / 2, L / 2 - 0.1, 0.18), (-w / 2 + 0.05, L / 2 - 0.05, 1.25), metal),
                 box((w / 2 - 0.05, L / 2 - 0.1, 0.18), (w / 2, L / 2 - 0.05, 1.25), metal),
                 box((-w / 2, L / 2 - 0.3, 1.05), (w / 2, L / 2 - 0.05, 1.1), metal),
                 box((-w * 0.3, L / 2 - 0.2, 1.2), (w * 0.3, L / 2 - 0.02, 1.4), dark)]
    elif style == 1:  # exercise bike
        parts = [box((-0.25, -0.45, 0.0), (0.25, -0.37, 0.06), metal),   # feet
                 box((-0.25, 0.37, 0.0), (0.25, 0.45, 0.06), metal),
                 box((-0.04, -0.45, 0.06), (0.04, 0.45, 0.12), metal),   # frame
                 horizontal_cylinder((-0.04, 0.22, 0.35), (0.04, 0.22, 0.35), 0.24, dark, 12),  # flywheel
                 box((-0.03, -0.25, 0.12), (0.03, -0.19, 0.75), metal),  # seat post and seat
                 box((-0.13, -0.35, 0.75), (0.13, -0.12, 0.82), pad),
                 box((-0.03, 0.3, 0.12), (0.03, 0.36, 1.05), metal),     # handlebar post and bar
                 box((-0.25, 0.28, 1.05), (0.25, 0.38, 1.09), dark)]
    else:  # weight bench with a barbell on a rack
        parts = [box((-0.14, -0.6, 0.38), (0.14, 0.55, 0.46), pad),      # bench pad and legs
                 box((-0.1, -0.55, 0.0), (0.1, -0.45, 0.38), metal),
                 box((-0.1, 0.3, 0.0), (0.1, 0.4, 0.38), metal),
                 box((-0.35, 0.5, 0.0), (-0.3, 0.6, 1.15), metal),       # rack
                 box((0.3, 0.5, 0.0), (0.35, 0.6, 1.15), metal),
                 box((-0.45, 0.45, 0.0), (0.45, 0.65, 0.04), metal),
                 horizontal_cylinder((-0.7, 0.55, 1.1), (0.7, 0.55, 1.1), 0.015, metal, 6),
                 horizontal_cylinder((-0.62, 0.55, 1.1), (-0.55, 0.55, 1.1), 0.2, dark, 12),
                 horizontal_cylinder((0.55, 0.55, 1.1), (0.62, 0.55, 1.1), 0.2, dark, 12)]
    return ObjectModel("gym_equipment", parts)


def seating(rng) -> ObjectModel:
    fabric, wood = _color(rng, FABRIC), _color(rng, WOOD + DARK)
    style = rng.random()
    if style < 0.45:  # armchair
        w, d, sh = _u(rng, 0.75, 0.95), _u(rng, 0.75, 0.9), _u(rng, 0.4, 0.45)
        parts = _legs(w - 0.06, d - 0.06, 0.08, 0.04, wood)
        parts += [box((-w / 2, -d / 2, 0.08), (w / 2, d / 2, sh), fabric),
                  box((-w / 2, d / 2 - 0.18, sh), (w / 2, d / 2, _u(rng, 0.8, 1.0)), fabric),
                  box((-w / 2, -d / 2, sh), (-w / 2 + 0.15, d / 2 - 0.18, sh + 0.2), fabric),
                  box((w / 2 - 0.15, -d / 2, sh), (w / 2, d / 2 - 0.18, sh + 0.2), fabric)]
        return ObjectModel("seating", parts, [(-w / 2 + 0.15, -d / 2, w / 2 - 0.15, d / 2 - 0.18, sh)])
    if style < 0.8:  # bench
        w, d, sh = _u(rng, 0.9, 1.5), _u(rng, 0.35, 0.45), _u(rng, 0.42, 0.48)
        parts = [box((-w / 2, -d / 2, sh - 0.05), (w / 2, d / 2, sh), wood),
                 box((-w / 2 + 0.05, -d / 2 + 0.03, 0.0), (-w / 2 + 0.1, d / 2 - 0.03, sh - 0.05), wood),
                 box((w / 2 - 0.1, -d / 2 + 0.03, 0.0), (w / 2 - 0.05, d / 2 - 0.03, sh - 0.05), wood)]
        if rng.random() < 0.5:  # upholstered top
            parts.append(box((-w / 2 + 0.02, -d / 2 + 0.02, sh), (w / 2 - 0.02, d / 2 - 0.02, sh + 0.06),
                             fabric))
        return ObjectModel("seating", parts, [(-w / 2, -d / 2, w / 2, d / 2, sh)])
    r, h = _u(rng, 0.25, 0.35), _u(rng, 0.38, 0.45)  # ottoman / pouf
    top = (-r * 0.6, -r * 0.6, r * 0.6, r * 0.6, h)
    return ObjectModel("seating", [frustum(0, 0, 0, h, r, r * 0.95, fabric, 12)], [top])


def clothes(rng, style: str = "pile") -> ObjectModel:
    """style: "pile" (folded clothes on a bed or chair) or "rack" (a clothes rack with garments)."""
    if style not in ("pile", "rack"):
        raise ValueError(f"clothes style must be 'pile' or 'rack', got {style!r}")
    if style == "pile":
        parts, z = [], 0.0
        for _ in range(int(rng.integers(2, 5))):
            w, d, t = _u(rng, 0.3, 0.45), _u(rng, 0.25, 0.35), _u(rng, 0.03, 0.06)
            dx, dy = rng.uniform(-0.04, 0.04, size=2)
            parts.append(box((-w / 2 + dx, -d / 2 + dy, z), (w / 2 + dx, d / 2 + dy, z + t),
                             _color(rng, FABRIC + BRIGHT, 30)))
            z += t
        return ObjectModel("clothes", parts)
    w, d, h = _u(rng, 0.9, 1.4), 0.45, _u(rng, 1.5, 1.7)
    metal = _color(rng, METAL + DARK)
    parts = [box((-w / 2, -d / 2, 0.0), (-w / 2 + 0.04, d / 2, 0.04), metal),   # feet
             box((w / 2 - 0.04, -d / 2, 0.0), (w / 2, d / 2, 0.04), metal),
             box((-w / 2, -0.02, 0.04), (-w / 2 + 0.04, 0.02, h), metal),       # uprights
             box((w / 2 - 0.04, -0.02, 0.04), (w / 2, 0.02, h), metal),
             horizontal_cylinder((-w / 2 + 0.04, 0.0, h - 0.05), (w / 2 - 0.04, 0.0, h - 0.05), 0.012, metal, 6)]
    n = int(rng.integers(3, 7))
    for k in range(n):  # garments hang across the rail
        x = -w / 2 + 0.12 + k * (w - 0.24) / max(1, n - 1)
        length = _u(rng, 0.5, 1.0)
        parts.append(box((x - 0.02, -0.2, h - 0.1 - length), (x + 0.02, 0.2, h - 0.08),
                         _color(rng, FABRIC + BRIGHT, 30)))
    return ObjectModel("clothes", parts)


# ----------------------------------------------------------------------------- clutter kinds
def lamp(rng, floor: bool = True) -> ObjectModel:
    h = _u(rng, 1.4, 1.7) if floor else _u(rng, 0.35, 0.55)
    base_r = 0.15 if floor else 0.08
    metal, shade = _color(rng, METAL + DARK + WOOD), _color(rng, WHITE + FABRIC, 20)
    sh = h * (0.22 if floor else 0.4)
    sr = 0.2 if floor else 0.13
    parts = [frustum(0, 0, 0, 0.03, base_r, base_r * 0.9, metal, 10),
             frustum(0, 0, 0.03, h - sh * 0.5, 0.012 if floor else 0.03, 0.012 if floor else 0.02, metal, 6),
             frustum(0, 0, h - sh, h, sr, sr * 0.65, shade, 12)]
    return ObjectModel("lamp", parts)


def storage_box(rng) -> ObjectModel:
    c = _color(rng, ((180, 140, 95), (165, 125, 85), (200, 200, 195), (90, 110, 140)))
    parts, z = [], 0.0
    for _ in range(int(rng.integers(1, 3))):
        w, d, h = _u(rng, 0.3, 0.6), _u(rng, 0.3, 0.5), _u(rng, 0.2, 0.45)
        parts.append(box((-w / 2, -d / 2, z), (w / 2, d / 2, z + h), c))
        parts.append(box((-w / 2 + 0.02, -0.03, z + h), (w / 2 - 0.02, 0.03, z + h + 0.002), (200, 180, 120)))
        z += h + 0.002
    return ObjectModel("box", parts)


def rug(rng, width=None, depth=None) -> ObjectModel:
    w = width if width is not None else _u(rng, 1.2, 2.4)
    d = depth if depth is not None else _u(rng, 0.8, 1.7)
    border, field_c = _color(rng, FABRIC + BRIGHT, 20), _color(rng, FABRIC + BRIGHT, 20)
    b = min(w, d) * 0.1
    return ObjectModel("rug", [box((-w / 2, -d / 2, 0.0), (w / 2, d / 2, 0.01), border),
                               box((-w / 2 + b, -d / 2 + b, 0.01), (w / 2 - b, d / 2 - b, 0.012), field_c)])


def bookshelf_books(rng, width=None) -> ObjectModel:
    w = width if width is not None else _u(rng, 0.6, 1.2)
    d, h = _u(rng, 0.28, 0.38), _u(rng, 1.2, 2.0)
    wood = _color(rng, WOOD + WHITE + DARK)
    t = 0.02
    shelves = max(3, int(h / 0.38))
    parts = [box((-w / 2, -d / 2, 0.0), (-w / 2 + t, d / 2, h), wood),
             box((w / 2 - t, -d / 2, 0.0), (w / 2, d / 2, h), wood),
             box((-w / 2 + t, d / 2 - t, 0.0), (w / 2 - t, d / 2, h), wood)]
    gap = (h - t) / shelves
    for k in range(shelves + 1):
        z = k * gap
        parts.append(box((-w / 2 + t, -d / 2, z), (w / 2 - t, d / 2 - t, z + t), wood))
        if k == shelves:
            break
        x = -w / 2 + t
        while x < w / 2 - t - 0.1:  # runs of books of one colour and height
            run = min(_u(rng, 0.08, 0.3), w / 2 - t - x)
            bh = gap * _u(rng, 0.55, 0.85)
            parts.append(box((x, -d / 2 + 0.03, z + t), (x + run, d / 2 - t - 0.01, z + t + bh),
                             _color(rng, BRIGHT, 30)))
            x += run + _u(rng, 0.0, 0.1)
    return ObjectModel("bookshelf_books", parts, [(-w / 2, -d / 2, w / 2, d / 2, h)])


def waste_bin(rng) -> ObjectModel:
    r, h = _u(rng, 0.1, 0.16), _u(rng, 0.25, 0.4)
    return ObjectModel("bin", [frustum(0, 0, 0, h, r * 0.85, r, _color(rng, METAL + DARK + BRIGHT), 10)])


def vase(rng, floor: bool = False) -> ObjectModel:
    h = _u(rng, 0.5, 0.9) if floor else _u(rng, 0.15, 0.35)
    r = h * _u(rng, 0.18, 0.3)
    c = _color(rng, BRIGHT + WHITE + POT, 25)
    parts = [ellipsoid((0, 0, h * 0.35), (r, r, h * 0.35), c),
             frustum(0, 0, h * 0.6, h, r * 0.35, r * 0.5, c, 10)]
    return ObjectModel("vase", parts)


BUILDERS = {
    "chair": chair, "table": table, "picture": picture, "cabinet": cabinet, "cushion": cushion,
    "sofa": sofa, "bed": bed, "chest_of_drawers": chest_of_drawers, "plant": plant, "sink": sink,
    "toilet": toilet, "stool": stool, "towel": towel, "tv_monitor": tv_monitor, "shower": shower,
    "bathtub": bathtub, "counter": counter, "fireplace": fireplace, "gym_equipment": gym_equipment,
    "seating": seating, "clothes": clothes,
    "lamp": lamp, "box": storage_box, "rug": rug, "bookshelf_books": bookshelf_books, "bin": waste_bin,
    "vase": vase,
}
assert set(BUILDERS) == set(MP3D21) | set(CLUTTER_KINDS)


def build_object(kind: str, rng: np.random.Generator, **options) -> ObjectModel:
    """A new randomised model of `kind` (an MP3D kind or a clutter kind). `options` are the
    builder's keyword arguments (e.g. width=, mount=, style=, floor=)."""
    try:
        builder = BUILDERS[kind]
    except KeyError:
        raise ValueError(f"unknown object kind {kind!r}; expected one of {sorted(BUILDERS)}") from None
    model = builder(rng, **options)
    model.kind = kind
    return model
