"""Tests of navfusion.fmm: the C++ Fast Marching solver against scikit-fmm and analytic
distances, the band and stop_at cut-offs, and bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest

from navfusion import fmm


def random_grid(seed: int, shape=(120, 130), blocked=0.08):
    rng = np.random.default_rng(seed)
    domain = rng.random(shape) >= blocked
    domain[shape[0] // 3:3 * shape[0] // 4, shape[1] // 2] = False  # a wall to go around
    sources = np.zeros(shape, dtype=bool)
    sources[5:8, 5:9] = True
    return domain, sources


def test_open_grid_matches_euclidean_distance():
    domain = np.ones((101, 101), dtype=bool)
    sources = np.zeros_like(domain)
    sources[50, 50] = True
    d = fmm.distance(domain, sources)
    rr, cc = np.mgrid[:101, :101]
    exact = np.hypot(rr - 50, cc - 50)
    # The point source's first-order start leaves an absolute error of ~0.2-0.35 cells along the
    # diagonals (as scikit-fmm's), so under 1 % beyond 25 cells.
    far = exact > 25
    assert np.max(np.abs(d - exact)) < 0.4
    assert np.max(np.abs(d[far] - exact[far]) / exact[far]) < 0.01
    assert d[50, 50] == 0 and d[50, 90] == pytest.approx(40.0, abs=1e-9)  # along an axis: exact


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("order", [1, 2])
def test_native_agrees_with_skfmm(seed, order):
    pytest.importorskip("skfmm")
    domain, sources = random_grid(seed)
    a = fmm.distance(domain, sources, order=order)
    b = fmm.distance(domain, sources, backend="skfmm", order=order)
    assert np.array_equal(np.isfinite(a), np.isfinite(b))
    both = np.isfinite(a) & (b > 0)
    rel = np.abs(a[both] - b[both]) / b[both]
    assert np.median(rel) < 1e-3 and np.max(np.abs(a[both] - b[both])) < 1.0


def test_unreachable_blocked_and_sources():
    domain = np.ones((20, 20), dtype=bool)
    domain[:, 10] = False  # a full wall: the right half is unreachable
    sources = np.zeros_like(domain)
    sources[3, 3] = True
    sources[3, 10] = True  # a source on a blocked cell is ignored
    d = fmm.distance(domain, sources)
    assert np.all(np.isinf(d[:, 10:])) and np.all(np.isfinite(d[:, :10]))
    assert d[3, 3] == 0.0
    assert np.all(np.isinf(fmm.distance(domain, np.zeros_like(domain))))


def test_band_and_stop_at_cut_the_march_without_changing_what_they_keep():
    domain, sources = random_grid(7)
    full = fmm.distance(domain, sources)
    banded = fmm.distance(domain, sources, band=40.0)
    kept = np.isfinite(banded)
    assert np.all(full[kept] <= 40.0 + 1e-9) and np.all(np.isinf(banded[full > 40.0 + 1e-9]))
    np.testing.assert_array_equal(banded[kept], full[kept])
    agent = (100, 100)
    cut = fmm.distance(domain, sources, stop_at=agent, stop_margin=5.0)
    limit = full[agent] + 5.0
    kept = np.isfinite(cut)
    np.testing.assert_array_equal(cut[kept], full[kept])
    assert np.all(np.isfinite(cut[full <= full[agent]]))
    assert np.all(np.isinf(cut[full > limit + 1e-9]))
    assert kept.sum() < np.isfinite(full).sum()


def test_a_solve_does_not_depend_on_the_ones_before():
    # The solver keeps its grids and heap between calls (in each thread) and gives back grids
    # above 4M cells: a field must be the same whatever was solved before it.
    rng = np.random.default_rng(3)
    domain = rng.random((70, 90)) > 0.2
    sources = np.zeros_like(domain)
    sources[35, 45] = domain[35, 45] = True
    first = fmm.distance(domain, sources, stop_at=(5, 5), stop_margin=3.0)
    big = np.ones((2100, 2100), bool)
    big_src = np.zeros_like(big)
    big_src[0, 0] = True
    fmm.distance(big, big_src, band=40.0)  # above 4M cells: its grids are given back
    other = rng.random((130, 40)) > 0.3
    other_src = np.zeros_like(other)
    other_src[0, 0] = other[0, 0] = True
    fmm.distance(other, other_src, band=25.0)  # the band leaves entries and a high key behind
    np.testing.assert_array_equal(fmm.distance(domain, sources, stop_at=(5, 5), stop_margin=3.0), first)


def test_bad_input():
    domain, sources = random_grid(0, shape=(10, 10))
    with pytest.raises(TypeError, match="bool"):
        fmm.distance(domain.astype(np.uint8), sources)
    with pytest.raises(ValueError, match="shape"):
        fmm.distance(domain, sources[:5])
    with pytest.raises(ValueError, match="band"):
        fmm.distance(domain, sources, band=-1.0)
    with pytest.raises(ValueError, match="band"):
        fmm.distance(domain, sources, band=float("nan"))
    with pytest.raises(ValueError, match="order"):
        fmm.distance(domain, sources, order=3)
    with pytest.raises(ValueError, match="backend"):
        fmm.distance(domain, sources, backend="scipy")
    with pytest.raises(ValueError, match="outside"):
        fmm.distance(domain, sources, stop_at=(10, 0))
    with pytest.raises(ValueError, match="native"):
        fmm.distance(domain, sources, backend="skfmm", stop_at=(1, 1))


def reference_descent_path(dist: np.ndarray, start: int) -> list[int]:
    """The path rule of navfusion.fmm.descent_path, written out in Python."""
    h, w = dist.shape
    flat = dist.ravel()
    if not np.isfinite(flat[start]):
        return []
    steps = [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)]
    path, i = [start], start
    while True:
        r, c = divmod(i, w)
        best, choice = 0.0, i
        for dr, dc in steps:
            rr, cc = r + dr, c + dc
            if not (0 <= rr < h and 0 <= cc < w):
                continue
            j = i + dr * w + dc
            if flat[j] == np.inf or (dr and dc and (flat[i + dr * w] == np.inf or flat[i + dc] == np.inf)):
                continue
            slope = (flat[i] - flat[j]) / math.hypot(dr, dc)
            if slope > best:
                best, choice = slope, j
        if choice == i:
            return path
        path.append(choice)
        i = choice


@pytest.mark.parametrize("seed", range(6))
def test_descent_path_matches_the_reference(seed):
    domain, sources = random_grid(seed, blocked=0.15)
    dist = fmm.distance(domain, sources)
    if seed % 2:
        dist = np.where(np.isfinite(dist), np.round(dist), np.inf)  # integer fields: many ties
    rng = np.random.default_rng(seed)
    starts = rng.integers(0, dist.size, 40)
    for s in starts:
        got = fmm.descent_path(dist, int(s))
        assert got.tolist() == reference_descent_path(dist, int(s))
        if len(got):
            assert sources.ravel()[got[-1]] or dist.ravel()[got[-1]] == dist.ravel()[got].min()
            assert np.all(np.diff(dist.ravel()[got]) < 0)


def test_descent_path_does_not_cut_corners():
    dist = np.array([[2.0, np.inf], [np.inf, 0.0]])
    assert fmm.descent_path(dist, 0).tolist() == [0]  # the diagonal passes between two walls
    assert len(fmm.descent_path(dist, 1)) == 0
