"""Per-pixel class probabilities stored as a table of distinct rows and a per-pixel row index.

A semantic predictor gives every pixel of a piece of the frame (an object seen in one noise
cell, say) the same probability row, so a 160 x 120 frame with M + 1 = 22 classes holds a few
hundred distinct rows but 1.7 MB as a dense (H, W, M + 1) image. `IndexedProbabilities`
keeps the rows once; `PointMap.integrate_depth` and `SemanticMap2D.update` read it directly,
and `dense()` (or `np.asarray`) gives the image, value for value the same.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class IndexedProbabilities:
    """(H, W, C) float32 probabilities: pixel (r, c) has row `table[index[r, c]]`.

    table: (P, C) float32, C-contiguous, one probability row per distinct value.
    index: (H, W) int64 (intp) row of each pixel, in [0, P). Shapes and dtypes are checked
        here; the index values are checked by whoever reads them (`dense`, the fusion core and
        the map update raise on a value outside [0, P)).
    """

    table: np.ndarray
    index: np.ndarray

    def __post_init__(self):
        t, i = self.table, self.index
        if not isinstance(t, np.ndarray) or not isinstance(i, np.ndarray):
            raise TypeError("IndexedProbabilities needs numpy arrays for table and index")
        if t.dtype != np.float32 or t.ndim != 2 or not t.flags.c_contiguous or t.shape[0] == 0:
            raise ValueError(f"table must be a non-empty C-contiguous (P, C) float32 array, "
                             f"got {t.dtype} {t.shape}")
        if i.dtype != np.int64 or i.ndim != 2:
            raise ValueError(f"index must be an (H, W) int64 array, got {i.dtype} {i.shape}")

    @property
    def shape(self) -> tuple[int, int, int]:
        return (*self.index.shape, self.table.shape[1])

    @property
    def dtype(self) -> np.dtype:
        return self.table.dtype

    ndim = 3

    def dense(self) -> np.ndarray:
        """(H, W, C) float32 C-contiguous image (IndexError for an index outside [0, P))."""
        if self.index.size and self.index.min() < 0:  # np.take would wrap negative rows
            raise IndexError(f"index values must lie in [0, {len(self.table)}), got {self.index.min()}")
        return np.take(self.table, self.index.ravel(), axis=0).reshape(self.shape)

    def __array__(self, dtype=None, copy=None):
        if copy is False:  # numpy 2: the image is always a new array
            raise ValueError("IndexedProbabilities has no array to view; the image is always a copy")
        out = self.dense()
        return out if dtype is None else out.astype(dtype, copy=False)
