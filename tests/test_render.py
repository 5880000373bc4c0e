"""Tests of navfusion.sim.render: Embree against analytic and trimesh ray distances, Embree
against pybullet, semantics, depth range and input validation."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from navfusion.camera import Intrinsics, camera_to_world
from navfusion.sim.categories import get_category_set
from navfusion.sim.render import EmbreeRenderer, FaceTables, Frame, make_renderer

ROOM = (6.0, 5.0, 2.6)
CATEGORIES = get_category_set("mp3d21")


class BoxHouse:
    """A room of ROOM metres (inner faces at x = 0 / 6, y = 0 / 5, z = 0 / 2.6) with objects.

    Enough of the House interface for the renderers: mesh, face_instance, face_color,
    face_category(category_set).
    """

    def __init__(self, objects=(), subdivisions: int = 0):
        room = trimesh.creation.box(ROOM)
        room.apply_translation(np.array(ROOM) / 2)
        room.invert()  # normals into the room; renderers must not care
        parts, instances = [room], [np.full(len(room.faces), -1, np.int32)]
        self.kinds = []
        for i, (kind, extents, centre) in enumerate(objects):
            box = trimesh.creation.box(extents)
            box.apply_translation(centre)
            parts.append(box)
            instances.append(np.full(len(box.faces), i, np.int32))
            self.kinds.append(kind)
        mesh = trimesh.util.concatenate(parts)
        for _ in range(subdivisions):
            # keep per-face attributes aligned: subdivide splits every face into 4 in order
            mesh = trimesh.Trimesh(*trimesh.remesh.subdivide(mesh.vertices, mesh.faces), process=False)
            instances = [np.repeat(np.concatenate(instances), 4)]
        self.mesh = mesh
        self.face_instance = np.concatenate(instances)
        rng = np.random.default_rng(0)
        self.face_color = rng.integers(40, 255, (len(mesh.faces), 3)).astype(np.uint8)

    def face_category(self, category_set):
        lookup = np.array([category_set.category_of_kind(k) for k in self.kinds] + [-1], np.int16)
        return lookup[self.face_instance]


FURNISHED = (("chair", (0.5, 0.5, 0.9), (1.0, 1.0, 0.45)), ("sofa", (2.0, 0.9, 0.8), (1.5, 4.0, 0.4)),
             ("lamp", (0.3, 0.3, 1.6), (5.0, 1.0, 0.8)), ("bed", (2.0, 1.6, 0.6), (4.5, 3.8, 0.3)))
VIEWS = [(5.5, 0.5, 2.2, 0.0), (2.0, 3.0, -1.0, 0.2), (0.5, 2.5, -0.3, 0.3), (4.0, 2.0, 1.5, -0.1),
         (3.0, 0.4, 1.2, 0.5)]


@pytest.fixture(scope="module")
def furnished():
    return BoxHouse(FURNISHED, subdivisions=1)


def analytic_room_depth(intr: Intrinsics, T: np.ndarray) -> np.ndarray:
    """Planar depth of the empty room's inner walls, by slab intersection per ray."""
    d = intr.rays().reshape(-1, 3) @ T[:3, :3].T
    o = T[:3, 3]
    t_exit = np.full(len(d), np.inf)
    for axis, size in enumerate(ROOM):
        with np.errstate(divide="ignore"):
            t_hi = (size - o[axis]) / d[:, axis]
            t_lo = -o[axis] / d[:, axis]
        t_exit = np.minimum(t_exit, np.where(d[:, axis] > 0, t_hi, np.where(d[:, axis] < 0, t_lo, np.inf)))
    return t_exit.reshape(intr.height, intr.width)


def test_embree_depth_matches_analytic_room():
    house = BoxHouse()
    intr = Intrinsics.from_hfov(64, 48, 79.0)
    r = EmbreeRenderer(house, intr, CATEGORIES, min_depth=0.01, max_depth=50.0)
    for x, y, heading, tilt in [(3.0, 2.5, 0.3, 0.0), (0.7, 4.1, -2.0, 0.4), (5.2, 1.1, 2.9, -0.3)]:
        T = camera_to_world(x, y, heading, 0.88, tilt)
        frame = r.render(T)
        expected = analytic_room_depth(intr, T)
        assert np.all(frame.depth > 0)
        np.testing.assert_allclose(frame.depth, expected, rtol=1e-4, atol=1e-4)
        assert np.all(frame.instance == -1) and np.all(frame.category == -1)


def brute_force_first_hit(origin: np.ndarray, directions: np.ndarray, triangles: np.ndarray):
    """Möller–Trumbore against every triangle: (ray parameter t, triangle id) of the nearest
    hit per ray, (inf, -1) for none. directions (N, 3), triangles (F, 3, 3)."""
    v0, e1, e2 = triangles[:, 0], triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    p = np.cross(directions[:, None, :], e2[None])                  # (N, F, 3)
    det = np.einsum("nfk,fk->nf", p, e1)
    s = origin - v0                                                 # (F, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        u = np.einsum("nfk,fk->nf", p, s) * inv
        q = np.cross(s, e1)                                         # (F, 3)
        v = np.einsum("nk,fk->nf", directions, q) * inv
        t = np.einsum("fk,fk->f", e2, q)[None] * inv
    ok = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    t = np.where(ok, t, np.inf)
    face = np.argmin(t, axis=1)
    best = t[np.arange(len(t)), face]
    return best, np.where(np.isfinite(best), face, -1)


def test_embree_depth_matches_brute_force_ray_casting(furnished):
    intr = Intrinsics.from_hfov(40, 30, 79.0)
    r = EmbreeRenderer(furnished, intr, CATEGORIES, min_depth=0.01, max_depth=50.0)
    triangles = np.asarray(furnished.mesh.vertices)[np.asarray(furnished.mesh.faces)]
    for x, y, heading, tilt in VIEWS[:3]:
        T = camera_to_world(x, y, heading, 0.88, tilt)
        frame = r.render(T)
        directions = intr.rays().reshape(-1, 3).astype(np.float64) @ T[:3, :3].T
        t, face = brute_force_first_hit(T[:3, 3], directions, triangles)
        # the rays have camera-z component 1, so t is planar depth
        np.testing.assert_allclose(frame.depth.reshape(-1), t, atol=2e-4)
        expected_instance = np.where(face >= 0, furnished.face_instance[face], -1)
        assert np.mean(frame.instance.reshape(-1) == expected_instance) > 0.99  # ties on box edges


def test_frame_layout_and_semantics(furnished):
    intr = Intrinsics.from_hfov(160, 120, 79.0)
    r = EmbreeRenderer(furnished, intr, CATEGORIES)
    frame = r.render(camera_to_world(5.5, 2.5, 3.14, 0.88, 0.2))
    assert isinstance(frame, Frame)
    assert frame.rgb.shape == (120, 160, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (120, 160) and frame.depth.dtype == np.float32
    assert frame.category.dtype == np.int16 and frame.instance.dtype == np.int32
    assert frame.cos_incidence.dtype == np.float32
    valid = frame.depth > 0
    assert np.all((frame.depth[valid] >= 0.5) & (frame.depth[valid] <= 5.0))
    # categories follow instances: chair -> chair, lamp (clutter) -> background
    for i, kind in enumerate(furnished.kinds):
        seen = frame.instance == i
        if seen.any():
            assert np.all(frame.category[seen] == CATEGORIES.category_of_kind(kind))
    assert set(np.unique(frame.instance)) == {-1, 0, 1, 3}
    assert set(np.unique(frame.category)) == {-1, 0, 5, 6}  # chair, sofa, bed
    assert np.all(frame.category[frame.instance == -1] == -1)
    assert np.all((frame.cos_incidence > 0) & (frame.cos_incidence <= 1.0 + 1e-6))


def test_depth_range_zeroes_far_and_near_but_keeps_semantics():
    house = BoxHouse()
    intr = Intrinsics.from_hfov(32, 24, 79.0)
    T = camera_to_world(0.3, 2.5, 0.0, 0.88)  # looking along +x: far wall 5.7 m away
    full = EmbreeRenderer(house, intr, CATEGORIES, min_depth=0.01, max_depth=50).render(T)
    clipped = EmbreeRenderer(house, intr, CATEGORIES, min_depth=1.0, max_depth=5.0).render(T)
    outside = (full.depth < 1.0) | (full.depth > 5.0)
    assert outside.any() and (~outside).any()
    assert np.all(clipped.depth[outside] == 0)
    np.testing.assert_array_equal(clipped.depth[~outside], full.depth[~outside])
    np.testing.assert_array_equal(clipped.instance, full.instance)
    np.testing.assert_array_equal(clipped.cos_incidence, full.cos_incidence)


def test_no_hit_pixels_and_head_on_incidence():
    house = BoxHouse()
    intr = Intrinsics.from_hfov(33, 25, 60.0)
    r = EmbreeRenderer(house, intr, CATEGORIES, min_depth=0.01, max_depth=50)
    # outside the room, looking away from it: nothing to hit
    away = r.render(camera_to_world(-1.0, 2.5, math.pi, 1.0))
    assert np.all(away.depth == 0) and np.all(away.cos_incidence == 0)
    assert np.all(away.instance == -1) and np.all(away.category == -1) and np.all(away.rgb == 0)
    head_on = r.render(camera_to_world(3.0, 2.5, 0.0, 1.3))
    assert head_on.cos_incidence[12, 16] == pytest.approx(1.0, abs=1e-5)
    assert head_on.depth[12, 16] == pytest.approx(3.0, abs=1e-5)
    # incidence falls off towards the image border (rays hit the wall obliquely)
    assert head_on.cos_incidence[12, 0] < head_on.cos_incidence[12, 16]


def test_rgb_is_textured_and_deterministic():
    house = BoxHouse()
    intr = Intrinsics.from_hfov(80, 60, 79.0)
    r = EmbreeRenderer(house, intr, CATEGORIES)
    T = camera_to_world(1.0, 2.5, 0.0, 0.88)
    a, b = r.render(T), r.render(T)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(a.depth, b.depth)
    # the far wall (2 triangles, one colour each) shows at least the checker's two tones each
    wall = a.rgb[20:40, 30:50].reshape(-1, 3)
    assert len(np.unique(wall, axis=0)) >= 2


def interior(mask: np.ndarray, labels: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Pixels away from instance and depth edges (1-pixel erosion of both)."""
    edges = np.zeros_like(mask)
    for a in (labels, depth > 0):
        edges |= ndimage.morphological_gradient(a.astype(np.int32), size=3) != 0
    jump = ndimage.maximum_filter(depth, size=3) - ndimage.minimum_filter(depth, size=3) > 0.1
    return mask & ~edges & ~jump


def compare(a: Frame, b: Frame):
    keep = interior(np.ones(a.depth.shape, bool), a.instance, a.depth)
    both = keep & (a.depth > 0) & (b.depth > 0)
    depth_ok = np.mean(np.abs(a.depth[both] - b.depth[both]) < 0.02)
    instance_ok = np.mean(a.instance[keep] == b.instance[keep])
    valid_ok = np.mean((a.depth > 0)[keep] == (b.depth > 0)[keep])
    return depth_ok, instance_ok, valid_ok


def test_pybullet_agrees_with_embree(furnished):
    pytest.importorskip("pybullet")
    intr = Intrinsics.from_hfov(160, 120, 79.0)
    embree = make_renderer("embree", furnished, intr, CATEGORIES)
    with make_renderer("pybullet", furnished, intr, CATEGORIES) as pyb:
        assert not pyb.uses_egl
        for x, y, heading, tilt in VIEWS:
            T = camera_to_world(x, y, heading, 0.88, tilt)
            a, b = embree.render(T), pyb.render(T)
            depth_ok, instance_ok, valid_ok = compare(a, b)
            assert depth_ok >= 0.95 and instance_ok >= 0.95 and valid_ok >= 0.95, (x, y, heading)
            keep = interior(np.ones(a.depth.shape, bool), a.instance, a.depth)
            assert np.mean(a.category[keep] == b.category[keep]) >= 0.95
            assert np.mean(np.abs(a.cos_incidence - b.cos_incidence)[keep] < 1e-3) >= 0.95
    # a render after close is refused, not a crash
    with pytest.raises(RuntimeError, match="closed"):
        pyb.render(camera_to_world(1, 1, 0, 0.88))


def test_pybullet_half_pixel_convention_matters(furnished):
    """Without TinyRenderer's half-pixel correction the depth on slanted walls disagrees."""
    pytest.importorskip("pybullet")
    from navfusion.sim.render_pybullet import PybulletRenderer, gl_projection

    intr = Intrinsics.from_hfov(160, 120, 79.0)
    embree = EmbreeRenderer(furnished, intr, CATEGORIES)
    T = camera_to_world(5.5, 0.5, 2.2, 0.88, 0.0)
    a = embree.render(T)
    with PybulletRenderer(furnished, intr, CATEGORIES) as pyb:
        pyb._projection = gl_projection(intr, pyb._near, pyb._far, (0.0, 0.0)).T.reshape(-1).tolist()
        b = pyb.render(T)
    keep = interior(np.ones(a.depth.shape, bool), a.instance, a.depth) & (a.depth > 0) & (b.depth > 0)
    assert np.median(np.abs(a.depth - b.depth)[keep]) > 1e-3


def test_pybullet_egl_agrees_when_available(furnished):
    pytest.importorskip("pybullet")
    from navfusion.sim.render_pybullet import PybulletRenderer

    intr = Intrinsics.from_hfov(80, 60, 79.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # "EGL unavailable" falls back
        pyb = PybulletRenderer(furnished, intr, CATEGORIES, use_egl=True)
    try:
        if not pyb.uses_egl:
            pytest.skip("pybullet EGL plugin not available here")
        embree = EmbreeRenderer(furnished, intr, CATEGORIES)
        T = camera_to_world(*VIEWS[1][:3], 0.88, VIEWS[1][3])
        depth_ok, instance_ok, valid_ok = compare(embree.render(T), pyb.render(T))
        assert depth_ok >= 0.95 and instance_ok >= 0.95 and valid_ok >= 0.95
    finally:
        pyb.close()


@pytest.mark.parametrize("renderer", ["embree", "raster"])
def test_invalid_inputs(furnished, renderer):
    intr = Intrinsics.from_hfov(16, 12, 79.0)
    r = make_renderer(renderer, furnished, intr, CATEGORIES)
    with pytest.raises(ValueError, match="shape"):
        r.render(np.eye(3))
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        r.render(bad)
    with pytest.raises(ValueError, match="unknown renderer 'mitsuba'"):
        make_renderer("mitsuba", furnished, intr, CATEGORIES)
    with pytest.raises(ValueError, match="resolution"):
        EmbreeRenderer(furnished, Intrinsics(0, 12, 10.0, 10.0, 0.0, 5.5), CATEGORIES)
    with pytest.raises(ValueError, match="resolution"):
        Intrinsics.from_hfov(-4, 12)
    with pytest.raises(ValueError, match="min_depth"):
        EmbreeRenderer(furnished, intr, CATEGORIES, min_depth=3.0, max_depth=2.0)
    with pytest.raises(TypeError, match="Intrinsics"):
        EmbreeRenderer(furnished, (16, 12), CATEGORIES)
    with pytest.raises(TypeError, match="CategorySet"):
        EmbreeRenderer(furnished, intr, "mp3d21")


def test_face_tables_validate_house_arrays(furnished):
    class Broken(BoxHouse):
        pass

    house = Broken(FURNISHED)
    house.face_instance = house.face_instance[:-1]
    with pytest.raises(ValueError, match="face_instance"):
        FaceTables(house, CATEGORIES)
    house = Broken(FURNISHED)
    house.face_color = house.face_color.astype(np.float32)
    with pytest.raises(TypeError, match="uint8"):
        FaceTables(house, CATEGORIES)
    house = Broken(FURNISHED)
    house.mesh = trimesh.Trimesh(house.mesh.vertices * np.nan, house.mesh.faces, process=False)
    with pytest.raises(ValueError, match="NaN"):
        FaceTables(house, CATEGORIES)


def _embree_prim(embree: EmbreeRenderer, T: np.ndarray) -> np.ndarray:
    origins = np.broadcast_to(T[:3, 3].astype(np.float32), embree._rays_cam.shape).copy()
    return np.asarray(embree._scene.run(origins, embree.world_directions(T))).reshape(
        embree.intrinsics.height, embree.intrinsics.width)


def test_raster_agrees_with_embree(furnished):
    intr = Intrinsics.from_hfov(160, 120, 79.0)
    embree = make_renderer("embree", furnished, intr, CATEGORIES)
    raster = make_renderer("raster", furnished, intr, CATEGORIES)
    for x, y, heading, tilt in VIEWS:
        T = camera_to_world(x, y, heading, 0.88, tilt)
        a, b = embree.render(T), raster.render(T)
        # The same triangle wherever the ray caster's answer is unambiguous: the only
        # differences are pixel centres on an edge shared by coplanar triangles.
        assert np.mean(_embree_prim(embree, T) == raster.visible_faces(T)) >= 0.99
        assert np.mean(np.abs(a.depth - b.depth) < 1e-4) >= 0.9995, (x, y, heading)
        assert np.mean(a.category == b.category) >= 0.9995
        assert np.mean(a.instance == b.instance) >= 0.9995
        assert np.mean(np.abs(a.cos_incidence - b.cos_incidence) < 1e-4) >= 0.999
        assert np.mean(np.all(a.rgb == b.rgb, axis=-1)) >= 0.99
        assert b.depth.dtype == np.float32 and b.category.dtype == np.int16
        assert b.instance.dtype == np.int32 and b.rgb.dtype == np.uint8


def test_raster_has_no_cracks_on_a_finely_tessellated_room():
    """Four levels of subdivision put thousands of shared edges in view, some through pixel
    centres; every pixel of a closed room must still hit a triangle, at the analytic depth."""
    house = BoxHouse(subdivisions=4)
    intr = Intrinsics.from_hfov(160, 120, 79.0)
    raster = make_renderer("raster", house, intr, CATEGORIES, min_depth=1e-3, max_depth=50.0)
    # Poses on round coordinates make pixel centres fall exactly on edges.
    for x, y, heading, tilt in [(3.0, 2.5, 0.0, 0.0), (3.0, 2.5, math.pi / 2, 0.0), (1.0, 1.0, 0.7, 0.4),
                                (5.9, 4.9, -2.4, 0.9), (3.0, 2.5, math.pi / 4, math.pi / 2 - 1e-3)]:
        T = camera_to_world(x, y, heading, 1.3, tilt)
        prim = raster.visible_faces(T)
        assert np.all(prim >= 0), (x, y, heading, np.sum(prim < 0))
        depth = raster.render(T).depth
        np.testing.assert_allclose(depth, analytic_room_depth(intr, T), rtol=1e-4, atol=1e-4)
    # An exact axis-aligned pose with the principal point on a pixel centre: the vertical and
    # horizontal edges of the grid at x = 3 and z = 1.3 pass exactly through pixel centres,
    # where both neighbours' edge functions are exactly 0 (edges must count as inside).
    odd = Intrinsics.from_hfov(161, 121, 79.0)
    raster = make_renderer("raster", house, odd, CATEGORIES, min_depth=1e-3, max_depth=50.0)
    T = np.array([[1.0, 0, 0, 3.0], [0, 0, 1.0, 2.5], [0, -1.0, 0, 1.3], [0, 0, 0, 1]])
    assert np.all(raster.visible_faces(T) >= 0)


def test_raster_clips_triangles_behind_the_camera():
    """A camera in a room sees the floor and walls, whose triangles reach behind it: clipping
    at the near plane must keep what is in front (checked against the ray caster)."""
    house = BoxHouse()  # 12 big triangles: every one in view crosses the camera plane
    intr = Intrinsics.from_hfov(80, 60, 79.0)
    embree = make_renderer("embree", house, intr, CATEGORIES, max_depth=50.0)
    raster = make_renderer("raster", house, intr, CATEGORIES, max_depth=50.0)
    for x, y, heading, tilt in [(0.05, 0.05, 0.3, 0.1), (3.0, 2.5, 2.0, 1.2), (5.99, 2.0, math.pi, -0.3)]:
        T = camera_to_world(x, y, heading, 0.88, tilt)
        a, b = embree.render(T), raster.render(T)
        assert np.mean(np.abs(a.depth - b.depth) < 1e-4) >= 0.999



@pytest.mark.parametrize("name", ["raster", "embree"])
def test_rgb_false_leaves_everything_else_unchanged(furnished, name):
    r = make_renderer(name, furnished, Intrinsics.from_hfov(80, 60, 79.0), CATEGORIES)
    for x, y, heading, tilt in VIEWS:
        T = camera_to_world(x, y, heading, 0.88, tilt)
        a, b = r.render(T), r.render(T, rgb=False)
        assert a.rgb.shape == (60, 80, 3) and b.rgb is None
        for field in ("depth", "category", "instance", "cos_incidence"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_raster_occlusion_tiles_change_no_pixel():
    # The fast path (nearest first, hidden triangles skipped) against the plain z-buffer in
    # index order, on views of a generated, furnished house: the same triangle at every pixel.
    from navfusion.sim.houses import generate_house

    house = generate_house(3)
    intr = Intrinsics.from_hfov(160, 120, 79.0)
    raster = make_renderer("raster", house, intr, CATEGORIES)
    rng = np.random.default_rng(0)
    lo, hi = house.mesh.bounds[0], house.mesh.bounds[1]
    drawn = 0
    for _ in range(60):
        x, y = rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1])
        T = np.ascontiguousarray(camera_to_world(x, y, rng.uniform(-math.pi, math.pi), 0.88, rng.uniform(-0.3, 0.3)))
        fast = raster._raster.visible_faces(T, *raster._camera)
        plain = raster._raster.visible_faces(T, *raster._camera, reference=True)
        np.testing.assert_array_equal(fast, plain)
        drawn += np.count_nonzero(fast >= 0)
    assert drawn > 60 * 160 * 120 * 0.5  # the views do see the house
