"""How well a mesh and its poses agree with the masks, without any ground truth.

The hand-object is one rigid shape, so under right poses its mesh projects onto each frame's mask.
:func:`silhouette_agreement` samples points on the mesh's surface, projects them into a spread of
frames, fills their footprint (closing holes as wide as the points' spacing) and gives the IoU with
each frame's mask. A high agreement is necessary, not sufficient: a mesh carved from wrong poses
agrees with the masks it was carved from, so this is a check for a user's run (a low value means the
poses or the masks are off), not a score.
"""

from __future__ import annotations

import numpy as np


def footprint(points: np.ndarray, T: np.ndarray, K: np.ndarray, size: tuple[int, int], radius_px: float) -> np.ndarray:
    """``HxW`` bool: the pixels covered by ``Mx3`` object points projected under ``T`` (cam_from_obj
    ``4x4``) and ``K``, gaps up to ``radius_px`` pixels closed and holes filled. ``size``: ``(W, H)``."""
    from scipy.ndimage import binary_closing, binary_fill_holes

    w, h = size
    X = points @ T[:3, :3].T + T[:3, 3]
    front = X[:, 2] > 1e-9
    uv = X[front, :2] / X[front, 2:] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    out = np.zeros((h, w), bool)
    out[v[ok], u[ok]] = True
    r = max(1, int(np.ceil(radius_px)))
    out = binary_closing(np.pad(out, r), np.ones((2 * r + 1, 2 * r + 1), bool))[r:-r, r:-r] | out
    return binary_fill_holes(out)


def silhouette_agreement(mesh, poses: dict, masks, intrinsics, frames: int = 24, samples: int = 20000,
                         seed: int = 0) -> dict:
    """IoU of each of up to ``frames`` posed frames' mask with the mesh's footprint.

    ``mesh``: a trimesh in the frame of the poses; ``poses``: frame id -> ``cam_from_obj`` ``4x4`` or
    ``None``; ``masks``: frame id -> ``HxW`` bool mask or ``None``; ``intrinsics``: frame id ->
    :class:`~showme.geometry.camera.Intrinsics`. Returns ``{"median_iou", "min_iou", "frames"}``
    (``None`` values when no frame has both a pose and a mask).
    """
    posed = [f for f, T in poses.items() if T is not None]
    pick = [posed[int(i)] for i in np.unique(np.linspace(0, len(posed) - 1, min(frames, len(posed))).round())] \
        if posed else []
    if len(mesh.faces) == 0:
        return {"median_iou": None, "min_iou": None, "frames": 0}
    pts = np.asarray(mesh.sample(samples, seed=seed))
    spacing = np.sqrt(float(mesh.area) / samples)
    ious = []
    for f in pick:
        m = masks(f)
        if m is None:
            continue
        m = np.asarray(m) > 0
        intr = intrinsics(f)
        T = np.asarray(poses[f], float)
        depth = float(np.median((pts @ T[:3, :3].T + T[:3, 3])[:, 2]))
        foot = footprint(pts, T, intr.K, (m.shape[1], m.shape[0]), 1.5 * intr.fx * spacing / max(depth, 1e-9))
        union = (foot | m).sum()
        ious.append(float((foot & m).sum() / union) if union else 0.0)
    if not ious:
        return {"median_iou": None, "min_iou": None, "frames": 0}
    return {"median_iou": round(float(np.median(ious)), 3), "min_iou": round(float(np.min(ious)), 3),
            "frames": len(ious)}
