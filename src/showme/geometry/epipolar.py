"""Epipolar geometry of two posed, calibrated views."""

from __future__ import annotations

import numpy as np


def sampson_distance(K0: np.ndarray, K1: np.ndarray, T0: np.ndarray, T1: np.ndarray, p0: np.ndarray,
                     p1: np.ndarray) -> np.ndarray:
    """Sampson distance (pixels) of the point pairs ``p0[k] <-> p1[k]`` (``Nx2`` pixels each) to the
    epipolar geometry of two views with calibrations ``K0, K1`` (``3x3``) and ``cam_from_obj`` poses
    ``T0, T1`` (``4x4``); ``N`` distances, zero for a pair on its epipolar lines."""
    T = T1 @ np.linalg.inv(T0)
    t = T[:3, 3]
    E = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]]) @ T[:3, :3]
    F = np.linalg.inv(K1).T @ E @ np.linalg.inv(K0)
    x0, x1 = np.c_[p0, np.ones(len(p0))], np.c_[p1, np.ones(len(p1))]
    l1, l0 = x0 @ F.T, x1 @ F
    return np.abs(np.sum(x1 * l1, 1)) / np.sqrt(l1[:, 0] ** 2 + l1[:, 1] ** 2 + l0[:, 0] ** 2 + l0[:, 1] ** 2)
