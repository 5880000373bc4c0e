"""Tests of navfusion.sim.world: config validation, the episode schedule and determinism,
observations and their frames, STOP / max_steps and metrics, noise switches, BatchWorld."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from navfusion.camera import backproject, camera_to_world
from navfusion.sim.motion import Action
from navfusion.sim.world import BatchWorld, ObjectNavWorld, WorldConfig

SMALL = dict(width=64, height=48, split="val", episodes_per_house=3)


@pytest.fixture(scope="module")
def world():
    w = ObjectNavWorld(WorldConfig(**SMALL))
    yield w
    w.close()


def walk(world, n, seed=0, actions=(1, 1, 2, 3)):
    """Yield (obs, done, info) of n random non-STOP actions, one at a time (the world's
    state is that of the step just yielded)."""
    rng = np.random.default_rng(seed)
    for a in rng.choice(actions, size=n):
        yield world.step(int(a))


@pytest.mark.parametrize("bad, match", [
    (dict(split="dev"), "split"), (dict(category_set="coco"), "category set"),
    (dict(width=0), "width"), (dict(height=-3), "height"), (dict(renderer="optix"), "renderer"),
    (dict(predictor="rednet"), "predictor"), (dict(depth_noise="kinect"), "depth_noise"),
    (dict(success_mode="near"), "success_mode"), (dict(controller="pid"), "controller"),
    (dict(max_steps=0), "max_steps"), (dict(episodes_per_house=0), "episodes_per_house"),
    (dict(hfov_deg=180.0), "hfov_deg"), (dict(camera_height=float("nan")), "camera_height"),
    (dict(min_depth=6.0), "min_depth < max_depth"), (dict(actuation_noise=-1.0), "actuation_noise"),
    (dict(pose_noise=True), "needs actuation_noise"), (dict(seed=-1), "seed"),
    (dict(predictor_kwargs={"temperature": 2.0}), "oracle"), (dict(width=64.5), "width"),
])
def test_config_validation(bad, match):
    with pytest.raises(ValueError, match=match):
        WorldConfig(**bad)


def test_config_from_dict():
    c = WorldConfig.from_dict({"width": 160, "height": 120, "renderer": "pybullet"})
    assert (c.width, c.height, c.renderer, c.hfov_deg, c.max_steps) == (160, 120, "pybullet", 79.0, 500)
    with pytest.raises(ValueError, match="unknown WorldConfig keys \\['widht'\\]"):
        WorldConfig.from_dict({"widht": 160})


def test_observation_layout(world):
    obs = world.reset(seed=0)
    M = world.category_set.num_categories
    assert obs["rgb"].shape == (48, 64, 3) and obs["rgb"].dtype == np.uint8
    assert obs["depth"].shape == (48, 64) and obs["depth"].dtype == np.float32
    assert obs["semantic"].shape == (48, 64, M + 1) and obs["semantic"].dtype == np.float32
    np.testing.assert_allclose(obs["semantic"].sum(-1), 1.0, atol=1e-5)
    assert obs["pose"].dtype == np.float32 and obs["pose"].shape == (3,)
    np.testing.assert_array_equal(obs["pose"], 0.0)  # the episode starts at the origin
    assert obs["camera_pose"].shape == (4, 4) and obs["camera_pose"].dtype == np.float32
    assert obs["target"] == world.episode.target_category and obs["step"] == 0
    valid = obs["depth"] > 0
    assert valid.any() and np.all((obs["depth"][valid] >= 0.5) & (obs["depth"][valid] <= 5.0))
    assert world.grid.is_navigable(world.true_pose[:2])


def test_reset_seed_is_deterministic(world):
    a = world.reset(seed=1)
    list(walk(world, 5))
    a_after = world.step(Action.MOVE_FORWARD)[0]
    episode = world.episode
    fresh = ObjectNavWorld(WorldConfig(**SMALL))
    b = fresh.reset(seed=1)
    list(walk(fresh, 5))
    b_after = fresh.step(Action.MOVE_FORWARD)[0]
    assert fresh.episode == episode
    for key in ("rgb", "depth", "semantic", "pose", "camera_pose"):
        np.testing.assert_array_equal(a[key], b[key])
        np.testing.assert_array_equal(a_after[key], b_after[key])
    # reset(episode=...) of the same episode plays it the same way
    c = fresh.reset(episode=episode)
    np.testing.assert_array_equal(c["rgb"], a["rgb"])
    assert world.reset(seed=2)["target"] is not None and world.episode != episode
    fresh.close()


def test_schedule_moves_to_the_next_house(world):
    world.reset(seed=0)
    first = world.house.seed
    world.reset()  # entry 1
    assert world.house.seed == first
    world.reset(seed=2)
    assert world.house.seed == first
    ids = {world.episode.episode_id}
    world.reset()  # entry 3 = house 1 (episodes_per_house = 3)
    assert world.house.seed != first and world.episode.episode_id not in ids


def test_pose_is_relative_to_the_start(world):
    world.reset(seed=0)
    start = world.start_pose
    for obs, done, info in walk(world, 30, seed=3):
        rel = obs["pose"].astype(np.float64)
        x, y, h = world.true_pose
        c, s = math.cos(start[2]), math.sin(start[2])
        dx, dy = x - start[0], y - start[1]
        np.testing.assert_allclose(rel[:2], [c * dx + s * dy, -s * dx + c * dy], atol=1e-5)
        assert math.remainder(rel[2] - (h - start[2]), 2 * math.pi) == pytest.approx(0.0, abs=1e-5)
    # one turn left from a fresh start: heading +30°
    world.reset(seed=0)
    assert world.step(Action.TURN_LEFT)[0]["pose"][2] == pytest.approx(math.radians(30), abs=1e-6)


def test_camera_pose_backprojects_into_the_episode_frame(world):
    world.reset(seed=0)
    obs = list(walk(world, 6, seed=4))[-1][0]
    # points from the agent's camera_pose, mapped to the world, equal points from the true pose
    episode_points = backproject(obs["depth"], world.intrinsics, obs["camera_pose"].astype(np.float64))
    world_points = episode_points @ world.episode_to_world[:3, :3].T + world.episode_to_world[:3, 3]
    x, y, h = world.true_pose
    direct = backproject(obs["depth"], world.intrinsics, camera_to_world(x, y, h, 0.88))
    valid = obs["depth"] > 0
    np.testing.assert_allclose(world_points[valid], direct[valid], atol=1e-4)


def test_stop_in_the_goal_region_succeeds(world):
    world.reset(seed=0)
    goal = world.goal
    rows, cols = np.nonzero(goal.success_mask)
    inside = world.grid.cell_to_world(rows[:1], cols[:1])[0]
    episode = dataclasses.replace(world.episode, episode_id="at_goal", start_position=(float(inside[0]), float(inside[1])),
                                  geodesic_distance=0.0, euclidean_distance=0.0)
    world.reset(episode=episode)
    obs, done, info = world.step(Action.STOP)
    assert done and info["metrics"]["success"] == 1.0 and info["metrics"]["spl"] == 1.0
    assert info["metrics"]["dts"] == 0.0 and obs["step"] == 1
    with pytest.raises(RuntimeError, match="reset"):
        world.step(Action.MOVE_FORWARD)


def test_stop_away_from_the_goal_fails(world):
    world.reset(seed=0)
    assert world.episode.geodesic_distance >= 1.5  # episodes never start in the region
    obs, done, info = world.step(Action.STOP)
    m = info["metrics"]
    assert done and m["success"] == 0.0 and m["spl"] == 0.0
    assert m["dts"] == pytest.approx(world.episode.geodesic_distance, abs=0.06)
    assert m["path_length"] == 0.0


def test_max_steps_ends_unsuccessfully():
    w = ObjectNavWorld(WorldConfig(**dict(SMALL, max_steps=4)))
    w.reset(seed=0)
    results = list(walk(w, 4, seed=1))
    assert [d for _, d, _ in results] == [False, False, False, True]
    m = results[-1][2]["metrics"]
    assert m["success"] == 0.0 and "metrics" not in results[0][2]
    assert m["path_length"] >= 0 and m["shortest_path"] == pytest.approx(w.episode.geodesic_distance)
    w.close()


def test_invalid_action_leaves_state_unchanged(world):
    world.reset(seed=0)
    list(walk(world, 3))
    pose, step = world.true_pose, world.step(Action.TURN_LEFT)[0]["step"]
    for bad in (4, -1, 1.5, "left"):
        with pytest.raises((ValueError, TypeError)):
            world.step(bad)
    np.testing.assert_array_equal(world.true_pose[:2], pose[:2])
    assert world.step(Action.TURN_RIGHT)[0]["step"] == step + 1


def test_path_length_and_collisions(world):
    world.reset(seed=0)
    total, collided = 0.0, 0
    prev = world.true_pose
    for obs, done, info in walk(world, 80, seed=5, actions=(1, 1, 1, 2)):
        now = world.true_pose
        total += math.hypot(*(now[:2] - prev[:2]))
        collided += info["collided"]
        assert world.grid.is_navigable(now[:2])
        prev = now
    m = world.step(Action.STOP)[2]["metrics"]
    assert m["path_length"] == pytest.approx(total)
    assert collided > 0  # 80 mostly-forward steps in a house do hit walls


def test_depth_noise_changes_depth_not_semantics():
    clean = ObjectNavWorld(WorldConfig(**SMALL))
    noisy = ObjectNavWorld(WorldConfig(**dict(SMALL, depth_noise="redwood")))
    a, b = clean.reset(seed=0), noisy.reset(seed=0)
    np.testing.assert_array_equal(a["rgb"], b["rgb"])
    np.testing.assert_array_equal(a["semantic"], b["semantic"])
    assert not np.array_equal(a["depth"], b["depth"])
    assert np.all(b["depth"][a["depth"] == 0] == 0)
    both = (a["depth"] > 0) & (b["depth"] > 0)
    assert np.median(np.abs(a["depth"] - b["depth"])[both]) < 0.1
    clean.close()
    noisy.close()


def test_pose_noise_drifts_and_actuation_noise_alone_does_not():
    base = dict(SMALL, actuation_noise=1.0)
    for pose_noise in (False, True):
        w = ObjectNavWorld(WorldConfig(**base, pose_noise=pose_noise))
        w.reset(seed=0)
        start = w.start_pose
        errors = []
        for obs, done, info in walk(w, 40, seed=6):
            x, y, h = w.true_pose
            c, s = math.cos(start[2]), math.sin(start[2])
            true_rel = np.array([c * (x - start[0]) + s * (y - start[1]), -s * (x - start[0]) + c * (y - start[1])])
            errors.append(np.hypot(*(obs["pose"][:2] - true_rel)))
        if pose_noise:
            assert errors[-1] > 0.05  # odometry drifted
        else:
            assert max(errors) < 1e-5  # GPS + compass: the true pose
        w.close()


def test_pybullet_world_matches_embree_world():
    pytest.importorskip("pybullet")
    e = ObjectNavWorld(WorldConfig(**SMALL))
    p = ObjectNavWorld(WorldConfig(**dict(SMALL, renderer="pybullet")))
    a, b = e.reset(seed=0), p.reset(seed=0)
    valid = (a["depth"] > 0) & (b["depth"] > 0)
    assert np.mean(np.abs(a["depth"] - b["depth"])[valid] < 0.02) > 0.95
    assert np.mean(a["semantic"].argmax(-1) == b["semantic"].argmax(-1)) > 0.95
    e.close()
    p.close()


def test_batch_world():
    batch = BatchWorld(WorldConfig(**dict(SMALL, max_steps=3)), 2, auto_reset=True)
    obs = batch.reset(seeds=[0, 0])
    assert len(obs) == 2
    houses = [w.house.seed for w in batch.worlds]
    assert houses[0] != houses[1]  # worlds play disjoint houses
    with pytest.raises(ValueError, match="one action per world"):
        batch.step([1])
    with pytest.raises(ValueError, match="unknown action"):
        batch.step([1, 7])
    assert all(o["step"] == 0 for o in obs)  # the refused step moved nothing
    for _ in range(2):
        obs, dones, infos = batch.step([1, 2])
        assert dones == [False, False]
    obs, dones, infos = batch.step([1, 2])
    assert dones == [True, True]
    for o, info in zip(obs, infos):
        assert o["step"] == 0 and info["final_obs"]["step"] == 3 and "metrics" in info
    with pytest.raises(ValueError, match="num_worlds"):
        BatchWorld(WorldConfig(**SMALL), 0)
    batch.close()


def test_properties_need_an_episode():
    w = ObjectNavWorld(WorldConfig(**SMALL))
    with pytest.raises(RuntimeError, match="reset"):
        w.true_pose
    with pytest.raises(RuntimeError, match="reset"):
        w.step(Action.MOVE_FORWARD)
    with pytest.raises(ValueError, match="seed"):
        w.reset(seed=-2)
    with pytest.raises(TypeError, match="WorldConfig"):
        ObjectNavWorld({"width": 64})


def test_motion_lookup_agrees_with_the_navgrid(world):
    world.reset(seed=0)
    grid, motion = world.grid, world._cache.motion
    rng = np.random.default_rng(0)
    lo = grid.origin - 0.3
    hi = grid.origin + np.array(grid.shape[::-1]) * grid.cell_size + 0.3
    points = rng.uniform(lo, hi, size=(3000, 2))
    expected = grid.is_navigable(points)
    assert expected.any() and not expected.all()
    np.testing.assert_array_equal([motion.is_free(x, y) for x, y in points], expected)


def test_given_episodes_are_played_in_order(world):
    world.reset(seed=0)
    first = world.episode
    world.reset(seed=1)
    second = world.episode
    w = ObjectNavWorld(WorldConfig(**SMALL), episodes=[second, first])
    w.reset()
    assert w.episode == second
    w.reset()
    assert w.episode == first
    assert w.reset(seed=2) is not None and w.episode == second  # entry 2 = episodes[0]
    other = dataclasses.replace(first, category_set="gibson6")
    with pytest.raises(ValueError, match="category set 'gibson6'"):
        ObjectNavWorld(WorldConfig(**SMALL), episodes=[other])
    with pytest.raises(ValueError, match="category set"):
        w.reset(episode=other)
    with pytest.raises(ValueError, match="not both"):
        w.reset(seed=0, episode=first)
    w.close()


def test_noisy_predictor_world():
    oracle = ObjectNavWorld(WorldConfig(**SMALL))
    noisy = ObjectNavWorld(WorldConfig(**dict(SMALL, predictor="noisy")))
    a, b = oracle.reset(seed=0), noisy.reset(seed=0)
    np.testing.assert_allclose(b["semantic"].sum(-1), 1.0, atol=1e-4)
    assert not np.array_equal(a["semantic"], b["semantic"])
    np.testing.assert_array_equal(b["semantic"], noisy.reset(seed=0)["semantic"])  # seeded
    oracle.close()
    noisy.close()


def test_schedule_wraps_around_the_split():
    from navfusion.sim.houses import SPLITS

    w = ObjectNavWorld(WorldConfig(**dict(SMALL, episodes_per_house=1)))
    w.reset(seed=len(SPLITS["val"]))  # one past the last val house: house 0 again
    wrapped = w.house.seed
    w.reset(seed=0)
    assert w.house.seed == wrapped
    w.close()


def test_a_house_computes_its_goal_regions_once(monkeypatch):
    # generate_episodes hands its regions to the house cache: no episode computes one again
    import navfusion.sim.episodes as episodes

    w = ObjectNavWorld(WorldConfig(split="train", width=64, height=48, episodes_per_house=10))
    w.reset(seed=0)

    def again(*args, **kwargs):
        raise AssertionError("a goal region was computed again")

    monkeypatch.setattr(episodes, "goal_region", again)
    for k in range(1, 10):
        w.reset(seed=k)
    w.close()


def test_rgb_false_drops_only_the_colour_image():
    a = ObjectNavWorld(WorldConfig(**SMALL)).reset(seed=0)
    b = ObjectNavWorld(WorldConfig(**dict(SMALL, rgb=False))).reset(seed=0)
    assert a["rgb"] is not None and b["rgb"] is None
    for key in ("depth", "semantic", "pose", "camera_pose"):
        np.testing.assert_array_equal(a[key], b[key])
    with pytest.raises(TypeError, match="rgb"):
        WorldConfig(rgb="no")
