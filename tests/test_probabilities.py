"""IndexedProbabilities: the predictor's table + index form gives the dense image's values,
and the fusion core and the 2D map read it to the same result, bit for bit."""
import numpy as np
import pytest

from navfusion.camera import Intrinsics
from navfusion.fusion import PointMap
from navfusion.mapping import MapConfig, SemanticMap2D
from navfusion.probabilities import IndexedProbabilities
from navfusion.sim.world import ObjectNavWorld, WorldConfig

M = 21


def walk(predictor: str, n: int = 40, seed: int = 0):
    """(dense obs, indexed obs) pairs of one random walk, rendered once per format."""
    out = {}
    for fmt in ("dense", "indexed"):
        world = ObjectNavWorld(WorldConfig(width=80, height=60, split="val", predictor=predictor,
                                           semantic_format=fmt))
        rng = np.random.default_rng(seed)
        obs = world.reset(seed=seed)
        frames = []
        for _ in range(n):
            frames.append(obs)
            obs, done, _ = world.step(int(rng.choice([1, 1, 1, 2, 3])))
            if done:
                obs = world.reset(seed=seed + 1)
        world.close()
        out[fmt] = frames
    return list(zip(out["dense"], out["indexed"]))


@pytest.fixture(scope="module", params=["noisy", "oracle"])
def frames(request):
    return walk(request.param)


def test_indexed_observation_has_the_dense_values(frames):
    for dense, indexed in frames:
        sem = indexed["semantic"]
        assert isinstance(sem, IndexedProbabilities) and isinstance(dense["semantic"], np.ndarray)
        assert sem.shape == dense["semantic"].shape and sem.dtype == np.float32
        np.testing.assert_array_equal(sem.dense(), dense["semantic"])
        np.testing.assert_array_equal(np.asarray(sem), dense["semantic"])
        assert len(sem.table) < sem.index.size  # far fewer rows than pixels


@pytest.mark.parametrize("kwargs", [{}, {"pixel_stride": 1, "category_min_prob": 0.4}])
def test_map_update_reads_indexed_semantics_bit_for_bit(frames, kwargs):
    cfg = MapConfig(num_categories=M, **kwargs)
    a, b = SemanticMap2D(cfg), SemanticMap2D(cfg)
    for dense, indexed in frames:
        ua = a.update(dense["depth"], dense["semantic"], dense["camera_pose"], dense["pose"])
        ub = b.update(indexed["depth"], indexed["semantic"], indexed["camera_pose"], indexed["pose"])
        assert ua == ub
    assert np.array_equal(a.full, b.full) and np.array_equal(a.traversable(), b.traversable())
    assert np.array_equal(a._category_max, b._category_max)
    # The numpy reference takes the indexed form too.
    c = SemanticMap2D(cfg)
    for _, indexed in frames:
        c.update_numpy(indexed["depth"], indexed["semantic"], indexed["camera_pose"], indexed["pose"])
    assert np.array_equal(a.full, c.full)


def test_integrate_depth_reads_indexed_semantics_bit_for_bit(frames):
    intr = Intrinsics.from_hfov(80, 60, 79.0)
    a, b = PointMap(M + 1), PointMap(M + 1)
    for k, (dense, indexed) in enumerate(frames):
        sa = a.integrate_depth(dense["depth"], dense["semantic"], intr, dense["camera_pose"], 128, seed=k)
        sb = b.integrate_depth(indexed["depth"], indexed["semantic"], intr, indexed["camera_pose"], 128, seed=k)
        assert sa == sb
    assert len(a) > 0
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.probs, b.probs)


def _one_frame():
    depth = np.full((6, 8), 2.0, np.float32)
    table = np.full((3, M + 1), 1.0 / (M + 1), np.float32)
    index = np.zeros((6, 8), np.int64)
    return depth, table, index


def test_bad_index_raises_and_changes_nothing():
    from navfusion.camera import camera_to_world

    depth, table, index = _one_frame()
    T = camera_to_world(0.0, 0.0, 0.0, 0.88)
    intr = Intrinsics.from_hfov(8, 6, 79.0)
    smap = SemanticMap2D(MapConfig(num_categories=M, pixel_stride=1))
    pm = PointMap(M + 1)
    smap.update(depth, IndexedProbabilities(table, index), T, (0, 0, 0))
    pm.integrate_depth(depth, IndexedProbabilities(table, index), intr, T, 10, seed=0)
    before = (smap.full.copy(), len(pm), pm.positions.copy())
    for bad in (3, -1):
        wrong = index.copy()
        wrong[2, 3] = bad
        probs = IndexedProbabilities(table, wrong)
        with pytest.raises(ValueError, match="index"):
            smap.update(depth, probs, camera_to_world(0.5, 0.0, 0.3, 0.88), (0.5, 0, 0.3))
        wrong[:] = bad  # every pixel, so the drawn ones hit it
        with pytest.raises(ValueError, match="index"):
            pm.integrate_depth(depth * 1.5, IndexedProbabilities(table, wrong), intr, T, 10, seed=1)
        with pytest.raises(IndexError):
            IndexedProbabilities(table, wrong).dense()
    assert np.array_equal(before[0], smap.full) and before[1] == len(pm)
    np.testing.assert_array_equal(before[2], pm.positions)


def test_bad_tables_and_shapes_raise():
    depth, table, index = _one_frame()
    with pytest.raises(ValueError, match="table"):
        IndexedProbabilities(table.astype(np.float64), index)
    with pytest.raises(ValueError, match="table"):
        IndexedProbabilities(np.asfortranarray(np.ones((4, 3), np.float32)), index[:4, :3])
    with pytest.raises(ValueError, match="index"):
        IndexedProbabilities(table, index.astype(np.int32))
    with pytest.raises(TypeError):
        IndexedProbabilities(table.tolist(), index)
    with pytest.raises(ValueError, match="copy"):  # numpy 2: no view without a copy
        np.array(IndexedProbabilities(table, index), copy=False)
    smap = SemanticMap2D(MapConfig(num_categories=M))
    from navfusion.camera import camera_to_world

    with pytest.raises(ValueError, match="shape"):
        smap.update(depth, IndexedProbabilities(np.ascontiguousarray(table[:, :M]), index), camera_to_world(0, 0, 0, 0.88), (0, 0, 0))
    with pytest.raises(ValueError, match="shape"):
        PointMap(M + 1).integrate_depth(depth[:, :4], IndexedProbabilities(table, index),
                                        Intrinsics.from_hfov(8, 6, 79.0), np.eye(4), 5, seed=0)
    with pytest.raises(ValueError, match="semantic_format"):
        WorldConfig(semantic_format="sparse")
