"""Semantic predictors: output contract, oracle exactness, determinism, and the error
structure the noisy model promises (measured on synthetic frames)."""

import numpy as np
import pytest
from scipy import ndimage

import navfusion.sim.predictor as predictor_module
from navfusion.camera import Intrinsics
from navfusion.sim.calibrate_predictor import (PixelCalibration, SyntheticObject, fuse_max,
                                               identification_scores, random_synthetic_frame,
                                               synthetic_frame, truth_labels)
from navfusion.sim.categories import get_category_set
from navfusion.sim.predictor import SMALL_KINDS, NoisyPredictor, OraclePredictor, make_predictor
from navfusion.sim.render import Frame

MP3D = get_category_set("mp3d21")
GIBSON = get_category_set("gibson6")
INTR = Intrinsics.from_hfov(160, 120, 79.0)


def _row(category_set, kinds, depth_m, yaw_rad=0.0, first_id=0):
    """A frame with one object per kind side by side at `depth_m`."""
    n = len(kinds)
    half = depth_m * INTR.width / 2 / INTR.fx
    width = 2 * half / n
    objs = [SyntheticObject(first_id + i, category_set.index(k), depth_m, -half + (i + 0.5) * width,
                            0.8 * width, 1.0, yaw_rad) for i, k in enumerate(kinds)]
    return synthetic_frame(objs, INTR)


def _pixel_accuracy(pred, frames, category_set, draws=4, seed=0):
    """Per goal category: share of its pixels whose argmax is right, over frames x draws."""
    rng = np.random.default_rng(seed)
    cal = PixelCalibration(category_set)
    for f in frames:
        t = truth_labels(f, category_set)
        for _ in range(draws):
            cal.update(pred.predict(f, rng), t)
    return {r["name"]: r["recall"] for r in cal.per_category()[:-1]}


@pytest.mark.parametrize("category_set", [MP3D, GIBSON], ids=lambda c: c.name)
@pytest.mark.parametrize("size", [(160, 120), (128, 128), (7, 5), (641, 479)])
def test_output_contract(category_set, size):
    intr = Intrinsics.from_hfov(*size, 79.0)
    frame = random_synthetic_frame(np.random.default_rng(1), category_set, intr, n_objects=5)
    for pred in (NoisyPredictor(category_set), OraclePredictor(category_set)):
        out = pred.predict(frame, np.random.default_rng(0))
        assert out.shape == (size[1], size[0], category_set.num_categories + 1)
        assert out.dtype == np.float32
        assert np.all(np.isfinite(out)) and out.min() >= 0.0
        np.testing.assert_allclose(out.sum(axis=-1), 1.0, atol=2e-6)


@pytest.mark.parametrize("category_set", [MP3D, GIBSON], ids=lambda c: c.name)
def test_oracle_is_one_hot_ground_truth(category_set):
    frame = random_synthetic_frame(np.random.default_rng(2), category_set, INTR, n_objects=8)
    out = OraclePredictor(category_set).predict(frame)
    M = category_set.num_categories
    expected = np.eye(M + 1, dtype=np.float32)[truth_labels(frame, category_set)]
    assert np.array_equal(out, expected)


def test_noisy_is_deterministic_and_varies_between_views():
    frame = random_synthetic_frame(np.random.default_rng(3), MP3D, INTR)
    pred = NoisyPredictor(MP3D, seed=4)
    a = pred.predict(frame, np.random.default_rng(7))
    b = NoisyPredictor(MP3D, seed=4).predict(frame, np.random.default_rng(7))
    assert np.array_equal(a, b)
    rng = np.random.default_rng(7)
    first = pred.predict(frame, rng)
    second = pred.predict(frame, rng)  # the next view of the very same scene
    assert np.array_equal(first, a) and not np.array_equal(first, second)
    # Predictor seeds change the persistent per-instance traits, hence the output.
    assert not np.array_equal(a, NoisyPredictor(MP3D, seed=5).predict(frame, np.random.default_rng(7)))


def test_beliefs_change_from_view_to_view_per_instance():
    frame = _row(MP3D, ["chair", "cabinet", "cushion", "table", "sofa", "plant"], 3.8)
    pred = NoisyPredictor(MP3D)
    rng = np.random.default_rng(0)
    labels = np.empty((40, 6), dtype=int)
    for v in range(40):
        lab = pred.predict(frame, rng).argmax(-1)
        labels[v] = [np.bincount(lab[frame.instance == i], minlength=22).argmax() for i in range(6)]
    truth = [MP3D.index(k) for k in ["chair", "cabinet", "cushion", "table", "sofa", "plant"]]
    right = (labels == truth).mean(axis=0)
    # Every object is right in some views; most are wrong in others.
    assert right.min() > 0.05 and np.sum(right < 0.98) >= 4


def test_small_categories_are_harder():
    small = [k for k in MP3D.kinds if k in SMALL_KINDS]
    large = ["chair", "sofa", "bed", "toilet", "bathtub"]
    frames = [_row(MP3D, small + large, d, first_id=100 * i) for i, d in enumerate([1.5, 2.0, 2.5, 3.0] * 5)]
    acc = _pixel_accuracy(NoisyPredictor(MP3D), frames, MP3D)
    assert np.mean([acc[k] for k in small]) < np.mean([acc[k] for k in large]) - 0.12


def test_errors_grow_with_distance_and_grazing_angle():
    kinds = ["chair", "table", "cabinet", "sofa", "plant", "tv_monitor"]
    pred = NoisyPredictor(MP3D)

    def accuracy(depth, yaw):
        frames = [_row(MP3D, kinds, depth, yaw, first_id=10 * i) for i in range(30)]
        acc = _pixel_accuracy(pred, frames, MP3D, draws=2)
        return np.mean([acc[k] for k in kinds])

    near, mid, far = accuracy(1.2, 0.0), accuracy(3.5, 0.0), accuracy(4.5, 0.0)
    grazing = accuracy(1.2, 1.45)
    assert far < mid < near and far < near - 0.1
    assert grazing < near - 0.05


def test_false_positives_on_structure_are_coherent_blobs():
    empty = synthetic_frame([], INTR, wall_m=3.0)
    pred = NoisyPredictor(MP3D)
    rng = np.random.default_rng(0)
    fp_share, blob_sizes = [], []
    for _ in range(100):
        fp = pred.predict(empty, rng).argmax(-1) < MP3D.background
        fp_share.append(fp.mean())
        labelled, n = ndimage.label(fp)
        blob_sizes += list(np.bincount(labelled.ravel())[1:])
    assert 0.005 < np.mean(fp_share) < 0.2
    assert np.median(blob_sizes) >= 16  # whole 8 x 8-pixel cells or more, not speckle
    # The wall gets wall-like categories, the floor floor-like ones.
    counts = np.zeros((2, MP3D.num_categories + 1))
    floor = empty.depth < 2.9  # planar depth of the floor is below the wall's 3 m
    for _ in range(100):
        lab = pred.predict(empty, rng).argmax(-1)
        counts[0] += np.bincount(lab[~floor], minlength=22)
        counts[1] += np.bincount(lab[floor], minlength=22)
    for row, surface in ((0, "wall"), (1, "floor")):
        plausible = [MP3D.index(k) for k in predictor_module.SURFACE_PRIORS[surface]]
        assert counts[row, plausible].sum() > 0.9 * counts[row, :-1].sum() > 0
    assert MP3D.names[int(counts[0, :-1].argmax())] == "picture"
    assert MP3D.names[int(counts[1, :-1].argmax())] in ("clothes", "cushion")


def test_confusions_follow_lookalikes_and_misses_happen():
    frames = [_row(MP3D, ["chair", "sofa", "cabinet", "sink"], d, first_id=10 * i)
              for i, d in enumerate([2.0, 3.0, 4.0] * 15)]
    rng = np.random.default_rng(1)
    cal = PixelCalibration(MP3D)
    for f in frames:
        cal.update(NoisyPredictor(MP3D).predict(f, rng), truth_labels(f, MP3D))
    C = cal.confusion.astype(float)
    lookalikes = {"chair": {"stool", "seating", "sofa", "gym_equipment"},
                  "sofa": {"bed", "seating", "chair", "cushion"},
                  "cabinet": {"chest_of_drawers", "counter", "fireplace", "tv_monitor"},
                  "sink": {"bathtub", "counter", "toilet"}}
    for name, alike in lookalikes.items():
        i = MP3D.index(name)
        wrong_goal = C[i, :-1].copy()
        wrong_goal[i] = 0
        share = sum(wrong_goal[MP3D.index(a)] for a in alike) / wrong_goal.sum()
        assert share > 0.7, (name, share)
        assert C[i, -1] / C[i].sum() > 0.03  # missed detections: object pixels called background


def test_confidence_spread_is_realistic():
    frames = [random_synthetic_frame(np.random.default_rng(i), MP3D, INTR) for i in range(40)]
    pred, rng = NoisyPredictor(MP3D), np.random.default_rng(0)
    right, wrong = [], []
    for f in frames:
        out = pred.predict(f, rng).reshape(-1, 22)
        t = truth_labels(f, MP3D).ravel()
        conf, lab = out.max(1), out.argmax(1)
        right.append(conf[(lab == t) & (t < 21)])
        wrong.append(conf[lab != t])
    right, wrong = np.concatenate(right), np.concatenate(wrong)
    assert 0.25 < np.mean((right > 0.6) & (right < 0.95)) < 0.8
    assert np.median(right) > np.median(wrong)
    assert np.mean(wrong > 0.7) > 0.2  # wrong ones are often moderately confident


def test_multi_view_fusion_raises_identification_precision():
    rng = np.random.default_rng(0)
    pred = NoisyPredictor(MP3D)
    single, fused, truth = [], [], []
    for i in range(40):
        f = random_synthetic_frame(rng, MP3D, INTR)
        views = np.stack([pred.predict(f, rng) for _ in range(6)])
        pick = rng.choice(f.depth.size, 500, replace=False)
        single.append(views[0].reshape(-1, 22)[pick])
        fused.append(fuse_max(views).reshape(-1, 22)[pick])
        truth.append(truth_labels(f, MP3D).ravel()[pick])
    truth = np.concatenate(truth)
    s = identification_scores(np.concatenate(single), truth, 21, (0.5, 0.85))
    u = identification_scores(np.concatenate(fused), truth, 21, (0.5, 0.85))
    assert s[1]["precision"] < 0.9  # single frames are error-prone even at 0.85
    assert u[1]["precision"] > s[1]["precision"] + 0.1
    # With fusion a lower threshold beats the single frame's strict one on both counts.
    assert u[0]["precision"] > s[1]["precision"] and u[0]["recall"] > 0.5 * s[1]["recall"]


def test_instance_kinds_steer_what_clutter_is_taken_for():
    # Gibson has no "stool": a stool is clutter there, and a Gibson net calls it a chair.
    stools = [SyntheticObject(i, -1, 2.0, -1.0 + 0.6 * i, 0.4, 0.7) for i in range(4)]
    frame = synthetic_frame(stools, INTR)
    pred = NoisyPredictor(GIBSON, instance_kinds=["stool"] * 4, clutter_confusion=0.4)
    rng = np.random.default_rng(0)
    counts = np.zeros(GIBSON.num_categories + 1)
    for _ in range(50):
        counts += np.bincount(pred.predict(frame, rng).argmax(-1)[frame.instance >= 0], minlength=7)
    assert counts[GIBSON.index("chair")] > 0.8 * counts[:-1].sum() > 0
    with pytest.raises(ValueError, match="unknown object kind 'spaceship'"):
        NoisyPredictor(GIBSON, instance_kinds=["stool", "spaceship"])
    with pytest.raises(TypeError, match="instance_kinds"):
        NoisyPredictor(GIBSON, instance_kinds="stool")


def _brute_force_combos(instance, cell):
    """Reference: sorted unique (instance, cell) keys and each pixel's index among them."""
    keys = (instance.ravel().astype(np.int64) + 1) * 10_000 + cell
    uniq, inverse = np.unique(keys, return_inverse=True)
    return inverse.ravel(), uniq // 10_000 - 1, uniq % 10_000


@pytest.mark.parametrize("path", ["int32", "int64", "sparse"])
def test_combos_match_brute_force(path, monkeypatch):
    if path == "sparse":
        monkeypatch.setattr(predictor_module, "_MAX_DENSE_ID", 0)
    rng = np.random.default_rng(5)
    frame = random_synthetic_frame(rng, MP3D, INTR, n_objects=10)
    # The renderers' dtypes go straight to the C++ pass (csrc/segments.cpp), wider ones are
    # cast; huge ids take the sorting path.
    wide = path != "int32"
    instance = frame.instance.astype(np.int64 if wide else np.int32)
    category = frame.category.astype(np.int64 if wide else np.int16)
    pred = NoisyPredictor(MP3D)
    grid = pred._grid(120, 160)
    combo, ids, cells, cats, pixel = pred._combos(instance, category, int(frame.instance.max()), grid)
    ref_combo, ref_ids, ref_cells = _brute_force_combos(frame.instance, grid.cell)
    assert np.array_equal(combo, ref_combo) and np.array_equal(ids, ref_ids) and np.array_equal(cells, ref_cells)
    assert np.array_equal(cats[combo], frame.category.ravel())
    assert np.array_equal(combo[pixel], np.arange(len(ids)))
    assert np.all(pixel == [np.flatnonzero(combo == k).max() for k in range(len(ids))])  # the last pixel
    with pytest.raises(ValueError, match="constant over each instance"):
        bad = category.copy()
        bad.flat[np.flatnonzero(instance.ravel() == instance.max())[0]] += 1
        pred._combos(instance, bad, int(frame.instance.max()), grid)
    if path == "int64":  # a value no int16 holds is refused, not wrapped into a valid id
        huge = category.copy()
        huge[huge == huge.max()] = 2 ** 16 + int(huge.max())
        with pytest.raises(ValueError, match="category ids"):
            pred._combos(instance, huge, int(frame.instance.max()), grid)


def test_view_sums_in_cpp_equal_numpys_bincounts(monkeypatch):
    # The renderers' float32 frames take one C++ pass (csrc/segments.cpp, combo_view_sums);
    # other dtypes take numpy's bincounts. Both give the same float64 sums, bit for bit.
    from navfusion import _render

    frame = random_synthetic_frame(np.random.default_rng(7), MP3D, INTR, n_objects=10)
    depth = frame.depth.astype(np.float32)
    depth[::7, ::4] = 0.0  # pixels with no depth count as far
    cos = frame.cos_incidence.astype(np.float32)
    pred = NoisyPredictor(MP3D)
    combo, ids, _, _, pixel = pred._combos(frame.instance.astype(np.int32), frame.category.astype(np.int16),
                                           int(frame.instance.max()), pred._grid(120, 160))
    seg = np.cumsum(np.r_[True, ids[1:] != ids[:-1]]) - 1
    calls, native = [], _render.combo_view_sums
    monkeypatch.setattr(_render, "combo_view_sums", lambda *a: calls.append(1) or native(*a))
    fast = pred._view_quality(combo, pixel, seg, int(seg[-1]) + 1, depth, cos)
    assert calls == [1]
    slow = pred._view_quality(combo.astype(np.int32), pixel, seg, int(seg[-1]) + 1, depth, cos)
    assert calls == [1]  # the numpy path
    for a, b in zip(fast, slow):
        assert a.dtype == b.dtype and np.array_equal(a, b)


def _frame(**over):
    f = random_synthetic_frame(np.random.default_rng(0), MP3D, INTR)
    d = dict(rgb=f.rgb, depth=f.depth, category=f.category, instance=f.instance, cos_incidence=f.cos_incidence)
    d.update(over)
    return Frame(**d)


def test_bad_frames_raise():
    pred, rng = NoisyPredictor(MP3D), np.random.default_rng(0)
    f = _frame()
    depth_nan = f.depth.copy()
    depth_nan[3, 4] = np.nan
    inst = f.instance.copy()
    bad_cat = np.where(inst == inst.max(), 21, f.category).astype(np.int16)  # a whole instance
    mixed = f.category.copy()
    obj = np.argwhere(inst >= 0)[0]
    mixed[tuple(obj)] = (mixed[tuple(obj)] + 1) % 21
    cases = [
        (_frame(depth=f.depth[:, :-1]), ValueError, "shape"),
        (_frame(category=f.category.astype(np.float32)), TypeError, "integer"),
        (_frame(depth=f.depth.astype(np.int32)), TypeError, "float"),
        (_frame(depth=depth_nan), ValueError, "depth"),
        (_frame(depth=-f.depth), ValueError, "depth"),
        (_frame(cos_incidence=f.cos_incidence * 2), ValueError, "cos_incidence"),
        (_frame(category=bad_cat), ValueError, r"\[-1, 20\]"),
        (_frame(instance=np.where(inst < 0, -2, inst)), ValueError, ">= -1"),
        (_frame(category=mixed), ValueError, "constant over each instance"),
        (object(), TypeError, "frame must have"),
    ]
    for frame, exc, match in cases:
        with pytest.raises(exc, match=match):
            pred.predict(frame, rng)
    with pytest.raises(TypeError, match="Generator"):
        pred.predict(f, 0)
    with pytest.raises(ValueError, match=r"\[-1, 20\]"):
        OraclePredictor(MP3D).predict(_frame(category=bad_cat))


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="temperature"):
        NoisyPredictor(MP3D, temperature=0.0)
    with pytest.raises(ValueError, match="false_positive_rate"):
        NoisyPredictor(MP3D, false_positive_rate=1.5)
    with pytest.raises(TypeError, match="strength"):
        NoisyPredictor(MP3D, strength="high")
    with pytest.raises(ValueError, match="hard_accuracy"):
        NoisyPredictor(MP3D, hard_accuracy=0.99)
    with pytest.raises(ValueError, match="unknown category 'unicorn'"):
        NoisyPredictor(MP3D, accuracy={"unicorn": 0.5})
    with pytest.raises(ValueError, match="accuracy"):
        NoisyPredictor(MP3D, accuracy={"chair": 0.0})
    with pytest.raises(ValueError, match="seed"):
        NoisyPredictor(MP3D, seed=-1)
    with pytest.raises(ValueError, match="cells_across"):
        NoisyPredictor(MP3D, cells_across=0)
    with pytest.raises(TypeError, match="CategorySet"):
        NoisyPredictor("mp3d21")
    with pytest.raises(TypeError, match="unexpected keyword"):
        NoisyPredictor(MP3D, colour="red")


def test_make_predictor():
    assert isinstance(make_predictor("oracle", MP3D), OraclePredictor)
    noisy = make_predictor("noisy", GIBSON, seed=3, temperature=1.5)
    assert isinstance(noisy, NoisyPredictor) and noisy.seed == 3 and noisy.temperature == 1.5
    # Accuracy overrides accept category names and kinds alike.
    assert make_predictor("noisy", GIBSON, accuracy={"couch": 0.5}).accuracy[1] == 0.5
    with pytest.raises(ValueError, match="unknown predictor 'rednet'"):
        make_predictor("rednet", MP3D)
    with pytest.raises(ValueError, match="no parameters"):
        make_predictor("oracle", MP3D, temperature=2.0)


# ----------------------------------------------------------------------------- calibration tools
def test_calibration_of_the_oracle_is_perfect():
    cal = PixelCalibration(MP3D)
    oracle = OraclePredictor(MP3D)
    for i in range(3):
        f = random_synthetic_frame(np.random.default_rng(i), MP3D, INTR)
        cal.update(oracle.predict(f), truth_labels(f, MP3D), f.depth > 0)
    rows = [r for r in cal.per_category() if r["pixels"]]
    assert all(r["recall"] == 1.0 and r["precision"] == 1.0 for r in rows)
    bins, ece = cal.reliability()
    assert ece == 0.0 and bins[-1]["share"] == 1.0 and cal.background_false_positive_rate() == 0.0


def test_identification_scores_and_fusion_by_hand():
    M = 2  # two goal categories, background = 2
    probs = np.array([[0.9, 0.05, 0.05],   # goal 0 at 0.9: right
                      [0.6, 0.3, 0.1],     # goal 0 at 0.6, truth is 1: wrong
                      [0.1, 0.1, 0.8],     # background: not identified
                      [0.2, 0.7, 0.1]])    # goal 1 at 0.7, truth background: wrong
    truth = np.array([0, 1, 2, 2])
    s = {r["tau"]: r for r in identification_scores(probs, truth, M, (0.5, 0.65, 0.85))}
    assert (s[0.5]["identified"], s[0.5]["precision"], s[0.5]["recall"]) == (3, 1 / 3, 0.5)
    assert (s[0.65]["identified"], s[0.65]["precision"]) == (2, 0.5)
    assert (s[0.85]["identified"], s[0.85]["precision"], s[0.85]["recall"]) == (1, 1.0, 0.5)
    views = np.array([[0.8, 0.1, 0.1], [0.2, 0.2, 0.6]])
    np.testing.assert_allclose(fuse_max(views), np.array([0.8, 0.2, 0.6]) / 1.6)


def test_synthetic_frame_geometry():
    f = synthetic_frame([SyntheticObject(3, 0, 2.0, 0.0, 0.6, 0.8)], INTR, wall_m=4.0)
    v, u = 119, 80  # bottom row sees the floor
    ray_y = (v - INTR.cy) / INTR.fy
    assert f.depth[v, u] == pytest.approx(0.88 / ray_y, rel=1e-5)
    assert f.depth[5, 80] == pytest.approx(4.0) and f.instance[5, 80] == -1
    centre = (int(round(INTR.cy + (0.88 - 0.4) / 2.0 * INTR.fy)), 80)  # object at mid height
    assert f.instance[centre] == 3 and f.category[centre] == 0 and f.depth[centre] == pytest.approx(2.0)
    ray = INTR.rays()[centre]
    assert f.cos_incidence[centre] == pytest.approx(1.0 / np.linalg.norm(ray), rel=1e-5)  # frontal plane


def test_calibration_report_runs(tmp_path):
    from navfusion.sim.calibrate_predictor import main

    out = tmp_path / "predictor.md"
    main(["--synthetic", "--houses", "1", "--frames", "4", "--category-sets", "gibson6",
          "--cost-frames", "0", "--out", str(out)])
    text = out.read_text()
    assert "## gibson6" in text and "ECE =" in text and "| couch |" in text
