"""Global registration without an initial guess: FPFH features (Rusu et al., ICRA 2009) matched by
nearest neighbour in feature space, then RANSAC over 3-point correspondence sets with an edge-length
pre-check (as in Open3D's ``registration_ransac_based_on_feature_matching``), in numpy/scipy."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from showme.geometry.procrustes import umeyama
from showme.geometry.transforms import make_transform

BINS = 11


def _pair_features(p1, n1, p2, n2):
    """The Darboux-frame triple ``(f1, f2, f3)`` of point pairs (``Kx3`` each), as in PCL/Open3D."""
    dp = p2 - p1
    dist = np.linalg.norm(dp, axis=1)
    dist = np.where(dist > 0, dist, 1.0)
    a1 = np.einsum("ki,ki->k", n1, dp) / dist
    a2 = np.einsum("ki,ki->k", n2, dp) / dist
    swap = np.arccos(np.clip(np.abs(a1), 0, 1)) > np.arccos(np.clip(np.abs(a2), 0, 1))
    na = np.where(swap[:, None], n2, n1)
    nb = np.where(swap[:, None], n1, n2)
    dp = np.where(swap[:, None], -dp, dp)
    f3 = np.where(swap, -a2, a1)
    v = np.cross(dp, na)
    vn = np.linalg.norm(v, axis=1, keepdims=True)
    v = np.where(vn > 0, v / np.where(vn > 0, vn, 1), 0)
    w = np.cross(na, v)
    f2 = np.einsum("ki,ki->k", v, nb)
    f1 = np.arctan2(np.einsum("ki,ki->k", w, nb), np.einsum("ki,ki->k", na, nb))
    return f1, f2, f3


def fpfh_features(points: np.ndarray, normals: np.ndarray, radius: float) -> np.ndarray:
    """``Nx33`` FPFH descriptors of ``points`` with unit ``normals`` over neighbourhoods of ``radius``."""
    n = len(points)
    tree = cKDTree(points)
    pairs = tree.query_pairs(radius, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((n, 3 * BINS))
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    f1, f2, f3 = _pair_features(points[i], normals[i], points[j], normals[j])
    b1 = np.clip(((f1 + np.pi) / (2 * np.pi) * BINS).astype(int), 0, BINS - 1)
    b2 = np.clip(((f2 + 1) / 2 * BINS).astype(int), 0, BINS - 1)
    b3 = np.clip(((f3 + 1) / 2 * BINS).astype(int), 0, BINS - 1)
    spfh = np.zeros((n, 3 * BINS))
    for off, b in ((0, b1), (BINS, b2), (2 * BINS, b3)):
        np.add.at(spfh, (i, off + b), 1.0)
    cnt = np.bincount(i, minlength=n).astype(float)
    spfh *= 100.0 / np.maximum(cnt, 1)[:, None]
    d = np.linalg.norm(points[i] - points[j], axis=1)
    wgt = 1.0 / np.maximum(d, 1e-6)
    acc = np.zeros_like(spfh)
    np.add.at(acc, i, wgt[:, None] * spfh[j])
    wsum = np.bincount(i, weights=wgt, minlength=n)
    fpfh = spfh + acc / np.maximum(wsum, 1e-12)[:, None]
    for off in (0, BINS, 2 * BINS):
        block = fpfh[:, off:off + BINS]
        block *= 100.0 / np.maximum(block.sum(1, keepdims=True), 1e-12)
    return fpfh


def ransac_feature_registration(src: np.ndarray, src_feat: np.ndarray, dst: np.ndarray, dst_feat: np.ndarray,
                                inlier_dist: float, iterations: int = 20000, edge_ratio: float = 0.9,
                                seed: int = 0, top: int = 5) -> list[tuple[np.ndarray, int]]:
    """Rigid ``4x4`` candidates mapping ``src`` onto ``dst`` (best first, with their inlier counts).

    Every source point is paired with its nearest destination descriptor; each hypothesis is the
    Kabsch fit of 3 random pairs whose edge lengths agree within ``edge_ratio``, scored by the number
    of pairs within ``inlier_dist`` after the transform. Returns the ``top`` best, refit on their inliers.
    """
    rng = np.random.default_rng(seed)
    if len(src) < 3 or len(dst) < 3:
        return []
    _, nn = cKDTree(dst_feat).query(src_feat, workers=-1)
    A, B = src, dst[nn]
    hyps, scores = [], []
    batch = 2000
    for _ in range(max(1, iterations // batch)):
        idx = rng.integers(0, len(A), size=(batch, 3))
        a, b = A[idx], B[idx]
        ea = np.linalg.norm(a - np.roll(a, 1, axis=1), axis=2)
        eb = np.linalg.norm(b - np.roll(b, 1, axis=1), axis=2)
        ok = np.all((np.minimum(ea, eb) >= edge_ratio * np.maximum(ea, eb)) & (ea > 2 * inlier_dist), axis=1)
        a, b = a[ok], b[ok]
        if not len(a):
            continue
        ca, cb = a.mean(1, keepdims=True), b.mean(1, keepdims=True)
        H = np.einsum("bki,bkj->bij", a - ca, b - cb)
        U, _, Vt = np.linalg.svd(H)
        D = np.ones((len(a), 3))
        D[:, 2] = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", U, Vt)))
        R = np.einsum("bji,bj,bkj->bik", Vt, D, U)
        t = cb[:, 0] - np.einsum("bij,bj->bi", R, ca[:, 0])
        moved = np.einsum("bij,nj->bni", R, A) + t[:, None]
        score = (np.linalg.norm(moved - B[None], axis=2) < inlier_dist).sum(1)
        for k in np.argsort(-score)[:top]:
            hyps.append(make_transform(R[k], t[k]))
            scores.append(int(score[k]))
    order = np.argsort(-np.asarray(scores))[:top] if scores else []
    out = []
    for k in order:
        T = hyps[k]
        moved = A @ T[:3, :3].T + T[:3, 3]
        inl = np.linalg.norm(moved - B, axis=1) < inlier_dist
        if inl.sum() >= 3:
            _, R, t = umeyama(A[inl], B[inl], with_scale=False)
            T = make_transform(R, t)
        out.append((T, scores[k]))
    return out
