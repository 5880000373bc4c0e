"""Speed of the low-level world on one core (pytest-benchmark).

    OPENBLAS_NUM_THREADS=1 python -m pytest benchmarks/bench_world.py --benchmark-only

Groups:
  world-step    one ObjectNavWorld.step at 160 x 120 with depth + oracle semantics (render +
                motion + predictor), per renderer; target >= 300 steps/s
  render        one frame of the renderer alone, per renderer, on the same poses (Embree ray
                casting is the peer of the C++ rasteriser)
  predictor     NoisyPredictor.predict on the rasteriser's frames along a walk (M = 21);
                target well under 1 ms a frame
  noise         the depth noise models on one 160 x 120 frame
  generation    a house + its NavGrid + 50 episodes; target <= 2 s
Each result's extra_info holds the rate in the unit that matters (steps/s, frames/s).
"""
from __future__ import annotations

import itertools
import os

import numpy as np
import pytest

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from navfusion.camera import Intrinsics, camera_to_world  # noqa: E402
from navfusion.sim.categories import get_category_set  # noqa: E402
from navfusion.sim.motion import Action  # noqa: E402
from navfusion.sim.world import ObjectNavWorld, WorldConfig  # noqa: E402

WIDTH, HEIGHT = 160, 120
RENDERERS = ["raster", "embree", "pybullet"]


def _actions(seed: int = 0, n: int = 4096) -> itertools.cycle:
    # A random walk without STOP: forward twice as often as either turn.
    rng = np.random.default_rng(seed)
    return itertools.cycle(rng.choice([Action.MOVE_FORWARD, Action.MOVE_FORWARD, Action.TURN_LEFT,
                                       Action.TURN_RIGHT], size=n).tolist())


def _world(renderer: str) -> ObjectNavWorld:
    config = WorldConfig(width=WIDTH, height=HEIGHT, renderer=renderer, max_steps=10 ** 9, split="val")
    world = ObjectNavWorld(config)
    world.reset(seed=0)
    return world


@pytest.mark.parametrize("renderer", RENDERERS)
@pytest.mark.benchmark(group="world-step")
def test_world_step(benchmark, renderer):
    if renderer == "pybullet":
        pytest.importorskip("pybullet")
    world = _world(renderer)
    actions = _actions()

    def step():
        world.step(next(actions))

    benchmark.pedantic(step, rounds=600, iterations=1, warmup_rounds=20)
    benchmark.extra_info["steps_per_s"] = 1.0 / benchmark.stats.stats.mean
    world.close()


def _poses(world: ObjectNavWorld, n: int = 200) -> list[np.ndarray]:
    """Camera poses along a random walk in the world's house."""
    poses, actions = [], _actions(1)
    for _ in range(n):
        world.step(next(actions))
        x, y, h = world.true_pose
        poses.append(camera_to_world(x, y, h, world.config.camera_height))
    return poses


@pytest.mark.parametrize("renderer", RENDERERS)
@pytest.mark.benchmark(group="render")
def test_render(benchmark, renderer):
    if renderer == "pybullet":
        pytest.importorskip("pybullet")
    from navfusion.sim.render import make_renderer

    world = _world("embree")
    poses = itertools.cycle(_poses(world))
    r = make_renderer(renderer, world.house, Intrinsics.from_hfov(WIDTH, HEIGHT, 79.0),
                      get_category_set("mp3d21"))
    benchmark.pedantic(lambda: r.render(next(poses)), rounds=600, iterations=1, warmup_rounds=20)
    benchmark.extra_info["frames_per_s"] = 1.0 / benchmark.stats.stats.mean
    benchmark.extra_info["triangles"] = int(len(world.house.mesh.faces))
    r.close()
    world.close()


@pytest.mark.benchmark(group="render")
def test_render_raster_without_colour(benchmark):
    """The rasteriser with rgb=False (training worlds: WorldConfig.rgb=False)."""
    from navfusion.sim.render import make_renderer

    world = _world("embree")
    poses = itertools.cycle(_poses(world))
    r = make_renderer("raster", world.house, Intrinsics.from_hfov(WIDTH, HEIGHT, 79.0), get_category_set("mp3d21"))
    benchmark.pedantic(lambda: r.render(next(poses), rgb=False), rounds=600, iterations=1, warmup_rounds=20)
    benchmark.extra_info["frames_per_s"] = 1.0 / benchmark.stats.stats.mean
    world.close()


@pytest.mark.parametrize("form", ["dense", "indexed"])
@pytest.mark.benchmark(group="predictor")
def test_noisy_predictor(benchmark, form):
    from navfusion.sim.predictor import NoisyPredictor
    from navfusion.sim.render import make_renderer

    world = _world("raster")
    category_set = get_category_set("mp3d21")
    r = make_renderer("raster", world.house, Intrinsics.from_hfov(WIDTH, HEIGHT, 79.0), category_set)
    frames = itertools.cycle([r.render(p) for p in _poses(world)])
    predictor, rng = NoisyPredictor(category_set), np.random.default_rng(0)
    predict = predictor.predict if form == "dense" else predictor.predict_indexed
    benchmark.pedantic(lambda: predict(next(frames), rng), rounds=600, iterations=1, warmup_rounds=20)
    benchmark.extra_info["frames_per_s"] = 1.0 / benchmark.stats.stats.mean
    r.close()
    world.close()


@pytest.mark.parametrize("model", ["gaussian", "redwood"])
@pytest.mark.benchmark(group="noise")
def test_depth_noise(benchmark, model):
    from navfusion.sim.noise import make_depth_noise

    noise = make_depth_noise(model)
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 5.0, (HEIGHT, WIDTH)).astype(np.float32)
    benchmark.pedantic(lambda: noise(depth, rng), rounds=500, iterations=1, warmup_rounds=10)
    benchmark.extra_info["frames_per_s"] = 1.0 / benchmark.stats.stats.mean


@pytest.mark.benchmark(group="generation")
def test_generate_house_grid_episodes(benchmark):
    from navfusion.sim.episodes import generate_episodes
    from navfusion.sim.houses import generate_house, house_seed
    from navfusion.sim.navgrid import build_navgrid

    category_set = get_category_set("mp3d21")
    indices = itertools.count()

    def generate():
        i = next(indices)
        house = generate_house(house_seed("train", i))
        grid = build_navgrid(house)
        episodes = generate_episodes(house, grid, 50, category_set, "train", i)
        assert len(episodes) > 0
        return house

    benchmark.pedantic(generate, rounds=5, iterations=1)
    benchmark.extra_info["seconds"] = benchmark.stats.stats.mean
