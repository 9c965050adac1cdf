"""Posed views of known shapes (a sphere, a box) rendered by ray casting, with a procedural texture."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from showme.geometry.camera import Intrinsics
from showme.geometry.raycast import render_depth_labels
from showme.geometry.transforms import make_transform
from showme.recon.views import View, ViewSet

INTR = Intrinsics(160.0, 160.0, 59.5, 59.5, 120, 120)
RADIUS = 0.05
BOX = (0.08, 0.06, 0.05)


def look_at(centre: np.ndarray) -> np.ndarray:
    """cam_from_obj of a camera at ``centre`` looking at the origin (y down)."""
    z = -centre / np.linalg.norm(centre)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(-up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # rows: camera axes in the object frame
    return make_transform(R, -R @ centre)


def spiral_poses(n: int, distance: float = 0.45) -> list[np.ndarray]:
    out = []
    for i in range(n):
        a = 2 * np.pi * i / n * 2
        el = np.radians(-50 + 100 * i / max(n - 1, 1))
        c = distance * np.array([np.cos(el) * np.cos(a), np.cos(el) * np.sin(a), np.sin(el)])
        out.append(look_at(c))
    return out


def render_views(mesh: trimesh.Trimesh, n: int, with_rgb: bool = True, distance: float = 0.45) -> ViewSet:
    views = []
    for i, T in enumerate(spiral_poses(n, distance)):
        depth, lab = render_depth_labels([(mesh, 2)], INTR, T)
        rgb = None
        if with_rgb:
            v, u = np.mgrid[0:INTR.height, 0:INTR.width]
            z = np.where(depth > 0, depth, 1.0)
            pc = np.stack([(u - INTR.cx) / INTR.fx * z, (v - INTR.cy) / INTR.fy * z, z], -1)
            Tinv = np.linalg.inv(T)
            po = pc @ Tinv[:3, :3].T + Tinv[:3, 3]
            checker = (np.floor(po / 0.02).sum(-1) % 2).astype(np.float32)
            rgb = np.where((lab > 0)[..., None], np.stack([60 + 160 * checker, 120 + 0 * checker,
                                                           200 - 150 * checker], -1), 30).astype(np.uint8)
        views.append(View(f"{i:010d}", INTR.K, T, lab.astype(np.uint8), rgb))
    return ViewSet("shape", views)


@pytest.fixture(scope="session")
def sphere_views() -> ViewSet:
    return render_views(trimesh.creation.icosphere(subdivisions=4, radius=RADIUS), 24)


@pytest.fixture(scope="session")
def box_views() -> ViewSet:
    return render_views(trimesh.creation.box(extents=BOX), 24)


def box_surface_distance(points: np.ndarray) -> np.ndarray:
    """Unsigned distance of points to the surface of the centred box ``BOX``."""
    h = np.asarray(BOX) / 2
    q = np.abs(points) - h
    outside = np.linalg.norm(np.maximum(q, 0), axis=1)
    inside = np.minimum(q.max(axis=1), 0)
    return np.abs(outside + inside)
