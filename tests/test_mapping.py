"""Tests for navfusion.mapping: projection, exploration fill, categories, windows, inflation."""
import math

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from navfusion.camera import Intrinsics, camera_to_world
from navfusion.mapping import (EXPLORED, FIRST_CATEGORY, OBSTACLE, MapConfig, SemanticMap2D,
                               fill_fan, fill_fan_numpy)

W, H, M = 160, 120, 6
CH = 0.88


@pytest.fixture
def cfg():
    return MapConfig(num_categories=M)


@pytest.fixture
def smap(cfg):
    return SemanticMap2D(cfg)


def wall_depth(distance, width=W, height=H, camera_height=CH):
    """(H, W) planar depth of an untilted camera facing a tall wall `distance` ahead; rows that
    see the floor before the wall get the floor's depth."""
    intr = Intrinsics.from_hfov(width, height, 79.0)
    v = intr.rays()[..., 1]
    with np.errstate(divide="ignore"):
        floor = np.where(v > 0, camera_height / np.where(v > 0, v, 1.0), np.inf)
    return np.minimum(distance, floor).astype(np.float32)


def background(height=H, width=W):
    sem = np.zeros((height, width, M + 1), dtype=np.float32)
    sem[..., M] = 1.0
    return sem


def cells_of(smap, channel):
    return {tuple(rc) for rc in np.argwhere(smap.full[channel] > 0)}


def explored_at(smap, x, y):
    r, c = smap.cell_index((x, y))
    return smap.full[EXPLORED, r, c] > 0


# --------------------------------------------------------------------- geometry
def test_conversions_put_the_start_at_the_centre(smap):
    n = smap.shape[0]
    assert smap.shape == (960, 960)
    assert tuple(smap.cell_index((0.0, 0.0))) == (n // 2, n // 2)
    np.testing.assert_allclose(smap.world_to_cell((0.0, 0.0)), (n / 2 - 0.5, n / 2 - 0.5))
    # Rows follow y and columns follow x.
    assert tuple(smap.cell_index((1.0, 0.0))) == (n // 2, n // 2 + 20)
    assert tuple(smap.cell_index((0.0, -1.0))) == (n // 2 - 20, n // 2)
    xy = np.random.default_rng(0).uniform(-20, 20, (50, 2))
    np.testing.assert_allclose(smap.cell_to_world(smap.world_to_cell(xy)), xy, atol=1e-9)
    centres = smap.cell_to_world(smap.cell_index(xy))
    assert np.all(np.abs(centres - xy) <= 0.025 + 1e-9)
    origin = smap.local_origin((0.0, 0.0))
    assert origin == (n // 2 - 120, n // 2 - 120)
    rc = np.array([[500, 470]])
    np.testing.assert_array_equal(smap.local_to_full(smap.full_to_local(rc, origin), origin), rc)


@pytest.mark.parametrize("x0, y0, heading", [(1.0, -0.5, 0.0), (-2.3, 0.7, math.pi / 2),
                                             (0.4, 0.4, math.pi)])
def test_wall_projects_obstacles_on_the_right_cells(smap, x0, y0, heading):
    distance = 2.02  # keeps the wall off cell borders
    T = camera_to_world(x0, y0, heading, CH)
    update = smap.update(wall_depth(distance), background(), T, (x0, y0, heading))
    obstacles = np.argwhere(smap.full[OBSTACLE] > 0)
    fwd = np.array([math.cos(heading), math.sin(heading)])
    side = np.array([-fwd[1], fwd[0]])
    # Every obstacle cell holds the wall plane; the wall spans the field of view.
    rel = smap.cell_to_world(obstacles) - (x0, y0)
    assert np.all(np.abs(rel @ fwd - distance) <= 0.025 + 1e-6)
    intr = Intrinsics.from_hfov(W, H, 79.0)
    half_width = distance * (W - 2 - intr.cx) / intr.fx  # the last used column
    lateral = rel @ side
    assert lateral.min() == pytest.approx(-half_width, abs=0.05)
    assert lateral.max() == pytest.approx(half_width, abs=0.05)
    # No gaps along the wall: consecutive cells.
    along = np.sort(obstacles[:, 0] if abs(fwd[0]) > 0.5 else obstacles[:, 1])
    assert np.all(np.diff(along) == 1)
    assert update.new_obstacle_cells == len(obstacles)
    assert update.num_points == (H // 2) * (W // 2)


def test_explored_fills_the_view_up_to_the_wall(smap):
    smap.update(wall_depth(2.02), background(), camera_to_world(0, 0, 0, CH), (0, 0, 0))
    assert explored_at(smap, 1.0, 0.0)          # between the camera and the wall
    assert explored_at(smap, 1.5, 0.5)          # 18 degrees off the axis, inside the view
    assert explored_at(smap, 0.6, 0.0)          # floor too close to be seen, but in the view
    assert explored_at(smap, 0.0, 0.0)          # the agent's own footprint
    assert not explored_at(smap, 2.4, 0.0)      # behind the wall
    assert not explored_at(smap, 1.0, 1.2)      # 50 degrees off the axis, outside the view
    assert not explored_at(smap, -0.5, 0.0)     # behind the camera
    # Explored area ~ the triangle of the view (2.02 m deep, 39.5 degrees each side).
    triangle = 2.02 ** 2 * math.tan(math.radians(39.5))
    assert smap.explored_area_m2 == pytest.approx(triangle, rel=0.1)


def test_floor_only_view_explores_without_obstacles(smap):
    intr = Intrinsics.from_hfov(W, H, 79.0)
    v = intr.rays()[..., 1]
    depth = np.where(v > 0, CH / np.where(v > 0, v, 1.0), np.inf)
    depth = np.minimum(depth, 5.0).astype(np.float32)  # the sensor clips at its range
    update = smap.update(depth, background(), camera_to_world(0, 0, 0, CH), (0, 0, 0))
    assert update.new_obstacle_cells == 0
    assert not np.any(smap.full[OBSTACLE])
    assert smap.traversable().all()
    assert explored_at(smap, 3.0, 0.0) and explored_at(smap, 4.5, 1.0)
    assert not explored_at(smap, 7.0, 0.0)
    assert update.new_explored_m2 == pytest.approx(smap.explored_area_m2)
    assert smap.explored_area_m2 > 10.0


def test_invalid_depth_marks_only_the_footprint(smap):
    T = camera_to_world(0, 0, 0, CH)
    update = smap.update(np.zeros((H, W), np.float32), None, T, (0, 0, 0))
    assert update.num_points == 0 and update.new_obstacle_cells == 0
    footprint = math.pi * 0.18 ** 2
    assert smap.explored_area_m2 == pytest.approx(footprint, rel=0.35)
    assert not explored_at(smap, 0.5, 0.0)


def test_explored_area_counts_each_cell_once(smap):
    args = (wall_depth(3.0), background(), camera_to_world(0.3, 0.2, 0.4, CH), (0.3, 0.2, 0.4))
    first = smap.update(*args)
    second = smap.update(*args)
    assert first.new_explored_m2 > 0 and second.new_explored_m2 == 0.0
    assert second.new_obstacle_cells == 0
    cells = np.count_nonzero(smap.full[EXPLORED])
    assert smap.explored_area_m2 == pytest.approx(cells * 0.05 ** 2)


# ---------------------------------------------------------- brute-force reference
def reference_points(depth, T, cfg):
    """Float64 per-pixel projection of the used pixels: (N, 3) world points relative to the
    floor and a flag per point saying whether it lies within 1e-3 cell of a cell border (or
    1e-4 m of a band edge), where float32 rounding may legitimately differ."""
    intr = Intrinsics.from_hfov(depth.shape[1], depth.shape[0], cfg.hfov_deg)
    k, s, n = cfg.pixel_stride, cfg.cell_size_m, cfg.map_cells
    pts, pix = [], []
    for i in range(0, depth.shape[0], k):
        for j in range(0, depth.shape[1], k):
            d = float(depth[i, j])
            if not 0 < d < cfg.max_depth_m:
                continue
            ray = np.array([(j - intr.cx) / intr.fx, (i - intr.cy) / intr.fy, 1.0])
            pts.append(T[:3, :3] @ (ray * d) + T[:3, 3])
            pix.append((i, j))
    pts = np.array(pts)
    pts[:, 2] -= T[2, 3] - cfg.camera_height_m
    grid = pts[:, :2] / s + n / 2.0
    frac = grid - np.floor(grid)
    lo, hi = cfg.obstacle_height_m
    ambiguous = (np.minimum(frac, 1 - frac) < 1e-3).any(axis=1)
    ambiguous |= (np.abs(pts[:, 2] - lo) < 1e-4) | (np.abs(pts[:, 2] - hi) < 1e-4)
    cells = np.floor(grid).astype(np.int64)[:, ::-1]  # (row, col)
    return pts, cells, ambiguous, np.array(pix)


def random_scene(rng):
    depth = rng.uniform(0.3, 6.0, (H, W)).astype(np.float32)
    depth[rng.random((H, W)) < 0.1] = 0.0
    depth[rng.random((H, W)) < 0.05] = 5.0
    sem = rng.dirichlet(np.full(M + 1, 0.3), size=(H, W)).astype(np.float32)
    x, y, heading = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi)
    tilt = rng.uniform(-0.3, 0.3)
    return depth, sem, camera_to_world(x, y, heading, CH, tilt), (x, y, heading)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_projection_matches_bruteforce_reference(cfg, seed):
    rng = np.random.default_rng(seed)
    depth, sem, T, pose = random_scene(rng)
    smap = SemanticMap2D(cfg)
    smap.update(depth, sem, T, pose)
    pts, cells, ambiguous, pix = reference_points(depth, T, cfg)
    lo, hi = cfg.obstacle_height_m
    is_obstacle = (pts[:, 2] >= lo) & (pts[:, 2] <= hi)
    got = cells_of(smap, OBSTACLE)
    sure = {tuple(c) for c in cells[is_obstacle & ~ambiguous]}
    around = np.array([[dr, dc] for dr in (-1, 0, 1) for dc in (-1, 0, 1)])
    maybe = {tuple(c + d) for c in cells[(is_obstacle | ambiguous)] for d in around}
    assert sure <= got <= maybe
    assert len(sure) > 100
    # Every projected point's cell is explored.
    explored = cells_of(smap, EXPLORED)
    assert {tuple(c) for c in cells[~ambiguous]} <= explored
    # Category channels: the max probability of each cell's argmax-category points.
    probs = sem[pix[:, 0], pix[:, 1]]
    label = probs.argmax(axis=1)
    # Bounds: points near a cell border may land in a neighbouring cell.
    lower = np.zeros((M,) + smap.shape, np.float32)
    upper = np.zeros((M,) + smap.shape, np.float32)
    for (r, c), lab, p, amb in zip(cells, label, probs, ambiguous):
        if lab == M:
            continue
        if not amb:
            lower[lab, r, c] = max(lower[lab, r, c], p[lab])
            upper[lab, r, c] = max(upper[lab, r, c], p[lab])
        else:
            block = upper[lab, r - 1:r + 2, c - 1:c + 2]
            np.maximum(block, p[lab], out=block)
    got_cat = smap.full[FIRST_CATEGORY:]
    assert np.count_nonzero(lower) > 1000
    assert np.all(got_cat >= lower) and np.all(got_cat <= upper)
    exact = (lower == upper) & (lower > 0)
    np.testing.assert_array_equal(got_cat[exact], lower[exact])


def test_height_band_selects_obstacles(cfg):
    # One column of pixels seeing points at chosen heights: floor, in band, above band.
    smap = SemanticMap2D(cfg)
    intr = Intrinsics.from_hfov(W, H, 79.0)
    v = intr.rays()[::2, 0, 1]  # the used rows
    depth = np.zeros((H, W), np.float32)
    d = 3.02
    depth[::2, 80] = d
    z = CH - v * d
    smap.update(depth, None, camera_to_world(0, 0, 0, CH), (0, 0, 0))
    y = -d * (80 - intr.cx) / intr.fx  # column 80 looks slightly right, towards -y
    assert {tuple(smap.cell_index((d, y)))} == cells_of(smap, OBSTACLE)
    assert (z < 0.1).any() and (z > 1.5).any()  # the column also saw floor and high points
    # Only low points (all below the band): no obstacles at all.
    smap.reset()
    low = np.zeros((H, W), np.float32)
    rows = np.flatnonzero(CH - intr.rays()[:, 0, 1] * d < 0.1)
    low[rows, 80] = d
    smap.update(low, None, camera_to_world(0, 0, 0, CH), (0, 0, 0))
    assert not np.any(smap.full[OBSTACLE]) and explored_at(smap, d, y)


# --------------------------------------------------------------------- categories
def test_categories_land_on_the_wall_cells(smap):
    sem = background()
    sem[:, 60:100, M] = 0.1
    sem[:, 60:100, 2] = 0.9
    T = camera_to_world(0, 0, 0, CH)
    smap.update(wall_depth(2.02), sem, T, (0, 0, 0))
    cat = np.argwhere(smap.full[FIRST_CATEGORY + 2] > 0)
    xy = smap.cell_to_world(cat)
    intr = Intrinsics.from_hfov(W, H, 79.0)
    # Columns 60..98 (used) see the wall at y = -2.02 * (u - cx) / fx; the floor in front too.
    y_lo, y_hi = [-2.02 * (j - intr.cx) / intr.fx for j in (98, 60)]
    wall = np.abs(xy[:, 0] - 2.025) < 1e-6
    assert wall.sum() >= 10
    assert xy[wall, 1].min() == pytest.approx(y_lo, abs=0.05)
    assert xy[wall, 1].max() == pytest.approx(y_hi, abs=0.05)
    assert np.all(xy[:, 0] <= 2.025 + 1e-6)
    np.testing.assert_allclose(smap.full[FIRST_CATEGORY + 2][tuple(cat.T)], 0.9)
    others = np.delete(np.arange(M), 2) + FIRST_CATEGORY
    assert not np.any(smap.full[others])
    assert {tuple(c) for c in smap.category_cells(2, 0.85)} == {tuple(c) for c in cat}
    assert len(smap.category_cells(2, 0.95)) == 0
    assert len(smap.category_cells(3, 0.0)) == 0
    # Max over views: a weaker view keeps 0.9, a stronger one raises it.
    sem[:, 60:100, 2], sem[:, 60:100, M] = 0.6, 0.4
    smap.update(wall_depth(2.02), sem, T, (0, 0, 0))
    np.testing.assert_allclose(smap.full[FIRST_CATEGORY + 2][tuple(cat.T)], 0.9)
    sem[:, 60:100, 2], sem[:, 60:100, M] = 0.97, 0.03
    smap.update(wall_depth(2.02), sem, T, (0, 0, 0))
    np.testing.assert_allclose(smap.full[FIRST_CATEGORY + 2][tuple(cat.T)], 0.97)


def test_category_min_prob_drops_weak_points():
    smap = SemanticMap2D(MapConfig(num_categories=M, category_min_prob=0.8))
    sem = background()
    sem[:, 60:100, 1], sem[:, 60:100, M] = 0.7, 0.3
    smap.update(wall_depth(2.02), sem, camera_to_world(0, 0, 0, CH), (0, 0, 0))
    assert not np.any(smap.full[FIRST_CATEGORY:])


# ------------------------------------------------------------------------ views
def test_local_window_is_centred_and_padded(smap):
    T = camera_to_world(0, 0, 0, CH)
    smap.update(wall_depth(2.02), background(), T, (0, 0, 0))
    origin = smap.local_origin((0.0, 0.0))
    window = smap.local_window((0.0, 0.0))
    assert window.shape == (2 + M, 240, 240) and window.dtype == np.float32
    r0, c0 = origin
    np.testing.assert_array_equal(window, smap.full[:, r0:r0 + 240, c0:c0 + 240])
    # The agent's cell is the centre cell; the wall 2.02 m ahead is 40 cells to its right.
    assert window[EXPLORED, 120, 120] == 1
    assert window[OBSTACLE, 120, 120 + 40] == 1
    # Near the map edge the window is padded with zeros.
    x_edge = 23.5
    smap.update(wall_depth(2.02), background(), camera_to_world(x_edge - 3, 0, 0, CH),
                (x_edge - 3, 0, 0))
    window = smap.local_window((x_edge, 0.0))
    r0, c0 = smap.local_origin((x_edge, 0.0))
    inside = smap.shape[1] - c0
    assert 0 < inside < 240
    assert not np.any(window[:, :, inside:])
    np.testing.assert_array_equal(window[:, :, :inside], smap.full[:, r0:r0 + 240, c0:])
    out = np.full_like(window, 7.0)
    assert smap.local_window((x_edge, 0.0), out=out) is out
    np.testing.assert_array_equal(out, window)
    with pytest.raises(ValueError, match="out must be"):
        smap.local_window((0, 0), out=np.zeros((2, 240, 240), np.float32))


def test_local_window_as_bytes_is_the_rounded_values(smap):
    sem = background()
    sem[:, 60:100, 1], sem[:, 60:100, M] = 0.7, 0.3  # a category value that is not a byte step
    smap.update(wall_depth(2.02), sem, camera_to_world(0, 0, 0, CH), (0, 0, 0))
    assert smap.local_window((0.0, 0.0)).any()
    for xy in ((0.0, 0.0), (3.0, -11.0), (-30.0, 40.0)):  # centred, off-centre, outside the map
        values = smap.local_window(xy)
        window = smap.local_window(xy, dtype=np.uint8)
        assert window.dtype == np.uint8 and window.shape == values.shape
        np.testing.assert_array_equal(window, np.rint(values * np.float32(255)).astype(np.uint8))
        out = np.full_like(window, 9)
        assert smap.local_window(xy, out=out, dtype=np.uint8) is out
        np.testing.assert_array_equal(out, window)
    centred = smap.local_window((0, 0), dtype=np.uint8)
    assert centred.max() == 255 and np.isin(np.rint(0.7 * 255), centred)
    with pytest.raises(ValueError, match="out must be"):
        smap.local_window((0, 0), out=np.zeros((2 + M, 240, 240), np.float32), dtype=np.uint8)
    with pytest.raises(ValueError, match="dtype must be"):
        smap.local_window((0, 0), dtype=np.int16)


def test_bytes_round_like_numpy():
    from navfusion import _mapping

    steps = (np.arange(256, dtype=np.float32) + np.float32(0.5)) / np.float32(255)  # the ties
    values = np.concatenate([np.linspace(0, 1, 100_003, dtype=np.float32), steps, np.float32([0, 1])])
    for shape in ((1, 1, -1), (7, 1, -1)):  # contiguous rows (SIMD and tail) and a strided view
        src = np.resize(values, 7 * len(values)).reshape(shape) if shape[0] == 7 else values.reshape(shape)
        for view in (src, src[:, :, ::3]):
            out = np.zeros(view.shape, np.uint8)
            _mapping.to_bytes(view, out)
            np.testing.assert_array_equal(out, np.rint(np.minimum(view * np.float32(255), 255)).astype(np.uint8))


def test_traversable_is_the_inflated_obstacle_map(cfg):
    rng = np.random.default_rng(3)
    smap = SemanticMap2D(cfg)
    for _ in range(4):
        depth, sem, T, pose = random_scene(rng)
        smap.update(depth, sem, T, pose)
    obstacle = smap.full[OBSTACLE] > 0
    radius = cfg.inflation_m / cfg.cell_size_m
    expected = distance_transform_edt(~obstacle) > radius + 1e-9
    np.testing.assert_array_equal(smap.traversable(), expected)
    assert not smap.traversable().flags.writeable and not smap.full.flags.writeable


def test_reset_forgets_everything(cfg):
    rng = np.random.default_rng(4)
    smap = SemanticMap2D(cfg)
    smap.update(*random_scene(rng))
    assert smap.explored_area_m2 > 0 and smap.known_bounds() is not None
    smap.reset()
    assert smap.explored_area_m2 == 0 and smap.known_bounds() is None
    assert not np.any(smap.full) and smap.traversable().all()
    assert len(smap.category_cells(0, 0.0)) == 0


# --------------------------------------------------------------- exploration fill
@pytest.mark.parametrize("seed", range(40))
def test_fan_fill_equals_the_exact_reference(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 120))
    angles = rng.uniform(-math.pi, math.pi) + np.linspace(0.69, -0.69, k)
    directions = np.stack([np.sin(angles), np.cos(angles)], axis=1)
    # Piecewise-smooth ranges with jumps, as walls and furniture give, some rays seeing nothing.
    ranges = (np.repeat(rng.uniform(0, 60, 8), math.ceil(k / 8))[:k]
              + rng.normal(0, 0.5, k).clip(-1, 1)).clip(0)
    ranges[rng.random(k) < 0.05] = 0.0
    apex = rng.uniform(-5, 145, 2)  # also apexes outside the mask: the fan is clipped
    fast, exact = np.zeros((141, 141), np.uint8), np.zeros((141, 141), np.uint8)
    fill_fan(fast, apex, directions, ranges)
    fill_fan_numpy(exact, apex, directions, ranges)
    np.testing.assert_array_equal(fast, exact)


def test_fan_fill_refuses_bad_masks_and_values():
    d = np.array([[0.0, 1.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="uint8"):
        fill_fan(np.zeros((5, 5), np.float32), (2, 2), d, [1.0, 1.0])
    with pytest.raises(ValueError, match="C-contiguous"):
        fill_fan(np.zeros((5, 10), np.uint8)[:, ::2], (2, 2), d, [1.0, 1.0])
    with pytest.raises(ValueError, match="finite"):
        fill_fan(np.zeros((5, 5), np.uint8), (2, np.nan), d, [1.0, 1.0])
    with pytest.raises(ValueError, match=r"\(k, 2\)"):
        fill_fan(np.zeros((5, 5), np.uint8), (2, 2), d, [1.0])


def test_numpy_fan_fill_area_matches_the_polygon():
    angles = 0.3 + np.linspace(0.69, -0.69, 80)
    directions = np.stack([np.sin(angles), np.cos(angles)], axis=1)
    ranges = 30 + 10 * np.sin(np.arange(80) / 5)
    mask = np.zeros((141, 141), np.uint8)
    fill_fan_numpy(mask, (70.3, 70.7), directions, ranges)
    poly = np.vstack([[0, 0], ranges[:, None] * directions])
    x, y = poly[:, 1], poly[:, 0]
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))  # shoelace
    assert np.count_nonzero(mask) == pytest.approx(area, rel=0.03)


# ------------------------------------------------------------------ C++ update = numpy reference
def world_frames(n=60, seed=0):
    """Frames of a short random walk in a generated house (oracle and noisy semantics)."""
    from navfusion.sim.world import ObjectNavWorld, WorldConfig

    frames = []
    for predictor in ("oracle", "noisy"):
        world = ObjectNavWorld(WorldConfig(width=80, height=60, split="val", predictor=predictor))
        rng = np.random.default_rng(seed)
        obs = world.reset(seed=seed)
        for _ in range(n):
            frames.append((obs["depth"], obs["semantic"], obs["camera_pose"], obs["pose"]))
            obs, done, _ = world.step(int(rng.choice([1, 1, 1, 2, 3])))
            if done:
                obs = world.reset(seed=seed + 1)
        world.close()
    return frames


@pytest.mark.parametrize("kwargs", [{}, {"category_min_prob": 0.4, "pixel_stride": 1},
                                    {"cell_size_m": 0.2, "obstacle_height_m": (0.3, 0.7)},
                                    {"camera_height_m": 2.0, "obstacle_height_m": (0.1, 1.5), "full_size_m": 6.0}])
def test_cpp_update_equals_the_numpy_reference(kwargs):
    # Bit for bit: every channel, the traversability map, the counts and the bounds, on real
    # frames (the last config: a camera above the obstacle band and a map the view leaves).
    cfg = MapConfig(num_categories=21, **kwargs)
    a, b = SemanticMap2D(cfg), SemanticMap2D(cfg)
    rng = np.random.default_rng(1)
    for i, (depth, sem, T, pose) in enumerate(world_frames()):
        if i % 7 == 3:  # pixels with no return and invalid ones
            depth = depth.copy()
            depth[rng.random(depth.shape) < 0.1] = 0.0
            depth[rng.random(depth.shape) < 0.1] = cfg.max_depth_m
        use = None if i % 5 == 4 else sem
        assert a.update(depth, use, T, pose) == b.update_numpy(depth, use, T, pose), i
    assert np.array_equal(a.full, b.full) and np.array_equal(a.traversable(), b.traversable())
    assert np.array_equal(a._category_max, b._category_max)
    assert a.known_bounds() == b.known_bounds() and a.explored_area_m2 == b.explored_area_m2
    assert np.count_nonzero(a.full[OBSTACLE]) > 0 and np.count_nonzero(a.full[FIRST_CATEGORY:]) > 0


def test_bad_semantics_leave_the_map_unchanged(smap):
    T = camera_to_world(0, 0, 0, CH)
    smap.update(wall_depth(2.0), background(), T, (0, 0, 0))
    before = (smap.full.copy(), smap.traversable().copy(), smap.known_bounds(), smap.explored_area_m2)
    sem = background()
    sem[..., M] = 0.2
    sem[..., 0] = 1.5
    with pytest.raises(ValueError, match="probabilities"):
        smap.update(wall_depth(1.0), sem, camera_to_world(0.3, 0, 0.5, CH), (0.3, 0, 0.5))
    after = (smap.full, smap.traversable(), smap.known_bounds(), smap.explored_area_m2)
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1]) and before[2:] == after[2:]


# ------------------------------------------------------------------ validation
def test_bad_inputs_raise(smap):
    T = camera_to_world(0, 0, 0, CH)
    good = wall_depth(2.0)
    with pytest.raises(ValueError, match="NaN"):
        bad = good.copy()
        bad[::2, ::2][3, 3] = np.nan
        smap.update(bad, None, T, (0, 0, 0))
    with pytest.raises(ValueError, match=">= 0"):
        smap.update(-good, None, T, (0, 0, 0))
    with pytest.raises(TypeError, match="floating"):
        smap.update(good.astype(np.int32), None, T, (0, 0, 0))
    with pytest.raises(ValueError, match="2 dimensions"):
        smap.update(good[None], None, T, (0, 0, 0))
    with pytest.raises(ValueError, match=r"\(H, W, M \+ 1\)"):
        smap.update(good, np.zeros((H, W, M), np.float32), T, (0, 0, 0))
    with pytest.raises(ValueError, match="camera_to_world"):
        smap.update(good, None, T[:3], (0, 0, 0))
    with pytest.raises(ValueError, match="agent_pose"):
        smap.update(good, None, T, (0, np.nan, 0))
    with pytest.raises(ValueError, match="rotation"):
        smap.update(good, None, np.diag([1e30, 1e30, 1e30, 1.0]), (0, 0, 0))
    for far_T, far_pose in ((camera_to_world(1e30, 0, 0, CH), (0, 0, 0)), (T, (0, -1e300, 0))):
        for update in (smap.update, smap.update_numpy):
            with pytest.raises(ValueError, match="within"):
                update(good, None, far_T, far_pose)
    assert smap.known_bounds() is None  # nothing above changed the map
    far = camera_to_world(9e5, -9e5, 0.3, CH)  # valid, far outside the map: nothing to write
    assert smap.update(good, None, far, (9e5, -9e5, 0.3)).new_explored_m2 == 0.0 and smap.known_bounds() is None
    with pytest.raises(ValueError, match="probabilities"):
        sem = background()
        sem[..., M] = 0.2
        sem[..., 0] = 1.5
        smap.update(good, sem, T, (0, 0, 0))
    with pytest.raises(ValueError, match="category"):
        smap.category_cells(M, 0.5)
    with pytest.raises(ValueError, match="threshold"):
        smap.category_cells(0, 1.5)
    with pytest.raises(TypeError, match="MapConfig"):
        SemanticMap2D({"num_categories": 3})


@pytest.mark.parametrize("kwargs, match", [
    (dict(num_categories=0), "num_categories"),
    (dict(num_categories=3, cell_size_m=0.07), "integer"),
    (dict(num_categories=3, obstacle_height_m=(1.5, 0.1)), "obstacle_height_m"),
    (dict(num_categories=3, pixel_stride=0), "pixel_stride"),
    (dict(num_categories=3, max_depth_m=-1.0), "max_depth_m"),
    (dict(num_categories=3, hfov_deg=200.0), "hfov_deg"),
    (dict(num_categories=3, category_min_prob=2.0), "category_min_prob"),
])
def test_bad_config_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MapConfig(**kwargs)
