"""Choosing the visual hull's tolerance from the silhouettes themselves.

With exact poses and masks the strict hull (alpha = 0) reprojects onto every
mask exactly; any tolerance only makes it fatter. With estimated poses or
masks, every view's errors cut into the strict hull, and a hull that lets a
few views disagree reprojects better. :func:`select_alpha` computes the hull
for a few tolerances on a coarse lattice, renders each one's silhouette in a
sample of the views (its occupied cells projected and splatted) and keeps the
tolerance whose silhouettes agree best with the masks (mean IoU).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from showme.geometry.camera import project
from showme.geometry.transforms import transform_points
from showme.log import logger

DEFAULT_FRACTIONS = (0.0, 0.005, 0.01, 0.02, 0.04)


def hull_silhouette_iou(inside: np.ndarray, lo: np.ndarray, voxel: float, views) -> float:
    """Mean IoU between the masks of ``views`` and the silhouettes of the occupied lattice vertices
    ``inside`` (``IxJxK`` bool at ``lo + voxel * ijk``), each vertex splatted as a square of the
    size of a cell's footprint."""
    pts = np.argwhere(inside) * voxel + np.asarray(lo)
    if len(pts) == 0:
        return 0.0
    ious = []
    for v in views:
        mask = v.classes > 0
        h, w = mask.shape
        uv, z = project(v.K, transform_points(v.cam_from_obj, pts))
        ok = z > 1e-6
        r = max(0, int(np.ceil(0.5 * voxel * v.K[0, 0] / max(float(np.median(z[ok])), 1e-6))))
        sil = np.zeros((h + 2 * r + 1, w + 2 * r + 1), bool)  # padded: footprints of points just outside count
        ui = np.clip(np.round(uv[ok, 0]).astype(int), -r, w + r) + r
        vi = np.clip(np.round(uv[ok, 1]).astype(int), -r, h + r) + r
        sil[vi, ui] = True
        if r > 0:  # the cell's footprint
            sil = ndimage.binary_dilation(sil, structure=np.ones((2 * r + 1, 2 * r + 1), bool))
        sil = sil[r:r + h, r:r + w]
        union = (sil | mask).sum()
        ious.append((sil & mask).sum() / union if union else 1.0)
    return float(np.mean(ious))


def select_alpha(stack, views, lo, hi, beta: int, fractions=DEFAULT_FRACTIONS, resolution: int = 96,
                 sample_views: int = 24) -> tuple[int, dict]:
    """The hull tolerance (a number of views) whose silhouettes best match the masks, and the IoU of
    each candidate fraction of the views (``{fraction: iou}``)."""
    from showme.recon.vh import robust_hull_fields

    n = len(views)
    pick = np.linspace(0, n - 1, min(sample_views, n)).round().astype(int)
    sample = [views.views[i] for i in pick]
    scores, counts = {}, {}
    for frac in fractions:
        alpha = int(n * frac)
        if alpha not in counts.values():
            counts[frac] = alpha
    fields = robust_hull_fields(stack, lo, hi, resolution, min(32, resolution), list(counts.values()), beta)
    for frac, f in zip(counts, fields):
        scores[frac] = hull_silhouette_iou(f.values > 0, f.lo, f.voxel, sample)
    best = max(scores, key=lambda k: (round(scores[k], 4), -k))
    logger.info("%s: hull tolerance %d views (%.1f%%), silhouette IoU %s", views.sequence, counts[best],
                100 * best, " ".join(f"{100 * k:.1f}%:{v:.4f}" for k, v in scores.items()))
    return counts[best], scores
