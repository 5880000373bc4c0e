"""A generated indoor RGB-D + semantics stream for fusion demos and benchmarks.

A box-shaped room with box furniture of several categories is viewed by a camera (HFOV 79°,
height 0.88 m, depth range 0.5-5 m) that walks a smooth loop and looks around. Each frame gives
`points_per_frame` back-projected points of random valid pixels with noisy semantic
probabilities (peaked on the true category, with confusions), like the agent's per-frame sample.
Needs only numpy; deterministic for a seed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from navfusion.camera import Intrinsics, camera_to_world


@dataclass(frozen=True)
class StreamConfig:
    """Parameters of the generated stream (defaults: the fusion benchmark's workload)."""

    frames: int = 2000
    points_per_frame: int = 512
    num_classes: int = 21
    room_size_m: tuple[float, float, float] = (14.0, 12.0, 3.0)
    num_furniture: int = 36
    seed: int = 0


@dataclass(frozen=True)
class Frame:
    """points (N, 3) float32 world metres; probs (N, M) float32 rows summing to 1;
    labels (N,) int64 true class; pose (4, 4) camera-to-world."""

    points: np.ndarray
    probs: np.ndarray
    labels: np.ndarray
    pose: np.ndarray


class IndoorStream:
    """Iterates over the frames of a generated indoor sequence (see module docstring)."""

    def __init__(self, config: StreamConfig = StreamConfig()):
        if config.frames < 0 or config.points_per_frame < 1 or config.num_classes < 2:
            raise ValueError(f"invalid stream config {config}")
        if min(config.room_size_m) < 2.0:
            raise ValueError(f"room_size_m must be at least 2 m per side, got {config.room_size_m}")
        self.config = config
        rng = np.random.default_rng(config.seed)
        W, D, H = config.room_size_m
        self.room = np.array([W, D, H], np.float64)
        path = np.array([self.camera_pose(t)[:2, 3] for t in np.linspace(0, config.frames, 400)])
        lo, hi, labels = [], [], []
        for _ in range(100 * config.num_furniture):
            if len(lo) == config.num_furniture:
                break
            size = rng.uniform([0.4, 0.4, 0.4], [2.0, 1.2, 1.8])
            along_wall = rng.random() < 0.6
            if along_wall:
                x = rng.uniform(0, W - size[0])
                y = 0.0 if rng.random() < 0.5 else D - size[1]
            else:
                x, y = rng.uniform(1.0, W - 1.0 - size[0]), rng.uniform(1.0, D - 1.0 - size[1])
            # The camera walks a loop through the room: keep furniture 0.4 m off its path.
            inside = ((path[:, 0] > x - 0.4) & (path[:, 0] < x + size[0] + 0.4) &
                      (path[:, 1] > y - 0.4) & (path[:, 1] < y + size[1] + 0.4))
            if inside.any():
                continue
            lo.append([x, y, 0.0])
            hi.append([x + size[0], y + size[1], size[2]])
            labels.append(int(rng.integers(1, config.num_classes)))
        self.box_lo = np.array(lo, np.float64)
        self.box_hi = np.array(hi, np.float64)
        self.box_label = np.array(labels, np.int64)
        self.intrinsics = Intrinsics.from_hfov(640, 480, 79.0)
        # A look-alike partner per class: errors of the predictor go there first.
        self.confusion_partner = rng.permutation(config.num_classes)

    def __len__(self) -> int:
        return self.config.frames

    def camera_pose(self, t: int) -> np.ndarray:
        """(4, 4) camera-to-world pose of frame t: a loop through the room, turning its head."""
        W, D, _ = self.room
        s = 2 * math.pi * t / max(self.config.frames, 1)
        x = W / 2 + 0.32 * W * math.sin(2 * s)
        y = D / 2 + 0.3 * D * math.sin(3 * s + 0.5)
        heading = 5 * s + 0.8 * math.sin(11 * s)
        return camera_to_world(x, y, heading, 0.88, tilt=0.15 * math.sin(7 * s))

    def cast(self, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray lengths t (R,) and class labels (R,) of rays origin + t * dirs (slab method)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / dirs
            # Room interior: the exit distance of the room box; structure is class 0.
            t0 = (0.0 - origin) * inv
            t1 = (self.room - origin) * inv
            t_room = np.nanmin(np.maximum(t0, t1), axis=1)
            a = (self.box_lo[None] - origin) * inv[:, None]
            b = (self.box_hi[None] - origin) * inv[:, None]
        t_near = np.nanmax(np.minimum(a, b), axis=2)
        t_far = np.nanmin(np.maximum(a, b), axis=2)
        hit = (t_near <= t_far) & (t_near > 1e-6)
        t_box = np.where(hit, t_near, np.inf)
        k = np.argmin(t_box, axis=1)
        tb = t_box[np.arange(len(dirs)), k]
        use_box = tb < t_room
        t = np.where(use_box, tb, t_room)
        labels = np.where(use_box, self.box_label[k], 0)
        return t, labels

    def semantic_probs(self, labels: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(R, M) float32 noisy predictions: mostly right, sometimes the look-alike partner."""
        M = self.config.num_classes
        n = len(labels)
        logits = rng.normal(0.0, 1.0, (n, M)).astype(np.float32)
        wrong = rng.random(n) < 0.15
        guess = np.where(wrong, self.confusion_partner[labels], labels)
        logits[np.arange(n), guess] += rng.uniform(1.5, 5.0, n).astype(np.float32)
        logits[np.arange(n), labels] += 1.0
        e = np.exp(logits - logits.max(axis=1, keepdims=True))
        return (e / e.sum(axis=1, keepdims=True)).astype(np.float32)

    def __iter__(self) -> Iterator[Frame]:
        cfg = self.config
        rng = np.random.default_rng(cfg.seed + 1)
        K = self.intrinsics
        for t in range(cfg.frames):
            pose = self.camera_pose(t)
            n_rays = int(cfg.points_per_frame * 2.5)
            u = rng.integers(0, K.width, n_rays)
            v = rng.integers(0, K.height, n_rays)
            cam = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones(n_rays)], axis=1)
            dirs = cam @ pose[:3, :3].T
            depth, labels = self.cast(pose[:3, 3], dirs)  # forward component 1: t = planar depth
            ok = np.flatnonzero((depth >= 0.5) & (depth <= 5.0))[: cfg.points_per_frame]
            pts = (pose[:3, 3] + dirs[ok] * depth[ok, None]).astype(np.float32)
            yield Frame(pts, self.semantic_probs(labels[ok], rng), labels[ok], pose)


def generate_frames(config: StreamConfig = StreamConfig()) -> list[Frame]:
    """All frames of a stream in memory (2000 x 512 points take ~50 MB at M = 21)."""
    return list(IndoorStream(config))
