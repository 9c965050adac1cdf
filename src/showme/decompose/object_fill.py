"""The object alone as a watertight mesh: its labelled part of the fused surface, with the surface the
hand hid filled in.

The object's vertices (with their normals) go to screened Poisson surface reconstruction (Open3D,
Kazhdan and Hoppe 2013): its indicator function is closed, so the surface under the fingers is
interpolated from the object around it. The Poisson surface's largest connected piece is kept; the
parts of it far from every object vertex (``trim_m``: the closure Poisson invents around a large
opening) are reported (``invented_share``) but kept, so that the mesh stays watertight. Poisson's
output can have a few non-manifold edges: they are cut out and the holes filled, and when the surface
is still not closed its inside is sampled on a 1 mm lattice and meshed again by marching cubes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ObjectFillConfig:
    """``depth``: Poisson's octree depth; ``point_weight``: its screening weight; ``trim_m``: the
    distance from the object points beyond which the surface counts as invented; ``voxel_m``: the voxels
    that close a Poisson surface with non-manifold edges."""

    depth: int = 8
    point_weight: float = 4.0
    trim_m: float = 0.005
    voxel_m: float = 0.001


def _largest_piece(mesh):
    pieces = mesh.split(only_watertight=False)
    return max(pieces, key=lambda m: len(m.faces)) if len(pieces) > 1 else mesh


def _mend(mesh):
    """Poisson's few non-manifold edges (three or more faces on one edge) removed with their faces and the
    holes left filled (trimesh's fan fill), so that every edge has two faces."""
    import trimesh

    counts = trimesh.grouping.group_rows(mesh.edges_sorted, require_count=None)
    bad_edges = [g for g in counts if len(g) > 2]
    if bad_edges:
        bad_faces = np.unique(mesh.edges_face[np.concatenate(bad_edges)])
        keep = np.ones(len(mesh.faces), bool)
        keep[bad_faces] = False
        mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[keep], process=True)
    trimesh.repair.fill_holes(mesh)
    return _largest_piece(mesh)


def _closed_by_voxels(mesh, voxel_m: float):
    """A watertight surface by construction: the inside of ``mesh`` on a ``voxel_m`` lattice (Open3D's ray
    casting, the majority of three ray parities, so a few non-manifold edges do not matter), smoothed by
    one voxel and meshed by marching cubes (within about half a voxel of the input)."""
    import open3d as o3d
    from scipy.ndimage import gaussian_filter

    from showme.recon.mesh_extract import field_to_mesh

    lo = mesh.bounds[0] - 3 * voxel_m
    shape = np.ceil((mesh.bounds[1] + 3 * voxel_m - lo) / voxel_m).astype(int) + 1
    axes = [lo[k] + voxel_m * np.arange(shape[k]) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
    inside = scene.compute_occupancy(o3d.core.Tensor(grid), nsamples=3).numpy().reshape(shape)
    occ = gaussian_filter(inside.astype(np.float32), 1.0)
    return _largest_piece(field_to_mesh(occ - 0.5, lo, float(voxel_m), min_fraction=0.5))


def largest_part(mesh, min_share: float = 0.0):
    """The connected pieces of ``mesh`` (``trimesh``) holding at least ``min_share`` of its area, and always
    the largest: the fused mesh's object part carries small floaters and inner shells that would
    otherwise become blobs of the Poisson surface."""
    import trimesh

    pieces = mesh.split(only_watertight=False)
    if len(pieces) <= 1:
        return mesh
    areas = np.array([p.area for p in pieces])
    keep = [p for p, a in zip(pieces, areas) if a >= min_share * areas.sum() or a == areas.max()]
    return trimesh.util.concatenate(keep)


def watertight_object(points: np.ndarray, normals: np.ndarray, cfg: ObjectFillConfig | None = None):
    """A watertight ``trimesh.Trimesh`` through the object's points ``Nx3`` (m) with outward normals
    ``Nx3``, and what it did: ``{"watertight", "invented_share", "vertices", "faces"}``."""
    import open3d as o3d
    import trimesh
    from scipy.spatial import cKDTree

    cfg = cfg or ObjectFillConfig()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, np.float64))
    mesh, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
        pcd, depth=cfg.depth, point_weight=cfg.point_weight, linear_fit=False, n_threads=1)
    out = _largest_piece(trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.triangles), process=True))
    if not out.is_watertight:
        out = _mend(out)
    if not out.is_watertight:
        out = _closed_by_voxels(out, cfg.voxel_m)
    d, _ = cKDTree(points).query(out.triangles_center, workers=1)
    info = {"watertight": bool(out.is_watertight), "invented_share": round(float(np.mean(d > cfg.trim_m)), 4),
            "vertices": int(len(out.vertices)), "faces": int(len(out.faces))}
    return out, info
