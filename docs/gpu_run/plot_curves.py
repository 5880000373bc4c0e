"""Learning curves of a navfusion-train run from its metrics.csv.

    python docs/gpu_run/plot_curves.py docs/gpu_run/metrics.csv docs/gpu_run/learning_curves.png

A resumed run repeats the iteration it resumed from; the later row wins.
"""
from __future__ import annotations

import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path: str) -> list[dict]:
    rows: dict[int, dict] = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            if r["frames_per_s"]:
                rows[int(r["iteration"])] = {k: float(v) for k, v in r.items() if v != ""}
    return [rows[k] for k in sorted(rows)]


def main(src: str, dst: str) -> None:
    rows = read(src)
    frames = [r["frames"] / 1e3 for r in rows]
    panels = [("success_recent", "success (last 20 train episodes)"), ("spl_recent", "SPL (last 20 train episodes)"),
              ("reward_explore", "mean exploration reward / decision"), ("entropy_explore", "entropy: explore head"),
              ("entropy_identify", "entropy: identify head"), ("frames_per_s", "low-level frames/s")]
    fig, axes = plt.subplots(2, 3, figsize=(12, 6))
    for ax, (key, title) in zip(axes.ravel(), panels):
        ax.plot(frames, [r[key] for r in rows], marker=".")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("low-level frames (k)")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(dst, dpi=110)


if __name__ == "__main__":
    main(*sys.argv[1:3])
