"""The region to reconstruct: an axis-aligned box around the hand-object, in the frame of the poses.

Works without knowing the scale of the poses: the box centre is the point
closest (least squares) to the rays through the silhouette centroids, its
half-size the silhouettes' radius back-projected at that depth; a coarse
robust hull then shrinks it to the occupied region (plus a margin).
"""

from __future__ import annotations

import numpy as np

from showme.errors import ShowmeError
from showme.geometry.camera import nearest_point_equations
from showme.recon.views import View


def centroid_rays_box(views: list[View], margin: float = 1.6) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` (3-vectors, units of the poses) of a cube that holds every silhouette's back-projection."""
    origins, dirs, rays = [], [], []
    for v in views:
        vv, uu = np.nonzero(v.mask)
        R, t = v.cam_from_obj[:3, :3], v.cam_from_obj[:3, 3]
        C = -R.T @ t
        d = R.T @ np.linalg.solve(v.K, np.array([uu.mean(), vv.mean(), 1.0]))
        origins.append(C)
        dirs.append(d / np.linalg.norm(d))
        radius_px = 0.5 * np.hypot(np.ptp(uu) + 1, np.ptp(vv) + 1)
        rays.append((C, radius_px / (0.5 * (v.K[0, 0] + v.K[1, 1]))))
    A, b = nearest_point_equations(np.array(origins), np.array(dirs))
    if np.linalg.cond(A) > 1e8:
        raise ShowmeError("the posed views look along one line, so the object cannot be located", None,
                          "give frames with different poses (all poses are identical or collinear)")
    centre = np.linalg.solve(A, b)
    half = []
    for v, (C, r_over_f) in zip(views, rays):
        z = (v.cam_from_obj[:3, :3] @ centre + v.cam_from_obj[:3, 3])[2]
        if z > 0:
            half.append(r_over_f * z)
    if not half:
        raise ShowmeError("the object centre is behind every camera", None, "check the poses convention (cam_from_obj)")
    h = float(np.median(half)) * margin
    return centre - h, centre + h


def occupied_box(occupied: np.ndarray, lo: np.ndarray, voxel: float, margin_voxels: int = 2):
    """Bounds of the ``True`` cells of an ``IxJxK`` grid starting at ``lo`` with cubic cells of size ``voxel``."""
    idx = np.argwhere(occupied)
    a = lo + (idx.min(0) - margin_voxels) * voxel
    b = lo + (idx.max(0) + 1 + margin_voxels) * voxel
    return a, b
