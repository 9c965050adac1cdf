"""The scan as a dense voxel grid for differentiable volume rendering (step 3 of the annotation).

``resolution``³ voxels over the scan's bounding box (a few voxels of margin), each with a density
(1/m) from the mesh (occupancy of the voxel, from a signed distance: the surface voxels filled inside,
then Euclidean distance transforms) and an RGB colour from the scan's texture (the texel under the
nearest surface sample) or vertex colours. Arrays are indexed ``[z, y, x]`` so that torch's
``grid_sample`` reads them with points given as ``(x, y, z)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class VoxelScan:
    """``density`` ``ZxYxX`` float32 (1/m), ``colour`` ``3xZxYxX`` float32 in [0, 1], ``normals`` ``3xZxYxX`` (outward unit
    normals, the signed distance's gradient), the centre of voxel
    ``[0, 0, 0]`` at ``lo`` (metres, scan frame) and per-axis ``spacing`` (metres)."""

    density: np.ndarray
    colour: np.ndarray
    lo: np.ndarray
    spacing: np.ndarray
    normals: np.ndarray | None = None

    @property
    def hi(self) -> np.ndarray:
        shape_xyz = np.array(self.density.shape[::-1])
        return self.lo + (shape_xyz - 1) * self.spacing


def surface_colours(mesh, points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``Nx3`` RGB in [0, 1] of surface ``points`` on ``faces`` of ``mesh``: its texture when it has
    one, its vertex colours otherwise, mid-grey when it has neither."""
    import trimesh

    vis = mesh.visual
    tri = mesh.triangles[faces]
    bary = trimesh.triangles.points_to_barycentric(tri, points)
    if getattr(vis, "kind", None) == "texture" and vis.uv is not None and getattr(vis.material, "image", None) is not None:
        img = np.asarray(vis.material.image.convert("RGB"), np.float32) / 255.0
        uv = np.einsum("nk,nkj->nj", bary, np.asarray(vis.uv)[mesh.faces[faces]])
        h, w = img.shape[:2]
        x = np.clip((uv[:, 0] % 1.0) * (w - 1), 0, w - 1).astype(int)
        y = np.clip((1 - uv[:, 1] % 1.0) * (h - 1), 0, h - 1).astype(int)
        return img[y, x]
    try:
        vc = np.asarray(vis.vertex_colors, np.float32)[:, :3] / 255.0
        if len(vc) == len(mesh.vertices):
            return np.einsum("nk,nkj->nj", bary, vc[mesh.faces[faces]])
    except (AttributeError, ValueError):
        pass
    return np.full((len(points), 3), 0.5, np.float32)


def voxelize_scan(mesh, resolution: int = 128, margin_voxels: int = 4, samples: int = 600000,
                  seed: int = 0) -> VoxelScan:
    """The :class:`VoxelScan` of a (roughly closed) triangle ``mesh`` in metres."""
    import trimesh
    from scipy import ndimage
    from scipy.spatial import cKDTree

    V = np.asarray(mesh.vertices, np.float64)
    lo0, hi0 = V.min(0), V.max(0)
    spacing = (hi0 - lo0) / (resolution - 1 - 2 * margin_voxels)
    lo = lo0 - margin_voxels * spacing
    pts, fidx = trimesh.sample.sample_surface(mesh, samples, seed=seed)
    ijk = np.clip(np.round((pts - lo) / spacing).astype(int), 0, resolution - 1)
    surface = np.zeros((resolution,) * 3, bool)  # indexed [x, y, z] here
    surface[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
    surface = ndimage.binary_closing(surface, iterations=1) | surface
    inside = ndimage.binary_fill_holes(surface)
    sdf = (ndimage.distance_transform_edt(~inside, sampling=spacing)
           - ndimage.distance_transform_edt(inside, sampling=spacing))
    vox = float(spacing.min())
    occupancy = np.clip(0.5 - sdf / vox, 0.0, 1.0)
    density = occupancy * (4.0 / vox)  # a full voxel absorbs ~98% of the light
    cols = surface_colours(mesh, pts, fidx)
    grid_pts = np.stack(np.meshgrid(*[lo[a] + spacing[a] * np.arange(resolution) for a in range(3)],
                                    indexing="ij"), -1).reshape(-1, 3)
    near = np.abs(sdf.reshape(-1)) < 4 * vox
    colour = np.full((resolution ** 3, 3), 0.5, np.float32)
    _, j = cKDTree(pts).query(grid_pts[near], workers=-1)
    colour[near] = cols[j]
    colour = colour.reshape(resolution, resolution, resolution, 3)
    smooth = ndimage.gaussian_filter(sdf, 1.0)
    grad = np.stack(np.gradient(smooth, *spacing), 0)
    grad /= np.maximum(np.linalg.norm(grad, axis=0, keepdims=True), 1e-9)
    return VoxelScan(np.ascontiguousarray(density.transpose(2, 1, 0)).astype(np.float32),
                     np.ascontiguousarray(colour.transpose(3, 2, 1, 0)).astype(np.float32), lo, spacing,
                     np.ascontiguousarray(grad.transpose(0, 3, 2, 1)).astype(np.float32))
