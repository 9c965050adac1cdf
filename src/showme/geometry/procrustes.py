"""Weighted Procrustes / Umeyama: the rigid or similarity transform between point sets."""

from __future__ import annotations

import numpy as np

from showme.geometry.transforms import make_sim3


def umeyama(
    src: np.ndarray,
    dst: np.ndarray,
    weights: np.ndarray | None = None,
    with_scale: bool = True,
) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares ``(s, R, t)`` such that ``dst ≈ s R src + t``.

    Args:
        src, dst: ``Nx3`` corresponding points (any unit, the same for both).
        weights: ``N`` non-negative weights (default: all 1).
        with_scale: estimate ``s``; otherwise ``s = 1`` (rigid Procrustes).
    Returns:
        scale (float), rotation ``3x3`` (det +1), translation ``3``.
    Raises:
        ValueError: fewer than 3 points of positive weight, or all points equal.
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3:
        raise ValueError(f"umeyama needs two Nx3 arrays of the same shape, got {src.shape} and {dst.shape}")
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if np.count_nonzero(w > 0) < 3:
        raise ValueError("umeyama needs at least 3 points with positive weight")
    w = w / w.sum()
    mu_s = w @ src
    mu_d = w @ dst
    xs = src - mu_s
    xd = dst - mu_d
    var_s = float(w @ np.sum(xs**2, axis=1))
    if var_s <= 1e-300:
        raise ValueError("umeyama: the source points are all equal")
    cov = (xd * w[:, None]).T @ xs
    U, S, Vt = np.linalg.svd(cov)
    D = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[2, 2] = -1.0
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / var_s) if with_scale else 1.0
    t = mu_d - s * R @ mu_s
    return s, R, t


def umeyama_matrix(src, dst, weights=None, with_scale: bool = True) -> np.ndarray:
    """:func:`umeyama` as a 4x4 Sim(3) matrix mapping ``src`` onto ``dst``."""
    s, R, t = umeyama(src, dst, weights, with_scale)
    return make_sim3(s, R, t)
