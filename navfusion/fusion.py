"""`PointMap`: the fused 3D semantic point map (paper Sec. 3.2), a thin face of the C++ core.

The map stores points at least `merge_radius` apart. Each point carries per-class
probabilities fused by per-class max (paper eq. 1), links to its nearest neighbour in each of
the 8 octants within `link_radius`, and a spatial consistency value (max KL divergence to its
linked points). See `csrc/point_map.hpp` for the exact semantics; `tests/reference_fusion.py`
is the brute-force specification.

Arrays crossing this API: points are float32 metres (C-contiguous (N, 3)); probabilities are
float32 (N, M), non-negative rows with a positive sum (normalised here before use). Arrays of
another dtype are refused (TypeError) rather than silently converted, because the float32
coordinates define the distances exactly; non-contiguous float32 arrays are copied.
Every call validates its whole input before changing anything: on an exception the map is
exactly as it was. The C++ calls release the GIL; a map is not safe for concurrent mutation.
"""
from __future__ import annotations

import io
import os
import zipfile
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from navfusion import _fusion
from navfusion.camera import Intrinsics
from navfusion.probabilities import IndexedProbabilities

CapacityError = _fusion.CapacityError
IDENTIFY_RULES = {"two_ring": 0, "release": 1}
_FORMAT = "navfusion.PointMap/1"


@dataclass(frozen=True)
class IntegrateStats:
    """Outcome of one `integrate` call: `inserted` new points (the exploration reward counts
    these) and `fused` observations merged into existing points."""

    inserted: int
    fused: int


_new_object = object.__new__


def _stats(inserted: int, fused: int) -> IntegrateStats:
    """IntegrateStats(inserted, fused) without the frozen dataclass's __init__ (half the time)."""
    s = _new_object(IntegrateStats)
    d = s.__dict__
    d["inserted"] = inserted
    d["fused"] = fused
    return s


def _float32_image(a, ndim: int, name: str) -> np.ndarray:
    if not isinstance(a, np.ndarray):
        raise TypeError(f"{name} must be a numpy array, got {type(a).__name__}")
    if a.dtype != np.float32:
        raise TypeError(f"{name} must be float32, got {a.dtype}")
    if a.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions, got shape {a.shape}")
    return np.ascontiguousarray(a)


def _float32_rows(a, cols: int, name: str) -> np.ndarray:
    if not isinstance(a, np.ndarray):
        raise TypeError(f"{name} must be a numpy array, got {type(a).__name__}")
    if a.dtype != np.float32:
        raise TypeError(f"{name} must be float32, got {a.dtype} (convert with .astype(np.float32))")
    if a.ndim != 2 or a.shape[1] != cols:
        raise ValueError(f"{name} must have shape (N, {cols}), got {a.shape}")
    return np.ascontiguousarray(a)


class PointMap:
    """A sparse, exactly linked 3D point map with fused semantics.

    Args:
        num_classes: M, channels of the semantic probabilities.
        block_size: side of the cubic blocks that index the points, metres (paper: 0.10).
        merge_radius: an observation closer than this to a stored point is fused into it (0.04).
        link_radius: (min, max) distance of octant links, metres (paper: 0.04, 0.15).
        max_points: capacity; an `integrate` that would exceed it raises `CapacityError`.
    """

    def __init__(self, num_classes: int = 21, block_size: float = 0.10, merge_radius: float = 0.04,
                 link_radius: Sequence[float] = (0.04, 0.15), max_points: int = 2_000_000):
        if isinstance(num_classes, bool) or not isinstance(num_classes, (int, np.integer)):
            raise TypeError(f"num_classes must be an int, got {num_classes!r}")
        if len(link_radius) != 2:
            raise ValueError(f"link_radius must be (min, max), got {link_radius!r}")
        self._config = dict(num_classes=int(num_classes), block_size=float(block_size),
                            merge_radius=float(merge_radius),
                            link_radius=(float(link_radius[0]), float(link_radius[1])),
                            max_points=int(max_points))
        self._core = _fusion.PointMap(int(num_classes), float(block_size), float(merge_radius),
                                      float(link_radius[0]), float(link_radius[1]), int(max_points))

    # ----------------------------------------------------------------------------- properties
    @property
    def num_classes(self) -> int:
        return self._config["num_classes"]

    @property
    def config(self) -> dict:
        """The constructor arguments (a copy)."""
        return dict(self._config)

    def __len__(self) -> int:
        return len(self._core)

    def __repr__(self) -> str:
        return f"PointMap({len(self)} points, {self.nbytes / 1e6:.1f} MB, {self._config})"

    @property
    def positions(self) -> np.ndarray:
        """(P, 3) float32 point positions, metres, in insertion order."""
        return self._core.positions()

    @property
    def probs(self) -> np.ndarray:
        """(P, M) float32 fused class probabilities; rows sum to 1."""
        return self._core.probs()

    @property
    def links(self) -> np.ndarray:
        """(P, 8) int32 index of the nearest point in each octant, -1 where there is none.
        Octant o of j seen from i is 4*[x_j >= x_i] + 2*[y_j >= y_i] + [z_j >= z_i]."""
        return self._core.links()

    @property
    def consistency(self) -> np.ndarray:
        """(P,) float32 max over linked j of KL(p_i || p_j); 0 for points without links.
        Recomputed on read for the points whose inputs changed since the last read, from
        log-probabilities stored in steps of 1/2048 (int16): within 2.4e-4 of the exact value."""
        return self._core.consistency()

    @property
    def nbytes(self) -> int:
        """Bytes held by the map (allocated capacity of all its arrays and its grid)."""
        return int(self._core.nbytes)

    # ---------------------------------------------------------------------------------- update
    def integrate(self, points: np.ndarray, probs: np.ndarray) -> IntegrateStats:
        """Fuses N observations, processed in row order (each sees the rows before it).

        points: (N, 3) float32 metres. probs: (N, M) float32, >= 0, each row with a positive
        sum (normalised before use). Returns the counts of inserted and fused observations.
        """
        # The common case (C-contiguous float32 arrays of the right shapes) goes straight to the
        # core, which returns None for anything else: then the checks below name the problem or
        # make such arrays.
        r = self._core.integrate(points, probs)
        if r is None:
            points = _float32_rows(points, 3, "points")
            probs = _float32_rows(probs, self.num_classes, "probs")
            if len(points) != len(probs):
                raise ValueError(f"points has {len(points)} rows but probs has {len(probs)}")
            r = self._core.integrate(points, probs)
        return _stats(*r)

    def integrate_depth(self, depth: np.ndarray, probs_image: np.ndarray, intrinsics,
                        pose: np.ndarray, num_samples: int = 512, seed=None) -> IntegrateStats:
        """Back-projects a depth image and fuses `num_samples` valid pixels drawn at random.

        depth: (H, W) float32 planar depth in metres (<= 0 or non-finite = invalid pixel).
        probs_image: (H, W, M) float32 per-pixel probabilities (validated like `integrate`
            for the drawn pixels), or the same as `IndexedProbabilities` (read without the
            dense image).
        intrinsics: `navfusion.camera.Intrinsics` or (fx, fy, cx, cy) (pixel centres at
            integer coordinates).
        pose: (4, 4) camera-to-world transform (OpenCV camera axes: x right, y down, z forward).
        num_samples: pixels drawn without replacement among the valid ones (paper: 512), fused
            in the drawn order; all valid pixels when fewer.
        seed: int in [0, 2^64) or a `np.random.Generator` (one draw from it); None = random.
        The sampling and back-projection run in C++ (a partial Fisher-Yates shuffle).
        """
        depth = _float32_image(depth, 2, "depth")
        indexed = isinstance(probs_image, IndexedProbabilities)
        if not indexed:
            probs_image = _float32_image(probs_image, 3, "probs_image")
        if probs_image.shape != depth.shape + (self.num_classes,):
            raise ValueError(f"probs_image must have shape {depth.shape + (self.num_classes,)}, "
                             f"got {probs_image.shape}")
        pose = np.ascontiguousarray(pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError("pose must be a finite (4, 4) camera-to-world matrix")
        if isinstance(intrinsics, Intrinsics):
            K = intrinsics.as_array()
        else:
            K = np.asarray(intrinsics, dtype=np.float64).reshape(-1)
        if K.shape != (4,) or not np.all(np.isfinite(K)) or not (K[0] > 0 and K[1] > 0):
            raise ValueError(f"intrinsics must be finite (fx, fy, cx, cy) with fx, fy > 0, got {K}")
        if int(num_samples) < 0:
            raise ValueError(f"num_samples must be >= 0, got {num_samples}")
        if isinstance(seed, np.random.Generator):
            seed = int(seed.integers(0, 2**63))
        elif seed is None:
            seed = int(np.random.default_rng().integers(0, 2**63))
        elif not 0 <= int(seed) < 2**64:
            raise ValueError(f"seed must be in [0, 2^64), got {seed}")
        probs, index = ((probs_image.table, np.ascontiguousarray(probs_image.index)) if indexed
                        else (probs_image, None))
        s = self._core.integrate_depth(depth, probs, index, np.ascontiguousarray(K), pose,
                                       int(num_samples), int(seed))
        return IntegrateStats(int(s.inserted), int(s.fused))

    def clear(self) -> None:
        """Removes every point (keeps the configuration)."""
        self._core.clear()

    # ---------------------------------------------------------------------------------- queries
    def identify(self, category: int, threshold: float, rule: str = "two_ring") -> np.ndarray:
        """Indices (int64, ascending) of points accepted as the target `category`.

        Candidates are points with probs[:, category] > threshold. rule "two_ring" (paper):
        keep a candidate i with a linked candidate j that links to a candidate k != i.
        rule "release" (public release): keep a candidate when more than 4 of its 8 linked
        points share its argmax label.
        """
        if isinstance(category, bool) or not isinstance(category, (int, np.integer)):
            raise TypeError(f"category must be an int, got {category!r}")
        if not 0 <= category < self.num_classes:
            raise ValueError(f"category {category} is out of range [0, {self.num_classes})")
        if rule not in IDENTIFY_RULES:
            raise ValueError(f"unknown identify rule {rule!r}; expected one of {list(IDENTIFY_RULES)}")
        threshold = float(threshold)
        if not np.isfinite(threshold):
            raise ValueError(f"threshold must be finite, got {threshold}")
        return self._core.identify(int(category), threshold, IDENTIFY_RULES[rule])

    def sample(self, k: int = 4096, seed: int = 0) -> np.ndarray:
        """(k, 3 + M + 1) float32 rows xyz, probs, consistency of k distinct points drawn
        uniformly (ascending index order); zero rows pad the end when the map has fewer."""
        if int(k) < 0:
            raise ValueError(f"k must be >= 0, got {k}")
        seed = int(seed)
        if not 0 <= seed < 2**64:
            raise ValueError(f"seed must be in [0, 2^64), got {seed}")
        return self._core.sample(int(k), seed)

    # ---------------------------------------------------------------------------------- files
    def save(self, path: str | os.PathLike) -> None:
        """Writes the map to `path` (a compressed .npz with a format tag; CRC-checked)."""
        np.savez_compressed(path, format=np.array(_FORMAT), positions=self.positions,
                            probs=self.probs,
                            config=np.array([self.num_classes, self._config["block_size"],
                                             self._config["merge_radius"], *self._config["link_radius"],
                                             self._config["max_points"]], dtype=np.float64))

    @classmethod
    def load(cls, path: str | os.PathLike) -> "PointMap":
        """Reads a map written by `save` (float32 positions and probabilities, verbatim);
        links are rebuilt exactly and consistency is recomputed from them, the same values as
        the saved map's (both read the same quantised log-probabilities).
        Raises ValueError naming the problem for a corrupt, truncated or foreign file."""
        try:
            with np.load(path, allow_pickle=False) as f:
                data = {k: f[k] for k in ("format", "positions", "probs", "config")}
        except FileNotFoundError:
            raise
        except (zipfile.BadZipFile, KeyError, ValueError, OSError, EOFError, io.UnsupportedOperation) as e:
            raise ValueError(f"{path}: not a readable PointMap file ({type(e).__name__}: {e})") from None
        if str(data["format"]) != _FORMAT:
            raise ValueError(f"{path}: unknown format {data['format']!r}, expected {_FORMAT!r}")
        cfg = data["config"]
        if cfg.shape != (6,) or not np.all(np.isfinite(cfg)):
            raise ValueError(f"{path}: corrupt configuration record")
        m = cls(int(cfg[0]), float(cfg[1]), float(cfg[2]), (float(cfg[3]), float(cfg[4])), int(cfg[5]))
        pos, probs = data["positions"], data["probs"]
        if pos.dtype != np.float32 or probs.dtype != np.float32 or pos.ndim != 2 or \
                pos.shape[1:] != (3,) or probs.shape != (len(pos), m.num_classes):
            raise ValueError(f"{path}: positions/probs have wrong shapes or dtypes "
                             f"({pos.shape} {pos.dtype}, {probs.shape} {probs.dtype})")
        m._core.insert_unmerged(np.ascontiguousarray(pos), np.ascontiguousarray(probs))
        return m

    def export_ply(self, path: str | os.PathLike, color_by: str = "class",
                   palette: np.ndarray | None = None) -> None:
        """Writes a binary PLY of the points coloured by argmax class (`color_by="class"`,
        `palette` (M, 3) uint8 optional) or by consistency (`"consistency"`, a heat map)."""
        from navfusion.palette import class_colors, heat_colors

        if color_by == "class":
            labels = np.argmax(self.probs, axis=1) if len(self) else np.zeros(0, np.int64)
            pal = class_colors(self.num_classes) if palette is None else np.asarray(palette, np.uint8)
            if pal.shape != (self.num_classes, 3):
                raise ValueError(f"palette must have shape ({self.num_classes}, 3), got {pal.shape}")
            rgb = pal[labels]
        elif color_by == "consistency":
            rgb = heat_colors(self.consistency)
        else:
            raise ValueError(f"unknown color_by {color_by!r}; expected 'class' or 'consistency'")
        write_ply(path, self.positions, rgb)


def write_ply(path, xyz: np.ndarray, rgb: np.ndarray) -> None:
    """Writes (N, 3) float32 points with (N, 3) uint8 colours as a binary little-endian PLY."""
    n = len(xyz)
    rec = np.empty(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                             ("r", "u1"), ("g", "u1"), ("b", "u1")])
    rec["x"], rec["y"], rec["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    rec["r"], rec["g"], rec["b"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n")
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(rec.tobytes())
