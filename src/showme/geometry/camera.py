"""Pinhole cameras: intrinsics, projection and back-projection (no distortion)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera: focal lengths and principal point in pixels, image size in pixels.

    Pixel ``(u, v)`` has its centre at integer coordinates (OpenCV convention):
    ``u = fx x / z + cx``, ``v = fy y / z + cy``.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def K(self) -> np.ndarray:
        """The ``3x3`` calibration matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_K(cls, K: np.ndarray, width: int, height: int) -> "Intrinsics":
        K = np.asarray(K, dtype=np.float64)
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(width), int(height))

    def scaled(self, width: int, height: int) -> "Intrinsics":
        """The same camera for an image resized to ``width x height``
        (pixel centres at integers: ``c' = (c + 0.5) * ratio - 0.5``)."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(
            self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5, int(width), int(height)
        )

    def to_json(self) -> dict:
        return {"width": self.width, "height": self.height, "K": self.K.tolist()}


def project(K: np.ndarray, X_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project camera-frame points ``...x3`` (metres) to pixels ``...x2``.

    Returns ``(uv, z)``; points with ``z <= 0`` get ``uv = nan``.
    """
    X = np.asarray(X_cam, dtype=np.float64)
    z = X[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = X[..., 0] / z
        y = X[..., 1] / z
    uv = np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]], axis=-1)
    uv[z <= 0] = np.nan
    return uv, z


def backproject(K: np.ndarray, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Back-project pixels ``...x2`` with depths ``...`` (metres, along the optical axis) to ``...x3``."""
    uv = np.asarray(uv, dtype=np.float64)
    z = np.asarray(depth, dtype=np.float64)
    y = (uv[..., 1] - K[1, 2]) / K[1, 1]
    x = (uv[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
    return np.stack([x * z, y * z, z], axis=-1)


def depth_to_points(depth: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Camera-frame points ``Nx3`` of the valid (finite, > 0) depth pixels of an ``HxW`` map,
    restricted to ``mask`` (``HxW`` bool) when given; row-major pixel order."""
    depth = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        valid &= np.asarray(mask, dtype=bool)
    v, u = np.nonzero(valid)
    return backproject(K, np.stack([u, v], axis=-1), depth[v, u])


def nearest_point_equations(origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(A, b)`` (``3x3``, ``3``) of the least-squares point nearest to the lines through ``origins``
    (``Nx3``) along unit ``directions`` (``Nx3``): the point solves ``A x = b``."""
    P = np.eye(3)[None] - np.einsum("ni,nj->nij", directions, directions)
    return P.sum(0), np.einsum("nij,nj->i", P, origins)
