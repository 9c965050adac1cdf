"""A mask's signed distance image: how far each pixel is inside or outside the silhouette (pixels).

The visual hull and the initialisation of stage 2 (:mod:`showme.recon.silhouettes`) and the
silhouette-coherence refinement of stage 1 (:mod:`showme.poses.silhouette`) sample it at the
projections of 3-D points.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import distance_transform_edt


def signed_distance_image(mask: np.ndarray, margin: int = 48) -> np.ndarray:
    """``HxW`` float32 signed distance to the silhouette boundary, pixels (> 0 inside ``mask``).

    Computed exactly within ``margin`` pixels of the silhouette's bounding box;
    farther pixels get ``-margin`` (far outside: only the sign matters there).
    """
    mask = np.asarray(mask, dtype=bool)
    out = np.full(mask.shape, -float(margin), dtype=np.float32)
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    if len(rows) == 0:
        return out
    r0, r1 = max(rows[0] - margin, 0), min(rows[-1] + margin + 1, mask.shape[0])
    c0, c1 = max(cols[0] - margin, 0), min(cols[-1] + margin + 1, mask.shape[1])
    m = mask[r0:r1, c0:c1]
    inside = distance_transform_edt(m)
    outside = distance_transform_edt(~m)
    out[r0:r1, c0:c1] = np.maximum(np.where(m, inside - 0.5, -(outside - 0.5)), -float(margin))
    return out


def sample_at_projections(images, K, R, t, X):
    """Images ``Vx1xHxW`` (torch) sampled bilinearly at the projections of points ``X`` (``Nx3``, object
    frame) by cameras ``K`` / ``R`` / ``t`` (``Vx3x3``, ``Vx3x3``, ``Vx3``; cam_from_obj), pixel centres
    at integers, the border value beyond the edge; returns the values, the points' depths and whether
    they project into the image (each ``VxN``)."""
    import torch
    import torch.nn.functional as F

    Xc = torch.einsum("vij,nj->vni", R, X) + t[:, None]
    z = Xc[..., 2]
    zs = z.clamp_min(1e-9)
    u = K[:, None, 0, 0] * Xc[..., 0] / zs + K[:, None, 0, 2]
    v = K[:, None, 1, 1] * Xc[..., 1] / zs + K[:, None, 1, 2]
    height, width = images.shape[-2:]
    gx, gy = (u + 0.5) / width * 2 - 1, (v + 0.5) / height * 2 - 1
    grid = torch.stack([gx, gy], dim=-1)[:, None]  # V,1,N,2
    d = F.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=False)[:, 0, 0]
    return d, z, (gx.abs() <= 1) & (gy.abs() <= 1)
