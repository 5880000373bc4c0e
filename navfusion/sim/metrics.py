"""ObjectNav episode metrics (Habitat definitions) and their summaries over many episodes.

Per episode (all distances geodesic, metres):
  success  S: 1 if the agent called STOP within the success region, else 0;
  spl      S * l / max(l, p), l = shortest path from the start to the success region, p = the
           path actually walked;
  soft_spl max(0, 1 - d_T / d_0) * l / max(l, p), d_0 / d_T = distance to the success region
           at the start / end, so failed episodes that got closer still earn credit;
  dts      d_T, the distance to success at the end of the episode.

Edge cases Habitat leaves as a division by zero: l = p = 0 (the agent starts in the success
region and stops at once) counts as an optimal path, ratio 1; d_0 = 0 gives progress 1 if
d_T = 0 and 0 otherwise.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

METRICS: tuple[str, ...] = ("success", "spl", "soft_spl", "dts", "path_length", "shortest_path")
# How format_table prints each metric: (column title, scale, decimals).
COLUMNS: dict[str, tuple[str, float, int]] = {
    "success": ("Success (%)", 100.0, 1), "spl": ("SPL (%)", 100.0, 1),
    "soft_spl": ("SoftSPL (%)", 100.0, 1), "dts": ("DTS (m)", 1.0, 2),
    "path_length": ("path (m)", 1.0, 2), "shortest_path": ("shortest (m)", 1.0, 2),
}
_COLUMNS = COLUMNS  # older name, kept for callers that imported it
_Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def _distance(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number of metres, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise ValueError(f"{name} must be a finite distance >= 0 m, got {value}")
    return v


def _path_ratio(shortest_path: float, path_length: float) -> float:
    """l / max(l, p), with 0 / 0 taken as 1 (nothing to walk, nothing walked)."""
    longest = max(shortest_path, path_length)
    return 1.0 if longest == 0.0 else shortest_path / longest


def episode_metrics(success: bool, shortest_path: float, path_length: float,
                    start_distance: float, final_distance: float) -> dict[str, float]:
    """Metrics of one episode.

    success: bool (or 0/1). shortest_path l, path_length p, start_distance d_0,
    final_distance d_T: metres, finite and >= 0. Returns floats keyed by `METRICS`.
    """
    if isinstance(success, (bool, np.bool_)):
        s = float(bool(success))
    elif isinstance(success, (int, np.integer)) and int(success) in (0, 1):
        s = float(success)
    else:
        raise TypeError(f"success must be a bool (or 0/1), got {success!r}")
    l = _distance("shortest_path", shortest_path)
    p = _distance("path_length", path_length)
    d0 = _distance("start_distance", start_distance)
    dT = _distance("final_distance", final_distance)
    ratio = _path_ratio(l, p)
    progress = (1.0 if dT == 0.0 else 0.0) if d0 == 0.0 else max(0.0, 1.0 - dT / d0)
    return {"success": s, "spl": s * ratio, "soft_spl": progress * ratio, "dts": dT,
            "path_length": p, "shortest_path": l}


def _summarise(values: np.ndarray, bootstrap: int, rng: np.random.Generator | None) -> dict:
    """Mean, std and 95 % interval of one metric's (n,) values."""
    n = len(values)
    mean = float(values.mean())
    std = float(values.std(ddof=1)) if n > 1 else math.nan
    if bootstrap > 0 and n > 1:
        means = values[rng.integers(0, n, size=(bootstrap, n))].mean(axis=1)
        lo, hi = (float(v) for v in np.percentile(means, [2.5, 97.5]))
    else:
        half = _Z95 * std / math.sqrt(n) if n > 1 else math.nan
        lo, hi = mean - half, mean + half
    return {"mean": mean, "std": std, "ci95": (lo, hi), "half_width": 0.5 * (hi - lo)}


def aggregate(episodes: Sequence[Mapping], by: str | None = "category", bootstrap: int = 0,
              seed: int = 0) -> dict:
    """Summaries of many episodes, overall and per group.

    episodes: dicts holding the `METRICS` keys (as `episode_metrics` returns them, other keys
    allowed) and, unless `by` is None, a group key (e.g. "category"). bootstrap: 0 for a
    normal-approximation 95 % interval (mean +- 1.96 std / sqrt(n)), else the number of
    bootstrap resamples for a percentile interval (seeded by `seed`). With one episode the
    interval is NaN.

    Returns {"count": n, "by": by, "metrics": {metric: {"mean", "std", "ci95": (lo, hi),
    "half_width"}}, "groups": {group: {"count", "metrics"}}} with groups sorted by name.
    """
    if isinstance(episodes, Mapping) or not isinstance(episodes, Sequence) or len(episodes) == 0:
        raise ValueError("episodes must be a non-empty list of episode dicts")
    if isinstance(bootstrap, bool) or not isinstance(bootstrap, (int, np.integer)) or bootstrap < 0:
        raise ValueError(f"bootstrap must be an int >= 0, got {bootstrap!r}")
    table = np.empty((len(episodes), len(METRICS)))
    groups: list = []
    for i, ep in enumerate(episodes):
        if not isinstance(ep, Mapping):
            raise TypeError(f"episode {i} must be a dict, got {type(ep).__name__}")
        for j, key in enumerate(METRICS):
            if key not in ep:
                raise ValueError(f"episode {i} lacks metric {key!r}; expected keys {list(METRICS)}")
            v = ep[key]
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating, np.bool_)):
                raise TypeError(f"episode {i} metric {key!r} must be a number, got {v!r}")
            if not math.isfinite(float(v)):
                raise ValueError(f"episode {i} metric {key!r} must be finite, got {v}")
            table[i, j] = float(v)
        if by is not None:
            if by not in ep:
                raise ValueError(f"episode {i} has no group key {by!r}")
            groups.append(ep[by])
    rng = np.random.default_rng(seed) if bootstrap else None

    def summary(rows: np.ndarray) -> dict:
        return {"count": int(len(rows)),
                "metrics": {k: _summarise(rows[:, j], bootstrap, rng) for j, k in enumerate(METRICS)}}

    result = {"by": by, **summary(table), "groups": {}}
    if by is not None:
        names = np.array([str(g) for g in groups])
        for name in sorted(set(names)):
            result["groups"][name] = summary(table[names == name])
    return result


def format_cell(stats: Mapping, key: str) -> str:
    """One table cell, "mean ± 95 % half-width" of metric `key` in its `COLUMNS` units, from
    one entry of an `aggregate` summary's "metrics"."""
    _, scale, decimals = COLUMNS[key]
    mean, half = stats["mean"] * scale, stats["half_width"] * scale
    if math.isnan(half):
        return f"{mean:.{decimals}f}"
    return f"{mean:.{decimals}f} ± {half:.{decimals}f}"


_cell = format_cell  # older name, kept for callers that imported it


def format_table(summary: Mapping, metrics: Sequence[str] = ("success", "spl", "soft_spl", "dts")) -> str:
    """Markdown table of an `aggregate` summary: one row overall, then one per group.

    Cells read "mean ± 95 % half-width"; success, SPL and SoftSPL in percent, DTS in metres.
    """
    for key in metrics:
        if key not in COLUMNS:
            raise ValueError(f"unknown metric {key!r}; expected some of {list(METRICS)}")
    if not isinstance(summary, Mapping) or "metrics" not in summary or "count" not in summary:
        raise ValueError("summary must be the dict returned by aggregate()")
    group_title = summary.get("by") or "group"
    header = f"| {group_title} | episodes | " + " | ".join(COLUMNS[k][0] for k in metrics) + " |"
    lines = [header, "|" + "---|" * (len(metrics) + 2)]
    rows = [("**all**", summary)] + list(summary.get("groups", {}).items())
    for name, stats in rows:
        cells = " | ".join(format_cell(stats["metrics"][k], k) for k in metrics)
        lines.append(f"| {name} | {stats['count']} | {cells} |")
    return "\n".join(lines)
