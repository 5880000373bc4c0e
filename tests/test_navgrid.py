"""Tests of the navigability grid (navfusion.sim.navgrid)."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
import trimesh
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from trimesh.intersections import slice_faces_plane
from trimesh.triangles import closest_point

from navfusion.sim.houses import House, ObjectInstance, Room, generate_house
from navfusion.sim.navgrid import NavGrid, build_navgrid, inflation_kernel, rasterize_band
from navfusion.sim.objects import box

R_AGENT = 0.18


def box_house(rooms, walls, objects=(), ceiling=2.7, seed=0) -> House:
    """A House made of boxes. rooms: [(type, (x0, y0, x1, y1))], floors cover them; walls:
    [(lo, hi)] structure boxes; objects: [(kind, lo, hi)] one box per instance."""
    verts, faces, colors, inst = [], [], [], []

    def add(v, f, c, i):
        faces.append(f + sum(len(x) for x in verts))
        verts.append(v)
        colors.append(np.broadcast_to(np.asarray(c, np.uint8), (len(f), 3)))
        inst.append(np.full(len(f), i, np.int32))

    for _, (x0, y0, x1, y1) in rooms:
        add(np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float), np.array([[0, 1, 2], [0, 2, 3]]), (150, 120, 90), -1)
    for lo, hi in walls:
        p = box(lo, hi, (220, 220, 220))
        add(p.vertices, p.faces, p.colors, -1)
    objs = []
    for k, (kind, lo, hi) in enumerate(objects):
        p = box(lo, hi, (200, 50, 50))
        add(p.vertices, p.faces, p.colors, k)
        objs.append(ObjectInstance(k, kind, 0, np.array([lo, hi], float)))
    mesh = trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False)
    return House(seed, mesh, np.concatenate(inst), np.concatenate(colors).astype(np.uint8), objs,
                 [Room(i, t, r) for i, (t, r) in enumerate(rooms)], ceiling)


def walled_room(x0, y0, x1, y1, t=0.1, h=2.7):
    return [((x0 - t / 2, y0 - t / 2, 0), (x1 + t / 2, y0 + t / 2, h)), ((x0 - t / 2, y1 - t / 2, 0), (x1 + t / 2, y1 + t / 2, h)),
            ((x0 - t / 2, y0 - t / 2, 0), (x0 + t / 2, y1 + t / 2, h)), ((x1 - t / 2, y0 - t / 2, 0), (x1 + t / 2, y1 + t / 2, h))]


def rect_distance(p, lo, hi):
    """Horizontal distance from points p (N, 2) to the rectangle lo..hi (2,)."""
    d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return np.linalg.norm(d, axis=1)


@pytest.fixture(scope="module")
def real():
    house = generate_house(100_003)
    return house, build_navgrid(house)


def test_box_room_matches_the_analytic_free_space():
    table = ((1.5, 1.0, 0.0), (2.3, 1.6, 0.75))
    shelf = ((0.05, 2.0, 1.2), (0.4, 2.9, 1.5))      # above the body: must not block
    rug = ((2.6, 0.3, 0.0), (3.6, 1.2, 0.01))        # below 5 cm: must not block
    house = box_house([("bedroom", (0.0, 0.0, 4.0, 3.0))], walled_room(0.0, 0.0, 4.0, 3.0),
                      [("table", *table), ("picture", *shelf), ("rug", *rug)])
    g = build_navgrid(house, agent_radius=R_AGENT)
    rr, cc = np.nonzero(np.ones(g.shape, bool))
    p = g.cell_to_world(rr, cc)
    inner_lo, inner_hi = np.array([0.05, 0.05]), np.array([3.95, 2.95])
    to_walls = np.min(np.concatenate([p - inner_lo, inner_hi - p], axis=1), axis=1)
    to_table = rect_distance(p, np.array(table[0][:2]), np.array(table[1][:2]))
    clearance = np.minimum(to_walls, to_table).reshape(g.shape)
    # Never navigable within the radius; always navigable with one cell of slack beyond it.
    assert not (g.navigable & (clearance <= R_AGENT)).any()
    assert g.navigable[clearance > R_AGENT + g.cell_size].all()


def test_rasterize_band_matches_a_brute_force_reference():
    rng = np.random.default_rng(1)
    cell, shape, origin = 0.1, (12, 14), np.array([-0.2, -0.1])
    z_lo, z_hi = 0.2, 0.6
    tris = rng.uniform([0.0, 0.0, 0.0], [1.2, 1.0, 0.9], size=(60, 3, 3))
    tris[::3, :, 2] = rng.uniform(0.3, 0.5)              # some horizontal ones
    tris[1::3, 1, :2] = tris[1::3, 0, :2]                # and some vertical ones
    got = rasterize_band(tris, origin, cell, shape, z_lo, z_hi)
    want = np.zeros(shape, bool)
    h = np.array([cell / 2, cell / 2, (z_hi - z_lo) / 2])
    for r, c in itertools.product(range(shape[0]), range(shape[1])):
        centre = np.array([origin[0] + (c + 0.5) * cell, origin[1] + (r + 0.5) * cell, (z_lo + z_hi) / 2])
        want[r, c] = any(_tri_box_reference(t - centre, h) for t in tris)
    assert np.array_equal(got, want)
    # And every point of a triangle inside the slab falls in a marked cell.
    w = rng.dirichlet(np.ones(3), size=4000)
    pts = np.einsum("nk,tkd->tnd", w, tris).reshape(-1, 3)
    pts = pts[(pts[:, 2] >= z_lo) & (pts[:, 2] <= z_hi)]
    cols = np.floor((pts[:, 0] - origin[0]) / cell).astype(int)
    rows = np.floor((pts[:, 1] - origin[1]) / cell).astype(int)
    ok = (rows >= 0) & (rows < shape[0]) & (cols >= 0) & (cols < shape[1])
    assert got[rows[ok], cols[ok]].all()


def _tri_box_reference(v, h):
    """Scalar separating-axis test (13 axes) of triangle v (3, 3) against the box |x| <= h."""
    axes = [np.eye(3)[i] for i in range(3)]
    e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]]
    axes.append(np.cross(e[0], e[1]))
    axes += [np.cross(ei, np.eye(3)[j]) for ei in e for j in range(3)]
    for a in axes:
        p = v @ a
        r = np.abs(a) @ h
        if p.min() > r + 1e-12 or p.max() < -r - 1e-12:
            return False
    return True


def test_navigable_cells_are_clear_of_geometry(real):
    """Independent check with trimesh: no navigable centre within the radius of anything in
    the body's height band. The 3-D distance from the centre at 17 heights bounds the
    horizontal distance from above by at most sqrt(r^2 + (dz/2)^2)."""
    house, g = real
    v, f = np.asarray(house.mesh.vertices), np.asarray(house.mesh.faces)
    v, f = slice_faces_plane(v, f, [0, 0, 1], [0, 0, 0.05])[:2]
    v, f = slice_faces_plane(v, f, [0, 0, -1], [0, 0, 0.88])[:2]
    tris = v[f]
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    levels = np.linspace(0.05, 0.88, 17)
    check_r = R_AGENT - 0.01
    bound = np.hypot(check_r, (levels[1] - levels[0]) / 2)
    edge = g.navigable & ~ndimage.binary_erosion(g.navigable)  # the cells closest to geometry
    rr, cc = np.nonzero(edge)
    pick = np.random.default_rng(0).choice(len(rr), 300, replace=False)
    for p in g.cell_to_world(rr[pick], cc[pick]):
        near = np.nonzero((lo[:, 0] < p[0] + 0.3) & (hi[:, 0] > p[0] - 0.3) & (lo[:, 1] < p[1] + 0.3) & (hi[:, 1] > p[1] - 0.3))[0]
        assert len(near) > 0
        T = np.repeat(tris[near], len(levels), axis=0)
        P = np.tile(np.c_[np.full((len(levels), 2), p), levels], (len(near), 1))
        d = np.linalg.norm(closest_point(T, P) - P, axis=1).min()
        assert d > bound, f"navigable cell at {p} is {d:.3f} m from geometry"


def test_rooms_connected_and_doorways_passable():
    for seed in (100_000, 100_001, 100_002):
        house = generate_house(seed)
        g = build_navgrid(house)
        all_parts = build_navgrid(house, keep_largest=False)
        labels, n = ndimage.label(all_parts.navigable)
        sizes = np.bincount(labels.ravel())[1:]
        assert sizes.max() >= 0.97 * sizes.sum()  # the pockets left out are tiny
        assert np.array_equal(g.navigable, labels == sizes.argmax() + 1)
        rr, cc = np.nonzero(g.navigable)
        xy = g.cell_to_world(rr, cc)
        for room in house.rooms:
            x0, y0, x1, y1 = room.rect
            inside = (xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1)
            assert inside.sum() * g.cell_size ** 2 > 0.5, (seed, room)
        for door in house.doors:
            assert g.is_navigable(np.array(door.center)), (seed, door)


def _dijkstra_from(g: NavGrid, target_cells):
    nav = g.navigable
    R, C = nav.shape
    index = -np.ones(nav.shape, int)
    rr, cc = np.nonzero(nav)
    index[rr, cc] = np.arange(len(rr))
    rows, cols, w = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r2, c2 = rr + dr, cc + dc
        ok = (r2 >= 0) & (r2 < R) & (c2 >= 0) & (c2 < C)
        ok[ok] &= nav[r2[ok], c2[ok]]
        rows.append(index[rr[ok], cc[ok]])
        cols.append(index[r2[ok], c2[ok]])
        w.append(np.full(ok.sum(), np.hypot(dr, dc) * g.cell_size))
    A = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(len(rr), len(rr)))
    d = dijkstra(A.tocsr(), directed=False, indices=index[tuple(np.array(target_cells).T)], min_only=True)
    out = np.full(nav.shape, np.inf)
    out[rr, cc] = d
    return out


def test_geodesic_matches_dijkstra(real):
    _, g = real
    rr, cc = np.nonzero(g.navigable)
    target = np.zeros(g.shape, bool)
    target[rr[len(rr) // 3], cc[len(rr) // 3]] = True
    fmm = g.geodesic(target)
    dij = _dijkstra_from(g, [(rr[len(rr) // 3], cc[len(rr) // 3])])
    assert np.array_equal(np.isfinite(fmm), np.isfinite(dij))
    far = np.isfinite(fmm) & (fmm > 1.0)
    ratio = fmm[far] / dij[far]
    # An 8-connected Dijkstra overestimates straight diagonals-free paths by up to ~8 %.
    assert 0.9 < ratio.min() and ratio.max() < 1.05 and 0.93 < ratio.mean() < 1.0
    p = g.cell_to_world(rr, cc)
    euclid = np.linalg.norm(p - g.cell_to_world(*np.nonzero(target)), axis=1)
    assert (fmm[rr, cc] >= euclid - 0.06).all()


def test_geodesic_edge_cases():
    nav = np.zeros((20, 30), bool)
    nav[2:8, 2:28] = True
    nav[12:18, 2:28] = True  # a second, separate corridor
    g = NavGrid(nav, np.zeros(2), 0.1)
    assert np.isinf(g.geodesic(np.zeros_like(nav))).all()
    target = np.zeros_like(nav)
    target[5, 2] = True
    d = g.geodesic(target)
    assert d[5, 2] == 0.0
    assert np.isclose(d[5, 27], 2.5, atol=0.02)
    assert np.isinf(d[15, 10]) and np.isinf(d[0, 0])
    assert np.isfinite(d[nav][:6 * 26]).all()
    everything = nav.copy()
    assert (g.geodesic(everything)[nav] == 0).all()
    with pytest.raises(ValueError, match="target_mask"):
        g.geodesic(target[:, :5])
    with pytest.raises(ValueError, match="target_mask"):
        g.geodesic(target.astype(np.uint8))


def test_conversions():
    g = NavGrid(np.ones((10, 20), bool), np.array([-1.0, 2.0]), 0.05)
    rows, cols = np.array([0, 3, 9]), np.array([0, 19, 7])
    xy = g.cell_to_world(rows, cols)
    assert xy.shape == (3, 2) and np.allclose(xy[0], [-0.975, 2.025])
    r2, c2 = g.world_to_cell(xy)
    assert np.array_equal(r2, rows) and np.array_equal(c2, cols)
    assert g.is_navigable(np.array([[-0.9, 2.1], [-2.0, 2.1], [5.0, 5.0]])).tolist() == [True, False, False]
    assert g.is_navigable(np.array([-0.9, 2.1])).shape == ()
    with pytest.raises(ValueError, match="finite"):
        g.is_navigable(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        g.world_to_cell(np.zeros((4, 3)))


def test_navgrid_validation(real):
    house, _ = real
    with pytest.raises(TypeError, match="bool"):
        NavGrid(np.ones((4, 4)), np.zeros(2))
    with pytest.raises(ValueError, match="origin"):
        NavGrid(np.ones((4, 4), bool), np.zeros(3))
    with pytest.raises(ValueError, match="cell_size"):
        NavGrid(np.ones((4, 4), bool), np.zeros(2), 0.0)
    for kwargs, name in ((dict(agent_radius=-0.1), "agent_radius"), (dict(agent_height=0.0), "agent_height"),
                         (dict(cell_size=float("nan")), "cell_size"), (dict(cell_size=0.5), "cell_size"),
                         (dict(min_height=1.0), "min_height")):
        with pytest.raises(ValueError, match=name):
            build_navgrid(house, **kwargs)


def test_navgrid_is_deterministic(real):
    house, g = real
    g2 = build_navgrid(house)
    assert np.array_equal(g.navigable, g2.navigable) and np.array_equal(g.origin, g2.origin)
    assert np.array_equal(g.occupied, g2.occupied) and np.array_equal(g.structure, g2.structure)


def test_inflation_kernel():
    k = inflation_kernel(0.18, 0.05)
    assert k.shape == (9, 9) and k[4, 4] == 1 and k[4, 0] == 1 and k[0, 0] == 0
    for (i, j), v in np.ndenumerate(k):
        gap = np.maximum(np.abs([i - 4, j - 4]) - 0.5, 0) * 0.05
        assert v == (np.hypot(*gap) <= 0.18)
