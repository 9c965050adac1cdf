"""SE(3) and Sim(3) as 4x4 homogeneous matrices (numpy, float64).

A Sim(3) matrix is ``[[s R, t], [0, 1]]``: it maps ``x -> s R x + t``.
"""

from __future__ import annotations

import numpy as np


def make_transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Build ``...x4x4`` rigid transforms from rotations ``...x3x3`` and translations ``...x3``."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    batch = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros(batch + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def make_sim3(scale: float | np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Build ``...x4x4`` similarity matrices ``x -> scale R x + t``."""
    scale = np.asarray(scale, dtype=np.float64)
    return make_transform(scale[..., None, None] * np.asarray(R, dtype=np.float64), t)


def decompose_sim3(M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split ``...x4x4`` similarity matrices into ``(scale ..., R ...x3x3, t ...x3)``.

    The scale is the cube root of the determinant of the linear part.
    """
    M = np.asarray(M, dtype=np.float64)
    A = M[..., :3, :3]
    scale = np.cbrt(np.linalg.det(A))
    R = A / scale[..., None, None]
    return scale, R, M[..., :3, 3].copy()


def invert(T: np.ndarray) -> np.ndarray:
    """Invert ``...x4x4`` rigid or similarity transforms exactly (no general matrix inverse)."""
    scale, R, t = decompose_sim3(T)
    Rinv = np.swapaxes(R, -1, -2) / scale[..., None, None]
    out = make_transform(Rinv, -np.einsum("...ij,...j->...i", Rinv, t))
    return out


def compose(*Ts: np.ndarray) -> np.ndarray:
    """Matrix product ``Ts[0] @ Ts[1] @ ...`` (apply the last one first)."""
    out = np.asarray(Ts[0], dtype=np.float64)
    for T in Ts[1:]:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def transform_points(T: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform ``T`` to points ``X`` of shape ``...x3`` (or batched ``...x4x4`` with ``...xNx3``)."""
    T = np.asarray(T, dtype=np.float64)
    X = np.asarray(X, dtype=np.float64)
    if T.ndim == 2:
        return X @ T[:3, :3].T + T[:3, 3]
    return np.einsum("...ij,...nj->...ni", T[..., :3, :3], X) + T[..., None, :3, 3]


def camera_center(cam_from_obj: np.ndarray) -> np.ndarray:
    """Camera centres ``...x3`` in the object frame: ``-R^T t``."""
    T = np.asarray(cam_from_obj, dtype=np.float64)
    R = T[..., :3, :3]
    return -np.einsum("...ji,...j->...i", R, T[..., :3, 3])


def is_finite_transform(T: np.ndarray, rigid: bool = True, tol: float = 1e-4) -> bool:
    """True when ``T`` is a finite 4x4 matrix with last row ``0 0 0 1`` and, if
    ``rigid``, an orthonormal rotation part of determinant +1 (within ``tol``)."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=tol):
        return False
    A = T[:3, :3]
    if rigid:
        return bool(np.allclose(A.T @ A, np.eye(3), atol=tol) and np.linalg.det(A) > 0)
    return bool(np.linalg.det(A) > 0)
