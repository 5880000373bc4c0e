"""Semantic predictors: what the agent's 2D segmenter says about a rendered frame.

The paper feeds RedNet (MP3D) or Mask R-CNN (Gibson) predictions into its point map. Their
weights are not available here, so the world offers two stand-ins with the same output:
(H, W, M + 1) float32 class probabilities, the M goal categories then background (index M),
every pixel summing to 1.

- `OraclePredictor`: the ground truth as one-hot rows.
- `NoisyPredictor`: a model of a real segmenter's errors, built so that a single frame is an
  unreliable witness while several views of the same object, fused per class by max and
  renormalised (the paper's fusion), are much more reliable. Its error sources:
    * one *belief* per visible instance per view: the right category, a look-alike
      (`LOOKALIKES`), or nothing (a missed detection), with per-category accuracy
      (`ACCURACY`; small and thin things are harder) falling in far and grazing views;
    * persistent traits per instance (a seeded hash of its id): some objects are hard and keep
      drifting to one particular look-alike; clutter keeps looking like one goal category
      (the one its kind resembles when `instance_kinds` is given);
    * spatially coherent false positives on structure: blobs of a low-resolution random field,
      labelled with a category plausible for the surface under them (wall, floor, ceiling,
      told apart by how depth changes down the image);
    * logit noise per (instance, noise cell) piece on a coarse grid (`cells_across` cells per
      image row), growing with distance and grazing angle;
    * a softmax with a temperature, so confidences spread like a real net's.

Speed: randomness is drawn per instance, per blob or per (instance, cell) piece (a few hundred
per frame), never per pixel; the per-pixel work is integer bookkeeping and one final gather of
the pieces' probability rows, and writing the (H, W, M + 1) float32 output is a good part of
the cost (about 0.6 ms per 160 x 120 frame for 21 categories on one core; the oracle 0.09 ms).
See `docs/predictor.md` for the calibration and the measured cost.
"""
from __future__ import annotations

import math

import numpy as np

from navfusion.sim.categories import MP3D21, CategorySet
from navfusion.probabilities import IndexedProbabilities

# Probability that the net believes the right category in one close (<= near_m), frontal
# view. Design targets in the range reported for RedNet / Mask R-CNN on indoor scenes, not
# measured from those nets (their weights are not public).
ACCURACY: dict[str, float] = {
    "chair": 0.80, "table": 0.72, "picture": 0.55, "cabinet": 0.65, "cushion": 0.50,
    "sofa": 0.85, "bed": 0.90, "chest_of_drawers": 0.60, "plant": 0.50, "sink": 0.70,
    "toilet": 0.90, "stool": 0.55, "towel": 0.40, "tv_monitor": 0.75, "shower": 0.60,
    "bathtub": 0.80, "counter": 0.65, "fireplace": 0.70, "gym_equipment": 0.50,
    "seating": 0.55, "clothes": 0.35,
}
# Small or thin kinds: when the net gets them wrong it more often misses them altogether.
SMALL_KINDS: frozenset[str] = frozenset({"picture", "cushion", "plant", "towel", "clothes"})

# Look-alike pairs (symmetric) with a relative weight: the confusion structure.
LOOKALIKES: tuple[tuple[str, str, float], ...] = (
    ("sofa", "bed", 1.0), ("sofa", "seating", 1.5), ("bed", "seating", 0.5),
    ("chair", "stool", 1.5), ("chair", "seating", 1.5), ("stool", "seating", 1.0),
    ("chair", "sofa", 0.7), ("table", "counter", 1.5), ("table", "chest_of_drawers", 0.5),
    ("cabinet", "chest_of_drawers", 1.5), ("cabinet", "counter", 1.0), ("sink", "bathtub", 1.0),
    ("sink", "counter", 0.7), ("shower", "bathtub", 1.5), ("tv_monitor", "picture", 1.5),
    ("cushion", "sofa", 1.0), ("cushion", "bed", 0.5), ("cushion", "clothes", 0.7),
    ("towel", "clothes", 1.5), ("toilet", "sink", 0.7), ("fireplace", "cabinet", 0.5),
    ("gym_equipment", "chair", 0.5), ("gym_equipment", "table", 0.3), ("cabinet", "tv_monitor", 0.3),
)
# Weight of any unrelated category in a confusion, relative to a look-alike weight of 1; it
# keeps categories without look-alikes in a set (Gibson's toilet) confusable at all.
UNRELATED_WEIGHT = 0.02

# Categories plausible for a false positive on each kind of structure surface.
SURFACE_PRIORS: dict[str, dict[str, float]] = {
    "wall": {"picture": 3.0, "tv_monitor": 1.5, "cabinet": 1.5, "shower": 1.0, "fireplace": 0.7,
             "towel": 0.7, "chest_of_drawers": 0.5, "counter": 0.5},
    "floor": {"clothes": 1.0, "cushion": 0.8, "gym_equipment": 0.5, "table": 0.5, "bed": 0.4,
              "sofa": 0.4, "chair": 0.4, "stool": 0.4, "seating": 0.3},
    "ceiling": {"picture": 0.3},
}
SURFACES: tuple[str, ...] = ("wall", "floor", "ceiling")
# False positives are rarer on floors and ceilings than on walls.
SURFACE_RATE: tuple[float, ...] = (1.0, 0.7, 0.2)
# What a non-goal object (lamp, box, vase, a non-goal kind of the set) is most often taken for.
CLUTTER_LOOKALIKE: dict[str, float] = {
    "plant": 1.0, "picture": 1.0, "cabinet": 1.0, "table": 1.0, "chair": 0.8, "tv_monitor": 0.6,
    "cushion": 0.6, "chest_of_drawers": 0.5, "sofa": 0.4, "towel": 0.4, "clothes": 0.4,
    "counter": 0.4, "stool": 0.4,
}
CLUTTER_LOOKALIKE_DEFAULT = 0.2
# When the predictor knows each instance's kind (`instance_kinds`), a non-goal object is
# taken for the goal categories its kind resembles: these for clutter kinds, `LOOKALIKES`
# for goal kinds outside the category set (a stool is a chair to a Gibson net).
CLUTTER_KIND_LOOKALIKES: dict[str, dict[str, float]] = {
    "lamp": {"plant": 1.0, "tv_monitor": 0.2}, "vase": {"plant": 1.5},
    "box": {"cabinet": 0.6, "chest_of_drawers": 0.6, "tv_monitor": 0.3},
    "rug": {"clothes": 0.5, "towel": 0.5}, "bin": {"toilet": 0.3, "plant": 0.3, "stool": 0.3},
    "bookshelf_books": {"cabinet": 1.0, "tv_monitor": 0.4, "picture": 0.4},
}
# A non-goal kind that resembles nothing in the set is hallucinated this much less often.
UNRESEMBLING_CLUTTER = 0.25

_NOISE_POOL = 8192       # rows of the precomputed standard-normal pool
_MAX_DENSE_ID = 1 << 20  # instance ids below this are compacted by counting, not sorting
_OFF_LOGIT = -4.0        # logit of a class with no evidence (the bg baseline is 0)
# On an object's pixels the net leans away from background even before it settles on a
# class, so a right belief leaves little background mass for max-fusion to accumulate.
_OBJECT_BACKGROUND_LOGIT = -1.0
_FRAME_FIELDS = ("category", "instance", "depth", "cos_incidence")


def _frame_arrays(frame):
    """Validated (category, instance, depth, cos_incidence) arrays of a Frame-like object."""
    try:
        arrays = (frame.category, frame.instance, frame.depth, frame.cos_incidence)
    except AttributeError as e:
        raise TypeError(f"frame must have category, instance, depth and cos_incidence arrays "
                        f"(a navfusion.sim.render.Frame); {e}") from None
    shape = getattr(arrays[0], "shape", None)
    for name, a, kinds in zip(_FRAME_FIELDS, arrays, ("iu", "iu", "f", "f")):
        if not isinstance(a, np.ndarray):
            raise TypeError(f"frame.{name} must be a numpy array, got {type(a).__name__}")
        if a.ndim != 2 or a.size == 0 or a.shape != shape:
            raise ValueError(f"frame.{name} must be a non-empty (H, W) array like frame.category "
                             f"{shape}, got shape {a.shape}")
        if a.dtype.kind not in kinds:
            expected = "an integer" if kinds == "iu" else "a float"
            raise TypeError(f"frame.{name} must be {expected} array, got dtype {a.dtype}")
    return arrays


def _check_ranges(instance: np.ndarray, depth: np.ndarray, cos_incidence: np.ndarray) -> int:
    """Raise ValueError on impossible values; returns the largest instance id."""
    lo_id, hi_id = int(instance.min()), int(instance.max())
    if lo_id < -1:
        raise ValueError(f"frame.instance ids must be >= -1 (-1 = structure), got {lo_id}")
    d_lo, d_hi = float(depth.min()), float(depth.max())
    if not (d_lo >= 0.0 and d_hi < math.inf):  # NaN fails too
        raise ValueError(f"frame.depth must be finite and >= 0 metres, got range [{d_lo}, {d_hi}]")
    c_lo, c_hi = float(cos_incidence.min()), float(cos_incidence.max())
    if not (c_lo >= 0.0 and c_hi <= 1.0 + 1e-5):
        raise ValueError(f"frame.cos_incidence must lie in [0, 1], got range [{c_lo}, {c_hi}]")
    return hi_id


def _as_int16(category: np.ndarray) -> np.ndarray:
    """frame.category as C-contiguous int16 (the renderers' dtype); values that do not fit
    cannot be category ids."""
    if category.dtype != np.int16:
        lo, hi = int(category.min()), int(category.max())
        if lo < -1 or hi > np.iinfo(np.int16).max:
            raise ValueError(f"frame.category values must be category ids >= -1, got range [{lo}, {hi}]")
    return np.ascontiguousarray(category, dtype=np.int16)


def _check_categories(category: np.ndarray, M: int) -> None:
    lo, hi = int(category.min()), int(category.max())
    if lo < -1 or hi >= M:
        raise ValueError(f"frame.category values must lie in [-1, {M - 1}] for {M} goal categories, "
                         f"got range [{lo}, {hi}]")


class OraclePredictor:
    """Ground-truth semantics: one-hot rows over M + 1 channels (background = index M)."""

    def __init__(self, category_set: CategorySet):
        if not isinstance(category_set, CategorySet):
            raise TypeError(f"category_set must be a CategorySet, got {type(category_set).__name__}")
        self.category_set = category_set
        M = category_set.num_categories
        # Row 0 is background so that `category + 1` indexes it directly (-1 -> background).
        self._table = np.vstack([np.eye(M + 1, dtype=np.float32)[M], np.eye(M + 1, dtype=np.float32)[:M]])

    def predict(self, frame, rng: np.random.Generator | None = None) -> np.ndarray:
        """(H, W, M + 1) float32 one-hot probabilities of `frame.category`; `rng` is unused."""
        return self.predict_indexed(frame, rng).dense()

    def predict_indexed(self, frame, rng: np.random.Generator | None = None) -> IndexedProbabilities:
        """`predict` as the M + 1 one-hot rows and the row of each pixel."""
        category = frame.category if hasattr(frame, "category") else None
        if not isinstance(category, np.ndarray) or category.ndim != 2 or category.dtype.kind not in "iu":
            raise TypeError("frame.category must be an (H, W) integer array")
        _check_categories(category, self.category_set.num_categories)
        return IndexedProbabilities(self._table, category.astype(np.int64) + 1)


def _hash_uniform(ids: np.ndarray, seed: int, salt: int) -> np.ndarray:
    """(N,) float64 uniforms in [0, 1), a fixed function of (ids, seed, salt) (splitmix64)."""
    with np.errstate(over="ignore"):
        x = ids.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)
        x ^= np.uint64((seed * 0x632BE59BD9B4E019 + salt * 0x85EBCA77C2B2AE63) & 0xFFFFFFFFFFFFFFFF)
        x ^= x >> np.uint64(30)
        x *= np.uint64(0xBF58476D1CE4E5B9)
        x ^= x >> np.uint64(27)
        x *= np.uint64(0x94D049BB133111EB)
        x ^= x >> np.uint64(31)
    return (x >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


def _inverse_cdf(cdf: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Row-wise categorical draw: cdf (N, C) cumulative rows ending at 1, u (N,) -> (N,) int."""
    return np.minimum((cdf < u[:, None]).sum(axis=1), cdf.shape[1] - 1)


def _lookalike_weights(kinds: tuple[str, ...]) -> np.ndarray:
    """(M, M) symmetric look-alike weights between the kinds of a category set, 0 on the diagonal."""
    index = {k: i for i, k in enumerate(kinds)}
    W = np.zeros((len(kinds), len(kinds)))
    for a, b, w in LOOKALIKES:
        if a in index and b in index:
            W[index[a], index[b]] = W[index[b], index[a]] = w
    return W


def _prior_cdf(kinds: tuple[str, ...], weights: dict[str, float], default: float = 0.0):
    """Cumulative distribution over the kinds from a weight table; (cdf (M,), total weight)."""
    w = np.array([weights.get(k, default) for k in kinds], dtype=np.float64)
    total = w.sum()
    if total <= 0:
        return np.linspace(1.0 / len(kinds), 1.0, len(kinds)), 0.0
    return np.cumsum(w) / total, total


def _check_param(name: str, value, lo: float, hi: float = math.inf, lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v) and not (v == math.inf and hi == math.inf):
        raise ValueError(f"{name} must be finite, got {value}")
    if v < lo or (lo_open and v == lo) or v > hi:
        left = "(" if lo_open else "["
        raise ValueError(f"{name} must lie in {left}{lo}, {hi}], got {value}")
    return v


class _CellGrid:
    """The coarse grid of square noise cells over an H x W frame, and 2 x 2-cell blobs.

    cell: (H*W,) intp cell of each pixel (row-major); rows, cols: grid size; blob: (cells,)
    intp blob of each cell."""

    def __init__(self, H: int, W: int, size: int):
        self.H, self.W, self.size = H, W, size
        self.rows, self.cols = math.ceil(H / size), math.ceil(W / size)
        self.cells = self.rows * self.cols
        r, c = np.arange(H) // size, np.arange(W) // size
        self.cell = (r[:, None] * self.cols + c[None, :]).ravel().astype(np.intp)
        cr, cc = np.divmod(np.arange(self.cells), self.cols)
        self.blob = ((cr // 2) * math.ceil(self.cols / 2) + cc // 2).astype(np.intp)
        self.blobs = int(self.blob[-1]) + 1
        self.pixel_index = np.arange(H * W, dtype=np.intp)


class NoisyPredictor:
    """A seeded model of a real segmenter's errors (see the module docstring).

    Parameters (all keyword-only after `seed`; defaults are the calibrated model of
    `docs/predictor.md`):
      seed: int, fixes the persistent per-instance traits (which objects are hard, what
        clutter looks like); pass a different seed per house. Per-view randomness comes from
        the `rng` given to `predict`.
      accuracy: {kind or category name: probability} overrides of `ACCURACY`, each in (0, 1].
      temperature (> 0): softmax temperature; above 1 flattens every confidence.
      strength (> 0): mean logit margin of the believed class in a close frontal view.
      strength_sd (>= 0): per-view spread of that margin.
      near_m (>= 0), range_m (> 0): distances in metres; the view quality
        q = exp(-max(0, d - near_m) / range_m) * max(cos, 0.1) ** grazing_exp
        scales confidence and noise, and accuracy in poor views:
        p = accuracy * min(1, q / good_quality) ** quality_exp.
      good_quality (in (0, 1]), quality_exp (>= 0): views better than good_quality (about
        2.5 m, frontal) are as accurate as close ones; worse ones lose accuracy this fast.
      grazing_exp (>= 0): how fast grazing views (small cos_incidence) lose quality.
      miss_share, small_miss_share (in [0, 1]): share of wrong beliefs that are missed
        detections (predicted background), for ordinary and for `SMALL_KINDS`.
      easy_accuracy, hard_accuracy (0 <= hard < easy <= 1): per-view probability of a right
        belief (close, frontal) for an easy and for a hard instance. Whether an instance is
        hard is a persistent trait; the share of hard instances of category c is set so that
        the mean is accuracy[c]: (easy - acc) / (easy - hard). Hard instances mostly drift to
        one fixed look-alike, so their errors repeat from view to view, as a real net's do.
      wrong_confidence (> 0): margin of a wrong belief relative to a right one.
      lookalike_leak (>= 0): how much evidence the believed class lends its look-alikes.
      cell_noise (>= 0), far_cell_noise (>= 0): logit noise std per cell segment,
        cell_noise * (1 + far_cell_noise * (1 - q)).
      structure_strength (> 0): background logit margin on walls, floors and ceilings.
      false_positive_rate (in [0, 1]): probability that a blob of 2 x 2 cells of frontal, close
        wall shows a false detection with all of `SURFACE_PRIORS` in the set (x SURFACE_RATE for
        floors, ceilings; x the share of the surface's prior weight the set covers; doubles at
        q = 0).
      fp_margin, fp_margin_sd (>= 0): logit margin of a false positive over background; its
        confidence is about sigmoid(margin).
      clutter_confusion (in [0, 0.5]): mean per-view probability that a non-goal object is
        taken for its look-alike goal category (grows to double at q = 0).
      instance_kinds: optional sequence, the object kind of instance id i at index i (e.g.
        `[o.kind for o in house.objects]`). With it, non-goal objects are mistaken for what
        their kind resembles (`CLUTTER_KIND_LOOKALIKES`, `LOOKALIKES`); without it, for a
        category drawn from `CLUTTER_LOOKALIKE`.
      cells_across (int >= 1): noise cells per image row (square cells; 20 -> 8 px at 160 x 120).
      far_depth_m (> 0): depth assumed where the frame has none (out of range, no hit).
      floor_gradient (> 0): relative depth change per cell row above which structure is taken
        for floor (below its negative: ceiling).
    """

    def __init__(self, category_set: CategorySet, seed: int = 0, *, accuracy: dict | None = None,
                 temperature: float = 1.0, strength: float = 4.0, strength_sd: float = 1.2,
                 near_m: float = 1.0, range_m: float = 3.0, grazing_exp: float = 1.0,
                 good_quality: float = 0.5, quality_exp: float = 1.0,
                 miss_share: float = 0.45, small_miss_share: float = 0.65,
                 easy_accuracy: float = 0.97, hard_accuracy: float = 0.3,
                 wrong_confidence: float = 0.75, lookalike_leak: float = 0.4,
                 cell_noise: float = 0.6, far_cell_noise: float = 1.0,
                 structure_strength: float = 5.0, false_positive_rate: float = 0.04,
                 fp_margin: float = 0.5, fp_margin_sd: float = 1.5,
                 clutter_confusion: float = 0.15, instance_kinds=None,
                 cells_across: int = 20, far_depth_m: float = 5.0, floor_gradient: float = 0.06):
        if not isinstance(category_set, CategorySet):
            raise TypeError(f"category_set must be a CategorySet, got {type(category_set).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        if isinstance(cells_across, bool) or not isinstance(cells_across, (int, np.integer)) or cells_across < 1:
            raise ValueError(f"cells_across must be an int >= 1, got {cells_across!r}")
        self.category_set = category_set
        self.seed = int(seed)
        self.cells_across = int(cells_across)
        self.temperature = _check_param("temperature", temperature, 0.0, lo_open=True)
        self.strength = _check_param("strength", strength, 0.0, lo_open=True)
        self.strength_sd = _check_param("strength_sd", strength_sd, 0.0)
        self.near_m = _check_param("near_m", near_m, 0.0)
        self.range_m = _check_param("range_m", range_m, 0.0, lo_open=True)
        self.grazing_exp = _check_param("grazing_exp", grazing_exp, 0.0)
        self.good_quality = _check_param("good_quality", good_quality, 0.0, 1.0, lo_open=True)
        self.quality_exp = _check_param("quality_exp", quality_exp, 0.0)
        self.easy_accuracy = _check_param("easy_accuracy", easy_accuracy, 0.0, 1.0, lo_open=True)
        self.hard_accuracy = _check_param("hard_accuracy", hard_accuracy, 0.0, 1.0)
        if not self.hard_accuracy < self.easy_accuracy:
            raise ValueError(f"hard_accuracy ({hard_accuracy}) must be below easy_accuracy ({easy_accuracy})")
        self.wrong_confidence = _check_param("wrong_confidence", wrong_confidence, 0.0, lo_open=True)
        self.lookalike_leak = _check_param("lookalike_leak", lookalike_leak, 0.0)
        self.cell_noise = _check_param("cell_noise", cell_noise, 0.0)
        self.far_cell_noise = _check_param("far_cell_noise", far_cell_noise, 0.0)
        self.structure_strength = _check_param("structure_strength", structure_strength, 0.0, lo_open=True)
        self.false_positive_rate = _check_param("false_positive_rate", false_positive_rate, 0.0, 1.0)
        self.fp_margin = _check_param("fp_margin", fp_margin, -math.inf)
        self.fp_margin_sd = _check_param("fp_margin_sd", fp_margin_sd, 0.0)
        self.clutter_confusion = _check_param("clutter_confusion", clutter_confusion, 0.0, 0.5)
        self.far_depth_m = _check_param("far_depth_m", far_depth_m, 0.0, lo_open=True)
        self.floor_gradient = _check_param("floor_gradient", floor_gradient, 0.0, lo_open=True)
        miss = _check_param("miss_share", miss_share, 0.0, 1.0)
        small_miss = _check_param("small_miss_share", small_miss_share, 0.0, 1.0)

        kinds = category_set.kinds
        M = category_set.num_categories
        self._M = M
        acc = {k: ACCURACY.get(k, 0.6) for k in kinds}
        for name, p in (accuracy or {}).items():
            kind = kinds[category_set.index(name)]  # raises ValueError on unknown names
            acc[kind] = _check_param(f"accuracy[{name!r}]", p, 0.0, 1.0, lo_open=True)
        self.accuracy = np.array([acc[k] for k in kinds])
        self._hard_share = np.clip((self.easy_accuracy - self.accuracy)
                                   / (self.easy_accuracy - self.hard_accuracy), 0.0, 1.0)
        miss_shares = np.array([small_miss if k in SMALL_KINDS else miss for k in kinds])

        # What a wrong belief is, per true class (rows) over believed classes (columns):
        # goal rows split between background (a missed detection) and look-alikes; the
        # background row (clutter) holds what non-goal objects are taken for.
        look = _lookalike_weights(kinds)
        confusion = look + UNRELATED_WEIGHT * (1.0 - np.eye(M)) if M > 1 else np.ones((1, 1))
        wrong = np.zeros((M + 1, M + 1))
        wrong[:M, :M] = (1.0 - miss_shares)[:, None] * confusion / confusion.sum(axis=1, keepdims=True)
        wrong[:M, M] = miss_shares
        clutter_cdf, _ = _prior_cdf(kinds, CLUTTER_LOOKALIKE, CLUTTER_LOOKALIKE_DEFAULT)
        wrong[M, :M] = np.diff(clutter_cdf, prepend=0.0)
        self._wrong_cdf = np.cumsum(wrong, axis=1)
        self._wrong_cdf[:, -1] = 1.0
        self._clutter_rows, self._clutter_resemblance = self._clutter_tables(instance_kinds)
        # Leak rows (M + 1, M + 1): evidence the believed class b lends each look-alike j.
        self._leak = np.zeros((M + 1, M + 1), dtype=np.float32)
        row_max = look.max(axis=1, keepdims=True)
        self._leak[:M, :M] = np.divide(look, row_max, out=np.zeros_like(look), where=row_max > 0)
        self._base_row = np.full(M + 1, _OFF_LOGIT, dtype=np.float32)
        self._base_row[M] = _OBJECT_BACKGROUND_LOGIT
        self._surface_cdf = np.empty((len(SURFACES), M))
        self._surface_rate = np.empty(len(SURFACES))
        for s, name in enumerate(SURFACES):
            cdf, total = _prior_cdf(kinds, SURFACE_PRIORS[name])
            self._surface_cdf[s] = cdf
            # A net that knows fewer of the plausible categories has fewer to hallucinate.
            self._surface_rate[s] = SURFACE_RATE[s] * total / sum(SURFACE_PRIORS[name].values())
        pool_rng = np.random.default_rng([self.seed, 0x5EED])
        self._noise_pool = pool_rng.standard_normal((_NOISE_POOL, M + 1), dtype=np.float32)
        self._grids: dict[tuple[int, int], _CellGrid] = {}
        self._traits = np.empty((0, 3))

    def _clutter_tables(self, instance_kinds):
        """Per instance id (plus a last row for unknown ids): the cumulative distribution
        (n + 1, M + 1) of what it is mistaken for if it is clutter, and how readily (n + 1,)."""
        kinds = self.category_set.kinds
        generic = self._wrong_cdf[self._M]
        if instance_kinds is None:
            return generic[None, :], np.ones(1)
        if isinstance(instance_kinds, str) or not all(isinstance(k, str) for k in instance_kinds):
            raise TypeError("instance_kinds must be a sequence of kind names (str), one per instance id")
        rows, resemblance = [], []
        for kind in instance_kinds:
            if kind in kinds:  # a goal instance: its clutter row is never used
                weights = np.zeros(len(kinds))
            elif kind in CLUTTER_KIND_LOOKALIKES:
                weights = np.array([CLUTTER_KIND_LOOKALIKES[kind].get(k, 0.0) for k in kinds])
            else:
                if kind not in MP3D21:
                    raise ValueError(f"unknown object kind {kind!r} in instance_kinds; expected an MP3D "
                                     f"category or one of {sorted(CLUTTER_KIND_LOOKALIKES)}")
                weights = _lookalike_weights(tuple(kinds) + (kind,))[-1, :-1]
            if weights.sum() > 0:
                rows.append(np.append(np.cumsum(weights) / weights.sum(), 1.0))
                resemblance.append(min(1.0, weights.max()))
            else:
                rows.append(generic)
                resemblance.append(UNRESEMBLING_CLUTTER)
        rows.append(generic)
        resemblance.append(1.0)
        return np.array(rows), np.array(resemblance)

    @property
    def num_channels(self) -> int:
        """M + 1: the goal categories then background."""
        return self._M + 1

    def _grid(self, H: int, W: int) -> "_CellGrid":
        grid = self._grids.get((H, W))
        if grid is None:
            grid = self._grids[(H, W)] = _CellGrid(H, W, max(1, math.ceil(W / self.cells_across)))
        return grid

    def _quality(self, depth_m: np.ndarray, cos: np.ndarray) -> np.ndarray:
        """View quality in (0, 1] from mean depth (m) and mean |cos incidence|."""
        far = np.maximum(depth_m - self.near_m, 0.0) / self.range_m
        return np.exp(-far) * np.maximum(cos, 0.1) ** self.grazing_exp

    def predict(self, frame, rng: np.random.Generator) -> np.ndarray:
        """(H, W, M + 1) float32 class probabilities of one frame; rows sum to 1.

        frame: a `navfusion.sim.render.Frame` (category, instance, depth, cos_incidence are
        read; rgb is not). Deterministic given the frame, `seed` and the state of `rng`.
        """
        return self.predict_indexed(frame, rng).dense()

    def predict_indexed(self, frame, rng: np.random.Generator) -> IndexedProbabilities:
        """`predict` as one probability row per combo (an instance in one noise cell) and the
        combo of each pixel: the same values, without writing the (H, W, M + 1) image."""
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        category, instance, depth, cos_incidence = _frame_arrays(frame)
        M, K = self._M, self._M + 1
        H, W = category.shape
        hi_id = _check_ranges(instance, depth, cos_incidence)

        # Combos, the (instance, noise cell) pieces all per-pixel noise is drawn for, and the
        # segments (visible instances, structure = -1) they belong to.
        grid = self._grid(H, W)
        combo, combo_ids, combo_cell, combo_cat, combo_pixel = self._combos(instance, category, hi_id, grid)
        if combo_cat.min() < -1 or combo_cat.max() >= M:
            raise ValueError(f"frame.category values must lie in [-1, {M - 1}] for {M} goal categories, "
                             f"got range [{combo_cat.min()}, {combo_cat.max()}]")
        new_seg = np.empty(len(combo_ids), dtype=bool)  # combos come sorted by instance id
        new_seg[0] = True
        np.not_equal(combo_ids[1:], combo_ids[:-1], out=new_seg[1:])
        combo_seg = np.cumsum(new_seg) - 1
        seg_start = np.flatnonzero(new_seg)
        seg_ids, seg_cat = combo_ids[seg_start], combo_cat[seg_start]
        if not np.array_equal(combo_cat, seg_cat[combo_seg]):  # pixels agree within pieces, pieces too
            raise ValueError("frame.category must be constant over each instance id (one category per instance)")
        combo_depth, combo_q, seg_q = self._view_quality(combo, combo_pixel, combo_seg, len(seg_ids),
                                                         depth, cos_incidence)

        # Logits: one belief row per object, copied to its combos; structure and noise per combo.
        logits = np.full((len(seg_ids), K), _OFF_LOGIT, dtype=np.float32)
        logits[:, M] = 0.0
        is_structure = (seg_ids < 0) & (seg_cat < 0)
        objects = np.flatnonzero(~is_structure)
        if len(objects):
            logits[objects] = self._object_logits(seg_ids[objects], seg_cat[objects], seg_q[objects], rng)
        Z = np.take(logits, combo_seg, axis=0)
        structure_rows = np.flatnonzero(is_structure[combo_seg])
        if len(structure_rows):
            self._structure_logits(Z, structure_rows, combo_cell[structure_rows], combo_depth[structure_rows],
                                   combo_q[structure_rows], grid, rng)
        noise = np.take(self._noise_pool, rng.integers(0, _NOISE_POOL, len(Z)), axis=0)
        noise *= (self.cell_noise * (1.0 + self.far_cell_noise * (1.0 - combo_q))).astype(np.float32)[:, None]
        Z += noise
        if self.temperature != 1.0:
            Z *= np.float32(1.0 / self.temperature)
        # Logits are bounded by construction; the clip only guards extreme temperatures and
        # is much cheaper than a row-wise max.
        np.clip(Z, -80.0, 80.0, out=Z)
        np.exp(Z, out=Z)
        Z /= (Z @ np.ones(K, dtype=np.float32))[:, None]
        return IndexedProbabilities(Z, combo.reshape(H, W))

    def _view_quality(self, combo, combo_pixel, combo_seg, n_seg, depth, cos_incidence):
        """Mean depth (m) and view quality of each combo, and the quality of each segment.

        Measured on each piece's own pixels (not its cell's), so that a near object in front
        of a far wall is judged by its own distance. Means over every other row and column
        are as good and four times cheaper; a piece with no such pixel uses its own
        representative pixel `combo_pixel`."""
        H, W = depth.shape
        n_combo = len(combo_pixel)
        far = np.float32(self.far_depth_m)
        if combo.dtype == np.int64 and depth.dtype == np.float32 and cos_incidence.dtype == np.float32 \
                and depth.flags.c_contiguous and cos_incidence.flags.c_contiguous:
            from navfusion import _render  # the three bincounts below in one C++ pass, bit for bit

            n_sub, d_sum, c_sum = _render.combo_view_sums(combo, depth, cos_incidence, n_combo, float(far))
        else:
            sub = combo.reshape(H, W)[::2, ::2].ravel()
            depth_sub = depth[::2, ::2]
            n_sub = np.bincount(sub, minlength=n_combo).astype(np.float64)
            d_sum = np.bincount(sub, weights=np.where(depth_sub > 0, depth_sub, far).ravel(), minlength=n_combo)
            c_sum = np.bincount(sub, weights=cos_incidence[::2, ::2].ravel(), minlength=n_combo)
        lone = np.flatnonzero(n_sub == 0)
        if len(lone):
            d = depth.ravel()[combo_pixel[lone]]
            d_sum[lone] = np.where(d > 0, d, far)
            c_sum[lone] = cos_incidence.ravel()[combo_pixel[lone]]
            n_sub[lone] = 1.0
        combo_depth = d_sum / n_sub
        combo_q = self._quality(combo_depth, c_sum / n_sub)
        seg_n = np.bincount(combo_seg, weights=n_sub, minlength=n_seg)
        seg_q = self._quality(np.bincount(combo_seg, weights=d_sum, minlength=n_seg) / seg_n,
                              np.bincount(combo_seg, weights=c_sum, minlength=n_seg) / seg_n)
        return combo_depth, combo_q, seg_q

    def _combos(self, instance: np.ndarray, category: np.ndarray, hi_id: int, grid: "_CellGrid"):
        """Compact a frame into its (instance, noise cell) pieces, sorted by instance id then cell.

        Returns the combo of each pixel (H*W,) intp and per combo its instance id, cell,
        category and one of its pixels (flat index). An instance must carry one category (as
        the renderer guarantees); this is checked.
        """
        if hi_id + 2 > _MAX_DENSE_ID:
            return self._combos_sparse(instance, category, grid)
        # One C++ pass (csrc/segments.cpp) over dense tables of hi_id + 2 ids and ids x cells
        # keys; ids are in [-1, hi_id] (checked), so int32 holds them.
        from navfusion import _render

        ok, combo, ids, cells, cats, pixel = _render.frame_combos(
            np.ascontiguousarray(instance, dtype=np.int32), _as_int16(category), grid.cell, grid.cells, hi_id)
        if not ok:
            raise ValueError("frame.category must be constant over each instance id (one category per instance)")
        return combo, ids, cells, cats, pixel

    @staticmethod
    def _combos_sparse(instance: np.ndarray, category: np.ndarray, grid: "_CellGrid"):
        """`_combos` for huge instance ids: the ids are ranked by sorting instead of a table."""
        uniq_ids, seg = np.unique(instance.ravel(), return_inverse=True)
        key = seg.ravel() * grid.cells
        key += grid.cell
        size = len(uniq_ids) * grid.cells
        seen = np.zeros(size, dtype=bool)
        seen[key] = True
        present = np.flatnonzero(seen)
        lut = np.empty(size, dtype=np.intp)
        lut[present] = np.arange(len(present))
        combo = np.take(lut, key)
        pixel = np.empty(len(present), dtype=np.intp)
        pixel[combo] = grid.pixel_index
        flat_category = category.ravel()
        combo_cat = flat_category[pixel]
        if not np.array_equal(np.take(combo_cat, combo), flat_category):
            raise ValueError("frame.category must be constant over each instance id (one category per instance)")
        seg, cells = np.divmod(present, grid.cells)
        return combo, uniq_ids[seg], cells, combo_cat.astype(np.intp), pixel

    def _persistent_traits(self, ids: np.ndarray) -> np.ndarray:
        """(n, 3) float64 uniforms fixed per (seed, instance id): how hard a goal object is,
        which wrong class it (or a clutter object) drifts to, how confusable clutter is."""
        top = int(ids.max()) + 2
        if top > len(self._traits):
            size = max(top, 2 * len(self._traits), 256)
            all_ids = np.arange(-1, size - 1)
            self._traits = np.stack([_hash_uniform(all_ids, self.seed, salt) for salt in range(3)], axis=1)
        return self._traits[ids + 1]

    def _object_logits(self, ids, cat, q, rng):
        """(n, M + 1) float32 logits of the n visible objects in this view.

        ids (n,) instance ids, cat (n,) goal category or -1 (clutter), q (n,) view quality.
        Each object gets one belief per view: right (its category; background for clutter)
        or wrong (a look-alike, or for goal objects a missed detection).
        """
        M, n = self._M, len(ids)
        goal = cat >= 0
        truth = np.where(goal, cat, M)
        traits = self._persistent_traits(ids)
        hard = goal & (traits[:, 0] < self._hard_share[truth % M])
        p_goal = (np.where(hard, self.hard_accuracy, self.easy_accuracy)
                  * np.minimum(q / self.good_quality, 1.0) ** self.quality_exp)
        clutter_row = np.minimum(ids, len(self._clutter_rows) - 1)
        confusability = 2.0 * self.clutter_confusion * traits[:, 2] * self._clutter_resemblance[clutter_row]
        p_clutter = 1.0 - np.minimum(confusability * (2.0 - q), 1.0)
        u_correct, u_wrong, u_persist, u_leak, u_runner = rng.random((5, n))
        correct = u_correct < np.where(goal, p_goal, p_clutter)
        # Hard objects mostly drift to one fixed wrong class, clutter always resembles the
        # same thing; the errors of easy objects vary from view to view.
        persistent = ~goal | (hard & (u_persist < 0.8))
        u_wrong = np.where(persistent, traits[:, 1], u_wrong)
        wrong_cdf = np.where(goal[:, None], self._wrong_cdf[truth], self._clutter_rows[clutter_row])
        believed = np.where(correct, truth, _inverse_cdf(wrong_cdf, u_wrong))
        s = self.strength * (0.4 + 0.6 * q) + self.strength_sd * rng.standard_normal(n)
        s = np.clip(s * np.where(correct, 1.0, self.wrong_confidence), 0.5, 3.0 * self.strength).astype(np.float32)
        rows = self._leak[believed] * (self.lookalike_leak * (s - _OFF_LOGIT) * u_leak.astype(np.float32))[:, None]
        rows += self._base_row
        r = np.arange(n)
        rows[r, believed] = s
        # When wrong, the truth is usually the runner-up.
        rows[r, truth] = np.where(correct, s, s * (0.2 + 0.7 * u_runner).astype(np.float32))
        return rows

    def _structure_logits(self, Z, rows, cells, depth_m, q, grid, rng):
        """Background margins and coherent false-positive blobs on walls, floors, ceilings.

        Z (n_combo, M + 1) float32 is edited in place at `rows`, the structure combos, whose
        noise cells, mean depths (m) and view qualities are `cells`, `depth_m`, `q`.
        """
        M = self._M
        background = (self.structure_strength * (0.5 + 0.5 * q)).astype(np.float32)
        Z[rows, M] = background
        surface = self._surfaces(cells, depth_m, grid)
        blob = grid.blob[cells]
        u_blob, u_category = rng.random((2, grid.blobs))
        margin = self.fp_margin + self.fp_margin_sd * rng.standard_normal(grid.blobs)
        rate = self.false_positive_rate * self._surface_rate[surface] * (2.0 - q)
        fp = np.flatnonzero(u_blob[blob] < rate)
        if len(fp):
            # The cells of a blob share one category and one margin: a coherent detection.
            fp_category = _inverse_cdf(self._surface_cdf[surface[fp]], u_category[blob[fp]])
            Z[rows[fp], fp_category] = background[fp] + margin[blob[fp]].astype(np.float32)

    def _surfaces(self, cells: np.ndarray, depth_m: np.ndarray, grid: "_CellGrid") -> np.ndarray:
        """Surface kind (index into SURFACES) of structure in `cells` with mean depths
        `depth_m`, from how its depth changes down the image: a floor's planar depth falls
        row by row below the horizon, a level view of a wall keeps it, a ceiling's rises."""
        d = np.full(grid.cells + 2 * grid.cols, np.nan)  # a NaN row above and below the grid
        d[cells + grid.cols] = depth_m
        up, down = d[cells], d[cells + 2 * grid.cols]
        up_ok, down_ok = ~np.isnan(up), ~np.isnan(down)
        steps = np.maximum(up_ok.astype(np.float64) + down_ok, 1.0)
        fall = (np.where(up_ok, up, depth_m) - np.where(down_ok, down, depth_m)) / (depth_m * steps)
        return (fall > self.floor_gradient) + 2 * (fall < -self.floor_gradient)


def make_predictor(name: str, category_set: CategorySet, seed: int = 0, **kw):
    """The predictor called `name`: "oracle" (no parameters) or "noisy" (NoisyPredictor(**kw))."""
    if name == "oracle":
        if kw:
            raise ValueError(f"the oracle predictor takes no parameters, got {sorted(kw)}")
        return OraclePredictor(category_set)
    if name == "noisy":
        return NoisyPredictor(category_set, seed, **kw)
    raise ValueError(f"unknown predictor {name!r}; expected 'oracle' or 'noisy'")
