"""Colours for categories and scalar fields, shared by PLY export, maps and pictures."""
from __future__ import annotations

import numpy as np


def class_colors(n: int) -> np.ndarray:
    """(n, 3) uint8 distinct colours: matplotlib's tab20 then tab20b, cycled; the last of n + 1
    is usually used for background by callers that pass n = M + 1."""
    from matplotlib import colormaps

    base = np.concatenate([colormaps["tab20"].colors, colormaps["tab20b"].colors])
    return (np.asarray(base)[np.arange(n) % len(base)] * 255).astype(np.uint8)


def heat_colors(values: np.ndarray, vmax: float | None = None) -> np.ndarray:
    """(N, 3) uint8 'inferno' colours of non-negative scalars, scaled to [0, vmax]
    (default: the 99th percentile)."""
    from matplotlib import colormaps

    v = np.asarray(values, dtype=np.float64)
    if vmax is None:
        vmax = float(np.percentile(v, 99)) if v.size else 1.0
    t = np.clip(v / max(vmax, 1e-12), 0.0, 1.0)
    return (colormaps["inferno"](t)[:, :3] * 255).astype(np.uint8)
