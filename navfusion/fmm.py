"""Geodesic distance on a 2D grid by Fast Marching — a C++ solver (`csrc/fmm.cpp`) and the same
call through scikit-fmm, which serves as its reference — and the steepest-descent path that
the planner follows on such a field.

Both solvers solve |grad T| = 1 (T in cells) from the source cells through the passable cells
with upwind differences, second order where the upwind cells allow it. The C++ one is 1.7x
scikit-fmm on a full 240^2 grid and can stop early (`band`, `stop_at`), which halves the
planner's cost (`benchmarks/bench_planning.py`).
"""
from __future__ import annotations

import numpy as np

BACKENDS = ("native", "skfmm")


def distance(domain: np.ndarray, sources: np.ndarray, band: float | None = None,
             backend: str = "native", order: int = 2, stop_at=None,
             stop_margin: float = 0.0) -> np.ndarray:
    """(h, w) float64 distance in cells from `sources` through `domain`.

    domain, sources: (h, w) bool (True = passable / source; sources outside the domain are
    ignored). band: stop at this distance (None: no limit). stop_at: a (row, col) cell; once
    the march reaches it, it goes on only `stop_margin` cells farther (native backend; a
    planner needs the field only up to the agent). Cells that are unreachable, outside the
    domain or beyond where the march stopped get +inf; the sources get 0.
    """
    domain = np.asarray(domain)
    sources = np.asarray(sources)
    if domain.dtype != np.bool_ or sources.dtype != np.bool_:
        raise TypeError(f"domain and sources must be bool arrays, got {domain.dtype} and {sources.dtype}")
    if domain.ndim != 2 or domain.shape != sources.shape or min(domain.shape) < 1:
        raise ValueError(f"domain and sources must be non-empty 2D arrays of one shape, got "
                         f"{domain.shape} and {sources.shape}")
    if band is not None and not (np.isfinite(band) and band > 0):
        raise ValueError(f"band must be None or a positive finite distance, got {band!r}")
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got {order!r}")
    if backend == "native":
        from navfusion import _fmm

        stop = -1
        if stop_at is not None:
            r, c = (int(v) for v in stop_at)
            if not (0 <= r < domain.shape[0] and 0 <= c < domain.shape[1]):
                raise ValueError(f"stop_at {stop_at!r} lies outside the {domain.shape} grid")
            stop = r * domain.shape[1] + c
        out, _ = _fmm.distance(np.ascontiguousarray(domain).view(np.uint8),
                               np.ascontiguousarray(sources).view(np.uint8),
                               0.0 if band is None else float(band), order, stop, float(stop_margin))
        return out
    if backend == "skfmm":
        if stop_at is not None:
            raise ValueError("stop_at needs the native backend")
        return _skfmm_distance(domain, sources, band, order)
    raise ValueError(f"unknown FMM backend {backend!r}; expected one of {BACKENDS}")


def _skfmm_distance(domain, sources, band, order) -> np.ndarray:
    import skfmm

    src = sources & domain
    if not src.any():
        return np.full(domain.shape, np.inf)
    if src[domain].all():  # nothing to march over
        return np.where(src, 0.0, np.inf)
    phi = np.ma.MaskedArray(np.where(src, 0.0, 1.0), mask=~domain)
    try:
        dist = skfmm.distance(phi, dx=1.0, order=order, narrow=0.0 if band is None else float(band))
    except ValueError:  # skfmm: "no zero contour" and friends
        return np.full(domain.shape, np.inf)
    out = np.ma.filled(dist.astype(np.float64), np.inf)
    out[~domain] = np.inf
    out[src] = 0.0
    return out


def descent_path(dist: np.ndarray, start: int) -> np.ndarray:
    """(L,) intp flat indices of the steepest-descent path of a distance field `dist` ((h, w)
    float64, +inf = unreachable) from flat cell `start`, start first; empty where dist[start]
    is not finite. Each step goes to the 8-neighbour with the largest drop per unit length
    (ties: the first of up, down, left, right, then the diagonals up-left, up-right,
    down-left, down-right); a diagonal step needs both side cells reachable, so paths never slip
    between two blocked cells that touch at a corner; the path ends where no neighbour is lower."""
    from navfusion import _fmm

    dist = np.ascontiguousarray(dist, dtype=np.float64)
    if dist.ndim != 2:
        raise ValueError(f"dist must be a 2D array, got shape {dist.shape}")
    return _fmm.descent_path(dist, int(start)).astype(np.intp, copy=False)
