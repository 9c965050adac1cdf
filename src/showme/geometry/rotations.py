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


def consecutive_turns(R: np.ndarray, index) -> tuple[np.ndarray, np.ndarray]:
    """The turn (degrees, ``N-1``) between consecutive rotations of ``R`` (``Nx3x3``, in time order) and the
    frames between them (``N-1``, at least 1), ``index`` giving each rotation's frame index."""
    if len(R) < 2:
        return np.zeros(0), np.ones(0)
    return np.degrees(geodesic_distance(R[:-1], R[1:])), np.maximum(np.diff(np.asarray(index)), 1)


def rotation_about_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    """The 3x3 rotation of ``angle`` radians about ``axis`` (any non-zero length)."""
    axis = np.asarray(axis, dtype=np.float64)
    return rotvec_to_matrix(axis / np.linalg.norm(axis) * angle)


def robust_rotation_offset(model_R: np.ndarray, ref_R: np.ndarray, outlier_factor: float = 3.0,
                           min_kept: int = 4, floor_deg: float = 5.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rotation ``O`` (3x3) from a model's object frame to a reference's, from two sets of camera
    rotations of the same frames (``N x 3 x 3`` each, ``cam_from_obj``): the projected mean of the
    per-frame offsets ``ref_i^T model_i``, frames whose offset lies more than ``outlier_factor`` times the
    median deviation (at least ``floor_deg``) from it left out, up to three rounds.

    Returns ``(O, kept, dev_deg)``: ``kept`` the ``N`` frames used (bool), ``dev_deg`` each frame's angle
    (degrees) between its offset and ``O``, which is the angle between ``model_i O^T`` (the model's
    rotation in the reference frame) and ``ref_i``."""
    offsets = np.einsum("nji,njk->nik", np.asarray(ref_R, float), np.asarray(model_R, float))
    keep = np.ones(len(offsets), bool)
    for _ in range(3):
        O = project_to_rotation(offsets[keep].sum(0))
        dev = np.rad2deg(geodesic_distance(offsets, np.broadcast_to(O, offsets.shape)))
        new = dev <= max(outlier_factor * np.median(dev[keep]), floor_deg)
        if np.array_equal(new, keep) or new.sum() < min_kept:
            break
        keep = new
    return O, keep, dev
