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
