"""Rotation conversions and distances, computed with roma (float64 torch tensors).

Inputs and outputs are numpy arrays; rotations are ``...x3x3`` matrices,
rotation vectors ``...x3`` (axis times angle, radians), quaternions ``...x4``
in roma's XYZW order.
"""

from __future__ import annotations

import numpy as np


def _t(x):
    import torch

    return torch.as_tensor(np.array(x, dtype=np.float64))


def rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rotation vectors ``...x3`` (radians) to matrices ``...x3x3``."""
    import roma

    return roma.rotvec_to_rotmat(_t(rotvec)).numpy()


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation matrices ``...x3x3`` to rotation vectors ``...x3`` (radians, angle in [0, pi])."""
    import roma

    return roma.rotmat_to_rotvec(_t(R)).numpy()


def quat_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """Unit quaternions ``...x4`` (XYZW) to matrices ``...x3x3``."""
    import roma

    return roma.unitquat_to_rotmat(_t(q_xyzw)).numpy()


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrices ``...x3x3`` to unit quaternions ``...x4`` (XYZW)."""
    import roma

    return roma.rotmat_to_unitquat(_t(R)).numpy()


def project_to_rotation(M: np.ndarray) -> np.ndarray:
    """Nearest rotation (Frobenius norm) to each ``...x3x3`` matrix, det +1."""
    import roma

    return roma.special_procrustes(_t(M)).numpy()


def geodesic_distance(R1: np.ndarray, R2: np.ndarray) -> np.ndarray:
    """Angle (radians, ``...``) of the rotation ``R1^T R2``."""
    import roma

    return roma.rotmat_geodesic_distance(_t(R1), _t(R2)).numpy()


def rotation_about_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    """The 3x3 rotation of ``angle`` radians about ``axis`` (any non-zero length)."""
    axis = np.asarray(axis, dtype=np.float64)
    return rotvec_to_matrix(axis / np.linalg.norm(axis) * angle)
