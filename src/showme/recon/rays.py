"""Rays of the posed views: per-class pixel pools, class-balanced sampling, ray-box intersection.

Pixels are pooled by class (background near the silhouette, hand, object);
each batch draws a share of rays from each pool, and the shares move over
training (HHOR: 35/35/30 background/hand/object early, 10/10/80 at the end).
"""

from __future__ import annotations

import numpy as np

from showme.recon.views import PIX_BACKGROUND, PIX_HAND, PIX_OBJECT, View


def class_pools(views: list[View], bg_margin: float = 0.3):
    """Per class, a ``Px3`` int32 array of ``(view, u, v)`` (by view, then in raster order); background pixels
    only within the silhouette's bounding box grown by ``bg_margin`` of its size (farther ones are trivially
    empty). A view without silhouette pixels adds none."""
    classes = (PIX_BACKGROUND, PIX_HAND, PIX_OBJECT)
    pools = {c: [] for c in classes}
    for i, v in enumerate(views):
        c = v.classes
        rows, cols = np.flatnonzero(c.any(1)), np.flatnonzero(c.any(0))
        if len(rows) == 0:
            continue
        h, w = c.shape
        mu, mv = bg_margin * (cols[-1] - cols[0] + 1), bg_margin * (rows[-1] - rows[0] + 1)
        u0, u1 = int(max(cols[0] - mu, 0)), int(min(cols[-1] + mu + 1, w))
        v0, v1 = int(max(rows[0] - mv, 0)), int(min(rows[-1] + mv + 1, h))
        flat = np.ascontiguousarray(c[v0:v1, u0:u1]).ravel()
        order = np.argsort(flat, kind="stable")  # the pixels grouped by class, each group in raster order
        ends = np.cumsum(np.bincount(flat, minlength=len(classes))[:len(classes)])
        y, x = np.divmod(order.astype(np.int32), np.int32(u1 - u0))
        for cls, a, b in zip(classes, np.concatenate([[0], ends[:-1]]), ends):
            if b > a:
                pools[cls].append(np.stack([np.full(b - a, i, np.int32), x[a:b] + u0, y[a:b] + v0], -1))
    return {k: (np.concatenate(p) if p else np.zeros((0, 3), np.int32)) for k, p in pools.items()}


def class_shares(progress: float, start=(0.35, 0.35, 0.30), end=(0.10, 0.10, 0.80)) -> np.ndarray:
    """Background/hand/object shares at training ``progress`` in 0..1 (linear from ``start`` to ``end``)."""
    p = float(np.clip(progress, 0, 1))
    return (1 - p) * np.asarray(start) + p * np.asarray(end)


class RaySampler:
    """Draws ``(view, u, v)`` batches with the class shares of :func:`class_shares`.

    With ``views_per_batch``, each batch comes from that many random views
    (so that every view in it gets enough rays for its pose correction);
    ``None`` draws from all pixels of all views.
    """

    def __init__(self, views: list[View], seed: int = 0, start=(0.35, 0.35, 0.30), end=(0.10, 0.10, 0.80),
                 views_per_batch: int | None = None):
        self.pools = class_pools(views)
        self.num_views = len(views)
        self.rng = np.random.default_rng(seed)
        self.start, self.end = start, end
        self.views_per_batch = views_per_batch
        self.offsets, self.counts = {}, {}
        for c, p in self.pools.items():  # pools are ordered by view: per-view segments
            counts = np.bincount(p[:, 0], minlength=self.num_views) if len(p) else np.zeros(self.num_views, int)
            self.counts[c] = counts
            self.offsets[c] = np.concatenate([[0], np.cumsum(counts)[:-1]])

    def sample(self, count: int, progress: float) -> np.ndarray:
        """``count x 3`` int64 ``(view, u, v)``; an empty pool's share goes to the others."""
        classes = (PIX_BACKGROUND, PIX_HAND, PIX_OBJECT)
        shares = class_shares(progress, self.start, self.end)
        sizes = np.array([len(self.pools[c]) for c in classes])
        shares = np.where(sizes > 0, shares, 0)
        shares = shares / shares.sum()
        counts = np.floor(shares * count).astype(int)
        counts[np.argmax(shares)] += count - counts.sum()
        if self.views_per_batch is None or self.views_per_batch >= self.num_views:
            out = [self.pools[c][self.rng.integers(0, n, k)] for c, n, k in zip(classes, sizes, counts) if k > 0]
            return np.concatenate(out).astype(np.int64)
        chosen = self.rng.choice(self.num_views, self.views_per_batch, replace=False)
        out = []
        for c, k in zip(classes, counts):
            if k == 0:
                continue
            have = chosen[self.counts[c][chosen] > 0]
            if len(have) == 0:
                have = np.flatnonzero(self.counts[c] > 0)
            v = have[self.rng.integers(0, len(have), k)]
            j = self.offsets[c][v] + np.floor(self.rng.random(k) * self.counts[c][v]).astype(np.int64)
            out.append(self.pools[c][j])
        return np.concatenate(out).astype(np.int64)


def pixel_rays(K, R, t, uv):
    """Object-frame rays through pixel centres: ``K`` (Mx3x3), ``R`` (Mx3x3), ``t`` (Mx3) cam_from_obj,
    ``uv`` (Mx2) -> origins ``Mx3`` and unit directions ``Mx3`` (torch)."""
    import torch

    x = (uv[:, 0] - K[:, 0, 2]) / K[:, 0, 0]
    y = (uv[:, 1] - K[:, 1, 2]) / K[:, 1, 1]
    d_cam = torch.stack([x, y, torch.ones_like(x)], -1)
    d = torch.einsum("mji,mj->mi", R, d_cam)  # R^T d
    d = d / d.norm(dim=-1, keepdim=True)
    o = -torch.einsum("mji,mj->mi", R, t)
    return o, d


def box_intersection(o, d, lo, hi):
    """Entry and exit distances ``(near, far)`` (M each) of rays with the box; ``far <= near`` means a miss."""
    import torch

    lo = torch.as_tensor(lo, dtype=o.dtype, device=o.device)
    hi = torch.as_tensor(hi, dtype=o.dtype, device=o.device)
    inv = 1.0 / torch.where(d.abs() < 1e-12, torch.full_like(d, 1e-12), d)
    t0, t1 = (lo - o) * inv, (hi - o) * inv
    near = torch.minimum(t0, t1).amax(-1).clamp_min(0)
    far = torch.maximum(t0, t1).amin(-1)
    return near, far
