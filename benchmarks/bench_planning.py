"""Speed of the 2D semantic map and the FMM planner on one core (pytest-benchmark).

    OPENBLAS_NUM_THREADS=1 python -m pytest benchmarks/bench_planning.py --benchmark-only
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_planning.py     # a plain summary table

Groups:
  map-update  one SemanticMap2D.update at 160 x 120 (pixel stride 2, 21 categories) on frames
              rendered by ObjectNavWorld with oracle semantics, with and without semantics:
              the C++ update (`navfusion._mapping.update_map`) and its numpy reference
              (`update_numpy`, the peer, bit for bit the same map); target well under 0.5 ms
  planner     one FMMPlanner.act inside a closed loop (world -> map -> corner goals of the
              local window every 25 steps, or the target's cells once seen -> planner ->
              world), with the replanning rule and with a fresh FMM every step (the release);
              target well under 1 ms amortised
  fan-fill    the map's view-fan fill (an 80-ray fan over 160^2 cells): the C++ scanline fill
              (`navfusion.mapping.fill_fan`, used by update), its exact numpy reference
              (`fill_fan_numpy`, the peer) and OpenCV's fillPoly when installed (which also
              fills the cells the outline crosses; the map no longer uses it)
  fmm         one Fast Marching solve on a 240^2 grid (5 % blocked), navfusion's C++ solver
              (`navfusion.fmm`, the planner's default) and its peer scikit-fmm
  fmm-planner the solves a training-like loop asks for (the agent with random goals every 25
              steps, train houses, 1,500 steps; recorded once, then replayed through the C++
              solver with the planner's stop at the agent): ns per frozen cell
Each result's extra_info holds the per-step figure that matters, the replans per step and
what triggered them.
"""
from __future__ import annotations

import os
import time

import numpy as np
import pytest

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from navfusion.mapping import MapConfig, SemanticMap2D  # noqa: E402
from navfusion.planning import FMMPlanner  # noqa: E402
from navfusion.sim.world import ObjectNavWorld, WorldConfig  # noqa: E402

WIDTH, HEIGHT = 160, 120
CORNERS = ((0, 0), (0, 239), (239, 239), (239, 0))


class ExplorationLoop:
    """World, map and a simple goal rule, advanced one step per planner decision.

    The goal is a corner of the local window, changing every 25 steps, until the map shows the
    episode's target category (max probability > 0.85); then its cells, with STOP."""

    def __init__(self, planner: FMMPlanner, seed: int = 0):
        self.world = ObjectNavWorld(WorldConfig(width=WIDTH, height=HEIGHT, split="val"))
        self.map = SemanticMap2D(MapConfig(num_categories=21))
        self.planner = planner
        self.episode = seed
        self.map_seconds = 0.0
        self.steps = 0
        self.episodes_done = 0
        self.successes = 0
        self._start_episode()

    def _start_episode(self):
        self.obs = self.world.reset(seed=self.episode)
        self.map.reset()
        self.planner.reset()
        self.t = 0
        self.action = None

    def next_call(self):
        """Apply the previous action, update the map, return the planner's arguments."""
        if self.action is not None:
            self.obs, done, info = self.world.step(self.action)
            self.t += 1
            if done:
                self.episodes_done += 1
                self.successes += int(info["metrics"]["success"])
                self.episode += 1
                self._start_episode()
        obs = self.obs
        start = time.perf_counter()
        self.map.update(obs["depth"], obs["semantic"], obs["camera_pose"], obs["pose"])
        self.map_seconds += time.perf_counter() - start
        xy = obs["pose"][:2].astype(np.float64)
        found = self.map.category_cells(obs["target"], 0.85)
        if self.t % 25 == 0:
            corner = CORNERS[(self.t // 25 + self.episode) % 4]
            self.corner = np.array(corner) + self.map.local_origin(xy)
        goal = found if len(found) else self.corner
        return (self.map.traversable(), self.map.world_to_cell(xy), float(obs["pose"][2]), goal,
                len(found) > 0), {}

    def act(self, *args):
        self.action = self.planner.act(*args).action
        self.steps += 1


def record_frames(n: int = 150, seed: int = 1) -> list[tuple]:
    """Observations along an exploration run (the loop's own trajectory)."""
    loop = ExplorationLoop(FMMPlanner(), seed)
    frames = []
    for _ in range(n):
        args, _ = loop.next_call()
        o = loop.obs
        frames.append((o["depth"], o["semantic"], o["camera_pose"], o["pose"]))
        loop.act(*args)
    loop.world.close()
    return frames


@pytest.fixture(scope="module")
def frames():
    return record_frames()


@pytest.mark.parametrize("impl", ["cpp", "numpy"])
@pytest.mark.parametrize("semantics", [True, False], ids=["depth+semantic", "depth"])
@pytest.mark.benchmark(group="map-update")
def test_map_update(benchmark, frames, semantics, impl):
    smap = SemanticMap2D(MapConfig(num_categories=21))
    step = smap.update if impl == "cpp" else smap.update_numpy
    cycle = iter(range(10 ** 9))

    def update():
        depth, semantic, camera_pose, pose = frames[next(cycle) % len(frames)]
        step(depth, semantic if semantics else None, camera_pose, pose)

    benchmark.pedantic(update, rounds=3 * len(frames), iterations=1, warmup_rounds=5)
    benchmark.extra_info["us_per_update"] = benchmark.stats.stats.mean * 1e6


@pytest.mark.parametrize("backend", ["native", "skfmm"])
@pytest.mark.parametrize("replan", [True, False], ids=["replan-rule", "every-step"])
@pytest.mark.benchmark(group="planner")
def test_planner_step(benchmark, replan, backend):
    planner = FMMPlanner(replan=replan, fmm_backend=backend)
    loop = ExplorationLoop(planner, seed=0)
    benchmark.pedantic(loop.act, setup=loop.next_call, rounds=400, iterations=1)
    benchmark.extra_info["ms_per_step"] = benchmark.stats.stats.mean * 1e3
    benchmark.extra_info["replans_per_step"] = planner.stats["replans"] / max(1, loop.steps)
    benchmark.extra_info["replan_reasons"] = dict(planner.stats["replan_reasons"])
    loop.world.close()


@pytest.mark.parametrize("backend", ["native", "skfmm"])
@pytest.mark.benchmark(group="fmm")
def test_fmm_240(benchmark, backend):
    from navfusion import fmm

    rng = np.random.default_rng(0)
    free = rng.random((240, 240)) > 0.05
    source = np.zeros_like(free)
    source[120, 120] = free[120, 120] = True
    benchmark(fmm.distance, free, source, backend=backend)
    benchmark.extra_info["ms"] = benchmark.stats.stats.mean * 1e3


@pytest.fixture(scope="module")
def planner_solves():
    """(domain, sources, band, stop cell, stop margin) of every native solve of a 1,500-step
    training-like loop (`bench_collect.peer_steps_per_s` at paper sizes)."""
    import navfusion.fmm as fmm_module
    from bench_collect import env_config, peer_steps_per_s

    solves, original = [], fmm_module.distance

    def record(domain, sources, band=None, backend="native", order=2, stop_at=None, stop_margin=0.0):
        if backend == "native":
            stop = -1 if stop_at is None else int(stop_at[0]) * domain.shape[1] + int(stop_at[1])
            solves.append((domain.view(np.uint8).copy(), sources.view(np.uint8).copy(),
                           0.0 if band is None else float(band), stop, float(stop_margin)))
        return original(domain, sources, band, backend, order, stop_at, stop_margin)

    fmm_module.distance = record
    try:
        peer_steps_per_s(env_config(4096, 240, split="train"), 1500)
    finally:
        fmm_module.distance = original
    return solves


@pytest.mark.benchmark(group="fmm-planner")
def test_fmm_planner_solves(benchmark, planner_solves):
    from navfusion import _fmm

    def replay():
        return sum(_fmm.distance(d, s, band, 2, stop, margin)[1] for d, s, band, stop, margin in planner_solves)

    frozen = replay()
    benchmark.pedantic(replay, rounds=5, iterations=1, warmup_rounds=1)
    benchmark.extra_info["solves"] = len(planner_solves)
    benchmark.extra_info["ms_per_solve"] = benchmark.stats.stats.mean * 1e3 / len(planner_solves)
    benchmark.extra_info["ns_per_frozen_cell"] = benchmark.stats.stats.mean * 1e9 / frozen


@pytest.mark.parametrize("impl", ["cpp", "numpy", "opencv"])
@pytest.mark.benchmark(group="fan-fill")
def test_fan_fill(benchmark, impl):
    from navfusion.mapping import fill_fan, fill_fan_numpy

    angles = 0.3 + np.linspace(0.69, -0.69, 80)
    directions = np.stack([np.sin(angles), np.cos(angles)], axis=1)
    ranges = 60 + 20 * np.sin(np.arange(80) / 5)
    apex = np.array([80.3, 80.6])
    mask = np.zeros((160, 160), np.uint8)
    if impl == "opencv":
        cv2 = pytest.importorskip("cv2")
        poly = np.concatenate([apex[None], apex + ranges[:, None] * directions])
        pts = np.round(poly[:, ::-1] * 16.0).astype(np.int32)
        benchmark(cv2.fillPoly, mask, [pts], 1, lineType=cv2.LINE_8, shift=4)
    else:
        benchmark(fill_fan if impl == "cpp" else fill_fan_numpy, mask, apex, directions, ranges)
    benchmark.extra_info["us"] = benchmark.stats.stats.mean * 1e6


def main(steps: int = 1500) -> None:
    """Run the closed loop with both planner settings and print one table."""
    rows = []
    for replan in (True, False):
        planner = FMMPlanner(replan=replan)  # the native FMM
        loop = ExplorationLoop(planner, seed=0)
        planner_seconds = 0.0
        for _ in range(steps):
            args, _ = loop.next_call()
            start = time.perf_counter()
            loop.act(*args)
            planner_seconds += time.perf_counter() - start
        loop.world.close()
        rows.append((("replan rule" if replan else "every step"), loop.map_seconds / steps * 1e6,
                     planner_seconds / steps * 1e3, planner.stats["fmm_seconds"] / steps * 1e3,
                     planner.stats["replans"] / steps, loop.episodes_done, loop.successes,
                     planner.stats["replan_reasons"]))
    print(f"{'planner':<12} {'map us/step':>11} {'plan ms/step':>12} {'fmm ms/step':>11} "
          f"{'replans/step':>12} {'episodes':>8} {'success':>7}  replan triggers")
    for name, map_us, plan_ms, fmm_ms, rate, episodes, wins, reasons in rows:
        print(f"{name:<12} {map_us:>11.0f} {plan_ms:>12.2f} {fmm_ms:>11.2f} {rate:>12.2f} "
              f"{episodes:>8d} {wins:>7d}  {reasons}")


if __name__ == "__main__":
    main()
