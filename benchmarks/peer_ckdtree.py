"""The benchmark's peer: PointMap's semantics in numpy + scipy's cKDTree.

What a careful Python implementation would do: a KD-tree over the stored points, rebuilt in
batches; points added since the last rebuild are searched by brute force; links updated for
the new points of each frame only; consistency recomputed for the stale points only; sampling
with numpy. Distances follow the core's float32 definition, so both give the same map (the
test `tests/test_fusion_peer.py` checks it).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

LOG_EPS = 1e-6


def _d2(a: np.ndarray, p: np.ndarray) -> np.ndarray:
    d = a - p
    return d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]


def _sq32(r: float) -> np.float32:
    f = np.float32(r)
    return f * f


class CKDTreePointMap:
    def __init__(self, num_classes: int, merge_radius: float = 0.04,
                 link_radius: tuple[float, float] = (0.04, 0.15), rebuild_every: int = 512):
        self.M = num_classes
        self.mr, self.r1 = merge_radius, link_radius[1]
        self.merge2, self.lo2, self.hi2 = _sq32(merge_radius), _sq32(link_radius[0]), _sq32(link_radius[1])
        self.rebuild_every = rebuild_every
        cap = 1 << 16
        self.pos = np.zeros((cap, 3), np.float32)
        self.probs = np.zeros((cap, num_classes), np.float32)
        self.links = np.full((cap, 8), -1, np.int32)
        self.cons = np.zeros(cap, np.float32)
        self.stale = np.zeros(cap, bool)
        self.changed = np.zeros(cap, bool)
        self.n = 0
        self.tree, self.tree_n = None, 0

    def __len__(self):
        return self.n

    def _grow(self, need):
        if need <= len(self.pos):
            return
        cap = max(need, 2 * len(self.pos))
        for name, fill in [("pos", 0), ("probs", 0), ("links", -1), ("cons", 0), ("stale", False),
                           ("changed", False)]:
            old = getattr(self, name)
            new = np.full((cap,) + old.shape[1:], fill, old.dtype)
            new[: len(old)] = old
            setattr(self, name, new)

    def _neighbours(self, p, radius):
        """Indices of stored points within `radius` (float64, slightly padded) of p."""
        out = [] if self.tree is None else self.tree.query_ball_point(p, radius * (1 + 1e-6) + 1e-7)
        recent = np.arange(self.tree_n, self.n)
        d2 = _d2(self.pos[recent], p)
        extra = recent[d2 <= np.float32(radius * radius) * np.float32(1.0001)]
        return np.concatenate([np.asarray(out, np.int64), extra]) if len(out) else extra

    def _nearest_existing(self, points):
        """Nearest stored point (float32 d2 < merge2) for every row, ignoring this call's rows."""
        n = len(points)
        best_d2 = np.full(n, np.inf, np.float32)
        best = np.full(n, -1, np.int64)
        if self.tree is not None:
            # k = 2 so that an exact float32 tie is resolved to the lower index.
            _, idx = self.tree.query(points, k=2, distance_upper_bound=self.mr * (1 + 1e-6) + 1e-7)
            for c in range(2):
                ok = idx[:, c] < self.tree_n
                j = idx[ok, c]
                d2 = _d2(self.pos[j], points[ok])
                better = (d2 < best_d2[ok]) | ((d2 == best_d2[ok]) & (j < best[ok]))
                rows = np.flatnonzero(ok)[better]
                best_d2[rows], best[rows] = d2[better], j[better]
        if self.n > self.tree_n:
            R = self.pos[self.tree_n:self.n]
            D2 = _d2(R[None, :, :], points[:, None, :])
            j = np.argmin(D2, axis=1)
            d2 = D2[np.arange(n), j]
            better = d2 < best_d2  # recent points have higher indices than tree points
            best_d2[better], best[better] = d2[better], j[better] + self.tree_n
        best[best_d2 >= self.merge2] = -1
        return best, best_d2

    def integrate(self, points: np.ndarray, probs: np.ndarray):
        probs = (probs / probs.sum(axis=1, keepdims=True)).astype(np.float32)
        self._grow(self.n + len(points))
        best, best_d2 = self._nearest_existing(points)
        # Rows of this call may merge into earlier rows of it that were appended: resolve those
        # few in order with scalar Python; everything else is decided by the vectorised query.
        earlier: dict[int, list[int]] = {}
        for a, b in cKDTree(points).query_pairs(self.mr * (1 + 1e-6) + 1e-7, output_type="ndarray"):
            lo, hi = min(a, b), max(a, b)
            earlier.setdefault(int(hi), []).append(int(lo))
        row_id = np.full(len(points), -1, np.int64)   # id of the point a row became, if appended
        target = best.copy()
        next_id = self.n
        for r in range(len(points)):
            if r in earlier:
                t, t_d2 = best[r], best_d2[r]
                for e in earlier[r]:
                    i = row_id[e]
                    if i < 0:
                        continue
                    d2 = _d2(points[e][None], points[r])[0]
                    if d2 < self.merge2 and (t < 0 or d2 < t_d2 or (d2 == t_d2 and i < t)):
                        t, t_d2 = i, d2
                target[r] = t
            if target[r] < 0:
                row_id[r] = next_id
                next_id += 1
        appended = np.flatnonzero(target < 0)
        ids = row_id[appended]
        self.pos[ids], self.probs[ids] = points[appended], probs[appended]
        self.changed[ids] = True
        self.n = next_id
        # Fusions in row order; a point fused by several rows takes them one after another.
        fuse_rows = np.flatnonzero(target >= 0)
        order = np.argsort(target[fuse_rows], kind="stable")
        rows_sorted = fuse_rows[order]
        tgt = target[rows_sorted]
        rank = np.arange(len(tgt)) - np.searchsorted(tgt, tgt)
        for k in range(int(rank.max()) + 1 if len(rank) else 0):
            sel = rank == k
            q, r = tgt[sel], rows_sorted[sel]
            f = np.maximum(self.probs[q], probs[r])
            self.probs[q] = f / f.sum(axis=1, keepdims=True)
            self.changed[q] = True
        self._link_batch(ids)
        if self.n - self.tree_n > self.rebuild_every:
            self.tree, self.tree_n = cKDTree(self.pos[: self.n]), self.n
        return len(appended), len(points) - len(appended)

    def _link_batch(self, new):
        """Links of the new points, and the old points' links they improve (order-free:
        the links are a function of the stored set)."""
        if not len(new):
            return
        P = self.pos[new]
        pad = self.r1 * (1 + 1e-6) + 1e-7
        pi, pj = [], []
        if self.tree is not None:
            for a, js in enumerate(self.tree.query_ball_point(P, pad)):
                pi.append(np.full(len(js), a)), pj.append(np.asarray(js, np.int64))
        recent = np.arange(self.tree_n, self.n)
        D2 = _d2(self.pos[recent][None], P[:, None])
        a, b = np.nonzero(D2 <= self.hi2)
        pi.append(a), pj.append(recent[b])
        i = new[np.concatenate(pi)]
        j = np.concatenate(pj)
        keep = i != j
        i, j = i[keep], j[keep]
        d2 = _d2(self.pos[j], self.pos[i])
        ok = (d2 >= self.lo2) & (d2 <= self.hi2)
        i, j, d2 = i[ok], j[ok], d2[ok]
        # Forward: for each new i and octant, the nearest j (ties: lowest j).
        ge = self.pos[j] >= self.pos[i]
        o = 4 * ge[:, 0] + 2 * ge[:, 1] + ge[:, 2]
        order = np.lexsort((j, d2, o, i))
        key = i[order] * 8 + o[order]
        first = np.ones(len(order), bool)
        first[1:] = key[1:] != key[:-1]
        self.links[i[order][first], o[order][first]] = j[order][first]
        # Reverse: each old j takes the nearest new i in i's octant if strictly nearer than its
        # current link (new points are the highest indices, so a tie keeps the current link).
        old = j < new[0]
        i, j, d2 = i[old], j[old], d2[old]
        le = self.pos[i] >= self.pos[j]
        o = 4 * le[:, 0] + 2 * le[:, 1] + le[:, 2]
        order = np.lexsort((i, d2, o, j))
        key = j[order] * 8 + o[order]
        first = np.ones(len(order), bool)
        first[1:] = key[1:] != key[:-1]
        jj, oo, ii, dd = j[order][first], o[order][first], i[order][first], d2[order][first]
        cur = self.links[jj, oo]
        cur_d2 = np.where(cur >= 0, _d2(self.pos[np.maximum(cur, 0)], self.pos[jj]), np.inf)
        win = dd < cur_d2
        self.links[jj[win], oo[win]] = ii[win]
        self.stale[jj[win]] = True
        self.stale[new] = True

    @property
    def consistency(self):
        n = self.n
        L = self.links[:n]
        linked_changed = (L >= 0) & self.changed[np.maximum(L, 0)]
        stale = np.flatnonzero(self.stale[:n] | self.changed[:n] | linked_changed.any(axis=1))
        if len(stale):
            logp = np.log(self.probs[:n] + LOG_EPS)
            p = self.probs[stale]
            self_term = np.sum(p * logp[stale], axis=1)
            Ls = L[stale]
            cross = np.einsum("sk,sok->so", p, logp[np.maximum(Ls, 0)])
            kl = np.where(Ls >= 0, self_term[:, None] - cross, -np.inf)
            self.cons[stale] = np.where((Ls >= 0).any(axis=1), kl.max(axis=1), 0.0)
        self.stale[:n] = False
        self.changed[:n] = False
        return self.cons[:n]

    def sample(self, k, seed):
        cons = self.consistency
        out = np.zeros((k, 3 + self.M + 1), np.float32)
        idx = np.arange(self.n) if self.n <= k else np.sort(
            np.random.default_rng(seed).choice(self.n, k, replace=False))
        out[: len(idx), :3] = self.pos[idx]
        out[: len(idx), 3:3 + self.M] = self.probs[idx]
        out[: len(idx), -1] = cons[idx]
        return out

    @property
    def nbytes(self):
        return sum(getattr(self, a).nbytes for a in ("pos", "probs", "links", "cons", "stale", "changed"))
