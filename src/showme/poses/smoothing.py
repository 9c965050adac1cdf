"""A robust temporal smoother for SE(3) trajectories (``cam_from_obj`` per frame).

1. Outliers: a pose whose rotation is more than ``outlier_deg`` or whose translation is more than
   ``outlier_m`` from the median of its ``window`` (rotations averaged on SO(3)) is dropped.
2. Smoothing: each frame becomes the Gaussian-weighted (``sigma`` frames) mean of the inliers in
   its window: rotations by the projected weighted mean of matrices (the chordal L2 mean on SO(3)),
   translations by the weighted mean.
3. Gaps (no detection or an outlier) are filled from the nearest inliers on both sides (slerp and
   linear interpolation); frames before the first / after the last inlier take the nearest one.
"""

from __future__ import annotations

import numpy as np

from showme.geometry.rotations import geodesic_distance, matrix_to_rotvec, project_to_rotation, rotvec_to_matrix
from showme.geometry.transforms import make_transform


def _chordal_mean(Rs: np.ndarray, w: np.ndarray) -> np.ndarray:
    return project_to_rotation(np.einsum("n,nij->ij", w, Rs))


def smooth_poses(poses: dict[str, np.ndarray | None], frames: list[str], sigma: float = 2.0, window: int = 9,
                 outlier_deg: float = 20.0, outlier_m: float = 0.05) -> tuple[dict[str, np.ndarray], int]:
    """Smoothed and gap-filled poses for every frame (when at least one pose exists) and the number
    of outliers rejected."""
    idx = [i for i, f in enumerate(frames) if poses.get(f) is not None]
    if not idx:
        return {f: None for f in frames}, 0
    T = {i: np.asarray(poses[frames[i]], dtype=np.float64) for i in idx}
    half = window // 2
    arr = np.array(idx)
    inliers = []
    for i in idx:
        near = arr[(arr >= i - half) & (arr <= i + half)]
        Rs = np.stack([T[j][:3, :3] for j in near])
        ts = np.stack([T[j][:3, 3] for j in near])
        Rm = _chordal_mean(Rs, np.ones(len(near)) / len(near))
        tm = np.median(ts, axis=0)
        rot_dev = np.rad2deg(geodesic_distance(T[i][:3, :3], Rm))
        if rot_dev <= outlier_deg and np.linalg.norm(T[i][:3, 3] - tm) <= outlier_m:
            inliers.append(i)
    if not inliers:
        inliers = idx
    n_out = len(idx) - len(inliers)
    good = np.array(inliers)
    smoothed = {}
    for i in inliers:
        near = good[(good >= i - half) & (good <= i + half)]
        w = np.exp(-0.5 * ((near - i) / sigma) ** 2)
        w /= w.sum()
        R = _chordal_mean(np.stack([T[j][:3, :3] for j in near]), w)
        t = np.einsum("n,ni->i", w, np.stack([T[j][:3, 3] for j in near]))
        smoothed[i] = make_transform(R, t)
    out = {}
    for i, f in enumerate(frames):
        if i in smoothed:
            out[f] = smoothed[i]
            continue
        before, after = good[good < i], good[good > i]
        if len(before) and len(after):
            a, b = before[-1], after[0]
            u = (i - a) / (b - a)
            Ra, Rb = smoothed[a][:3, :3], smoothed[b][:3, :3]
            R = Ra @ rotvec_to_matrix(u * matrix_to_rotvec(Ra.T @ Rb))
            t = (1 - u) * smoothed[a][:3, 3] + u * smoothed[b][:3, 3]
            out[f] = make_transform(R, t)
        else:
            out[f] = smoothed[before[-1] if len(before) else after[0]].copy()
    return out, n_out
