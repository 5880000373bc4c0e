"""Seeded procedural houses: floor plans, walls with doorways, furnished rooms.

A house is a rectangle footprint split recursively into 4-12 rectangular rooms (optionally with
a corridor carved through the middle first), typed by size and shape (living room, kitchen,
bathroom, ...), connected by doorways along a random spanning tree of the room adjacency graph
(plus a few extra doors), then furnished room by room (`furnishing.py`, with the part-based
models of `objects.py`). Placement keeps every object inside its room, clear of every other
object (3D AABBs) and of the area in front of every doorway, and rejects any object that would
cut a room's doorways off from each other or leave an object unreachable, checked on a coarse
passability grid inflated by ~agent radius.

World frame: metres, z up, floor at z = 0. Walls (0.1 m) are centred on the room boundaries;
doorways are >= 0.9 m wide and 2.1 m high; ceilings 2.6-3.0 m. A house is fully determined by
its seed and HouseConfig; `SPLITS` gives disjoint seed ranges for train / val / test.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
import zipfile

import numpy as np
import trimesh

from navfusion.sim.categories import CLUTTER_KINDS, MP3D21, CategorySet
from navfusion.sim.furnishing import furnish_room
from navfusion.sim.objects import BOX_SIDES, ObjectModel, box, yaw_matrix

ROOM_TYPES: tuple[str, ...] = ("living_room", "kitchen", "dining_room", "bedroom", "bathroom",
                               "office", "corridor")
KINDS: tuple[str, ...] = MP3D21 + CLUTTER_KINDS

SPLITS: dict[str, range] = {"train": range(0, 100_000), "val": range(100_000, 101_000),
                            "test": range(101_000, 102_000)}

FORMAT = "navfusion-house"
FORMAT_VERSION = 1


@dataclass
class ObjectInstance:
    """One placed object. bounds: (2, 3) float64 world AABB min/max, metres. support: the
    instance it rests on or in (a TV on a cabinet, a cushion on a sofa), -1 for none."""

    instance_id: int
    kind: str
    room: int
    bounds: np.ndarray
    support: int = -1


@dataclass
class Room:
    """A room; rect = (xmin, ymin, xmax, ymax) of its wall centre lines, metres."""

    index: int
    type: str
    rect: tuple[float, float, float, float]


@dataclass
class Doorway:
    """An opening between rooms[0] and rooms[1]. normal: "x" if the wall lies at x = const
    (one walks through along x), "y" otherwise. center: (x, y) on the wall line; width: metres."""

    rooms: tuple[int, int]
    center: tuple[float, float]
    width: float
    normal: str


@dataclass
class HouseConfig:
    """Generator parameters; validated on construction (impossible values -> ValueError)."""

    min_rooms: int = 4
    max_rooms: int = 12
    min_size: tuple[float, float] = (8.0, 8.0)       # footprint (x, y) bounds, metres
    max_size: tuple[float, float] = (25.0, 20.0)
    min_room_side: float = 2.4                        # metres, wall centre to wall centre
    room_area: tuple[float, float] = (12.0, 40.0)    # target m^2 per room, sets the footprint
    wall_thickness: float = 0.1
    ceiling_height: tuple[float, float] = (2.6, 3.0)
    door_width: tuple[float, float] = (0.9, 1.2)
    door_height: float = 2.1
    extra_door_prob: float = 0.25                     # doors beyond the spanning tree
    corridor_prob: float = 0.5                        # carve a corridor in houses of >= 6 rooms
    clutter_per_room: tuple[int, int] = (0, 3)

    def __post_init__(self):
        def positive_pair(name, lo_ok=0.0):
            v = getattr(self, name)
            if len(v) != 2 or not all(np.isfinite(v)) or v[0] <= lo_ok or v[1] <= lo_ok:
                raise ValueError(f"HouseConfig.{name} must be two finite numbers > {lo_ok}, got {v}")

        if int(self.min_rooms) != self.min_rooms or self.min_rooms < 1:
            raise ValueError(f"HouseConfig.min_rooms must be an integer >= 1, got {self.min_rooms}")
        if int(self.max_rooms) != self.max_rooms or self.max_rooms < self.min_rooms:
            raise ValueError(f"HouseConfig.max_rooms must be an integer >= min_rooms "
                             f"({self.min_rooms}), got {self.max_rooms}")
        for name in ("min_size", "max_size", "room_area", "ceiling_height", "door_width"):
            positive_pair(name)
        for name in ("room_area", "ceiling_height", "door_width"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"HouseConfig.{name} must be (low, high) with low <= high, got {(lo, hi)}")
        if any(a > b for a, b in zip(self.min_size, self.max_size)):
            raise ValueError(f"HouseConfig.min_size {self.min_size} exceeds max_size {self.max_size}")
        if not 0.05 <= self.wall_thickness <= 0.5:
            raise ValueError(f"HouseConfig.wall_thickness must lie in [0.05, 0.5] m, "
                             f"got {self.wall_thickness}")
        if self.min_room_side < 1.8:
            raise ValueError(f"HouseConfig.min_room_side must be >= 1.8 m, got {self.min_room_side}")
        if min(self.min_size) < self.min_room_side:
            raise ValueError(f"HouseConfig.min_size {self.min_size} is smaller than one room "
                             f"(min_room_side {self.min_room_side})")
        if self.door_width[0] < 0.9:
            raise ValueError(f"HouseConfig.door_width must be >= 0.9 m (the agent must fit), "
                             f"got {self.door_width}")
        if self.door_width[1] + 0.5 > self.min_room_side:
            raise ValueError(f"HouseConfig.door_width {self.door_width} does not fit a wall of "
                             f"min_room_side {self.min_room_side} m")
        if not 1.9 <= self.door_height < self.ceiling_height[0]:
            raise ValueError(f"HouseConfig.door_height must lie in [1.9, ceiling_height[0]), "
                             f"got {self.door_height}")
        if self.ceiling_height[0] < 2.2:
            raise ValueError(f"HouseConfig.ceiling_height must be >= 2.2 m, got {self.ceiling_height}")
        cells = [math.floor(s / self.min_room_side) for s in self.max_size]
        if cells[0] * cells[1] < self.max_rooms:
            raise ValueError(f"HouseConfig.max_rooms={self.max_rooms} rooms of side >= "
                             f"{self.min_room_side} m cannot fit a max_size {self.max_size} footprint")
        for name in ("extra_door_prob", "corridor_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"HouseConfig.{name} must be a probability, got {getattr(self, name)}")
        lo, hi = self.clutter_per_room
        if lo < 0 or hi < lo:
            raise ValueError(f"HouseConfig.clutter_per_room must be (low, high) with 0 <= low <= high, "
                             f"got {self.clutter_per_room}")


@dataclass
class House:
    """A generated house.

    mesh: all static geometry (z up, metres, floor at z = 0), faces in a fixed order.
    face_instance: (F,) int32 instance id per face (-1 = structure: floor, walls, ceiling).
    face_color: (F, 3) uint8 base colour per face. objects[i].instance_id == i.
    """

    seed: int
    mesh: trimesh.Trimesh
    face_instance: np.ndarray
    face_color: np.ndarray
    objects: list[ObjectInstance]
    rooms: list[Room]
    ceiling_height: float
    doors: list[Doorway] = field(default_factory=list)
    wall_thickness: float = 0.1

    def instance_category(self, category_set: CategorySet) -> np.ndarray:
        """(num_objects,) int16 goal category id of every instance (-1 = not a goal)."""
        return np.array([category_set.category_of_kind(o.kind) for o in self.objects], dtype=np.int16)

    def face_category(self, category_set: CategorySet) -> np.ndarray:
        """(F,) int16 goal category id of every face (-1 = background / structure)."""
        lookup = np.append(self.instance_category(category_set), np.int16(-1))
        return lookup[self.face_instance]  # index -1 reads the appended background entry

    def room_at(self, xy) -> np.ndarray:
        """(N,) int room index containing each (x, y) of xy (N, 2), -1 outside every room."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        out = np.full(len(xy), -1, dtype=np.int64)
        for r in self.rooms:
            x0, y0, x1, y1 = r.rect
            inside = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
            out[inside & (out < 0)] = r.index
        return out

    def save(self, path) -> None:
        """Write the house to an .npz file (no pickles)."""
        objs = self.objects
        np.savez_compressed(
            path, format=np.array(FORMAT), version=np.array(FORMAT_VERSION), seed=np.array(self.seed),
            vertices=np.asarray(self.mesh.vertices, dtype=np.float64),
            faces=np.asarray(self.mesh.faces, dtype=np.int32),
            face_instance=self.face_instance.astype(np.int32), face_color=self.face_color.astype(np.uint8),
            obj_kind=np.array([o.kind for o in objs], dtype="<U32"),
            obj_room=np.array([o.room for o in objs], dtype=np.int32),
            obj_bounds=np.array([o.bounds for o in objs], dtype=np.float64).reshape(-1, 2, 3),
            obj_support=np.array([o.support for o in objs], dtype=np.int32),
            room_type=np.array([r.type for r in self.rooms], dtype="<U32"),
            room_rect=np.array([r.rect for r in self.rooms], dtype=np.float64).reshape(-1, 4),
            door_rooms=np.array([d.rooms for d in self.doors], dtype=np.int32).reshape(-1, 2),
            door_center=np.array([d.center for d in self.doors], dtype=np.float64).reshape(-1, 2),
            door_width=np.array([d.width for d in self.doors], dtype=np.float64),
            door_normal=np.array([d.normal for d in self.doors], dtype="<U1"),
            ceiling_height=np.array(self.ceiling_height), wall_thickness=np.array(self.wall_thickness))

    @classmethod
    def load(cls, path) -> "House":
        """Read a house written by `save`; a missing, truncated or inconsistent file -> ValueError."""
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as e:
            raise ValueError(f"cannot read house file {os.fspath(path)!r}: {e}") from None
        return _house_from_arrays(data, path)


def _house_from_arrays(d: dict, path) -> House:
    def need(key):
        if key not in d:
            raise ValueError(f"house file {os.fspath(path)!r} lacks the array {key!r}")
        return d[key]

    if str(need("format")) != FORMAT or int(need("version")) != FORMAT_VERSION:
        raise ValueError(f"{os.fspath(path)!r} is not a {FORMAT} v{FORMAT_VERSION} file "
                         f"(format={d.get('format')}, version={d.get('version')})")
    v, f = need("vertices"), need("faces")
    fi, fc = need("face_instance"), need("face_color")
    kinds, rooms_t = need("obj_kind"), need("room_type")
    n_obj, n_rooms = len(kinds), len(rooms_t)
    checks = [
        (v.ndim == 2 and v.shape[1] == 3 and np.isfinite(v).all(), "vertices must be finite (V, 3)"),
        (f.ndim == 2 and f.shape[1] == 3 and f.size > 0 and f.min() >= 0 and f.max() < len(v),
         "faces must be (F, 3) indices into vertices"),
        (fi.shape == (len(f),) and (fi.size == 0 or (fi.min() >= -1 and fi.max() < n_obj)),
         "face_instance must be (F,) ids in [-1, num_objects)"),
        (fc.shape == (len(f), 3) and fc.dtype == np.uint8, "face_color must be (F, 3) uint8"),
        (need("obj_room").shape == (n_obj,) and need("obj_bounds").shape == (n_obj, 2, 3)
         and need("obj_support").shape == (n_obj,), "object arrays must all have num_objects rows"),
        (all(k in KINDS for k in kinds.tolist()), "obj_kind holds unknown kinds"),
        (all(t in ROOM_TYPES for t in rooms_t.tolist()) and need("room_rect").shape == (n_rooms, 4),
         "room arrays are inconsistent"),
        (n_obj == 0 or (need("obj_room").min() >= 0 and need("obj_room").max() < n_rooms),
         "obj_room must index rooms"),
    ]
    for ok, what in checks:
        if not ok:
            raise ValueError(f"corrupt house file {os.fspath(path)!r}: {what}")
    objects = [ObjectInstance(i, str(k), int(r), np.array(b, dtype=np.float64), int(s))
               for i, (k, r, b, s) in enumerate(zip(kinds.tolist(), d["obj_room"], d["obj_bounds"],
                                                    d["obj_support"]))]
    rooms = [Room(i, str(t), tuple(float(x) for x in rect))
             for i, (t, rect) in enumerate(zip(rooms_t.tolist(), d["room_rect"]))]
    doors = [Doorway((int(a), int(b)), (float(c[0]), float(c[1])), float(w), str(n))
             for (a, b), c, w, n in zip(need("door_rooms"), need("door_center"), need("door_width"),
                                        need("door_normal").tolist())]
    mesh = trimesh.Trimesh(vertices=v, faces=f, process=False, validate=False)
    return House(int(need("seed")), mesh, fi.astype(np.int32), fc, objects, rooms,
                 float(need("ceiling_height")), doors, float(need("wall_thickness")))


def house_seed(split: str, index: int) -> int:
    """The seed of house `index` of `split` ("train", "val", "test"); splits never overlap."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {sorted(SPLITS)}")
    r = SPLITS[split]
    if isinstance(index, bool) or int(index) != index or not 0 <= index < len(r):
        raise ValueError(f"house index {index!r} out of range for split {split!r} (0..{len(r) - 1})")
    return r[int(index)]


# ----------------------------------------------------------------------------- floor plans
def _split_floor_plan(rng, cfg: HouseConfig):
    """Rooms as rects and which of them is a carved corridor, or None if the draw failed."""
    n = int(rng.integers(cfg.min_rooms, cfg.max_rooms + 1))
    area = n * rng.uniform(*cfg.room_area)
    aspect = rng.uniform(1.0, 1.6)
    W, H = math.sqrt(area * aspect), math.sqrt(area / aspect)
    if rng.random() < 0.5:
        W, H = H, W
    W = float(np.clip(W, cfg.min_size[0], cfg.max_size[0]))
    H = float(np.clip(H, cfg.min_size[1], cfg.max_size[1]))
    W, H = round(W * 20) / 20, round(H * 20) / 20  # 5 cm grid keeps coordinates exact
    side = cfg.min_room_side
    rooms: list[tuple[float, float, float, float]] = [(0.0, 0.0, W, H)]
    locked: list[bool] = [False]
    if n >= 6 and rng.random() < cfg.corridor_prob:
        long_x = W >= H
        span = H if long_x else W
        cw = round(rng.uniform(1.4, 1.8) * 20) / 20
        lo = round(rng.uniform(side, span - side - cw) * 20) / 20 if span - cw >= 2 * side else None
        if lo is not None:
            if long_x:
                rooms = [(0.0, 0.0, W, lo), (0.0, lo, W, lo + cw), (0.0, lo + cw, W, H)]
            else:
                rooms = [(0.0, 0.0, lo, H), (lo, 0.0, lo + cw, H), (lo + cw, 0.0, W, H)]
            locked = [False, True, False]
    while len(rooms) < n:
        splittable = [not lk and max(r[2] - r[0], r[3] - r[1]) >= 2 * side for r, lk in zip(rooms, locked)]
        areas = np.array([(r[2] - r[0]) * (r[3] - r[1]) * ok for r, ok in zip(rooms, splittable)])
        if areas.sum() == 0:
            break
        i = int(rng.choice(len(rooms), p=areas ** 2 / (areas ** 2).sum()))
        x0, y0, x1, y1 = rooms[i]
        w, h = x1 - x0, y1 - y0
        split_x = w > h if abs(w - h) > 0.25 * min(w, h) or min(w, h) < 2 * side else rng.random() < 0.5
        L = w if split_x else h
        cut = round(float(np.clip(rng.uniform(0.3, 0.7) * L, side, L - side)) * 20) / 20
        if split_x:
            rooms[i:i + 1] = [(x0, y0, x0 + cut, y1), (x0 + cut, y0, x1, y1)]
        else:
            rooms[i:i + 1] = [(x0, y0, x1, y0 + cut), (x0, y0 + cut, x1, y1)]
        locked[i:i + 1] = [False, False]
    if len(rooms) < cfg.min_rooms:
        return None
    return rooms, locked


def _assign_types(rng, rects, corridor) -> list[str]:
    n = len(rects)
    types = ["corridor" if c else "" for c in corridor]
    area = [(r[2] - r[0]) * (r[3] - r[1]) for r in rects]
    order = [i for i in np.argsort(area)[::-1] if not corridor[i]]
    types[order[0]] = "living_room"
    if len(order) > 1:
        types[order[1]] = "kitchen"
    rest = order[2:]
    n_bath = max(1, int(round(n / 4.5))) if rest else 0
    for i in sorted(rest, key=lambda i: area[i])[:n_bath]:
        types[i] = "bathroom"
    for i in rest:
        if types[i]:
            continue
        if "dining_room" not in types and len(order) >= 5 and rng.random() < 0.6:
            types[i] = "dining_room"
        elif rng.random() < 0.25:
            types[i] = "office"
        else:
            types[i] = "bedroom"
    if len(order) == 2 or (len(order) > 2 and "bathroom" not in types):
        types[order[-1]] = "bathroom"
    return types


def _adjacency(rects, min_shared):
    """Shared wall segments: (i, j, normal, coord, lo, hi) for rooms sharing >= min_shared m."""
    out = []
    for i, a in enumerate(rects):
        for j in range(i + 1, len(rects)):
            b = rects[j]
            for normal, ca, cb, lo, hi in (("x", a[2], b[0], max(a[1], b[1]), min(a[3], b[3])),
                                            ("x", a[0], b[2], max(a[1], b[1]), min(a[3], b[3])),
                                            ("y", a[3], b[1], max(a[0], b[0]), min(a[2], b[2])),
                                            ("y", a[1], b[3], max(a[0], b[0]), min(a[2], b[2]))):
                if abs(ca - cb) < 1e-6 and hi - lo >= min_shared:
                    out.append((i, j, normal, ca, lo, hi))
    return out


def _place_doors(rng, cfg, rects, types):
    """Doorways along a random spanning tree (bathrooms kept as leaves) plus extra doors.
    Returns None when the usable adjacency graph is not connected."""
    t = cfg.wall_thickness
    adj = _adjacency(rects, cfg.door_width[1] + 2 * (t / 2 + 0.25))
    n = len(rects)
    hub = types.index("corridor") if "corridor" in types else types.index("living_room")
    in_tree, chosen = {hub}, []
    while len(in_tree) < n:
        best, best_cost = None, math.inf
        for e in adj:
            i, j = e[0], e[1]
            if (i in in_tree) == (j in in_tree):
                continue
            inner = i if i in in_tree else j
            cost = rng.random() + 10.0 * (types[inner] == "bathroom")
            if cost < best_cost:
                best, best_cost = e, cost
        if best is None:
            return None
        chosen.append(best)
        in_tree.update(best[:2])
    for e in adj:
        # Extra doors make loops; bathrooms keep a single door.
        if e not in chosen and "bathroom" not in (types[e[0]], types[e[1]]) and rng.random() < cfg.extra_door_prob:
            chosen.append(e)
    doors = []
    for i, j, normal, coord, lo, hi in chosen:
        open_plan = {types[i], types[j]} <= {"living_room", "dining_room", "kitchen", "corridor"}
        w = rng.uniform(*cfg.door_width)
        if open_plan and rng.random() < 0.4:
            w = min(rng.uniform(1.4, 2.4), hi - lo - t - 0.5)
        margin = t / 2 + 0.25 + w / 2
        c = round(rng.uniform(lo + margin, hi - margin) * 100) / 100
        center = (coord, c) if normal == "x" else (c, coord)
        doors.append(Doorway((i, j), center, float(w), normal))
    return doors


# ----------------------------------------------------------------------------- structure mesh
WALL_PAINT = ((235, 230, 220), (225, 220, 205), (205, 215, 225), (215, 225, 210), (240, 235, 235),
              (230, 215, 200), (200, 200, 205))
FLOORS = {"bathroom": ((215, 215, 210), (170, 180, 190), (230, 230, 230)),
          "kitchen": ((190, 185, 175), (150, 150, 150), (220, 210, 195)),
          "corridor": ((160, 120, 85), (140, 130, 120)),
          None: ((165, 125, 85), (140, 100, 65), (185, 150, 110), (125, 110, 100), (175, 165, 150))}
EXTERIOR = np.array((190, 190, 190), np.uint8)
JAMB = np.array((245, 245, 240), np.uint8)
CEILING = np.array((240, 240, 238), np.uint8)


def _structure(rng, cfg, rects, types, doors, H):
    """Floor, ceiling and wall parts: list of (vertices, faces, colors)."""
    t = cfg.wall_thickness
    paint = [np.array(WALL_PAINT[int(rng.integers(len(WALL_PAINT)))], np.uint8) for _ in rects]
    parts = []
    for r, ty in zip(rects, types):
        pal = FLOORS.get(ty, FLOORS[None])
        col = np.array(pal[int(rng.integers(len(pal)))], np.uint8)
        x0, y0, x1, y1 = r
        quad = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
        parts.append((quad, np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.tile(col, (2, 1))))
        # The ceiling stops at the inner wall faces so that nothing is coplanar with a wall's
        # top face: the navgrid's inside test reads the first face above a point.
        ceil = quad * (1, 1, 0) + (0, 0, H) + np.array([[t, t, 0], [-t, t, 0], [-t, -t, 0], [t, -t, 0]]) / 2
        parts.append((ceil, np.array([[0, 2, 1], [0, 3, 2]], np.int32), np.tile(CEILING, (2, 1))))

    def room_at(p):
        for k, (x0, y0, x1, y1) in enumerate(rects):
            if x0 < p[0] < x1 and y0 < p[1] < y1:
                return k
        return -1

    lines: dict[tuple[str, float], list[tuple[float, float]]] = {}
    for x0, y0, x1, y1 in rects:
        for normal, coord, iv in (("y", y0, (x0, x1)), ("y", y1, (x0, x1)), ("x", x0, (y0, y1)), ("x", x1, (y0, y1))):
            lines.setdefault((normal, round(coord, 6)), []).append(iv)
    eps = 1e-4
    for (normal, coord), ivs in sorted(lines.items()):
        across, along_axis = (0, 1) if normal == "x" else (1, 0)
        spans = [(d.center[along_axis] - d.width / 2, d.center[along_axis] + d.width / 2)
                 for d in doors if d.normal == normal and abs(d.center[across] - coord) < 1e-6]
        ivs.sort()
        union = []  # merged covered intervals of this line
        for a, b in ivs:
            if union and a <= union[-1][1] + 1e-9:
                union[-1] = (union[-1][0], max(union[-1][1], b))
            else:
                union.append((a, b))
        for ua, ub in union:
            cuts = sorted({ua, ub, *[p for iv in ivs for p in iv if ua < p < ub],
                           *[p for s in spans for p in s if ua < p < ub]})
            runs = []
            for a, b in zip(cuts[:-1], cuts[1:]):
                m = 0.5 * (a + b)
                pm = (coord - eps, m) if normal == "x" else (m, coord - eps)
                pp = (coord + eps, m) if normal == "x" else (m, coord + eps)
                sig = (room_at(pm), room_at(pp), any(s0 <= m <= s1 for s0, s1 in spans))
                if runs and runs[-1][2] == sig:
                    runs[-1][1] = b
                else:
                    runs.append([a, b, sig])
            for a, b, (rm, rp, is_door) in runs:
                a0 = a - t / 2 if a == ua else a
                b1 = b + t / 2 if b == ub else b
                z0 = cfg.door_height if is_door else 0.0
                if normal == "x":
                    lo, hi = (coord - t / 2, a0, z0), (coord + t / 2, b1, H)
                    minus, plus = "-x", "+x"
                else:
                    lo, hi = (a0, coord - t / 2, z0), (b1, coord + t / 2, H)
                    minus, plus = "-y", "+y"
                p = box(lo, hi, JAMB)
                p.colors[BOX_SIDES[minus]] = paint[rm] if rm >= 0 else EXTERIOR
                p.colors[BOX_SIDES[plus]] = paint[rp] if rp >= 0 else EXTERIOR
                parts.append((p.vertices, p.faces, p.colors))
    return parts


# ----------------------------------------------------------------------------- assembly
def generate_house(seed: int, config: HouseConfig | None = None) -> House:
    """A furnished house, fully determined by `seed` (an int >= 0) and `config`."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"house seed must be an integer >= 0, got {seed!r}")
    cfg = config if config is not None else HouseConfig()
    if not isinstance(cfg, HouseConfig):
        raise TypeError(f"config must be a HouseConfig, got {type(cfg).__name__}")
    rng = np.random.default_rng([int(seed), 0x4853])
    for _ in range(50):
        plan = _split_floor_plan(rng, cfg)
        if plan is None:
            continue
        rects, corridor = plan
        types = _assign_types(rng, rects, corridor)
        doors = _place_doors(rng, cfg, rects, types)
        if doors is not None:
            break
    else:
        raise RuntimeError(f"could not draw a connected floor plan for seed {seed} with {cfg}")
    H = round(float(rng.uniform(*cfg.ceiling_height)), 3)
    rooms = [Room(i, ty, tuple(float(c) for c in r)) for i, (r, ty) in enumerate(zip(rects, types))]
    structure = _structure(rng, cfg, rects, types, doors, H)

    scene = _Scene()
    for room in rooms:
        room_doors = [d for d in doors if room.index in d.rooms]
        furnish_room(scene, room, room_doors, rng, cfg, H)

    verts, faces, colors, inst = [], [], [], []
    offset = 0
    for v, f, c, i in [(v, f, c, -1) for v, f, c in structure] + scene.geometry:
        verts.append(v)
        faces.append(f + offset)
        colors.append(c)
        inst.append(np.full(len(f), i, np.int32))
        offset += len(v)
    mesh = trimesh.Trimesh(vertices=np.concatenate(verts), faces=np.concatenate(faces).astype(np.int64),
                           process=False, validate=False)
    return House(int(seed), mesh, np.concatenate(inst), np.concatenate(colors).astype(np.uint8),
                 scene.objects, rooms, H, doors, cfg.wall_thickness)


class _Scene:
    """Accumulates placed objects: world geometry per instance and ObjectInstance records."""

    def __init__(self):
        self.objects: list[ObjectInstance] = []
        self.geometry: list[tuple[np.ndarray, np.ndarray, np.ndarray, int]] = []
        self.yaw: list[int] = []
        self.surfaces: list[list[tuple[float, float, float, float, float]]] = []

    def add(self, model: ObjectModel, yaw: int, translation: np.ndarray, room: int, support: int = -1) -> int:
        """Place `model` rotated by yaw * 90 degrees CCW, then translated; returns its id."""
        iid = len(self.objects)
        R = yaw_matrix(yaw)
        v = np.concatenate([p.vertices for p in model.parts]) @ R.T + translation
        f, off = [], 0
        for p in model.parts:
            f.append(p.faces + off)
            off += len(p.vertices)
        c = np.concatenate([p.colors for p in model.parts])
        self.geometry.append((v, np.concatenate(f), c, iid))
        bounds = np.stack([v.min(axis=0), v.max(axis=0)])
        self.objects.append(ObjectInstance(iid, model.kind, room, bounds, support))
        self.yaw.append(yaw % 4)
        world_surfaces = []
        for x0, y0, x1, y1, z in model.surfaces:
            corners = np.array([[x0, y0, z], [x1, y1, z]]) @ R.T + translation
            lo, hi = corners.min(axis=0), corners.max(axis=0)
            world_surfaces.append((lo[0], lo[1], hi[0], hi[1], lo[2]))
        self.surfaces.append(world_surfaces)
        return iid

