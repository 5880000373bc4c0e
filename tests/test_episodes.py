"""Tests of ObjectNav episodes and goal regions (navfusion.sim.episodes)."""
from __future__ import annotations

from collections import Counter
import dataclasses
import gzip
import json

import numpy as np
import pytest

from navfusion.sim.categories import get_category_set
from navfusion.sim.episodes import generate_episodes, goal_region, load_episodes, save_episodes
from navfusion.sim.houses import generate_house
from navfusion.sim.navgrid import build_navgrid
from test_navgrid import _dijkstra_from, box_house, rect_distance

MP3D = get_category_set("mp3d21")


@pytest.fixture(scope="module")
def world():
    house = generate_house(100_001)
    grid = build_navgrid(house)
    return house, grid, generate_episodes(house, grid, 50, "mp3d21", "val", seed=0)


def test_episodes_pass_the_filters(world):
    house, grid, episodes = world
    assert len(episodes) == 50
    assert len({e.episode_id for e in episodes}) == 50
    inst_cat = house.instance_category(MP3D)
    regions = {}
    for e in episodes:
        assert e.house_seed == house.seed and e.split == "val" and e.category_set == "mp3d21"
        assert MP3D.names[e.target_category] == e.target_name
        assert 0.0 <= e.start_heading < 2 * np.pi
        start = np.array(e.start_position)
        assert grid.is_navigable(start)
        assert e.geodesic_distance >= 1.5 and e.geodesic_distance <= 30.0
        assert e.geodesic_distance >= 1.1 * e.euclidean_distance - 1e-9
        assert e.goal_instances and all(inst_cat[i] == e.target_category for i in e.goal_instances)
        region = regions.setdefault(e.target_category, goal_region(house, grid, e.target_category, MP3D))
        assert not region.is_success(start)
        assert region.distance_at(start) == pytest.approx(e.geodesic_distance)
        sr, sc = np.nonzero(region.success_mask)
        euclid = np.linalg.norm(grid.cell_to_world(sr, sc) - start, axis=1).min()
        assert e.euclidean_distance == pytest.approx(euclid)


def test_categories_are_balanced(world):
    house, grid, episodes = world
    counts = Counter(e.target_category for e in episodes)
    present = set(house.instance_category(MP3D).tolist()) - {-1}
    assert set(counts) <= present and len(counts) >= 0.8 * len(present)
    assert max(counts.values()) - min(counts.values()) <= 1


def test_geodesic_matches_an_independent_dijkstra(world):
    house, grid, episodes = world
    for cat in sorted({e.target_category for e in episodes})[:6]:
        region = goal_region(house, grid, cat, MP3D)
        dij = _dijkstra_from(grid, np.argwhere(region.success_mask))
        for e in episodes:
            if e.target_category == cat:
                r, c = grid.world_to_cell(np.array(e.start_position))
                ratio = e.geodesic_distance / dij[r, c]
                assert 0.88 < ratio < 1.03, (e.episode_id, e.geodesic_distance, dij[r, c])


def two_rooms():
    """Rooms A (x 0..4) and B (x 4..8) with a wall at x = 4 and a doorway at y 2.1..2.95; a
    toilet against the wall in A near y = 0.5, so it is within 1 m of B only through the wall."""
    t, h = 0.1, 2.7
    walls = [((-t / 2, -t / 2, 0), (8 + t / 2, t / 2, h)), ((-t / 2, 3 - t / 2, 0), (8 + t / 2, 3 + t / 2, h)),
             ((-t / 2, -t / 2, 0), (t / 2, 3 + t / 2, h)), ((8 - t / 2, -t / 2, 0), (8 + t / 2, 3 + t / 2, h)),
             ((4 - t / 2, -t / 2, 0), (4 + t / 2, 2.1, h)), ((4 - t / 2, 2.95, 0), (4 + t / 2, 3 + t / 2, h))]
    toilet = ("toilet", (3.3, 0.3, 0.0), (3.95, 0.7, 0.8))
    return box_house([("bathroom", (0, 0, 4, 3)), ("bedroom", (4, 0, 8, 3))], walls, [toilet])


def test_success_region_respects_walls():
    house = two_rooms()
    grid = build_navgrid(house)
    cat = MP3D.index("toilet")
    region = goal_region(house, grid, cat, MP3D, mode="paper")
    rr, cc = np.nonzero(region.success_mask)
    xy = grid.cell_to_world(rr, cc)
    assert len(xy) > 50
    assert (xy[:, 0] < 4.0).all(), "success must not leak through the wall"
    to_obj = rect_distance(xy, np.array([3.3, 0.3]), np.array([3.95, 0.7]))
    assert to_obj.max() <= 1.0 + grid.cell_size
    # Navigable cells in room A well within 1 m of the toilet are successes.
    nr, nc = np.nonzero(grid.navigable)
    nxy = grid.cell_to_world(nr, nc)
    close = (rect_distance(nxy, np.array([3.3, 0.3]), np.array([3.95, 0.7])) < 0.9) & (nxy[:, 0] < 3.95)
    assert close.any() and region.success_mask[nr[close], nc[close]].all()
    # Room B is reached through the doorway, so its distance exceeds the straight line.
    b = np.array([4.6, 0.5])
    assert region.distance_at(b) > 1.5
    assert not region.is_success(b)


def test_habitat_mode_grows_the_region_by_the_view_point_radius():
    house = two_rooms()
    grid = build_navgrid(house)
    cat = MP3D.index("toilet")
    paper = goal_region(house, grid, cat, MP3D, mode="paper")
    habitat = goal_region(house, grid, cat, MP3D, mode="habitat")
    assert np.array_equal(paper.view_points, habitat.view_points)
    assert (habitat.success_mask >= paper.success_mask).all()
    assert habitat.success_mask.sum() > paper.success_mask.sum()
    assert (paper.distance[habitat.success_mask] <= 0.1 + 1e-9).all()
    assert np.array_equal(paper.distance, habitat.distance)


def test_missing_category_gives_an_empty_region():
    house = two_rooms()
    grid = build_navgrid(house)
    region = goal_region(house, grid, MP3D.index("bed"), MP3D)
    assert not region.success_mask.any() and np.isinf(region.distance).all()
    assert generate_episodes(house, grid, 5, MP3D, "train", seed=0, min_geodesic=0.5)[0].target_name == "toilet"


def test_episodes_are_deterministic(world):
    house, grid, episodes = world
    again = generate_episodes(house, grid, 50, "mp3d21", "val", seed=0)
    assert again == episodes
    other = generate_episodes(house, grid, 50, "mp3d21", "val", seed=1)
    assert other != episodes


def test_the_regions_handed_out_equal_fresh_goal_regions(world):
    house, grid, episodes = world
    regions = {}
    again = generate_episodes(house, grid, 50, "mp3d21", "val", seed=0, regions=regions)
    assert again == episodes  # asking for the regions changes nothing
    present = set(house.instance_category(MP3D).tolist()) - {-1}
    assert set(regions) == present and {e.target_category for e in episodes} <= present
    for c, region in regions.items():
        fresh = goal_region(house, grid, c, MP3D)
        for field in ("success_mask", "distance", "view_points"):
            assert np.array_equal(getattr(region, field), getattr(fresh, field)), (c, field)
        assert region.category == fresh.category and region.mode == fresh.mode


def test_gibson_and_habitat_episodes(world):
    house, grid, _ = world
    gib = get_category_set("gibson6")
    eps = generate_episodes(house, grid, 12, gib, "val", seed=3, mode="habitat")
    assert len(eps) == 12 and all(e.category_set == "gibson6" and e.success_mode == "habitat" for e in eps)
    assert {e.target_name for e in eps} <= set(gib.names)
    for e in eps:
        region = goal_region(house, grid, e.target_category, gib, mode="habitat")
        assert region.distance_at(np.array(e.start_position)) == pytest.approx(e.geodesic_distance)


def test_save_load_round_trip(world, tmp_path):
    _, _, episodes = world
    for name in ("episodes.json", "episodes.json.gz"):
        path = tmp_path / name
        save_episodes(path, episodes)
        assert load_episodes(path) == episodes
    with gzip.open(tmp_path / "episodes.json.gz", "rt") as fh:
        assert json.load(fh)["format"] == "navfusion-episodes"


def test_corrupt_episode_files_raise(world, tmp_path):
    _, _, episodes = world
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="cannot read"):
        load_episodes(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="cannot read"):
        load_episodes(tmp_path / "missing.json")
    (tmp_path / "bad.json.gz").write_bytes(b"not gzip at all")
    with pytest.raises(ValueError, match="cannot read"):
        load_episodes(tmp_path / "bad.json.gz")
    (tmp_path / "other.json").write_text(json.dumps({"format": "something", "version": 1, "episodes": []}))
    with pytest.raises(ValueError, match="navfusion-episodes"):
        load_episodes(tmp_path / "other.json")
    good = dataclasses.asdict(episodes[0])
    for change in ({"target_name": "dragon"}, {"house_seed": "12"}, {"start_position": [1.0]},
                   {"geodesic_distance": None}, {"category_set": "coco"}, {"goal_instances": [-3]}):
        doc = {"format": "navfusion-episodes", "version": 1, "episodes": [dict(good, **change)]}
        (tmp_path / "e.json").write_text(json.dumps(doc))
        with pytest.raises(ValueError):
            load_episodes(tmp_path / "e.json")
    doc = {"format": "navfusion-episodes", "version": 1, "episodes": [{k: v for k, v in good.items() if k != "split"}]}
    (tmp_path / "e.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="fields"):
        load_episodes(tmp_path / "e.json")


def test_bad_arguments_raise(world):
    house, grid, _ = world
    for kwargs, match in ((dict(n=-1), "n must"), (dict(n=2.5), "n must"), (dict(split="validation"), "split"),
                          (dict(mode="close"), "mode"), (dict(min_ratio=0.9), "min_ratio"),
                          (dict(min_geodesic=5.0, max_geodesic=2.0), "min_geodesic"),
                          (dict(category_set="coco"), "category set")):
        args = dict(n=3, category_set="mp3d21", split="val", seed=0) | kwargs
        with pytest.raises(ValueError, match=match):
            generate_episodes(house, grid, **args)
    with pytest.raises(ValueError, match="category_id"):
        goal_region(house, grid, 21, MP3D)
    with pytest.raises(ValueError, match="success_distance"):
        goal_region(house, grid, 0, MP3D, success_distance=0.0)
    region = goal_region(house, grid, 0, MP3D)
    with pytest.raises(ValueError, match="finite"):
        region.distance_at(np.array([np.nan, 1.0]))
    with pytest.raises(TypeError, match="category_set"):
        goal_region(house, grid, 0, 7)
    assert generate_episodes(house, grid, 0, MP3D, "val") == []


def test_pictures_are_written(tmp_path):
    import matplotlib.image as mpimg

    from navfusion.sim.pictures import main

    assert main(["--seed", "100003", "--out", str(tmp_path), "--episode", "0"]) == 0
    for name in ("house_top_down_100003.png", "agent_view_100003.png"):
        img = mpimg.imread(tmp_path / name)
        assert img.shape[0] > 300 and img.shape[1] > 600
        assert img[..., :3].std() > 0.05  # not a blank canvas
