"""Point-cloud helpers: voxel down-sampling, PCA normals, a scan as a nearest-point model, and how well
a camera-frame cloud fits it (front-facing nearest-point pairs; used by the annotation's ICP tracker
and the RGB-D odometry)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree


def surface_tree(points: np.ndarray) -> cKDTree:
    """A k-d tree over ``Nx3`` points sampled from a surface, for nearest-point queries.

    Built without median balancing and compact nodes: on surface samples, a query a few millimetres or
    more off the surface visits 3-5 times fewer nodes that way (docs/benchmarks.md); the answers are
    exact either way."""
    return cKDTree(points, balanced_tree=False, compact_nodes=False)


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

    @cached_property
    def open3d_cloud(self):
        """The scan as an Open3D point cloud with its normals (built once, for
        :mod:`showme.geometry.registration`)."""
        from showme.geometry.registration import point_cloud

        return point_cloud(self.points, self.normals)

    @property
    def extent(self) -> float:
        return float(np.linalg.norm(self.points.max(0) - self.points.min(0)))

    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (self.points.max(0) + self.points.min(0))


@dataclass
class FitStats:
    """How well a frame cloud fits the scan: ``inliers`` fraction of frame points within
    ``final_radius_m`` (front-facing), their ``rmse_m``, and the number of ``points`` used."""

    inliers: float
    rmse_m: float
    points: int

    def to_json(self) -> dict:
        return {"inliers": round(self.inliers, 4), "rmse_mm": round(self.rmse_m * 1e3, 3), "points": self.points}


def front_facing_pairs(model: ScanModel, X_cam: np.ndarray, obj_from_cam: np.ndarray, radius: float):
    """Frame points moved into the scan frame, their nearest scan points and normals, for the pairs
    within ``radius`` whose scan normal faces the camera."""
    Y = X_cam @ obj_from_cam[:3, :3].T + obj_from_cam[:3, 3]
    d, j = model.tree.query(Y, distance_upper_bound=radius, workers=-1)
    ok = np.isfinite(d)
    j = np.where(ok, j, 0)
    q, n = model.points[j], model.normals[j]
    centre = obj_from_cam[:3, 3]
    ok &= np.einsum("ni,ni->n", n, centre - q) > 0
    return Y[ok], q[ok], n[ok], ok


def fit_stats(model: ScanModel, X_cam: np.ndarray, obj_from_cam: np.ndarray, radius: float) -> FitStats:
    Y, q, n, ok = front_facing_pairs(model, X_cam, obj_from_cam, radius)
    if not ok.any():
        return FitStats(0.0, float("inf"), len(X_cam))
    r = np.einsum("ni,ni->n", n, Y - q)
    return FitStats(float(ok.mean()), float(np.sqrt(np.mean(r**2))), len(X_cam))
