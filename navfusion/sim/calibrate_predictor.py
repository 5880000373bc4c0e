"""Measure a semantic predictor and write its calibration report (`docs/predictor.md`).

    python -m navfusion.sim.calibrate_predictor [--houses 6] [--frames 60] [--out docs/predictor.md]

What it measures, on frames rendered from generated houses (or, with --synthetic, on
`synthetic_frame`s that need no renderer):
  * single-frame pixel recall / precision per category and the look-alike confusions
    (`PixelCalibration`);
  * reliability: accuracy of the argmax per confidence bin, and the expected calibration
    error ECE = sum_b n_b / N * |acc_b - conf_b|;
  * identification with and without multi-view fusion: 8 views of the same object are
    back-projected into 5 cm voxels; a voxel's single-view prediction is the per-class max
    of its pixels in that view, its n-view prediction the per-class max over the first n
    views that saw it, renormalised (the paper's fusion); a point is identified as goal c
    when p_c > tau. Scored on the voxels seen by >= 5 views, so every n scores the same points;
  * the predictor's cost in microseconds per frame at 160x120 and 640x480.

The pieces (`PixelCalibration`, `identification_scores`, `fuse_max`, `synthetic_frame`) take
plain frames and arrays, so tests and other tools can use them without houses.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
import os
import time

import numpy as np

from navfusion.camera import Intrinsics, backproject, camera_to_world
from navfusion.sim.categories import CategorySet, get_category_set
from navfusion.sim.predictor import LOOKALIKES, SMALL_KINDS, make_predictor
from navfusion.sim.render import Frame

CAMERA_HEIGHT_M = 0.88
MIN_DEPTH_M, MAX_DEPTH_M = 0.5, 5.0
THRESHOLDS = (0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95)


def truth_labels(frame, category_set: CategorySet) -> np.ndarray:
    """(H, W) intp true class per pixel: the goal category, or M for background."""
    M = category_set.num_categories
    c = np.asarray(frame.category).astype(np.intp)
    return np.where(c >= 0, c, M)


class PixelCalibration:
    """Accumulates single-frame pixel statistics of a predictor over many frames.

    confusion: (M + 1, M + 1) int64 counts, rows = true class, columns = argmax class.
    bins: reliability bins of the argmax confidence (n_bins equal bins over [0, 1]).
    """

    def __init__(self, category_set: CategorySet, n_bins: int = 10):
        if n_bins < 1:
            raise ValueError(f"n_bins must be >= 1, got {n_bins}")
        self.category_set = category_set
        K = category_set.num_categories + 1
        self.confusion = np.zeros((K, K), dtype=np.int64)
        self.n_bins = n_bins
        self.bin_count = np.zeros(n_bins, dtype=np.int64)
        self.bin_confidence = np.zeros(n_bins)
        self.bin_correct = np.zeros(n_bins, dtype=np.int64)

    def update(self, probs: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Add one frame: probs (H, W, M + 1), truth (H, W) true classes, mask (H, W) bool of
        the pixels to count (e.g. depth > 0), all pixels if None."""
        K = self.confusion.shape[0]
        if probs.ndim != 3 or probs.shape[-1] != K or probs.shape[:2] != truth.shape:
            raise ValueError(f"probs {probs.shape} and truth {truth.shape} must be (H, W, {K}) and (H, W)")
        p = probs.reshape(-1, K)
        t = truth.ravel()
        if mask is not None:
            p, t = p[mask.ravel()], t[mask.ravel()]
        pred = p.argmax(axis=1)
        conf = p[np.arange(len(p)), pred]
        self.confusion += np.bincount(t * K + pred, minlength=K * K).reshape(K, K)
        b = np.minimum((conf * self.n_bins).astype(np.intp), self.n_bins - 1)
        self.bin_count += np.bincount(b, minlength=self.n_bins)
        self.bin_confidence += np.bincount(b, weights=conf, minlength=self.n_bins)
        self.bin_correct += np.bincount(b, weights=(pred == t), minlength=self.n_bins).astype(np.int64)

    def per_category(self) -> list[dict]:
        """Per class (goal categories, then background): pixels, recall, precision."""
        rows = []
        names = list(self.category_set.names) + ["background"]
        for c, name in enumerate(names):
            true_n = self.confusion[c].sum()
            pred_n = self.confusion[:, c].sum()
            hit = self.confusion[c, c]
            rows.append({"name": name, "pixels": int(true_n),
                         "recall": hit / true_n if true_n else math.nan,
                         "precision": hit / pred_n if pred_n else math.nan,
                         "missed": self.confusion[c, -1] / true_n if true_n and c < len(names) - 1 else math.nan})
        return rows

    def lookalike_pairs(self) -> list[dict]:
        """For each look-alike pair (a, b) of the set: share of a's pixels predicted b and back."""
        kinds = self.category_set.kinds
        out = []
        for a, b, _ in LOOKALIKES:
            if a in kinds and b in kinds:
                i, j = kinds.index(a), kinds.index(b)
                na, nb = self.confusion[i].sum(), self.confusion[j].sum()
                out.append({"a": self.category_set.names[i], "b": self.category_set.names[j],
                            "a_as_b": self.confusion[i, j] / na if na else math.nan,
                            "b_as_a": self.confusion[j, i] / nb if nb else math.nan})
        return out

    def reliability(self) -> tuple[list[dict], float]:
        """(bins, ECE): per bin its confidence range, pixel share, mean confidence, accuracy."""
        total = self.bin_count.sum()
        bins, ece = [], 0.0
        for b in range(self.n_bins):
            n = self.bin_count[b]
            conf = self.bin_confidence[b] / n if n else math.nan
            acc = self.bin_correct[b] / n if n else math.nan
            if n:
                ece += n / total * abs(acc - conf)
            bins.append({"lo": b / self.n_bins, "hi": (b + 1) / self.n_bins, "share": n / total if total else 0.0,
                         "confidence": conf, "accuracy": acc})
        return bins, ece

    def background_false_positive_rate(self) -> float:
        """Share of background pixels whose argmax is a goal category."""
        bg = self.confusion[-1]
        return float(bg[:-1].sum() / bg.sum()) if bg.sum() else math.nan


def fuse_max(probs: np.ndarray, axis: int = 0) -> np.ndarray:
    """The paper's multi-view fusion: per-class max over `axis` (the views), then each
    distribution renormalised to sum 1. probs (..., M + 1) with views along `axis`."""
    m = np.max(probs, axis=axis)
    return m / m.sum(axis=-1, keepdims=True)


def identification_scores(probs: np.ndarray, truth: np.ndarray, M: int,
                          thresholds=THRESHOLDS) -> list[dict]:
    """Identification quality of points with class probabilities probs (N, M + 1) and true
    classes truth (N,) (M = background). A point is identified as goal category c when
    p_c > tau. Returns per tau: identified points, precision (identified correctly /
    identified) and recall (goal points identified correctly / goal points)."""
    goal_p = probs[:, :M]
    best = goal_p.argmax(axis=1)
    best_p = goal_p[np.arange(len(goal_p)), best]
    goal_points = int((truth < M).sum())
    out = []
    for tau in thresholds:
        found = best_p > tau
        correct = int((found & (best == truth)).sum())
        n = int(found.sum())
        out.append({"tau": tau, "identified": n, "precision": correct / n if n else math.nan,
                    "recall": correct / goal_points if goal_points else math.nan})
    return out


@dataclass
class SyntheticObject:
    """A vertical rectangle standing on the floor, facing the camera up to `yaw_rad`.

    depth_m: planar distance; lateral_m: centre offset to the right; width_m, height_m: size;
    category: goal category id or -1 (clutter); instance_id >= 0.
    """

    instance_id: int
    category: int
    depth_m: float
    lateral_m: float = 0.0
    width_m: float = 0.6
    height_m: float = 0.8
    yaw_rad: float = 0.0


def synthetic_frame(objects, intrinsics: Intrinsics, wall_m: float = 5.5,
                    camera_height_m: float = CAMERA_HEIGHT_M, max_depth_m: float = MAX_DEPTH_M) -> Frame:
    """A Frame of a level camera facing a frontal wall at `wall_m` over a floor, with the
    `objects` (SyntheticObject) in front; depth and incidence are exact for this geometry and
    depth outside [0.5, max_depth_m] is 0, as the renderer does."""
    rays = intrinsics.rays()
    x, y = rays[..., 0], rays[..., 1]
    norm = np.linalg.norm(rays, axis=-1)
    H, W = intrinsics.height, intrinsics.width
    depth = np.full((H, W), wall_m, dtype=np.float32)
    cos = (1.0 / norm).astype(np.float32)
    with np.errstate(divide="ignore"):
        floor_t = np.where(y > 0, camera_height_m / np.where(y > 0, y, 1.0), np.inf)
    on_floor = floor_t < depth
    depth[on_floor] = floor_t[on_floor]
    cos[on_floor] = (y / norm)[on_floor]
    category = np.full((H, W), -1, dtype=np.int16)
    instance = np.full((H, W), -1, dtype=np.int32)
    for o in sorted(objects, key=lambda o: -o.depth_m):  # far to near: nearer ones overwrite
        d = o.depth_m
        height_above_floor = camera_height_m - y * d
        inside = ((np.abs(x * d - o.lateral_m) <= o.width_m / 2) & (height_above_floor >= 0)
                  & (height_above_floor <= o.height_m) & (d < depth))
        depth[inside] = d
        normal_x, normal_z = math.sin(o.yaw_rad), -math.cos(o.yaw_rad)
        cos[inside] = (np.abs(x * normal_x + normal_z) / norm)[inside]
        category[inside] = o.category
        instance[inside] = o.instance_id
    valid = (depth >= MIN_DEPTH_M) & (depth <= max_depth_m)
    depth = np.where(valid, depth, 0.0).astype(np.float32)
    rgb = np.zeros((H, W, 3), dtype=np.uint8)
    return Frame(rgb=rgb, depth=depth, category=category, instance=instance,
                 cos_incidence=np.clip(cos, 0.0, 1.0).astype(np.float32))


def random_synthetic_frame(rng: np.random.Generator, category_set: CategorySet, intrinsics: Intrinsics,
                           n_objects: int = 6, depth_range_m=(1.0, 4.5)) -> Frame:
    """A synthetic frame with `n_objects` random objects (a quarter of them clutter)."""
    M = category_set.num_categories
    objects = []
    for i in range(n_objects):
        d = float(rng.uniform(*depth_range_m))
        half_view = d * (intrinsics.width / 2) / intrinsics.fx
        category = int(rng.integers(0, M)) if rng.random() > 0.25 else -1
        objects.append(SyntheticObject(
            instance_id=int(rng.integers(0, 500)) * 8 + i, category=category,
            depth_m=d, lateral_m=float(rng.uniform(-half_view, half_view)), width_m=float(rng.uniform(0.3, 1.6)),
            height_m=float(rng.uniform(0.3, 1.2)), yaw_rad=float(rng.uniform(-1.2, 1.2))))
    return synthetic_frame(objects, intrinsics)


# ----------------------------------------------------------------------------- house frames
@dataclass
class View:
    """A rendered frame with the camera it was taken from: pose (4, 4) camera-to-world."""

    frame: Frame
    pose: np.ndarray


def _navigable_points(grid) -> np.ndarray:
    rows, cols = np.nonzero(grid.navigable)
    return grid.cell_to_world(rows, cols)


def random_views(house, grid, renderer, rng: np.random.Generator, n: int) -> list[View]:
    """`n` views from uniformly random navigable positions and headings (level camera)."""
    points = _navigable_points(grid)
    views = []
    for i in rng.choice(len(points), size=n):
        pose = camera_to_world(points[i, 0], points[i, 1], rng.uniform(-math.pi, math.pi), CAMERA_HEIGHT_M)
        views.append(View(renderer.render(pose), pose))
    return views


def object_views(house, grid, renderer, category_set: CategorySet, rng: np.random.Generator,
                 views_per_object: int = 8, distance_m=(1.0, 3.5), min_pixels: int = 40,
                 max_objects: int | None = None) -> list[tuple[int, list[View]]]:
    """For each goal object of the house: (instance id, views of it) taken from random
    navigable positions `distance_m` from its centre, heading at it with ~8 deg of jitter;
    a view counts only if at least `min_pixels` pixels of the object are visible."""
    points = _navigable_points(grid)
    out = []
    goals = [o for o in house.objects if category_set.category_of_kind(o.kind) >= 0]
    rng.shuffle(goals)
    for obj in goals[:max_objects]:
        centre = obj.bounds.mean(axis=0)
        dist = np.linalg.norm(points - centre[:2], axis=1)
        candidates = np.flatnonzero((dist >= distance_m[0]) & (dist <= distance_m[1]))
        views = []
        for i in rng.permutation(candidates)[: 6 * views_per_object]:
            heading = math.atan2(centre[1] - points[i, 1], centre[0] - points[i, 0]) + rng.normal(0.0, 0.14)
            pose = camera_to_world(points[i, 0], points[i, 1], heading, CAMERA_HEIGHT_M)
            frame = renderer.render(pose)
            if int((frame.instance == obj.instance_id).sum()) >= min_pixels:
                views.append(View(frame, pose))
                if len(views) == views_per_object:
                    break
        if len(views) >= 2:
            out.append((obj.instance_id, views))
    return out


def voxel_fusion_scores(views: list[View], probs: list[np.ndarray], intrinsics: Intrinsics,
                        category_set: CategorySet, n_views=(1, 2, 3, 5, 8), min_views: int = 5,
                        voxel_m: float = 0.05, min_confidence: float = 0.0) -> dict:
    """Predictions of the same 3D points fused from n = 1, 2, ... views.

    Every valid pixel of every view is back-projected into voxels of `voxel_m`; a voxel's
    prediction in one view is the per-class max of its pixels there. The points scored are
    the voxels seen by at least `min_views` views, so every n compares the same points; with
    n views a point's distribution is the per-class max over the first n views that saw it,
    renormalised (n = 1: a single frame). Truth: the most frequent true class of the voxel's
    pixels. Returns {n: (fused (N, M + 1) float, truth (N,) intp)}.
    """
    M = category_set.num_categories
    K = M + 1
    keys, view_of, p_all, t_all = [], [], [], []
    for v, (view, p) in enumerate(zip(views, probs)):
        valid = np.flatnonzero(view.frame.depth.ravel() > 0)
        world = backproject(view.frame.depth, intrinsics, view.pose).reshape(-1, 3)[valid]
        cell = np.floor(world / voxel_m).astype(np.int64) + (1 << 20)
        keys.append((cell[:, 0] << 42) | (cell[:, 1] << 21) | cell[:, 2])
        view_of.append(np.full(len(valid), v))
        p = p.reshape(-1, K)[valid]
        if min_confidence > 0:
            p = np.where(p.max(axis=1, keepdims=True) >= min_confidence, p, 0.0)
        p_all.append(p)
        t_all.append(truth_labels(view.frame, category_set).ravel()[valid])
    keys, view_of = np.concatenate(keys), np.concatenate(view_of)
    p_all, t_all = np.concatenate(p_all), np.concatenate(t_all)
    voxel_ids, voxel = np.unique(keys, return_inverse=True)
    votes = np.bincount(voxel * K + t_all, minlength=len(voxel_ids) * K).reshape(-1, K)
    truth = votes.argmax(axis=1)
    # One row per (voxel, view): the per-class max of that view's pixels in the voxel.
    pair_key = voxel * len(views) + view_of
    order = np.argsort(pair_key, kind="stable")
    pair_key = pair_key[order]
    starts = np.flatnonzero(np.r_[True, pair_key[1:] != pair_key[:-1]])
    pair_p = np.maximum.reduceat(p_all[order], starts, axis=0)
    pair_voxel = pair_key[starts] // len(views)
    first = np.flatnonzero(np.r_[True, pair_voxel[1:] != pair_voxel[:-1]])
    seen_by = np.diff(np.r_[first, len(pair_voxel)])
    rank = np.arange(len(pair_voxel)) - np.repeat(first, seen_by)  # 0 = first view to see it
    scored = np.repeat(seen_by >= min_views, seen_by)
    out = {}
    for n in n_views:
        sel = scored & (rank < n)
        vox = pair_voxel[sel]
        if len(vox) == 0:
            continue
        group = np.flatnonzero(np.r_[True, vox[1:] != vox[:-1]])
        fused = np.maximum.reduceat(pair_p[sel], group, axis=0)
        total = fused.sum(axis=1, keepdims=True)
        fused /= np.where(total > 0, total, 1.0)
        out[n] = (fused, truth[vox[group]])
    return out


# ----------------------------------------------------------------------------- the report
def time_predictor(predictor, frames: list[Frame], repeats: int = 15) -> float:
    """Microseconds per frame: the best of `repeats` passes over `frames`."""
    rng = np.random.default_rng(0)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for f in frames:
            predictor.predict(f, rng)
        best = min(best, (time.perf_counter() - t0) / len(frames))
    return best * 1e6


def _fmt(x: float, digits: int = 2) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def calibrate(category_set: CategorySet, houses: int, random_frames: int, objects_per_house: int,
              views_per_object: int, seed: int, width: int = 160, height: int = 120,
              synthetic: bool = False, progress=print, **predictor_kw) -> dict:
    """Run every measurement for one category set; returns the numbers the report prints."""
    intrinsics = Intrinsics.from_hfov(width, height, 79.0)
    rng = np.random.default_rng(seed)
    cal = PixelCalibration(category_set)
    fused: dict[int, list] = {}
    fused_release: dict[int, list] = {}
    for h in range(houses):
        if synthetic:
            predictor = make_predictor("noisy", category_set, seed=h, **predictor_kw)
            frames = [random_synthetic_frame(rng, category_set, intrinsics) for _ in range(random_frames)]
            groups = []
        else:
            from navfusion.sim.houses import generate_house, house_seed
            from navfusion.sim.navgrid import build_navgrid
            from navfusion.sim.render import EmbreeRenderer

            house = generate_house(house_seed("val", h))
            grid = build_navgrid(house)
            renderer = EmbreeRenderer(house, intrinsics, category_set, MIN_DEPTH_M, MAX_DEPTH_M)
            predictor = make_predictor("noisy", category_set, seed=house.seed,
                                       instance_kinds=[o.kind for o in house.objects], **predictor_kw)
            frames = [v.frame for v in random_views(house, grid, renderer, rng, random_frames)]
            groups = object_views(house, grid, renderer, category_set, rng, views_per_object,
                                  max_objects=objects_per_house)
        for f in frames:
            cal.update(predictor.predict(f, rng), truth_labels(f, category_set), f.depth > 0)
        for _, views in groups:
            probs = [predictor.predict(v.frame, rng) for v in views]
            for n, pair in voxel_fusion_scores(views, probs, intrinsics, category_set).items():
                fused.setdefault(n, []).append(pair)
            for n, pair in voxel_fusion_scores(views, probs, intrinsics, category_set, min_confidence=0.8).items():
                fused_release.setdefault(n, []).append(pair)
        progress(f"  {category_set.name}: house {h + 1}/{houses}, {len(frames)} frames, {len(groups)} objects")
    M = category_set.num_categories

    def scores(table):
        return {n: identification_scores(np.concatenate([p for p, _ in pairs]),
                                         np.concatenate([t for _, t in pairs]), M)
                for n, pairs in sorted(table.items())}

    fusion, fusion_release = scores(fused), scores(fused_release)
    bins, ece = cal.reliability()
    return {"category_set": category_set, "per_category": cal.per_category(), "pairs": cal.lookalike_pairs(),
            "bins": bins, "ece": ece, "background_fp": cal.background_false_positive_rate(),
            "fusion": fusion, "fusion_release": fusion_release, "pixels": int(cal.confusion.sum()),
            "frames": houses * random_frames, "objects": len(fused.get(1, [])), "resolution": (width, height)}


def report_section(r: dict) -> str:
    """Markdown for one category set's measurements."""
    cs = r["category_set"]
    from navfusion.sim.predictor import ACCURACY

    lines = [f"## {cs.name} ({cs.num_categories} categories)", "",
             f"{r['frames']} single frames ({r['pixels']:,} valid-depth pixels); fusion over "
             f"{r['objects']} objects.", "",
             "### Single-frame pixel accuracy", "",
             "recall = pixel accuracy of the category (share of its pixels predicted as it), precision = share "
             "of pixels predicted as it that are it, missed = share of its pixels predicted background, "
             "target = `ACCURACY` (per-view right-belief probability, close and frontal).", "",
             "| category | pixels | recall | precision | missed | target |", "|---|---|---|---|---|---|"]
    for row, kind in zip(r["per_category"], list(cs.kinds) + ["background"]):
        small = " (small)" if kind in SMALL_KINDS else ""
        target = _fmt(ACCURACY.get(kind, math.nan)) if kind != "background" else "–"
        lines.append(f"| {row['name']}{small} | {row['pixels']:,} | {_fmt(row['recall'])} | "
                     f"{_fmt(row['precision'])} | {_fmt(row['missed'])} | {target} |")
    goal_rows = [row for row in r["per_category"][:-1] if row["pixels"]]
    small_rows = [row for row, k in zip(r["per_category"], cs.kinds) if k in SMALL_KINDS and row["pixels"]]
    other_rows = [row for row, k in zip(r["per_category"], cs.kinds) if k not in SMALL_KINDS and row["pixels"]]
    lines += ["", f"Mean recall over goal categories: {np.mean([x['recall'] for x in goal_rows]):.2f}"
              + (f" (small kinds {np.mean([x['recall'] for x in small_rows]):.2f}, others "
                 f"{np.mean([x['recall'] for x in other_rows]):.2f})" if small_rows and other_rows else "")
              + f". Background pixels predicted as a goal category: {100 * r['background_fp']:.1f} %.", ""]
    if r["pairs"]:
        lines += ["### Look-alike confusions", "", "| a | b | a predicted b | b predicted a |", "|---|---|---|---|"]
        for p in r["pairs"]:
            lines.append(f"| {p['a']} | {p['b']} | {_fmt(p['a_as_b'], 3)} | {_fmt(p['b_as_a'], 3)} |")
        lines.append("")
    lines += ["### Reliability (argmax confidence → accuracy)", "",
              "| confidence | pixels | mean confidence | accuracy |", "|---|---|---|---|"]
    for b in r["bins"]:
        if b["share"] > 0:
            lines.append(f"| {b['lo']:.1f}–{b['hi']:.1f} | {100 * b['share']:.1f} % | {_fmt(b['confidence'])} | "
                         f"{_fmt(b['accuracy'])} |")
    lines += ["", f"ECE = {r['ece']:.3f}.", "", "### Identification with and without fusion", "",
              "Points = 5 cm voxels of 8 views of one object (several objects per house, views from "
              "1–3.5 m, heading at it) seen by at least 5 of the views, so every row scores the same points. "
              "With n views a point's distribution is the per-class max over the first n views that saw it, "
              "renormalised (n = 1: a single frame). A point is identified as goal c when p_c > τ. "
              "P = precision, R = recall of goal points.", ""]
    taus = (0.5, 0.7, 0.85, 0.95)

    def fusion_table(table):
        out = ["| views | " + " | ".join(f"τ={t} P | τ={t} R" for t in taus) + " |",
               "|---|" + "---|---|" * len(taus)]
        for n, scores in table.items():
            by_tau = {s["tau"]: s for s in scores}
            cells = " | ".join(f"{_fmt(by_tau[t]['precision'], 3)} | {_fmt(by_tau[t]['recall'], 3)}" for t in taus)
            out.append(f"| {n} | {cells} |")
        return out

    lines += fusion_table(r["fusion"])
    if 1 in r["fusion"] and 3 in r["fusion"]:
        one = {x["tau"]: x for x in r["fusion"][1]}
        three = {x["tau"]: x for x in r["fusion"][3]}
        lines += ["", f"Reading: a single frame at τ = 0.85 identifies with precision {_fmt(one[0.85]['precision'])} "
                  f"(recall {_fmt(one[0.85]['recall'])}); after 3 views the same τ gives "
                  f"{_fmt(three[0.85]['precision'])} (recall {_fmt(three[0.85]['recall'])}), and τ = 0.5 gives "
                  f"{_fmt(three[0.5]['precision'])} at recall {_fmt(three[0.5]['recall'])} "
                  f"({'more' if three[0.5]['precision'] > one[0.95]['precision'] else 'less'} precise than a "
                  f"single frame at τ = 0.95: {_fmt(one[0.95]['precision'])}). Max-fusion lets any view's doubt "
                  "lower the fused top probability, so recall at a high τ falls as views accumulate; a lower, "
                  "category-aware τ on fused points is what recovers it."]
    lines += ["", "The same points when pixels whose top probability is below 0.8 are dropped before "
              "fusing, as the public release does:", ""]
    lines += fusion_table(r["fusion_release"])
    return "\n".join(lines) + "\n"


def cost_section(synthetic: bool, resolutions=((160, 120), (640, 480)), frames: int = 20) -> str:
    """Markdown table of both predictors' cost per frame at several resolutions."""
    lines = ["## Cost", "", "Microseconds per frame on one core (`OPENBLAS_NUM_THREADS=1`), best of 15 passes over "
             f"{frames} frames; this machine is shared, so treat them as orders of magnitude.", "",
             "| resolution | category set | noisy | oracle |", "|---|---|---|---|"]
    rng = np.random.default_rng(0)
    for W, H in resolutions:
        intrinsics = Intrinsics.from_hfov(W, H, 79.0)
        for name in ("mp3d21", "gibson6"):
            cs = get_category_set(name)
            if synthetic:
                views = [random_synthetic_frame(rng, cs, intrinsics) for _ in range(frames)]
            else:
                from navfusion.sim.houses import generate_house, house_seed
                from navfusion.sim.navgrid import build_navgrid
                from navfusion.sim.render import EmbreeRenderer

                house = generate_house(house_seed("val", 0))
                renderer = EmbreeRenderer(house, intrinsics, cs, MIN_DEPTH_M, MAX_DEPTH_M)
                views = [v.frame for v in random_views(house, build_navgrid(house), renderer, rng, frames)]
            noisy = time_predictor(make_predictor("noisy", cs), views)
            oracle = time_predictor(make_predictor("oracle", cs), views)
            lines.append(f"| {W}x{H} | {name} | {noisy:.0f} | {oracle:.0f} |")
    return "\n".join(lines) + "\n\n"


INTRO = """# The noisy semantic predictor: calibration

Made by `python -m navfusion.sim.calibrate_predictor {args}` (file `navfusion/sim/calibrate_predictor.py`);
every number below is measured by that run, on frames rendered ({W}x{H}, HFOV 79°, camera at
0.88 m, depth 0.5–5 m) from generated validation houses at random navigable positions.

RedNet and Mask R-CNN weights are not available, so `NoisyPredictor` (`navfusion/sim/predictor.py`)
models a segmenter's errors instead of running one. Its *targets* (the per-category accuracy table,
the look-alike structure, the false-positive surface priors) are design choices in the range
reported for those nets on indoor scenes, not values fitted to them; the tables below measure what
the model actually produces on this simulator's frames. The model, in short:

* one belief per visible instance per view: right, a look-alike (or, for goal objects, a missed
  detection); accuracy falls with distance and grazing angle, q = exp(-max(0, d - 1 m) / 3 m) ·
  max(cos, 0.1) scales confidence and noise, and accuracy beyond about 2.5 m or at
  grazing angles: p = accuracy · min(1, q / 0.5);
* persistent per-instance traits from a hash of (house seed, instance id): hard objects (share set
  by the category's accuracy) keep drifting to one fixed look-alike; clutter keeps resembling one
  goal category. These errors survive fusion, as a real net's systematic errors do;
* coherent false-positive blobs (2 x 2 cells of 8 px) on structure, labelled with a category
  plausible for the surface (wall, floor, ceiling told apart by the depth gradient);
* logit noise per 8 x 8-pixel cell, larger when far or grazing; softmax.

The predictor here is built as `make_predictor("noisy", category_set, seed=house.seed,
instance_kinds=[o.kind for o in house.objects])`: with the kinds, non-goal objects are mistaken
for what they resemble (a stool for a chair under Gibson's categories); without them, for a
category drawn from a generic prior.

"""


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--houses", type=int, default=6, help="validation houses per category set")
    parser.add_argument("--frames", type=int, default=60, help="random single frames per house")
    parser.add_argument("--objects", type=int, default=12, help="goal objects per house for the fusion table")
    parser.add_argument("--views", type=int, default=8, help="views per object for the fusion table")
    parser.add_argument("--category-sets", default="mp3d21,gibson6")
    parser.add_argument("--width", type=int, default=160)
    parser.add_argument("--height", type=int, default=120)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--synthetic", action="store_true", help="synthetic frames instead of houses")
    parser.add_argument("--cost-frames", type=int, default=20, help="frames per cost measurement (0: skip)")
    parser.add_argument("--out", default=os.path.join("docs", "predictor.md"))
    args = parser.parse_args(argv)
    for name in ("houses", "frames", "objects", "views", "width", "height"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    shown = " ".join(a for a in (argv if argv is not None else __import__("sys").argv[1:]) if a)
    sections = []
    t0 = time.perf_counter()
    for name in args.category_sets.split(","):
        cs = get_category_set(name.strip())
        print(f"calibrating {cs.name} on {args.houses} houses ...")
        r = calibrate(cs, args.houses, args.frames, args.objects, args.views, args.seed,
                      args.width, args.height, args.synthetic)
        sections.append(report_section(r))
        by_tau = {s["tau"]: s for s in r["fusion"].get(1, [])}
        fused = {s["tau"]: s for s in r["fusion"].get(max(r["fusion"]), [])} if r["fusion"] else {}
        print(f"  {cs.name}: ECE {r['ece']:.3f}, background FP {100 * r['background_fp']:.1f} %, "
              f"precision at 0.85: single {_fmt(by_tau.get(0.85, {}).get('precision', math.nan), 3)}, "
              f"fused {_fmt(fused.get(0.85, {}).get('precision', math.nan), 3)}")
    cost = cost_section(args.synthetic, frames=args.cost_frames) if args.cost_frames > 0 else ""
    text = INTRO.format(args=shown, W=args.width, H=args.height) + cost + "\n".join(sections)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        f.write(text)
    print(f"wrote {args.out} in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
