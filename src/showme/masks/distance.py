"""A mask's signed distance image: how far each pixel is inside or outside the silhouette (pixels).

The visual hull and the initialisation of stage 2 (:mod:`showme.recon.silhouettes`) and the
silhouette-coherence refinement of stage 1 (:mod:`showme.poses.silhouette`) sample it at the
projections of 3-D points.
"""

from __future__ import annotations

import numpy as np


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
    inside, outside = _edt(m), _edt(~m)
    out[r0:r1, c0:c1] = np.maximum(np.where(m, inside - 0.5, -(outside - 0.5)), -float(margin))
    return out


def _edt(m: np.ndarray) -> np.ndarray:
    """``HxW`` float64 Euclidean distance of each ``True`` pixel of ``m`` to the nearest ``False`` one (0 on
    the ``False`` ones), SciPy's ``distance_transform_edt`` values several times faster: OpenCV's exact
    transform (Felzenszwalb's, ``DIST_MASK_PRECISE``), whose float32 square roots can differ in the last
    bit from call to call, snapped to the square root of the integer squared distance (exact and the same
    every time up to distances of a thousand pixels and more); SciPy's where ``m`` has no ``False`` pixel
    (OpenCV has no answer there)."""
    import cv2

    if m.all():
        from scipy.ndimage import distance_transform_edt

        return distance_transform_edt(m)
    d = cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.sqrt(np.rint(np.square(d, dtype=np.float64)))


def sample_at_projections(images, K, R, t, X):
    """Images ``Vx1xHxW`` (torch) sampled bilinearly at the projections of points ``X`` (``Nx3``, object
    frame) by cameras ``K`` / ``R`` / ``t`` (``Vx3x3``, ``Vx3x3``, ``Vx3``; cam_from_obj; ``K``'s last row
    ``0 0 1``), pixel centres at integers, the border value beyond the edge; returns the values, the
    points' depths and whether they project into the image (each ``VxN``).

    The projection and grid_sample's normalisation are one ``Vx3x4`` matrix a view, so the ``VxN`` work is
    three matrix products and two divisions."""
    import torch
    import torch.nn.functional as F

    height, width = images.shape[-2:]
    # pixel (u, v) -> grid_sample's (-1..1): (u + 0.5) / width * 2 - 1, the same for v
    A = torch.tensor([[2.0 / width, 0.0, 1.0 / width - 1.0], [0.0, 2.0 / height, 1.0 / height - 1.0],
                      [0.0, 0.0, 1.0]], dtype=K.dtype, device=K.device)
    G = A @ K @ torch.cat([R, t[:, :, None]], dim=2)  # V,3,4
    # the homogeneous grid coordinates, a VxN matrix product per row (a batched product of inner size 3 is
    # twice as slow)
    gx, gy, z = (torch.addmm(G[:, i, 3:4], G[:, i, :3], X.T) for i in range(3))
    zs = z.clamp_min(1e-9)
    gx, gy = gx / zs, gy / zs
    grid = torch.stack([gx, gy], dim=-1)[:, None]  # V,1,N,2
    d = F.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=False)[:, 0, 0]
    return d, z, (gx.abs() <= 1) & (gy.abs() <= 1)
