"""Aligning an estimated camera trajectory to the ground truth.

Both trajectories are ``cam_from_obj`` poses (4x4) keyed by frame id. The
result is a Sim(3) ``gt_obj_from_est_obj`` that maps the estimate's object
frame onto the GT's: camera centres ``c_gt ≈ s R c_est + t``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from showme.geometry.procrustes import umeyama
from showme.geometry.rotations import project_to_rotation
from showme.geometry.transforms import camera_center, make_sim3


@dataclass
class TrajectoryAlignment:
    """A Sim(3) from the estimated object frame to the GT object frame.

    Attributes:
        matrix: ``4x4`` Sim(3), ``x_gt = s R x_est + t``.
        scale: ``s`` (1 for a rigid alignment).
        with_scale: whether the scale was estimated.
        method: ``"umeyama-centres"`` or ``"rotations"`` (fallback for < 3
            frames or collinear centres) or ``"identity"``.
        frames: the frame ids used.
    """

    matrix: np.ndarray
    scale: float
    with_scale: bool
    method: str
    frames: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {
            "matrix": np.asarray(self.matrix).tolist(),
            "scale": float(self.scale),
            "with_scale": bool(self.with_scale),
            "method": self.method,
            "num_frames": len(self.frames),
        }


def align_trajectory(
    est: dict[str, np.ndarray | None],
    gt: dict[str, np.ndarray],
    with_scale: bool,
) -> TrajectoryAlignment:
    """Align ``est`` to ``gt`` on the frames both have (Umeyama on camera centres).

    Falls back to a rotation-only alignment (mean of ``R_gt_c2w R_est_c2w^T``,
    translation from the centroids, scale from the spread when there is any)
    when fewer than 3 frames are shared or the centres are (nearly) collinear.
    Returns the identity with method ``"identity"`` when no frame is shared.
    """
    frames = [f for f in gt if est.get(f) is not None]
    if not frames:
        return TrajectoryAlignment(np.eye(4), 1.0, with_scale, "identity", [])
    E = np.stack([np.asarray(est[f], dtype=np.float64) for f in frames])
    G = np.stack([np.asarray(gt[f], dtype=np.float64) for f in frames])
    ce, cg = camera_center(E), camera_center(G)
    if len(frames) >= 3:
        sv = np.linalg.svd(ce - ce.mean(0), compute_uv=False)
        spread = np.linalg.svd(cg - cg.mean(0), compute_uv=False)
        if sv[1] > 1e-6 * max(sv[0], 1e-12) and spread[1] > 1e-9:
            s, R, t = umeyama(ce, cg, with_scale=with_scale)
            return TrajectoryAlignment(make_sim3(s, R, t), s, with_scale, "umeyama-centres", frames)
    # rotation-based fallback: camera orientations in the object frame
    Re_c2w = np.swapaxes(E[:, :3, :3], -1, -2)
    Rg_c2w = np.swapaxes(G[:, :3, :3], -1, -2)
    R = project_to_rotation(np.einsum("nij,nkj->ik", Rg_c2w, Re_c2w))
    s = 1.0
    if with_scale and len(frames) >= 2:
        de = np.linalg.norm(ce - ce.mean(0), axis=1).sum()
        dg = np.linalg.norm(cg - cg.mean(0), axis=1).sum()
        s = float(dg / de) if de > 1e-12 else 1.0
    t = cg.mean(0) - s * R @ ce.mean(0)
    return TrajectoryAlignment(make_sim3(s, R, t), s, with_scale, "rotations", frames)


def apply_alignment_to_poses(
    poses: dict[str, np.ndarray | None], alignment: np.ndarray
) -> dict[str, np.ndarray | None]:
    """Express ``cam_from_obj`` poses in the GT object frame after a Sim(3) alignment.

    The rotation becomes ``R_est R_a^T``; the camera centre ``s R_a c + t_a``;
    the result is rigid (``4x4``), in GT units.
    """
    from showme.geometry.transforms import decompose_sim3, make_transform

    s, Ra, ta = decompose_sim3(alignment)
    out: dict[str, np.ndarray | None] = {}
    for f, T in poses.items():
        if T is None:
            out[f] = None
            continue
        T = np.asarray(T, dtype=np.float64)
        R = T[:3, :3] @ Ra.T
        c = s * Ra @ camera_center(T) + ta
        out[f] = make_transform(R, -R @ c)
    return out
