"""`navfusion-fusion-demo`: fuse the built-in generated indoor stream and write coloured PLYs.

    navfusion-fusion-demo [--frames 2000] [--out fusion_demo]

Prints throughput (frames/s, points/s), map size and memory, identification counts per class,
and writes <out>_class.ply (argmax class colours) and <out>_consistency.ply (KL heat map).
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def main(argv=None) -> None:
    from tqdm import tqdm

    from navfusion import PointMap
    from navfusion.synthetic import IndoorStream, StreamConfig

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--points", type=int, default=512, help="points sampled per frame")
    ap.add_argument("--classes", type=int, default=21)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="fusion_demo", help="prefix of the PLY files")
    a = ap.parse_args(argv)

    cfg = StreamConfig(frames=a.frames, points_per_frame=a.points, num_classes=a.classes, seed=a.seed)
    print(f"generating {a.frames} frames x {a.points} points (M = {a.classes}) ...")
    frames = list(tqdm(IndoorStream(cfg), total=a.frames, unit="frame", leave=False))
    m = PointMap(a.classes)
    t_int = t_read = 0.0
    for t, f in enumerate(tqdm(frames, unit="frame", desc="fusing", leave=False)):
        t0 = time.perf_counter()
        m.integrate(f.points, f.probs)
        t1 = time.perf_counter()
        t_int += t1 - t0
        if t % 25 == 24:  # the policies' cadence
            m.consistency
            m.sample(4096, seed=t)
            t_read += time.perf_counter() - t1
    n_pts = sum(len(f.points) for f in frames)
    total = t_int + t_read
    print(f"fused {n_pts} observations into {len(m)} points ({m.nbytes / len(m):.0f} bytes/point, "
          f"{m.nbytes / 1e6:.1f} MB)")
    print(f"throughput: {a.frames / total:.0f} frames/s, {n_pts / total / 1e6:.2f} M points/s "
          f"(integrate {a.frames / t_int:.0f} frames/s; consistency + sample every 25 frames "
          f"{t_read / a.frames * 1e6:.0f} us/frame)")
    cons = m.consistency
    print(f"consistency: mean {cons.mean():.3f}, 99th percentile {np.percentile(cons, 99):.3f}")
    found = {c: len(m.identify(c, 0.5)) for c in range(a.classes)}
    print("points identified at tau = 0.5 (2-ring check): " +
          ", ".join(f"{c}:{n}" for c, n in found.items() if n))
    m.export_ply(f"{a.out}_class.ply", color_by="class")
    m.export_ply(f"{a.out}_consistency.ply", color_by="consistency")
    print(f"wrote {a.out}_class.ply and {a.out}_consistency.ply")


if __name__ == "__main__":
    main()
