"""PointMap against the brute-force reference, its invariants, files and bad input."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from navfusion import PointMap
from navfusion.fusion import CapacityError
from reference_fusion import (ReferencePointMap, reference_consistency, reference_identify,
                              reference_links, sq32)

M = 5


def random_probs(rng, n, m=M, peaked=True):
    p = rng.random((n, m)).astype(np.float32) + 1e-3
    if peaked:
        p[np.arange(n), rng.integers(0, m, n)] += rng.uniform(0, 4, n).astype(np.float32)
    return p


def stream(kind: str, seed: int, n: int) -> np.ndarray:
    """(n, 3) float32 points of one of the test stream kinds."""
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        pts = rng.uniform(-0.4, 0.4, (n, 3))
    elif kind == "boundaries":  # on and around 10 cm block boundaries, including exact ones
        pts = rng.integers(-6, 6, (n, 3)) * 0.05 + rng.choice([0.0, 1e-7, -1e-7, 0.01], (n, 3))
    elif kind == "negative":
        pts = rng.uniform(-3.0, -2.5, (n, 3))
    elif kind == "duplicates":
        base = rng.uniform(-0.3, 0.3, (max(n // 4, 1), 3))
        pts = base[rng.integers(0, len(base), n)]
    elif kind == "clusters":  # far-apart clusters, one of them at large coordinates
        centers = np.array([[0, 0, 0], [50, -20, 3], [-1000, 2000, -5]], np.float64)
        pts = centers[rng.integers(0, 3, n)] + rng.uniform(-0.25, 0.25, (n, 3))
    elif kind == "surface":  # a wall and a floor, like depth data
        u = rng.uniform(0, 1.0, (n, 2))
        wall = rng.random(n) < 0.5
        pts = np.where(wall[:, None], np.c_[u[:, 0], np.zeros(n), u[:, 1]], np.c_[u, np.zeros(n)])
    else:
        raise ValueError(kind)
    return pts.astype(np.float32)


KINDS = ["uniform", "boundaries", "negative", "duplicates", "clusters", "surface"]


def assert_matches(m: PointMap, ref: ReferencePointMap):
    assert len(m) == len(ref)
    np.testing.assert_array_equal(m.positions, ref.positions)
    np.testing.assert_array_equal(m.links, ref.links)
    np.testing.assert_allclose(m.probs, ref.probs, atol=1e-3)
    np.testing.assert_allclose(m.consistency, ref.consistency, atol=1e-2)


@pytest.mark.parametrize("kind", KINDS)
def test_matches_reference_on_streams(kind):
    rng = np.random.default_rng(1)
    m, ref = PointMap(M), ReferencePointMap(M)
    pts = stream(kind, 2, 900)
    probs = random_probs(rng, len(pts))
    for chunk in np.array_split(np.arange(len(pts)), 5):  # several calls, reads in between
        s = m.integrate(pts[chunk], probs[chunk])
        assert (s.inserted, s.fused) == ref.integrate(pts[chunk], probs[chunk])
        assert_matches(m, ref)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(KINDS), seed=st.integers(0, 2**31), n=st.integers(1, 250),
       calls=st.integers(1, 4), block=st.sampled_from([0.05, 0.10, 0.15, 0.2]),
       read_between=st.booleans())
def test_property_equals_reference(kind, seed, n, calls, block, read_between):
    rng = np.random.default_rng(seed)
    m, ref = PointMap(M, block_size=block), ReferencePointMap(M)
    pts = stream(kind, seed, n)
    probs = random_probs(rng, n, peaked=bool(seed % 2))
    for chunk in np.array_split(np.arange(n), calls):
        m.integrate(pts[chunk], probs[chunk])
        ref.integrate(pts[chunk], probs[chunk])
        if read_between:
            np.testing.assert_allclose(m.consistency, ref.consistency, atol=1e-2)
    assert_matches(m, ref)


def test_lazy_consistency_follows_fusion_of_linked_points():
    # Point 0 links to point 1 but not vice versa after a third point; fusing into 1 must
    # refresh 0's consistency even though 0 itself did not change.
    m = PointMap(3)
    pts = np.array([[0, 0, 0], [0.1, 0, 0], [0.15, 0, 0]], np.float32)
    m.integrate(pts, np.array([[1, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32))
    before = m.consistency.copy()
    m.integrate(np.array([[0.101, 0, 0]], np.float32), np.array([[0, 0, 1]], np.float32))
    after = m.consistency
    assert after[0] > before[0] + 0.6  # KL([1,0,0] || [.5,0,.5]) = log 2
    # The KL reads log-probabilities quantised to 1/2048 (csrc/point_map.cpp, kLogScale): the
    # error is at most 2.4e-4.
    np.testing.assert_allclose(after, reference_consistency(m.probs, m.links), atol=5e-4)


def test_invariants_on_a_surface_stream():
    m = PointMap(M)
    pts = stream("surface", 3, 3000)
    m.integrate(pts, random_probs(np.random.default_rng(3), len(pts)))
    P, L = m.positions, m.links
    np.testing.assert_allclose(m.probs.sum(1), 1.0, atol=1e-5)
    i, o = np.nonzero(L >= 0)
    j = L[i, o]
    d = P[j] - P[i]
    d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
    assert np.all(d2 >= sq32(0.04)) and np.all(d2 <= sq32(0.15))
    ge = P[j] >= P[i]
    np.testing.assert_array_equal(4 * ge[:, 0] + 2 * ge[:, 1] + ge[:, 2], o)
    assert np.all(j != i)
    # Stored points are never closer than the merge radius.
    np.testing.assert_array_equal(L, reference_links(P, sq32(0.04), sq32(0.15)))


@pytest.mark.parametrize("rule", ["two_ring", "release"])
def test_identify_equals_reference_rule(rule):
    rng = np.random.default_rng(5)
    m = PointMap(M)
    pts = stream("surface", 5, 2000)
    m.integrate(pts, random_probs(rng, len(pts)))
    for c in range(M):
        for tau in (0.2, 0.4, 0.6):
            np.testing.assert_array_equal(m.identify(c, tau, rule),
                                          reference_identify(m.probs, m.links, c, tau, rule))


def test_identify_two_ring_cases():
    # A lone confident point is rejected. In a chain 1-2-3 the ends pass (1 -> 2 -> 3), the
    # middle does not: both its neighbours link only back to it (k != i fails).
    m = PointMap(2)
    hot = np.array([[0.9, 0.1]], np.float32)
    m.integrate(np.array([[5, 5, 5]], np.float32), hot)
    assert len(m.identify(0, 0.5)) == 0
    m.integrate(np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]], np.float32), np.repeat(hot, 3, 0))
    np.testing.assert_array_equal(m.identify(0, 0.5), [1, 3])
    assert len(m.identify(1, 0.5)) == 0
    # Two points only: each links the other, but the 2-ring needs k != i.
    m2 = PointMap(2)
    m2.integrate(np.array([[0, 0, 0], [0.1, 0, 0]], np.float32), np.repeat(hot, 2, 0))
    assert len(m2.identify(0, 0.5)) == 0


def test_sample_shapes_padding_and_determinism():
    m = PointMap(M)
    assert np.all(m.sample(16) == 0)
    pts = stream("uniform", 7, 500)
    m.integrate(pts, random_probs(np.random.default_rng(7), 500))
    P = len(m)
    small = m.sample(P + 10)
    assert small.shape == (P + 10, 3 + M + 1)
    np.testing.assert_array_equal(small[:P, :3], m.positions)
    np.testing.assert_array_equal(small[:P, 3:3 + M], m.probs)
    np.testing.assert_array_equal(small[:P, -1], m.consistency)
    assert np.all(small[P:] == 0)
    a, b, c = m.sample(64, seed=1), m.sample(64, seed=1), m.sample(64, seed=2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    rows = {tuple(r) for r in a[:, :3]}
    assert len(rows) == 64 and rows <= {tuple(r) for r in m.positions}


def test_sample_is_uniform():
    m = PointMap(1)
    pts = (np.arange(40, dtype=np.float32)[:, None] * np.float32([1, 0, 0]))
    m.integrate(pts, np.ones((40, 1), np.float32))
    counts = np.zeros(40)
    for s in range(2000):
        idx = np.rint(m.sample(10, seed=s)[:, 0]).astype(int)
        counts[idx] += 1
    # Each point is drawn with probability 1/4: 500 expected, sd ~19.
    assert counts.min() > 400 and counts.max() < 600


def test_save_load_round_trip(tmp_path):
    m = PointMap(M, block_size=0.15)
    pts = stream("surface", 9, 1500)
    m.integrate(pts, random_probs(np.random.default_rng(9), len(pts)))
    m.save(tmp_path / "map.npz")
    m2 = PointMap.load(tmp_path / "map.npz")
    assert m2.config == m.config
    np.testing.assert_array_equal(m2.positions, m.positions)
    np.testing.assert_array_equal(m2.probs, m.probs)
    np.testing.assert_array_equal(m2.links, m.links)
    np.testing.assert_allclose(m2.consistency, m.consistency, atol=1e-6)
    # Both continue identically.
    more = stream("surface", 10, 300)
    pr = random_probs(np.random.default_rng(10), 300)
    m.integrate(more, pr), m2.integrate(more, pr)
    np.testing.assert_array_equal(m2.links, m.links)


def test_corrupt_files_raise(tmp_path):
    m = PointMap(M)
    m.integrate(stream("uniform", 1, 200), random_probs(np.random.default_rng(1), 200))
    path = tmp_path / "map.npz"
    m.save(path)
    raw = path.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    (tmp_path / "junk.npz").write_bytes(b"not a map at all" * 10)
    flipped = bytearray(raw)
    flipped[len(raw) // 3] ^= 0xFF
    (tmp_path / "flip.npz").write_bytes(bytes(flipped))
    np.savez(tmp_path / "foreign.npz", format=np.array("something/else"), positions=np.zeros((1, 3)),
             probs=np.zeros((1, M)), config=np.zeros(6))
    for name in ["trunc.npz", "junk.npz", "flip.npz", "foreign.npz"]:
        with pytest.raises(ValueError):
            PointMap.load(tmp_path / name)


def snapshot(m):
    return (len(m), m.positions.copy(), m.probs.copy(), m.links.copy(), m.consistency.copy())


def assert_unchanged(m, snap):
    now = snapshot(m)
    assert now[0] == snap[0]
    for a, b in zip(now[1:], snap[1:]):
        np.testing.assert_array_equal(a, b)


def bad_inputs():
    ok_p = np.zeros((4, 3), np.float32) + np.float32([[0.5, 0, 0]])
    ok_q = np.ones((4, M), np.float32)
    nan_p = ok_p.copy(); nan_p[3, 1] = np.nan
    inf_q = ok_q.copy(); inf_q[2, 0] = np.inf
    neg_q = ok_q.copy(); neg_q[3, 4] = -0.1
    zero_q = ok_q.copy(); zero_q[3] = 0
    far = ok_p.copy(); far[3, 0] = 1e7
    return [
        (ok_p.astype(np.float64), ok_q, TypeError),
        (ok_p, ok_q.astype(np.float16), TypeError),
        (ok_p[:, :2].copy(), ok_q, ValueError),
        (ok_p, ok_q[:, :3].copy(), ValueError),
        (ok_p[:3], ok_q, ValueError),
        (ok_p.reshape(-1), ok_q, ValueError),
        (nan_p, ok_q, ValueError),
        (ok_p, inf_q, ValueError),
        (ok_p, neg_q, ValueError),
        (ok_p, zero_q, ValueError),
        (far, ok_q, ValueError),
        ([[0, 0, 0]], ok_q[:1], TypeError),
    ]


@pytest.mark.parametrize("points,probs,exc", bad_inputs())
def test_bad_integrate_input_leaves_map_unchanged(points, probs, exc):
    m = PointMap(M)
    m.integrate(stream("uniform", 4, 300), random_probs(np.random.default_rng(4), 300))
    snap = snapshot(m)
    with pytest.raises(exc):
        m.integrate(points, probs)
    assert_unchanged(m, snap)


def test_non_contiguous_input_is_copied():
    pts = stream("uniform", 6, 400)
    probs = random_probs(np.random.default_rng(6), 400)
    a, b = PointMap(M), PointMap(M)
    a.integrate(pts, probs)
    wide = np.zeros((400, 6), np.float32); wide[:, ::2] = pts
    b.integrate(wide[:, ::2], np.asfortranarray(probs))
    np.testing.assert_array_equal(a.links, b.links)


def test_capacity_error_leaves_map_unchanged():
    m = PointMap(1, max_points=10)
    m.integrate(np.arange(6, dtype=np.float32)[:, None] * np.float32([[1, 0, 0]]), np.ones((6, 1), np.float32))
    snap = snapshot(m)
    far = (np.arange(10, dtype=np.float32)[:, None] + 100) * np.float32([[1, 0, 0]])
    with pytest.raises(CapacityError):
        m.integrate(far, np.ones((10, 1), np.float32))
    assert_unchanged(m, snap)
    # P + N exceeds the capacity, but most rows merge: allowed.
    reps = np.repeat(far[:4], 5, axis=0) + np.float32(0.001)
    s = m.integrate(reps, np.ones((20, 1), np.float32))
    assert (s.inserted, s.fused, len(m)) == (4, 16, 10)


@pytest.mark.parametrize("kwargs", [dict(num_classes=0), dict(block_size=0.0), dict(merge_radius=-1),
                                    dict(link_radius=(0.2, 0.1)), dict(max_points=0),
                                    dict(link_radius=(0.1,)), dict(block_size=float("nan"))])
def test_bad_config_raises(kwargs):
    with pytest.raises(ValueError):
        PointMap(**kwargs)


def test_bad_queries_raise():
    m = PointMap(M)
    m.integrate(stream("uniform", 8, 100), random_probs(np.random.default_rng(8), 100))
    snap = snapshot(m)
    for args in [(M, 0.5), (-1, 0.5), (0, float("nan"))]:
        with pytest.raises(ValueError):
            m.identify(*args)
    with pytest.raises(ValueError):
        m.identify(0, 0.5, rule="majority")
    with pytest.raises(TypeError):
        m.identify(1.5, 0.5)
    with pytest.raises(ValueError):
        m.sample(-1)
    with pytest.raises(ValueError):
        m.export_ply("/tmp/x.ply", color_by="nope")
    assert_unchanged(m, snap)


def test_integrate_depth_back_projects_a_plane():
    from navfusion.camera import Intrinsics, camera_to_world

    intr = Intrinsics.from_hfov(40, 30, 79.0)
    depth = np.full((30, 40), 2.0, np.float32)
    depth[:5] = 0.0  # invalid rows are never sampled
    probs = np.zeros((30, 40, M), np.float32); probs[..., 2] = 1
    pose = camera_to_world(1.0, 2.0, 0.0, 0.88)  # looking along +x
    m = PointMap(M, merge_radius=0.001)
    s = m.integrate_depth(depth, probs, intr, pose, num_samples=100, seed=0)
    assert s.inserted == 100
    np.testing.assert_allclose(m.positions[:, 0], 3.0, atol=1e-5)  # the plane x = 1 + 2
    assert m.positions[:, 2].max() <= 0.88 + 1e-5 + 2.0 * (intr.cy - 5) / intr.fy
    m2 = PointMap(M, merge_radius=0.001)
    m2.integrate_depth(depth, probs, intr, pose, num_samples=100, seed=0)
    np.testing.assert_array_equal(m.positions, m2.positions)
    with pytest.raises(ValueError):
        m.integrate_depth(depth[:, :10], probs, intr, pose)


def test_export_ply(tmp_path):
    m = PointMap(M)
    m.integrate(stream("surface", 2, 500), random_probs(np.random.default_rng(2), 500))
    for mode in ("class", "consistency"):
        path = tmp_path / f"{mode}.ply"
        m.export_ply(path, color_by=mode)
        raw = path.read_bytes()
        header, body = raw.split(b"end_header\n", 1)
        assert f"element vertex {len(m)}".encode() in header
        assert len(body) == len(m) * 15


def test_nbytes_grows_and_is_small_per_point():
    m = PointMap(21)
    pts = stream("surface", 11, 20000) * np.float32(4.0)  # 4 m x 4 m of wall and floor
    m.integrate(pts, random_probs(np.random.default_rng(11), len(pts), m=21))
    assert 0 < m.nbytes / len(m) < 400


def test_integrate_depth_takes_every_valid_pixel_exactly():
    from navfusion.camera import Intrinsics, backproject, camera_to_world

    rng = np.random.default_rng(3)
    intr = Intrinsics.from_hfov(16, 12, 79.0)
    depth = rng.uniform(0.5, 4.0, (12, 16)).astype(np.float32)
    depth[0, :4] = [0.0, np.nan, np.inf, -1.0]  # invalid pixels are skipped, not errors
    probs = random_probs(rng, 12 * 16).reshape(12, 16, M)
    pose = camera_to_world(0.3, -1.2, 0.7, 0.88, tilt=0.2)
    m = PointMap(M, merge_radius=1e-4)
    s = m.integrate_depth(depth, probs, intr, pose, num_samples=10_000, seed=5)
    assert s.inserted == 12 * 16 - 4
    want = backproject(np.nan_to_num(depth, posinf=0.0), intr, pose).reshape(-1, 3)[4:]
    got = m.positions
    order = np.lexsort(got.T)
    np.testing.assert_allclose(got[order], want[np.lexsort(want.T)], atol=1e-5)


def test_integrate_depth_bad_pixel_probs_leave_map_unchanged():
    from navfusion.camera import Intrinsics, camera_to_world

    intr = Intrinsics.from_hfov(8, 6, 79.0)
    m = PointMap(M)
    m.integrate(stream("uniform", 1, 100), random_probs(np.random.default_rng(1), 100))
    snap = snapshot(m)
    depth = np.full((6, 8), 2.0, np.float32)
    probs = np.ones((6, 8, M), np.float32)
    probs[3, 3] = np.nan
    with pytest.raises(ValueError):
        m.integrate_depth(depth, probs, intr, camera_to_world(0, 0, 0, 0.88), num_samples=48, seed=0)
    with pytest.raises(TypeError):
        m.integrate_depth(depth.astype(np.float64), probs, intr, camera_to_world(0, 0, 0, 0.88))
    assert_unchanged(m, snap)


def test_rows_fuse_into_points_appended_earlier_in_the_same_call():
    # Row 1 has an old point 3.5 cm away and the point appended by row 0 of the same call 1 cm
    # away: it fuses into the new one. Row 3 is exactly 1/32 m from an old point and from the
    # point appended by row 2: the lower index (the old one) wins the tie.
    m, ref = PointMap(3), ReferencePointMap(3)
    old = np.array([[0, 0, 0], [1.0, 0, 0], [0.5, 0, 0]], np.float32)
    oh = np.eye(3, dtype=np.float32)
    for mm in (m, ref):
        mm.integrate(old, oh)
    rows = np.array([[0.045, 0, 0], [0.035, 0, 0], [0.5625, 0, 0], [0.53125, 0, 0]], np.float32)
    probs = np.array([[0, 0, 1], [0, 1, 0], [0, 0, 1], [0, 1, 0]], np.float32)
    s = m.integrate(rows, probs)
    assert (s.inserted, s.fused) == ref.integrate(rows, probs) == (2, 2)
    assert_matches(m, ref)
    np.testing.assert_allclose(m.probs[3], [0, 0.5, 0.5], atol=1e-6)  # row 1 went to point 3
    np.testing.assert_allclose(m.probs[2], [0, 0.5, 0.5], atol=1e-6)  # row 3 went to old point 2


@pytest.mark.parametrize("kind", ["surface", "duplicates", "boundaries"])
def test_one_large_call_equals_reference(kind):
    # Every row of one call against the points appended by earlier rows of the same call.
    rng = np.random.default_rng(12)
    m, ref = PointMap(M), ReferencePointMap(M)
    pts = stream(kind, 12, 2500)
    probs = random_probs(rng, len(pts))
    s = m.integrate(pts, probs)
    assert (s.inserted, s.fused) == ref.integrate(pts, probs)
    assert_matches(m, ref)


_BASELINE_SCRIPT = r"""
import sys
import numpy as np
sys.path.insert(0, sys.argv[2])
from navfusion import PointMap
from test_fusion import random_probs, stream
out = {}
for case, (m_cls, block, kinds) in enumerate([(21, 0.10, ("surface", "boundaries", "negative")),
                                              (5, 0.15, ("clusters", "duplicates")),
                                              (40, 0.05, ("surface",))]):
    m = PointMap(m_cls, block_size=block)
    rng = np.random.default_rng(case)
    for k, kind in enumerate(kinds):
        pts = stream(kind, 30 + k, 1500)
        for chunk in np.array_split(np.arange(len(pts)), 6):
            m.integrate(pts[chunk], random_probs(rng, len(chunk), m_cls))
            if k % 2 == 0:
                m.consistency
    for name in ("positions", "probs", "links", "consistency"):
        out[f"{case}_{name}"] = getattr(m, name)
# The validation kernels: a bad value at every class position (and an all-zero row) is refused.
for m_cls in (5, 21, 40):
    refused = []
    for k in range(m_cls):
        for bad in (np.nan, -1.0, np.inf, 1e35):
            probs = np.full((3, m_cls), 0.5, np.float32)
            probs[1, k] = bad
            try:
                PointMap(m_cls).integrate(np.arange(9, dtype=np.float32).reshape(3, 3), probs)
                refused.append(0)
            except ValueError:
                refused.append(1)
    probs = np.full((3, m_cls), 0.5, np.float32)
    probs[2] = 0.0
    try:
        PointMap(m_cls).integrate(np.arange(9, dtype=np.float32).reshape(3, 3), probs)
        refused.append(0)
    except ValueError:
        refused.append(1)
    out[f"refused_{m_cls}"] = np.array(refused)
np.savez(sys.argv[1], **out)
"""


def test_avx512_avx2_and_baseline_kernels_build_the_same_map(tmp_path):
    # The AVX2 kernels (chosen at run time where the CPU has them) and the baseline SSE2 ones
    # (what a machine without AVX2 runs; NAVFUSION_NO_AVX2 selects them here) give the same
    # positions, links and probabilities bit for bit, and consistency up to float summation
    # order. M = 21, 5 and 40 cover the kernels' tail, single-chunk and any-M paths.
    import os
    import subprocess
    import sys
    here = os.path.dirname(os.path.abspath(__file__))
    script = tmp_path / "run.py"
    script.write_text(_BASELINE_SCRIPT)
    results = {}
    for label, extra in (("default", {}), ("baseline", {"NAVFUSION_NO_AVX2": "1"}),
                         ("no_avx512", {"NAVFUSION_NO_AVX512": "1"})):
        env = {k: v for k, v in os.environ.items() if k not in ("NAVFUSION_NO_AVX2", "NAVFUSION_NO_AVX512")}
        env.update(extra)
        path = tmp_path / f"{label}.npz"
        subprocess.run([sys.executable, str(script), str(path), here], check=True, env=env, cwd=here)
        with np.load(path) as f:
            results[label] = {k: f[k] for k in f.files}
    a, b = results["default"], results["baseline"]
    # The AVX-512 kernels (where the CPU has them; NAVFUSION_NO_AVX512 selects the AVX2 ones
    # instead) give the same map as the AVX2 ones bit for bit, consistency included.
    c = results["no_avx512"]
    assert a.keys() == c.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], c[key])
    assert a.keys() == b.keys()
    assert all(a[k].all() for k in a if k.startswith("refused_"))  # and so, by the loop below, b
    for key in a:
        if key.endswith("consistency"):
            np.testing.assert_allclose(a[key], b[key], atol=1e-5)
        else:
            np.testing.assert_array_equal(a[key], b[key])
