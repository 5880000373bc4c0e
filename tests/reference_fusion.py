"""Brute-force reference of `navfusion.PointMap`: the executable specification.

O(P) per observation and O(P^2) for links; only for tests. Distances are float32 exactly as
the core evaluates them: d = q - p per axis, d2 = dx*dx + dy*dy + dz*dz in float32, radii
squared in float32. Probabilities are kept in float64.
"""
from __future__ import annotations

import numpy as np

LOG_EPS = 1e-6


def sq32(r: float) -> np.float32:
    f = np.float32(r)
    return f * f


def dist2(pos: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(P,) float32 squared distances from p (3,) float32 to every row of pos (P, 3) float32."""
    d = pos - p
    return d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]


class ReferencePointMap:
    def __init__(self, num_classes, merge_radius=0.04, link_radius=(0.04, 0.15)):
        self.M = num_classes
        self.merge2 = sq32(merge_radius)
        self.lo2, self.hi2 = sq32(link_radius[0]), sq32(link_radius[1])
        self.positions = np.zeros((0, 3), np.float32)
        self.probs = np.zeros((0, num_classes), np.float64)

    def __len__(self):
        return len(self.positions)

    def integrate(self, points, probs):
        inserted = fused = 0
        for p, pr in zip(np.asarray(points, np.float32), np.asarray(probs, np.float32)):
            pr = pr.astype(np.float64)
            pr = pr / pr.sum()
            if len(self.positions):
                d2 = dist2(self.positions, p)
                near = np.flatnonzero(d2 < self.merge2)
                if len(near):
                    q = near[np.argmin(d2[near])]  # argmin takes the first = lowest index
                    f = np.maximum(self.probs[q], pr)
                    self.probs[q] = f / f.sum()
                    fused += 1
                    continue
            self.positions = np.vstack([self.positions, p[None]])
            self.probs = np.vstack([self.probs, pr[None]])
            inserted += 1
        return inserted, fused

    @property
    def links(self):
        return reference_links(self.positions, self.lo2, self.hi2)

    @property
    def consistency(self):
        return reference_consistency(self.probs, self.links)


def reference_links(pos: np.ndarray, lo2, hi2) -> np.ndarray:
    """(P, 8) int32 nearest point per octant with lo2 <= d2 <= hi2, ties to the lowest index."""
    P = len(pos)
    out = np.full((P, 8), -1, np.int32)
    for i in range(P):
        d2 = dist2(pos, pos[i])
        ok = (d2 >= lo2) & (d2 <= hi2)
        ok[i] = False
        ge = pos >= pos[i]
        octant = 4 * ge[:, 0] + 2 * ge[:, 1] + ge[:, 2]
        for o in range(8):
            cand = np.flatnonzero(ok & (octant == o))
            if len(cand):
                out[i, o] = cand[np.argmin(d2[cand])]
    return out


def kl(p, q):
    return float(np.sum(p * (np.log(p + LOG_EPS) - np.log(q + LOG_EPS))))


def reference_consistency(probs: np.ndarray, links: np.ndarray) -> np.ndarray:
    probs = np.asarray(probs, np.float64)
    out = np.zeros(len(probs))
    for i in range(len(probs)):
        js = links[i][links[i] >= 0]
        if len(js):
            out[i] = max(kl(probs[i], probs[j]) for j in js)
    return out


def reference_identify(probs, links, category, threshold, rule="two_ring") -> np.ndarray:
    cand = probs[:, category] > threshold
    keep = []
    for i in np.flatnonzero(cand):
        js = [j for j in links[i] if j >= 0]
        if rule == "two_ring":
            ok = any(cand[j] and any(k >= 0 and k != i and cand[k] for k in links[j]) for j in js)
        else:
            label = np.argmax(probs[i])
            ok = sum(np.argmax(probs[j]) == label for j in js) > 4
        if ok:
            keep.append(i)
    return np.array(keep, dtype=np.int64)
