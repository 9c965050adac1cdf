"""Perspective-n-Point: a camera pose from 3D-2D correspondences (OpenCV)."""

from __future__ import annotations

import numpy as np

from showme.geometry.rotations import matrix_to_rotvec, rotvec_to_matrix
from showme.geometry.transforms import make_transform


def solve_pnp(
    points_obj: np.ndarray,
    points_px: np.ndarray,
    K: np.ndarray,
    init_cam_from_obj: np.ndarray | None = None,
    ransac: bool = False,
    reprojection_px: float = 8.0,
) -> np.ndarray | None:
    """The ``cam_from_obj`` pose (4x4) that projects ``points_obj`` (``Nx3``, metres)
    onto ``points_px`` (``Nx2``, pixels) through ``K`` (3x3), or ``None`` on failure.

    ``init_cam_from_obj`` warm-starts an iterative Levenberg-Marquardt solve (as
    for consecutive video frames); ``ransac`` rejects outlier correspondences
    with a ``reprojection_px`` threshold. Needs at least 4 points (6 without an init).
    """
    import cv2

    X = np.ascontiguousarray(points_obj, dtype=np.float64).reshape(-1, 1, 3)
    x = np.ascontiguousarray(points_px, dtype=np.float64).reshape(-1, 1, 2)
    K = np.asarray(K, dtype=np.float64)
    if len(X) != len(x) or len(X) < 4:
        return None
    use_guess = init_cam_from_obj is not None
    rvec = tvec = None
    if use_guess:
        rvec = matrix_to_rotvec(np.asarray(init_cam_from_obj)[:3, :3]).reshape(3, 1).copy()
        tvec = np.asarray(init_cam_from_obj, dtype=np.float64)[:3, 3].reshape(3, 1).copy()
    if ransac:
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            X, x, K, None, rvec, tvec, use_guess, iterationsCount=200,
            reprojectionError=reprojection_px, flags=cv2.SOLVEPNP_ITERATIVE if use_guess else cv2.SOLVEPNP_EPNP,
        )
        if not ok or inliers is None or len(inliers) < 4:
            return None
        idx = inliers.reshape(-1)
        ok, rvec, tvec = cv2.solvePnP(X[idx], x[idx], K, None, rvec, tvec, True, flags=cv2.SOLVEPNP_ITERATIVE)
    else:
        if use_guess:
            ok, rvec, tvec = cv2.solvePnP(X, x, K, None, rvec, tvec, True, flags=cv2.SOLVEPNP_ITERATIVE)
        if not use_guess or not ok or float(np.asarray(tvec).reshape(3)[2]) <= 0:
            # SQPnP is globally optimal (no local minimum behind the camera), then refined by LM
            ok, rvec, tvec = cv2.solvePnP(X, x, K, None, flags=cv2.SOLVEPNP_SQPNP)
            if ok:
                ok, rvec, tvec = cv2.solvePnP(X, x, K, None, rvec, tvec, True, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok or not np.all(np.isfinite(rvec)) or not np.all(np.isfinite(tvec)):
        return None
    return make_transform(rotvec_to_matrix(np.asarray(rvec).reshape(3)), np.asarray(tvec).reshape(3))
