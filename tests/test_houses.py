"""Tests of the procedural houses (navfusion.sim.houses, objects, furnishing)."""
from __future__ import annotations

from collections import deque

import numpy as np
import pytest
import trimesh

from navfusion.sim.categories import CLUTTER_KINDS, MP3D21, get_category_set
from navfusion.sim.furnishing import DOOR_ZONE_DEPTH_M
from navfusion.sim.houses import (KINDS, ROOM_TYPES, SPLITS, House, HouseConfig, generate_house,
                                  house_seed)
from navfusion.sim.objects import BUILDERS, build_object, rotated_bounds

SEEDS = list(range(100_000, 100_012))


@pytest.fixture(scope="module")
def houses():
    return {s: generate_house(s) for s in SEEDS}


def test_same_seed_same_house(houses):
    a, b = houses[SEEDS[0]], generate_house(SEEDS[0])
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
    assert np.array_equal(a.mesh.faces, b.mesh.faces)
    assert np.array_equal(a.face_instance, b.face_instance)
    assert np.array_equal(a.face_color, b.face_color)
    assert [(o.kind, o.room, o.support) for o in a.objects] == [(o.kind, o.room, o.support) for o in b.objects]
    assert all(np.array_equal(x.bounds, y.bounds) for x, y in zip(a.objects, b.objects))
    assert [(r.type, r.rect) for r in a.rooms] == [(r.type, r.rect) for r in b.rooms]


def test_different_seeds_differ(houses):
    a, b = houses[SEEDS[0]], houses[SEEDS[1]]
    assert a.mesh.vertices.shape != b.mesh.vertices.shape or not np.array_equal(a.mesh.vertices, b.mesh.vertices)


def test_every_kind_appears_across_a_few_seeds(houses):
    seen = {o.kind for h in houses.values() for o in h.objects}
    assert set(MP3D21) <= seen, sorted(set(MP3D21) - seen)
    assert set(CLUTTER_KINDS) <= seen, sorted(set(CLUTTER_KINDS) - seen)


def test_gibson_categories_present(houses):
    gibson = get_category_set("gibson6")
    for h in houses.values():
        cats = set(h.instance_category(gibson).tolist()) - {-1}
        assert len(cats) >= 3  # chairs, sofas, plants, beds, toilets, TVs: most houses have most


def test_mesh_arrays_consistent(houses):
    for h in houses.values():
        F = len(h.mesh.faces)
        assert h.face_instance.shape == (F,) and h.face_instance.dtype == np.int32
        assert h.face_color.shape == (F, 3) and h.face_color.dtype == np.uint8
        assert h.face_instance.min() == -1 and h.face_instance.max() == len(h.objects) - 1
        assert F < 20_000, f"house {h.seed} has {F} triangles"
        v = np.asarray(h.mesh.vertices)
        assert np.isfinite(v).all() and v[:, 2].min() >= -1e-9
        assert v[:, 2].max() <= h.ceiling_height + 1e-6
        assert 2.6 <= h.ceiling_height <= 3.0
        tris = v[np.asarray(h.mesh.faces)]
        area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
        assert (area > 1e-10).all(), "degenerate triangles"


def test_object_bounds_match_their_faces(houses):
    for h in houses.values():
        v = np.asarray(h.mesh.vertices)
        f = np.asarray(h.mesh.faces)
        for o in h.objects:
            assert o.instance_id == h.objects.index(o)
            pts = v[f[h.face_instance == o.instance_id]].reshape(-1, 3)
            assert len(pts) > 0
            assert np.allclose(pts.min(axis=0), o.bounds[0]) and np.allclose(pts.max(axis=0), o.bounds[1])
            assert o.kind in KINDS and 0 <= o.room < len(h.rooms)


def _overlap(a, b, tol=1e-6):
    return bool(np.all(a[0] < b[1] - tol) and np.all(b[0] < a[1] - tol))


def test_objects_do_not_overlap_each_other_or_walls(houses):
    for h in houses.values():
        t = h.wall_thickness
        for o in h.objects:
            x0, y0, x1, y1 = h.rooms[o.room].rect
            (bx0, by0, _), (bx1, by1, bz1) = o.bounds
            # Inside the room's inner wall faces, hence clear of every wall.
            assert bx0 >= x0 + t / 2 - 1e-6 and by0 >= y0 + t / 2 - 1e-6, (h.seed, o)
            assert bx1 <= x1 - t / 2 + 1e-6 and by1 <= y1 - t / 2 + 1e-6, (h.seed, o)
            assert bz1 <= h.ceiling_height
        for i, a in enumerate(h.objects):
            for b in h.objects[i + 1:]:
                if a.instance_id == b.support or b.instance_id == a.support:
                    continue  # a TV on its cabinet, a cushion on its sofa
                assert not _overlap(a.bounds, b.bounds), (h.seed, a.kind, b.kind, a.bounds, b.bounds)


def test_supported_objects_rest_on_their_support(houses):
    n = 0
    for h in houses.values():
        for o in h.objects:
            if o.support >= 0:
                s = h.objects[o.support]
                assert s.room == o.room
                assert s.bounds[0, 0] - 1e-6 <= o.bounds[0, 0] and o.bounds[1, 0] <= s.bounds[1, 0] + 1e-6
                assert s.bounds[0, 1] - 1e-6 <= o.bounds[0, 1] and o.bounds[1, 1] <= s.bounds[1, 1] + 1e-6
                assert s.bounds[0, 2] < o.bounds[0, 2] <= s.bounds[1, 2] + 1e-6
                n += 1
    assert n > 20


def test_doorways_are_not_blocked(houses):
    for h in houses.values():
        t = h.wall_thickness
        for d in h.doors:
            assert d.width >= 0.9
            cx, cy = d.center
            for room in d.rooms:
                x0, y0, x1, y1 = h.rooms[room].rect
                # The zone right in front of the doorway on this room's side.
                if d.normal == "x":
                    xs = (x0 + t / 2, x0 + t / 2 + DOOR_ZONE_DEPTH_M) if abs(cx - x0) < 1e-6 else (x1 - t / 2 - DOOR_ZONE_DEPTH_M, x1 - t / 2)
                    zone = np.array([[xs[0], cy - d.width / 2, 0.0], [xs[1], cy + d.width / 2, 2.0]])
                else:
                    ys = (y0 + t / 2, y0 + t / 2 + DOOR_ZONE_DEPTH_M) if abs(cy - y0) < 1e-6 else (y1 - t / 2 - DOOR_ZONE_DEPTH_M, y1 - t / 2)
                    zone = np.array([[cx - d.width / 2, ys[0], 0.0], [cx + d.width / 2, ys[1], 2.0]])
                for o in h.objects:
                    assert not _overlap(o.bounds, zone), (h.seed, o.kind, d)


def test_floor_plan_tiles_the_footprint_and_connects_rooms(houses):
    cfg = HouseConfig()
    for h in houses.values():
        rects = np.array([r.rect for r in h.rooms])
        assert cfg.min_rooms <= len(h.rooms) <= cfg.max_rooms
        w, d = rects[:, 2] - rects[:, 0], rects[:, 3] - rects[:, 1]
        corridor = np.array([r.type == "corridor" for r in h.rooms])
        assert np.all(np.minimum(w, d)[~corridor] >= cfg.min_room_side - 1e-9)
        assert np.all(np.minimum(w, d)[corridor] >= 1.4 - 1e-9)
        W, H = rects[:, 2].max() - rects[:, 0].min(), rects[:, 3].max() - rects[:, 1].min()
        assert 8.0 - 1e-9 <= W <= 25.0 + 1e-9 and 8.0 - 1e-9 <= H <= 20.0 + 1e-9
        assert np.isclose((w * d).sum(), W * H)  # rectangles that do not overlap and cover it
        for i in range(len(rects)):
            for j in range(i + 1, len(rects)):
                a, b = rects[i], rects[j]
                assert min(a[2], b[2]) - max(a[0], b[0]) <= 1e-9 or min(a[3], b[3]) - max(a[1], b[1]) <= 1e-9
        assert {r.type for r in h.rooms} <= set(ROOM_TYPES)
        graph = {i: set() for i in range(len(h.rooms))}
        for door in h.doors:
            a, b = door.rooms
            graph[a].add(b)
            graph[b].add(a)
        seen, queue = {0}, deque([0])
        while queue:
            for nb in graph[queue.popleft()] - seen:
                seen.add(nb)
                queue.append(nb)
        assert seen == set(graph), f"house {h.seed}: rooms {set(graph) - seen} have no doorway path"


def test_room_recipes(houses):
    key = {"bedroom": "bed", "bathroom": "toilet", "kitchen": "counter", "living_room": "sofa"}
    counts = {t: [0, 0] for t in key}
    for h in houses.values():
        for r in h.rooms:
            if r.type in key:
                counts[r.type][1] += 1
                counts[r.type][0] += any(o.room == r.index and o.kind == key[r.type] for o in h.objects)
        for o in h.objects:
            if o.kind in ("toilet", "shower", "bathtub"):
                assert h.rooms[o.room].type == "bathroom"
    for t, (have, total) in counts.items():
        assert total > 0 and have >= 0.8 * total, (t, have, total)


def test_category_lookups(houses):
    mp3d, gibson = get_category_set("mp3d21"), get_category_set("gibson6")
    h = houses[SEEDS[0]]
    ic = h.instance_category(mp3d)
    assert ic.dtype == np.int16 and ic.shape == (len(h.objects),)
    assert [mp3d.names[c] if c >= 0 else None for c in ic] == [o.kind if o.kind in MP3D21 else None for o in h.objects]
    fc = h.face_category(gibson)
    assert fc.dtype == np.int16 and fc.shape == (len(h.mesh.faces),)
    assert np.all(fc[h.face_instance < 0] == -1)
    obj = h.face_instance >= 0
    assert np.array_equal(fc[obj], h.instance_category(gibson)[h.face_instance[obj]])


def test_save_load_round_trip(houses, tmp_path):
    h = houses[SEEDS[2]]
    path = tmp_path / "house.npz"
    h.save(path)
    g = House.load(path)
    assert g.seed == h.seed and g.ceiling_height == h.ceiling_height and g.wall_thickness == h.wall_thickness
    assert np.array_equal(g.mesh.vertices, h.mesh.vertices) and np.array_equal(g.mesh.faces, h.mesh.faces)
    assert np.array_equal(g.face_instance, h.face_instance) and np.array_equal(g.face_color, h.face_color)
    assert [(o.instance_id, o.kind, o.room, o.support) for o in g.objects] == \
        [(o.instance_id, o.kind, o.room, o.support) for o in h.objects]
    assert all(np.array_equal(a.bounds, b.bounds) for a, b in zip(g.objects, h.objects))
    assert g.rooms == h.rooms and g.doors == h.doors


def test_corrupt_house_files_raise(houses, tmp_path):
    bad = tmp_path / "garbage.npz"
    bad.write_bytes(b"this is not a zip file")
    with pytest.raises(ValueError, match="cannot read"):
        House.load(bad)
    with pytest.raises(ValueError, match="cannot read"):
        House.load(tmp_path / "missing.npz")
    good = tmp_path / "good.npz"
    houses[SEEDS[0]].save(good)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ValueError):
        House.load(truncated)
    with np.load(good) as z:
        data = {k: z[k] for k in z.files}
    for key, value in (("faces", data["faces"] + len(data["vertices"])), ("obj_kind", np.array(["dragon"] * len(data["obj_kind"]))),
                       ("format", np.array("something-else")), ("face_instance", data["face_instance"][:-1])):
        broken = dict(data, **{key: value})
        p = tmp_path / f"broken_{key}.npz"
        np.savez(p, **broken)
        with pytest.raises(ValueError):
            House.load(p)
    missing = {k: v for k, v in data.items() if k != "vertices"}
    np.savez(tmp_path / "missing_key.npz", **missing)
    with pytest.raises(ValueError, match="vertices"):
        House.load(tmp_path / "missing_key.npz")


@pytest.mark.parametrize("kwargs, field", [
    (dict(min_rooms=5, max_rooms=4), "max_rooms"),
    (dict(min_rooms=0), "min_rooms"),
    (dict(min_size=(30.0, 8.0)), "min_size"),
    (dict(max_size=(0.0, 10.0)), "max_size"),
    (dict(door_width=(0.7, 1.0)), "door_width"),
    (dict(max_rooms=40, max_size=(10.0, 10.0)), "max_rooms"),
    (dict(wall_thickness=2.0), "wall_thickness"),
    (dict(ceiling_height=(3.0, 2.6)), "ceiling_height"),
    (dict(clutter_per_room=(3, 1)), "clutter_per_room"),
    (dict(min_size=(float("nan"), 8.0)), "min_size"),
])
def test_bad_configs_raise(kwargs, field):
    with pytest.raises(ValueError, match=field):
        HouseConfig(**kwargs)


def test_bad_generate_arguments():
    for seed in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="seed"):
            generate_house(seed)
    with pytest.raises(TypeError, match="HouseConfig"):
        generate_house(0, config={"min_rooms": 4})


def test_custom_config():
    cfg = HouseConfig(min_rooms=4, max_rooms=4, min_size=(8.0, 8.0), max_size=(9.0, 9.0), clutter_per_room=(0, 0))
    for seed in range(3):
        h = generate_house(seed, cfg)
        assert len(h.rooms) == 4
        rects = np.array([r.rect for r in h.rooms])
        assert rects[:, 2].max() <= 9.0 + 1e-9 and rects[:, 3].max() <= 9.0 + 1e-9


def test_splits_and_seeds():
    ranges = [set(r) for r in SPLITS.values()]
    assert sum(len(r) for r in ranges) == len(set().union(*ranges))
    assert house_seed("train", 0) == 0 and house_seed("val", 0) == 100_000 and house_seed("test", 999) == 101_999
    with pytest.raises(ValueError, match="split"):
        house_seed("validation", 0)
    for index in (-1, 1000, 2.5):
        with pytest.raises(ValueError, match="index"):
            house_seed("val", index)


def test_object_builders():
    rng = np.random.default_rng(0)
    for kind in BUILDERS:
        for _ in range(5):
            m = build_object(kind, rng)
            b = m.bounds
            assert m.kind == kind and np.all(b[1] > b[0])
            assert m.num_faces <= 600, (kind, m.num_faces)
            for p in m.parts:
                assert p.faces.max() < len(p.vertices) and p.colors.shape == (len(p.faces), 3)
                # Closed and outward-facing: the navgrid's inside test relies on it.
                part = trimesh.Trimesh(p.vertices, p.faces, process=False)
                assert part.is_watertight and part.is_winding_consistent and part.volume > 0, kind
            for x0, y0, x1, y1, z in m.surfaces:
                assert b[0, 0] - 1e-9 <= x0 < x1 <= b[1, 0] + 1e-9 and b[0, 1] - 1e-9 <= y0 < y1 <= b[1, 1] + 1e-9
    chair = build_object("chair", rng)
    assert len(chair.parts) >= 6  # four legs, a seat and a back
    with pytest.raises(ValueError, match="unknown object kind"):
        build_object("dragon", rng)
    with pytest.raises(ValueError, match="mount"):
        build_object("tv_monitor", rng, mount="ceiling")
    r = rotated_bounds(np.array([[0.0, 0.0, 0.0], [2.0, 1.0, 1.0]]), 1)
    assert np.allclose(r, [[-1.0, 0.0, 0.0], [0.0, 2.0, 1.0]])
