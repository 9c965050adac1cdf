"""Point-cloud helpers of the annotation pipeline: voxel down-sampling, PCA normals, the scan as a
nearest-point model."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point per occupied ``voxel``-sized cell (the mean of its points); ``Nx3`` -> ``Mx3``."""
    if len(points) == 0:
        return points.reshape(0, 3)
    keys = np.floor(points / voxel).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    out = np.zeros((len(counts), 3))
    np.add.at(out, inv.ravel(), points)
    return out / counts[:, None]


def estimate_normals(points: np.ndarray, k: int = 16, towards: np.ndarray | None = None,
                     tree: cKDTree | None = None) -> np.ndarray:
    """Unit normals ``Nx3`` by PCA of the ``k`` nearest neighbours, oriented towards ``towards``
    (a viewpoint, e.g. the camera centre ``[0, 0, 0]``) when given."""
    n = len(points)
    if n < 3:
        return np.tile([0.0, 0.0, -1.0], (n, 1))
    tree = tree or cKDTree(points)
    _, idx = tree.query(points, k=min(k, n), workers=-1)
    nb = points[idx] - points[idx].mean(1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    if towards is not None:
        flip = np.einsum("ni,ni->n", normals, np.asarray(towards) - points) < 0
        normals[flip] *= -1
    return normals


@dataclass
class ScanModel:
    """The scan as ``points`` ``Nx3`` with outward unit ``normals`` ``Nx3`` (metres, scan frame) and a
    KD-tree over them."""

    points: np.ndarray
    normals: np.ndarray
    tree: cKDTree

    @classmethod
    def from_mesh(cls, mesh, count: int = 60000, seed: int = 0) -> "ScanModel":
        from showme.geometry.sampling import sample_triangles

        pts, nrm = sample_triangles(np.asarray(mesh.vertices), np.asarray(mesh.faces), count, seed=seed)
        return cls(pts, nrm, cKDTree(pts))

    @property
    def extent(self) -> float:
        return float(np.linalg.norm(self.points.max(0) - self.points.min(0)))

    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (self.points.max(0) + self.points.min(0))
