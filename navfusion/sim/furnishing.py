"""Furniture placement: room recipes and the constraints every placement must meet.

A `RoomFurnisher` places `ObjectModel`s against walls, in corners, in the open, beside or in
front of other objects, or on their surfaces, rotated by multiples of 90 degrees. A placement is
accepted only if the object's AABB

- lies inside the room's inner wall faces and below the ceiling,
- overlaps no other object's AABB (except the object it rests on),
- stays out of the zone in front of every doorway of the room,
- keeps the room passable: on a 10 cm grid with every blocking footprint inflated by
  `CLEAR_M` (about the agent radius plus a navigation cell), all doorways stay in one free
  component holding >= 80 % of the free cells, and every object keeps a cell of that
  component within `REACH_M` of its footprint (so it can be reached and seen).

Blocking means occupying heights between 0.05 m and `BODY_HEIGHT_M` (the agent's body), the
same band the navigation grid rasterises.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from navfusion.sim.objects import ObjectModel, build_object, rotated_bounds

BODY_HEIGHT_M = 0.88
CLEAR_M = 0.24
REACH_M = 0.8
DOOR_ZONE_DEPTH_M = 1.0
DOOR_ZONE_SIDE_M = 0.25
GRID_M = 0.1

SIDE_YAW = {"north": 0, "west": 1, "south": 2, "east": 3}
OPPOSITE = {"north": "south", "south": "north", "east": "west", "west": "east"}
FRONT = {0: (0.0, -1.0), 1: (1.0, 0.0), 2: (0.0, 1.0), 3: (-1.0, 0.0)}  # world front per yaw


class RoomFurnisher:
    """Places objects in one room of a scene (see the module docstring for the rules)."""

    def __init__(self, scene, room, doors, rng: np.random.Generator, wall_thickness: float, ceiling: float):
        self.scene, self.room, self.rng, self.ceiling = scene, room, rng, ceiling
        x0, y0, x1, y1 = room.rect
        h = wall_thickness / 2
        self.inner = (x0 + h, y0 + h, x1 - h, y1 - h)
        self.ids: list[int] = []
        self.side: dict[int, str] = {}
        self.keepout, door_pts = [], []
        ix0, iy0, ix1, iy1 = self.inner
        for d in doors:
            cx, cy = d.center
            s = d.width / 2 + DOOR_ZONE_SIDE_M
            if d.normal == "x":
                inside_pos = abs(cx - x0) < 1e-6  # wall at the room's west side -> room lies at +x
                xa, xb = (ix0, ix0 + DOOR_ZONE_DEPTH_M) if inside_pos else (ix1 - DOOR_ZONE_DEPTH_M, ix1)
                self.keepout.append((xa, cy - s, xb, cy + s))
                door_pts.append((ix0 + 0.35 if inside_pos else ix1 - 0.35, cy))
            else:
                inside_pos = abs(cy - y0) < 1e-6
                ya, yb = (iy0, iy0 + DOOR_ZONE_DEPTH_M) if inside_pos else (iy1 - DOOR_ZONE_DEPTH_M, iy1)
                self.keepout.append((cx - s, ya, cx + s, yb))
                door_pts.append((cx, iy0 + 0.35 if inside_pos else iy1 - 0.35))
        nx, ny = max(1, int((ix1 - ix0) / GRID_M)), max(1, int((iy1 - iy0) / GRID_M))
        self.gx = ix0 + (np.arange(nx) + 0.5) * (ix1 - ix0) / nx
        self.gy = iy0 + (np.arange(ny) + 0.5) * (iy1 - iy0) / ny
        self.base_free = (((self.gy >= iy0 + CLEAR_M) & (self.gy <= iy1 - CLEAR_M))[:, None]
                          & ((self.gx >= ix0 + CLEAR_M) & (self.gx <= ix1 - CLEAR_M))[None, :])
        self.door_cells = [(int(np.abs(self.gy - py).argmin()), int(np.abs(self.gx - px).argmin()))
                           for px, py in door_pts]

    # ------------------------------------------------------------------ constraint checks
    @property
    def width(self) -> float:
        return self.inner[2] - self.inner[0]

    @property
    def depth(self) -> float:
        return self.inner[3] - self.inner[1]

    def _fits(self, b: np.ndarray, support: int) -> bool:
        ix0, iy0, ix1, iy1 = self.inner
        e = 1e-6
        if b[0, 0] < ix0 - e or b[0, 1] < iy0 - e or b[1, 0] > ix1 + e or b[1, 1] > iy1 + e:
            return False
        if b[1, 2] > self.ceiling - 0.005:
            return False
        for kx0, ky0, kx1, ky1 in self.keepout:
            if b[0, 0] < kx1 and kx0 < b[1, 0] and b[0, 1] < ky1 and ky0 < b[1, 1]:
                return False
        lo, hi = b[0] - (0.01, 0.01, 0.0), b[1] + (0.01, 0.01, 0.0)
        for i in self.ids:
            if i == support:
                continue
            o = self.scene.objects[i].bounds
            if np.all(lo < o[1]) and np.all(o[0] < hi):
                return False
        return True

    @staticmethod
    def _blocks(b: np.ndarray) -> bool:
        return b[0, 2] < BODY_HEIGHT_M and b[1, 2] > 0.05

    def _passable(self, new: np.ndarray) -> bool:
        objs = [self.scene.objects[i].bounds for i in self.ids] + [new]
        free = self.base_free.copy()
        for b in objs:
            if self._blocks(b):
                free[self._cells(b, CLEAR_M)] = False
        labels, n = ndimage.label(free)
        if n == 0:
            return False
        door_labels = {labels[c] for c in self.door_cells}
        if door_labels:
            if len(door_labels) != 1 or 0 in door_labels:
                return False
            main = door_labels.pop()
        else:
            main = int(np.bincount(labels.ravel())[1:].argmax()) + 1
        is_main = labels == main
        if is_main.sum() < 0.8 * free.sum():
            return False
        return all(is_main[self._cells(b, REACH_M)].any() for b in objs)

    def _cells(self, b: np.ndarray, margin: float):
        r0, r1 = np.searchsorted(self.gy, [b[0, 1] - margin, b[1, 1] + margin])
        c0, c1 = np.searchsorted(self.gx, [b[0, 0] - margin, b[1, 0] + margin])
        return slice(r0, r1), slice(c0, c1)

    def _try(self, model: ObjectModel, yaw: int, lo_xy, z0: float | None = None, support: int = -1,
             side: str | None = None) -> int | None:
        """Place with the rotated AABB's min corner at lo_xy (and its bottom at z0 if given)."""
        b = rotated_bounds(model.bounds, yaw)
        t = np.array([lo_xy[0] - b[0, 0], lo_xy[1] - b[0, 1], 0.0 if z0 is None else z0 - b[0, 2]])
        world = b + t
        if not self._fits(world, support):
            return None
        if (self._blocks(world) or support < 0) and not self._passable(world):
            return None
        iid = self.scene.add(model, yaw, t, self.room.index, support)
        self.ids.append(iid)
        if side is not None:
            self.side[iid] = side
        return iid

    # ------------------------------------------------------------------ placement modes
    def wall(self, model, side=None, along=None, gap=0.02, tries=12, end=None) -> int | None:
        """Back against a wall. along: centre position along the wall; end: "min"/"max" to
        push the object into that corner of the wall."""
        ix0, iy0, ix1, iy1 = self.inner
        for k in range(tries):
            s = side or ("north", "south", "east", "west")[int(self.rng.integers(4))]
            yaw = SIDE_YAW[s]
            b = rotated_bounds(model.bounds, yaw)
            size = b[1] - b[0]
            horizontal = s in ("north", "south")
            length, a0, a1 = (size[0], ix0, ix1) if horizontal else (size[1], iy0, iy1)
            if length > a1 - a0 - 2 * gap:
                if side is not None:
                    return None
                continue
            depth = size[1] if horizontal else size[0]
            if end == "min":
                pos = a0 + gap + length / 2
            elif end == "max":
                pos = a1 - gap - length / 2
            elif along is not None:
                pos = along
            else:
                pos = self._free_along(s, length, depth, gap, b[0, 2], b[1, 2])
                if pos is None:
                    if side is not None:
                        return None
                    continue
            lo = pos - length / 2
            if s == "north":
                xy = (lo, iy1 - gap - size[1])
            elif s == "south":
                xy = (lo, iy0 + gap)
            elif s == "east":
                xy = (ix1 - gap - size[0], lo)
            else:
                xy = (ix0 + gap, lo)
            iid = self._try(model, yaw, xy, side=s)
            if iid is not None or (side is not None and (along is not None or end is not None)):
                return iid  # placed, or a fully specified spot that did not work
        return None

    def _free_along(self, s, length, depth, gap, z0, z1) -> float | None:
        """A random centre position along wall `s` for an object of `length` x `depth` (m)
        spanning heights z0..z1 that clears the doorway zones and the objects already there."""
        ix0, iy0, ix1, iy1 = self.inner
        horizontal = s in ("north", "south")
        a0, a1 = (ix0, ix1) if horizontal else (iy0, iy1)
        if s == "north":
            band = (iy1 - gap - depth, iy1)
        elif s == "south":
            band = (iy0, iy0 + gap + depth)
        elif s == "east":
            band = (ix1 - gap - depth, ix1)
        else:
            band = (ix0, ix0 + gap + depth)
        blocked = []
        for kx0, ky0, kx1, ky1 in self.keepout:
            p0, p1, q0, q1 = (ky0, ky1, kx0, kx1) if horizontal else (kx0, kx1, ky0, ky1)
            if p0 < band[1] and band[0] < p1:
                blocked.append((q0, q1))
        for i in self.ids:
            o = self.scene.objects[i].bounds
            p0, p1, q0, q1 = ((o[0, 1], o[1, 1], o[0, 0], o[1, 0]) if horizontal
                              else (o[0, 0], o[1, 0], o[0, 1], o[1, 1]))
            if p0 < band[1] + 0.01 and band[0] - 0.01 < p1 and o[0, 2] < z1 and z0 < o[1, 2]:
                blocked.append((q0 - 0.01, q1 + 0.01))
        lo, hi = a0 + gap + length / 2, a1 - gap - length / 2
        if lo > hi:
            return None
        intervals = [(lo, hi)]
        for q0, q1 in blocked:  # centres within length / 2 of a blocked span are out
            c0, c1 = q0 - length / 2, q1 + length / 2
            pieces = [(a, min(b, c0)) for a, b in intervals] + [(max(a, c1), b) for a, b in intervals]
            intervals = sorted(p for p in pieces if p[1] > p[0])
        if not intervals:
            return None
        widths = np.array([b - a for a, b in intervals])
        k = int(self.rng.choice(len(intervals), p=widths / widths.sum()))
        return float(self.rng.uniform(*intervals[k]))

    def corner(self, model, tries=8, right_to_wall: bool = False) -> int | None:
        """Into a corner; right_to_wall puts the model's local +x side against the side wall."""
        options = [(s, e) for s in ("north", "south", "east", "west") for e in ("min", "max")
                   if not right_to_wall or e == ("max" if s in ("north", "west") else "min")]
        for k in self.rng.permutation(len(options))[:tries]:
            s, end = options[k]
            iid = self.wall(model, side=s, end=end, gap=0.01, tries=1)
            if iid is not None:
                return iid
        return None

    def free(self, model, margin=0.5, tries=15, yaw=None) -> int | None:
        """Anywhere in the open, at least `margin` from the walls."""
        ix0, iy0, ix1, iy1 = self.inner
        for _ in range(tries):
            k = int(self.rng.integers(4)) if yaw is None else yaw
            b = rotated_bounds(model.bounds, k)
            size = b[1] - b[0]
            if size[0] > ix1 - ix0 - 2 * margin or size[1] > iy1 - iy0 - 2 * margin:
                continue
            xy = (self.rng.uniform(ix0 + margin, ix1 - margin - size[0]),
                  self.rng.uniform(iy0 + margin, iy1 - margin - size[1]))
            iid = self._try(model, k, xy)
            if iid is not None:
                return iid
        return None

    def on(self, model, support: int, tries=8, yaw=None) -> int | None:
        """On a surface of `support` (a top, a seat, a mattress)."""
        surfaces = self.scene.surfaces[support]
        if not surfaces:
            return None
        k = self.scene.yaw[support] if yaw is None else yaw
        b = rotated_bounds(model.bounds, k)
        size = b[1] - b[0]
        for _ in range(tries):
            x0, y0, x1, y1, z = surfaces[int(self.rng.integers(len(surfaces)))]
            if size[0] > x1 - x0 or size[1] > y1 - y0:
                continue
            xy = (self.rng.uniform(x0, x1 - size[0]), self.rng.uniform(y0, y1 - size[1]))
            iid = self._try(model, k, xy, z0=z, support=support)
            if iid is not None:
                return iid
        return None

    def in_front(self, anchor: int, model, distance, offset=0.0, yaw=None) -> int | None:
        """In front of `anchor` (along its front direction), `distance` metres from its AABB."""
        a = self.scene.objects[anchor].bounds
        ay = self.scene.yaw[anchor]
        k = ay if yaw is None else yaw
        b = rotated_bounds(model.bounds, k)
        size = b[1] - b[0]
        fx, fy = FRONT[ay]
        cx, cy = (a[0, 0] + a[1, 0]) / 2, (a[0, 1] + a[1, 1]) / 2
        if fy:
            x = cx - size[0] / 2 + offset
            y = a[0, 1] - distance - size[1] if fy < 0 else a[1, 1] + distance
        else:
            y = cy - size[1] / 2 + offset
            x = a[0, 0] - distance - size[0] if fx < 0 else a[1, 0] + distance
        return self._try(model, k, (x, y))

    def beside(self, anchor: int, model, which: int, gap=0.05) -> int | None:
        """Against the same wall as `anchor`, right next to it (which = -1 before, +1 after)."""
        s = self.side.get(anchor)
        if s is None:
            return None
        a = self.scene.objects[anchor].bounds
        b = rotated_bounds(model.bounds, SIDE_YAW[s])
        axis = 0 if s in ("north", "south") else 1
        length = b[1, axis] - b[0, axis]
        pos = a[1, axis] + gap + length / 2 if which > 0 else a[0, axis] - gap - length / 2
        return self.wall(model, side=s, along=pos, tries=1)

    def table_with_chairs(self, table_model, n_chairs, against: bool = False) -> int | None:
        """A table in the open (or against a wall) with chairs facing it around its sides."""
        tid = self.wall(table_model, gap=0.02) if against else self.free(table_model, margin=0.75)
        if tid is None:
            return None
        t = self.scene.objects[tid].bounds
        lx, ly = t[1, 0] - t[0, 0], t[1, 1] - t[0, 1]
        # (yaw of a chair facing the table from that side, side length), long sides first
        sides = [(2, lx), (0, lx), (1, ly), (3, ly)] if lx >= ly else [(1, ly), (3, ly), (2, lx), (0, lx)]
        placed = 0
        for yaw, length in sides:
            per_side = max(1, int(length / 0.6))
            for j in range(per_side):
                if placed >= n_chairs:
                    return tid
                chair = build_object("chair", self.rng)
                b = rotated_bounds(chair.bounds, yaw)
                size = b[1] - b[0]
                along = (j + 0.5) / per_side
                gap = self.rng.uniform(0.04, 0.15)
                if yaw == 2:    # south side, facing north
                    xy = (t[0, 0] + along * lx - size[0] / 2, t[0, 1] - gap - size[1])
                elif yaw == 0:  # north side
                    xy = (t[0, 0] + along * lx - size[0] / 2, t[1, 1] + gap)
                elif yaw == 1:  # west side, facing east
                    xy = (t[0, 0] - gap - size[0], t[0, 1] + along * ly - size[1] / 2)
                else:           # east side
                    xy = (t[1, 0] + gap, t[0, 1] + along * ly - size[1] / 2)
                if self._try(chair, yaw, xy) is not None:
                    placed += 1
        return tid


# ---------------------------------------------------------------------- room recipes
def _obj(f, kind, **kw):
    return build_object(kind, f.rng, **kw)


def _chance(f, p) -> bool:
    return bool(f.rng.random() < p)


def _pictures(f, lo, hi):
    for _ in range(int(f.rng.integers(lo, hi + 1))):
        f.wall(_obj(f, "picture"), gap=0.003)


def _bedroom(f):
    u = f.rng.uniform
    short = min(f.width, f.depth)
    widths = [float(f.rng.choice([0.95, 1.4, 1.6, 1.8] if short > 3.2 else [0.95, 1.4])), 0.95]
    bed = None
    for bed_w in widths:  # headboard against a wall, centred on it if possible
        model = _obj(f, "bed", width=bed_w)
        for k in f.rng.permutation(4):
            s = ("north", "south", "east", "west")[k]
            axis = 0 if s in ("north", "south") else 1
            centre = (f.inner[axis] + f.inner[axis + 2]) / 2
            bed = f.wall(model, side=s, along=centre + u(-0.3, 0.3), tries=1)
            if bed is not None:
                break
        if bed is None:
            bed = f.wall(model, tries=8)
        if bed is not None:
            break
    if bed is not None:
        for which in (-1, 1):
            if _chance(f, 0.6):
                ns = f.beside(bed, _obj(f, "chest_of_drawers", width=u(0.4, 0.5), height=u(0.5, 0.6)), which)
                if ns is not None and _chance(f, 0.5):
                    f.on(_obj(f, "lamp", floor=False), ns)
        for _ in range(int(f.rng.integers(1, 4))):
            f.on(_obj(f, "cushion"), bed)
        if _chance(f, 0.45):
            f.on(_obj(f, "clothes", style="pile"), bed)
    if _chance(f, 0.7):
        f.wall(_obj(f, "cabinet", height=u(1.8, 2.1), depth=u(0.5, 0.6), width=u(0.8, 1.6)))
    chest = f.wall(_obj(f, "chest_of_drawers")) if _chance(f, 0.55) else None
    if chest is not None and _chance(f, 0.35):
        f.on(_obj(f, "tv_monitor", mount="stand"), chest)
    elif _chance(f, 0.15):
        f.wall(_obj(f, "tv_monitor", mount="wall"), gap=0.003)
    if _chance(f, 0.35):
        f.wall(_obj(f, "seating")) if _chance(f, 0.5) else f.free(_obj(f, "seating"))
    if _chance(f, 0.3):
        f.wall(_obj(f, "clothes", style="rack"))
    _pictures(f, 0, 2)
    if _chance(f, 0.5):
        f.corner(_obj(f, "plant"))
    if _chance(f, 0.3):
        f.free(_obj(f, "rug"), margin=0.3)


def _bathroom(f):
    u = f.rng.uniform
    tub = None  # the big fixtures first, into corners, while the walls are free
    if _chance(f, 0.6):
        tub = f.corner(_obj(f, "bathtub", length=min(1.75, max(f.width, f.depth) - 0.1)))
    if tub is None or _chance(f, 0.35):
        f.corner(_obj(f, "shower", ceiling_height=f.ceiling), right_to_wall=True)
    f.wall(_obj(f, "toilet"))
    if _chance(f, 0.4):
        vanity = f.wall(_obj(f, "cabinet", height=u(0.75, 0.85), depth=0.5, width=u(0.6, 1.0)))
        if vanity is not None:
            f.on(_obj(f, "sink", on_counter=True), vanity)
            if _chance(f, 0.4):
                f.on(_obj(f, "towel", folded=True), vanity)
    else:
        f.wall(_obj(f, "sink"))
    for _ in range(int(f.rng.integers(1, 3))):
        f.wall(_obj(f, "towel"), gap=0.003)
    if _chance(f, 0.3):
        cab = f.wall(_obj(f, "cabinet", height=u(0.8, 1.9), depth=0.4, width=u(0.4, 0.7)))
        if cab is not None and _chance(f, 0.5):
            f.on(_obj(f, "towel", folded=True), cab)
    if _chance(f, 0.5):
        f.corner(_obj(f, "bin"))
    if _chance(f, 0.25):
        f.corner(_obj(f, "plant", height=u(0.4, 0.9)))
    _pictures(f, 0, 1)


def _kitchen(f):
    u = f.rng.uniform
    counters = []
    for _ in range(2 if _chance(f, 0.6) else 1):
        for width in (3.0, 2.4, 1.8, 1.2):
            c = f.wall(_obj(f, "counter", width=width), tries=6)
            if c is not None:
                counters.append(c)
                break
    if counters:
        f.on(_obj(f, "sink", on_counter=True), counters[0])
        for c in counters:
            if _chance(f, 0.5):
                w = f.scene.objects[c].bounds
                length = max(w[1, 0] - w[0, 0], w[1, 1] - w[0, 1])
                s = f.side[c]
                along = ((w[0, 0] + w[1, 0]) / 2) if s in ("north", "south") else ((w[0, 1] + w[1, 1]) / 2)
                f.wall(_obj(f, "cabinet", width=length * u(0.5, 1.0), depth=0.35, height=0.7, bottom=1.45),
                       side=s, along=along, gap=0.003, tries=1)
            if _chance(f, 0.3):
                f.on(_obj(f, "towel", folded=True), c)
            if _chance(f, 0.25):
                f.on(_obj(f, "plant", height=u(0.25, 0.45)), c)
            if _chance(f, 0.15):
                f.on(_obj(f, "tv_monitor", mount="stand"), c)
    stools = int(f.rng.integers(2, 4))
    island = None
    if min(f.width, f.depth) > 3.4:
        island = f.free(_obj(f, "counter", width=u(1.2, 2.0), island=True), margin=0.9)
    if island is not None:
        for j in range(stools):
            offset = (j - (stools - 1) / 2) * 0.5  # side by side along the overhang
            f.in_front(island, _obj(f, "stool", seat_height=u(0.62, 0.72)), 0.03, offset=offset)
    else:
        for _ in range(stools if _chance(f, 0.6) else 0):
            f.free(_obj(f, "stool"), margin=0.4)
    if _chance(f, 0.35):
        f.table_with_chairs(_obj(f, "table", width=u(0.8, 1.2), depth=u(0.7, 0.9)), int(f.rng.integers(2, 5)))
    if _chance(f, 0.5):
        f.wall(_obj(f, "cabinet", height=u(1.8, 2.1), width=u(0.5, 0.9)))
    if _chance(f, 0.5):
        f.corner(_obj(f, "bin"))
    _pictures(f, 0, 1)


def _living_room(f):
    u = f.rng.uniform
    sofa = f.wall(_obj(f, "sofa"))
    table = None
    if sofa is not None:
        for _ in range(int(f.rng.integers(2, 5))):
            f.on(_obj(f, "cushion"), sofa)
        table = f.in_front(sofa, _obj(f, "table", width=u(0.8, 1.3), depth=u(0.5, 0.7),
                                      height=u(0.38, 0.48)), u(0.45, 0.6))
        tv_side = OPPOSITE[f.side[sofa]]
    else:
        tv_side = None
    if _chance(f, 0.7):
        stand = f.wall(_obj(f, "cabinet", height=u(0.45, 0.6), width=u(1.2, 1.8), depth=0.45), side=tv_side)
        if stand is not None:
            f.on(_obj(f, "tv_monitor", mount="stand"), stand)
    else:
        f.wall(_obj(f, "tv_monitor", mount="wall"), side=tv_side, gap=0.003)
    if _chance(f, 0.55):
        f.wall(_obj(f, "fireplace", ceiling_height=f.ceiling))
    for _ in range(int(f.rng.integers(0, 3))):
        chair = f.free(_obj(f, "seating"), margin=0.4)
        if chair is not None and _chance(f, 0.3):
            f.on(_obj(f, "cushion"), chair)
    if _chance(f, 0.25):
        if f.free(_obj(f, "gym_equipment"), margin=0.4) is None:
            f.wall(_obj(f, "gym_equipment"))
    if _chance(f, 0.4):
        f.wall(_obj(f, "bookshelf_books"))
    if _chance(f, 0.25):
        chest = f.wall(_obj(f, "chest_of_drawers"))
        if chest is not None and _chance(f, 0.5):
            f.on(_obj(f, "vase"), chest)
    if table is not None and _chance(f, 0.4):
        f.on(_obj(f, "vase"), table)
    _pictures(f, 1, 3)
    for _ in range(int(f.rng.integers(1, 3))):
        f.corner(_obj(f, "plant"))
    if _chance(f, 0.5):
        f.corner(_obj(f, "lamp"))
    if _chance(f, 0.4):
        f.free(_obj(f, "rug"), margin=0.3)


def _dining_room(f):
    u = f.rng.uniform
    t = f.table_with_chairs(_obj(f, "table", width=u(1.2, 2.0), depth=u(0.8, 1.0)), int(f.rng.integers(4, 9)))
    if t is not None and _chance(f, 0.5):
        f.on(_obj(f, "vase") if _chance(f, 0.5) else _obj(f, "plant", height=u(0.25, 0.4)), t)
    if _chance(f, 0.6):
        side = f.wall(_obj(f, "chest_of_drawers", height=u(0.8, 0.95), width=u(1.0, 1.6)))
        if side is not None and _chance(f, 0.5):
            f.on(_obj(f, "lamp", floor=False), side)
    if _chance(f, 0.3):
        f.wall(_obj(f, "cabinet", height=u(1.6, 2.0)))
    if _chance(f, 0.25):
        f.wall(_obj(f, "seating"))
    if _chance(f, 0.1):
        f.wall(_obj(f, "tv_monitor", mount="wall"), gap=0.003)
    _pictures(f, 1, 2)
    if _chance(f, 0.5):
        f.corner(_obj(f, "plant"))


def _office(f):
    u = f.rng.uniform
    desk = f.wall(_obj(f, "table", width=u(1.1, 1.6), depth=u(0.6, 0.75)))
    if desk is not None:
        f.in_front(desk, _obj(f, "chair"), 0.05, yaw=(f.scene.yaw[desk] + 2) % 4)
        if _chance(f, 0.7):
            f.on(_obj(f, "tv_monitor", mount="desk"), desk)
        if _chance(f, 0.3):
            f.on(_obj(f, "lamp", floor=False), desk)
    for _ in range(int(f.rng.integers(1, 3))):
        f.wall(_obj(f, "cabinet", height=u(0.7, 2.0), depth=u(0.4, 0.5)))
    for _ in range(int(f.rng.integers(0, 3))):
        f.wall(_obj(f, "bookshelf_books"))
    if _chance(f, 0.4):
        if f.free(_obj(f, "gym_equipment"), margin=0.4) is None:
            f.wall(_obj(f, "gym_equipment"))
    if _chance(f, 0.3):
        f.wall(_obj(f, "sofa", width=u(1.4, 1.8))) if _chance(f, 0.5) else f.free(_obj(f, "seating"))
    _pictures(f, 0, 2)
    if _chance(f, 0.5):
        f.corner(_obj(f, "plant"))


def _corridor(f):
    u = f.rng.uniform
    _pictures(f, 1, 3)
    if _chance(f, 0.3):
        f.corner(_obj(f, "plant", height=u(0.5, 1.2)))
    if _chance(f, 0.3):
        f.wall(_obj(f, "seating"))
    if _chance(f, 0.3):
        f.wall(_obj(f, "cabinet", depth=0.35, height=u(0.8, 1.1)))
    if _chance(f, 0.3):
        long = max(f.width, f.depth)
        f.free(_obj(f, "rug", width=min(3.0, long * 0.5), depth=min(f.width, f.depth) * 0.5), margin=0.1)


RECIPES = {"bedroom": _bedroom, "bathroom": _bathroom, "kitchen": _kitchen, "living_room": _living_room,
           "dining_room": _dining_room, "office": _office, "corridor": _corridor}


def _clutter(f, n):
    for _ in range(n):
        kind = ("lamp", "box", "bin", "vase", "bookshelf_books", "plant")[int(f.rng.integers(6))]
        if kind == "vase" and f.ids and _chance(f, 0.7):
            support = f.ids[int(f.rng.integers(len(f.ids)))]
            if f.scene.objects[support].support < 0:
                f.on(_obj(f, "vase"), support)
            continue
        model = _obj(f, kind, floor=True) if kind in ("lamp", "vase") else _obj(f, kind)
        if kind == "box":
            f.free(model, margin=0.3)
        elif _chance(f, 0.5):
            f.corner(model)
        else:
            f.wall(model)


def furnish_room(scene, room, doors, rng, cfg, ceiling) -> RoomFurnisher:
    """Furnish `room` by its type's recipe plus `cfg.clutter_per_room` clutter objects."""
    f = RoomFurnisher(scene, room, doors, rng, cfg.wall_thickness, ceiling)
    RECIPES[room.type](f)
    lo, hi = cfg.clutter_per_room
    _clutter(f, int(rng.integers(lo, hi + 1)))
    return f
