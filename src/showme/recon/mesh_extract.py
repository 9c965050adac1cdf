"""From a field on a voxel lattice to a mesh: connected-component clean-up and marching cubes."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy import ndimage


def keep_main_components(inside: np.ndarray, min_fraction: float = 0.1) -> np.ndarray:
    """``IxJxK`` bool: the connected inside regions with at least ``min_fraction`` of the largest one's cells."""
    lab, n = ndimage.label(inside)
    if n <= 1:
        return inside
    sizes = np.bincount(lab.ravel())[1:]
    keep = np.flatnonzero(sizes >= min_fraction * sizes.max()) + 1
    return np.isin(lab, keep)


def field_to_mesh(field: np.ndarray, lo: np.ndarray, voxel: float, min_fraction: float = 0.1) -> trimesh.Trimesh:
    """Marching cubes of the zero level of ``field`` (``IxJxK`` vertex lattice, > 0 inside) at ``lo + voxel * ijk``.

    Small disconnected pieces (under ``min_fraction`` of the largest) are removed first.
    Returns an empty mesh when the field has no zero crossing.
    """
    from skimage.measure import marching_cubes

    field = np.asarray(field, dtype=np.float32)
    inside = field > 0
    if not inside.any() or inside.all():
        return trimesh.Trimesh()
    keep = keep_main_components(inside, min_fraction)
    if not keep.all():
        dropped = inside & ~keep
        field = field.copy()
        field[dropped] = -np.abs(field[dropped]) - 1e-6
    padded = np.pad(field, 1, constant_values=-1.0)  # closes meshes that touch the box
    verts, faces, _, _ = marching_cubes(padded, level=0.0, spacing=(voxel, voxel, voxel),
                                        gradient_direction="ascent")  # > 0 inside: outward normals
    verts = verts - voxel + np.asarray(lo, dtype=np.float64)
    return trimesh.Trimesh(verts, faces, process=True)
