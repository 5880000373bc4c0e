"""ObjectNav episodes: goal regions, success, and balanced episode sampling.

Success regions ("how close is close enough"), for a target category:

- "paper" (the paper's wording: within 1 m of an object of the category): the navigable cells
  whose *reach distance* to an instance is <= success_distance. The reach distance is the
  length of the shortest path from the cell centre to the object's footprint (its geometry's
  xy shadow at any height) that does not cross walls; furniture does not block it (one reaches
  and sees across a table). It is computed by Fast Marching from the footprint cells over all
  cells not occupied by walls, so an object behind a wall is not "within 1 m". Inside a room
  it equals the straight-line distance to the object.
- "habitat" (Habitat's ObjectNav): view points are the navigable cells within success_distance
  of an instance (same reach distance); success means standing within 0.1 m (geodesic) of a
  view point.

`GoalRegion.distance` is the geodesic distance over navigable cells to the success region
("paper") or to the nearest view point ("habitat"): Habitat's DistanceToGoal, used for SPL's
shortest path l, SoftSPL and DTS.

Episode filters, after Habitat's dataset generation: the start must be navigable, connected
to the goal, at least `min_geodesic` and at most `max_geodesic` metres (geodesic) from the
success region, and the ratio geodesic / euclidean distance (both to the nearest success cell)
must be >= `min_ratio`. Habitat's PointNav generator accepts a few straighter episodes at
random; here the ratio filter is strict, so every episode has a turn or an obstacle in it.
Categories are balanced: episode i targets the (i mod K)-th category of a shuffled list of the
K categories that have a reachable success region in the house.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
import gzip
import json
import math
import os

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from navfusion.sim.categories import CategorySet, get_category_set
from navfusion.sim.houses import SPLITS, House
from navfusion.sim.navgrid import NavGrid, fmm_distance, footprint_cells

MODES = ("paper", "habitat")
HABITAT_VIEW_POINT_RADIUS_M = 0.1
FORMAT = "navfusion-episodes"
FORMAT_VERSION = 1


@dataclass
class Episode:
    """One ObjectNav episode. start_position: world (x, y) metres; start_heading: radians, CCW
    from +x; geodesic/euclidean_distance: metres from the start to the success region."""

    episode_id: str
    house_seed: int
    split: str
    category_set: str
    start_position: tuple[float, float]
    start_heading: float
    target_category: int
    target_name: str
    goal_instances: list[int]
    geodesic_distance: float
    euclidean_distance: float
    success_mode: str = "paper"
    success_distance: float = 1.0


@dataclass
class GoalRegion:
    """Where an episode of one category succeeds. success_mask: (R, C) bool on the grid;
    distance: (R, C) float64 geodesic metres to the region (np.inf unreachable);
    view_points: (R, C) bool cells within success_distance of an instance;
    instance_cells: instance id -> (rows, cols) of its view-point cells."""

    grid: NavGrid
    category: int
    mode: str
    success_distance: float
    success_mask: np.ndarray
    distance: np.ndarray
    view_points: np.ndarray
    instance_cells: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def _cell(self, xy):
        xy = np.asarray(xy, dtype=np.float64)
        if xy.shape != (2,) or not np.isfinite(xy).all():
            raise ValueError(f"expected one finite world point (x, y), got {xy!r}")
        r, c = self.grid.world_to_cell(xy)
        return int(r), int(c)

    def distance_at(self, xy) -> float:
        """Geodesic metres from world point (x, y) to the goal. A point in a cell that is not
        navigable (e.g. a hair inside an inflated wall margin) reads the nearest navigable
        cell within 2 cells plus the offset to it; np.inf if there is none."""
        r, c = self._cell(xy)
        R, C = self.grid.shape
        if 0 <= r < R and 0 <= c < C and np.isfinite(self.distance[r, c]):
            return float(self.distance[r, c])
        r0, r1, c0, c1 = max(r - 2, 0), min(r + 3, R), max(c - 2, 0), min(c + 3, C)
        if r0 >= r1 or c0 >= c1:
            return math.inf
        rr, cc = np.mgrid[r0:r1, c0:c1]
        d = self.distance[r0:r1, c0:c1]
        ok = np.isfinite(d)
        if not ok.any():
            return math.inf
        centres = self.grid.cell_to_world(rr[ok], cc[ok])
        return float((d[ok] + np.linalg.norm(centres - np.asarray(xy, dtype=np.float64), axis=1)).min())

    def is_success(self, xy) -> bool:
        """True if world point (x, y) lies in a success cell."""
        r, c = self._cell(xy)
        R, C = self.grid.shape
        return bool(0 <= r < R and 0 <= c < C and self.success_mask[r, c])


def _category_set(category_set) -> CategorySet:
    if isinstance(category_set, CategorySet):
        return category_set
    if isinstance(category_set, str):
        return get_category_set(category_set)
    raise TypeError(f"category_set must be a name or a CategorySet, got {type(category_set).__name__}")


def _reach_cells(grid: NavGrid, footprint, success_distance: float):
    """(rows, cols) of navigable cells whose wall-respecting reach distance to `footprint`
    (rows, cols) is <= success_distance, computed by FMM on a crop around the footprint."""
    rows, cols = footprint
    if len(rows) == 0:
        return rows, cols
    pad = int(math.ceil(success_distance / grid.cell_size)) + 2
    R, C = grid.shape
    r0, r1 = max(rows.min() - pad, 0), min(rows.max() + pad + 1, R)
    c0, c1 = max(cols.min() - pad, 0), min(cols.max() + pad + 1, C)
    target = np.zeros((r1 - r0, c1 - c0), dtype=bool)
    target[rows - r0, cols - c0] = True
    walls = grid.structure[r0:r1, c0:c1] if grid.structure is not None else np.zeros_like(target)
    reach = fmm_distance(target, ~walls | target, grid.cell_size)
    ok = grid.navigable[r0:r1, c0:c1] & (reach <= success_distance + 1e-9)
    rr, cc = np.nonzero(ok)
    return rr + r0, cc + c0


def goal_region(house: House, grid: NavGrid, category_id: int, category_set="mp3d21",
                mode: str = "paper", success_distance: float = 1.0, _footprints=None) -> GoalRegion:
    """The success region of goal category `category_id` in `house` (see the module docstring)."""
    cs = _category_set(category_set)
    M = cs.num_categories
    if isinstance(category_id, bool) or int(category_id) != category_id or not 0 <= category_id < M:
        raise ValueError(f"category_id must be in [0, {M}) for {cs.name!r}, got {category_id!r}")
    if mode not in MODES:
        raise ValueError(f"unknown success mode {mode!r}; expected one of {MODES}")
    if not (np.isfinite(success_distance) and success_distance > 0):
        raise ValueError(f"success_distance must be > 0 metres, got {success_distance}")
    ids = np.nonzero(house.instance_category(cs) == category_id)[0].tolist()
    footprints = _footprints if _footprints is not None else dict(zip(ids, footprint_cells(house, grid, ids)))
    view = np.zeros(grid.shape, dtype=bool)
    cells = {}
    for i in ids:
        rr, cc = _reach_cells(grid, footprints[i], success_distance)
        if len(rr):
            cells[i] = (rr, cc)
            view[rr, cc] = True
    distance = grid.geodesic(view)
    if mode == "paper":
        success = view
    else:
        success = grid.navigable & (distance <= HABITAT_VIEW_POINT_RADIUS_M + 1e-9)
    return GoalRegion(grid, int(category_id), mode, float(success_distance), success, distance, view, cells)


def generate_episodes(house: House, grid: NavGrid, n: int, category_set="mp3d21", split: str = "train",
                      seed: int | np.random.Generator = 0, mode: str = "paper", success_distance: float = 1.0,
                      min_geodesic: float = 1.5, max_geodesic: float = 30.0, min_ratio: float = 1.1,
                      tries: int = 8, regions: dict | None = None) -> list[Episode]:
    """`n` episodes in `house`, balanced over the categories present (see the module docstring).
    seed: an int (combined with the house seed) or a Generator. Fewer than n episodes come back
    only if no category admits a start that passes the filters. regions: a dict that receives
    the GoalRegion computed for each category present (key: category id), the same as
    `goal_region(house, grid, c, category_set, mode, success_distance)`."""
    cs = _category_set(category_set)
    if isinstance(n, bool) or int(n) != n or n < 0:
        raise ValueError(f"n must be an integer >= 0, got {n!r}")
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {sorted(SPLITS)}")
    if not 0 <= min_geodesic < max_geodesic:
        raise ValueError(f"need 0 <= min_geodesic < max_geodesic, got {min_geodesic}, {max_geodesic}")
    if not (np.isfinite(min_ratio) and min_ratio >= 1.0):
        raise ValueError(f"min_ratio must be >= 1 (geodesic >= euclidean always), got {min_ratio}")
    if isinstance(seed, np.random.Generator):
        rng = seed
    else:
        rng = np.random.default_rng([int(house.seed), int(seed)])
    inst_cat = house.instance_category(cs)
    cats = sorted(set(inst_cat[inst_cat >= 0].tolist()))
    ids = np.nonzero(inst_cat >= 0)[0].tolist()
    footprints = dict(zip(ids, footprint_cells(house, grid, ids)))
    labels, _ = ndimage.label(grid.navigable)
    pool = []
    for c in cats:
        region = goal_region(house, grid, c, cs, mode, success_distance, _footprints=footprints)
        if regions is not None:
            regions[c] = region
        if not region.success_mask.any():
            continue
        d = region.distance
        cand_r, cand_c = np.nonzero(grid.navigable & (d >= min_geodesic) & (d <= max_geodesic))
        if len(cand_r) == 0:
            continue
        sr, sc = np.nonzero(region.success_mask)
        pool.append((c, region, cand_r, cand_c, cKDTree(grid.cell_to_world(sr, sc))))
    order = [pool[k] for k in rng.permutation(len(pool))]
    episodes: list[Episode] = []
    while len(episodes) < n and order:
        failed = []
        for entry in order:
            if len(episodes) >= n:
                break
            ep = _sample_start(entry, rng, grid, labels, tries, min_ratio)
            if ep is None:
                failed.append(entry)
                continue
            c, region = entry[0], entry[1]
            (x, y), geo, euc, goals = ep
            heading = float(rng.uniform(0.0, 2.0 * math.pi))
            episodes.append(Episode(f"{split}_{house.seed}_{len(episodes):03d}", int(house.seed), split,
                                    cs.name, (x, y), heading, int(c), cs.names[c], goals, geo, euc, mode,
                                    float(success_distance)))
        order = [e for e in order if not any(e is f for f in failed)]
    return episodes


def _sample_start(entry, rng, grid, labels, tries, min_ratio):
    c, region, cand_r, cand_c, tree = entry
    for _ in range(tries):
        k = rng.integers(len(cand_r), size=32)
        xy = grid.cell_to_world(cand_r[k], cand_c[k])
        euc, _ = tree.query(xy)
        geo = region.distance[cand_r[k], cand_c[k]]
        ok = np.nonzero(geo >= min_ratio * np.maximum(euc, 1e-9))[0]
        if len(ok):
            j = int(ok[0])
            r, col = int(cand_r[k[j]]), int(cand_c[k[j]])
            start_label = labels[r, col]
            goals = sorted(i for i, (rr, cc) in region.instance_cells.items()
                           if (labels[rr, cc] == start_label).any())
            return (float(xy[j, 0]), float(xy[j, 1])), float(geo[j]), float(euc[j]), goals
    return None


# ----------------------------------------------------------------------------- files
def save_episodes(path, episodes: list[Episode]) -> None:
    """Write episodes as JSON (gzip-compressed when the path ends with .gz)."""
    doc = {"format": FORMAT, "version": FORMAT_VERSION, "episodes": [asdict(e) for e in episodes]}
    text = json.dumps(doc, indent=None, separators=(",", ":"))
    opener = gzip.open if os.fspath(path).endswith(".gz") else open
    with opener(path, "wt", encoding="utf-8") as fh:
        fh.write(text)


_FIELDS = {"episode_id": str, "house_seed": int, "split": str, "category_set": str, "start_position": list,
           "start_heading": float, "target_category": int, "target_name": str, "goal_instances": list,
           "geodesic_distance": float, "euclidean_distance": float, "success_mode": str,
           "success_distance": float}


def _episode_from_dict(d, where: str) -> Episode:
    if not isinstance(d, dict) or set(d) != set(_FIELDS):
        got = sorted(d) if isinstance(d, dict) else type(d).__name__
        raise ValueError(f"{where}: expected the fields {sorted(_FIELDS)}, got {got}")
    for k, t in _FIELDS.items():
        v = d[k]
        number_ok = isinstance(v, (int, float)) and not isinstance(v, bool)  # JSON writes 1.0 as 1.0, 1 as 1
        if not (number_ok if t is float else isinstance(v, t) and not isinstance(v, bool)):
            raise ValueError(f"{where}: field {k!r} must be {t.__name__}, got {v!r}")
    cs = get_category_set(d["category_set"])
    c = d["target_category"]
    if not 0 <= c < cs.num_categories or cs.names[c] != d["target_name"]:
        raise ValueError(f"{where}: target {c} / {d['target_name']!r} is not a category of {cs.name!r}")
    pos = d["start_position"]
    if len(pos) != 2 or not all(isinstance(p, (int, float)) and math.isfinite(p) for p in pos):
        raise ValueError(f"{where}: start_position must be 2 finite numbers, got {pos!r}")
    if d["split"] not in SPLITS or d["success_mode"] not in MODES:
        raise ValueError(f"{where}: unknown split {d['split']!r} or success_mode {d['success_mode']!r}")
    if not all(isinstance(i, int) and i >= 0 for i in d["goal_instances"]):
        raise ValueError(f"{where}: goal_instances must be instance ids >= 0, got {d['goal_instances']!r}")
    for k in ("start_heading", "geodesic_distance", "euclidean_distance", "success_distance"):
        if not math.isfinite(d[k]):
            raise ValueError(f"{where}: {k} must be finite, got {d[k]!r}")
    return Episode(d["episode_id"], d["house_seed"], d["split"], d["category_set"],
                   (float(pos[0]), float(pos[1])), float(d["start_heading"]), c, d["target_name"],
                   list(d["goal_instances"]), float(d["geodesic_distance"]), float(d["euclidean_distance"]),
                   d["success_mode"], float(d["success_distance"]))


def load_episodes(path) -> list[Episode]:
    """Read episodes written by `save_episodes`; unreadable or malformed files -> ValueError."""
    p = os.fspath(path)
    opener = gzip.open if p.endswith(".gz") else open
    try:
        with opener(p, "rt", encoding="utf-8") as fh:
            doc = json.load(fh)
    except (OSError, EOFError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"cannot read episode file {p!r}: {e}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("version") != FORMAT_VERSION:
        raise ValueError(f"{p!r} is not a {FORMAT} v{FORMAT_VERSION} file")
    if not isinstance(doc.get("episodes"), list):
        raise ValueError(f"{p!r}: 'episodes' must be a list")
    return [_episode_from_dict(d, f"{p!r} episode {i}") for i, d in enumerate(doc["episodes"])]
