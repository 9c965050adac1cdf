"""Colours for a reconstructed mesh from its posed frames, and turntable renders of it.

Each vertex takes the weighted mean of the frame colours it projects to, over the views that see it
(:func:`showme.geometry.vertex_views.vertex_means`).
"""

from __future__ import annotations

import numpy as np

from showme.geometry.camera import Intrinsics


def vertex_colours(mesh, views: list[tuple[np.ndarray, Intrinsics, np.ndarray]], scale: float = 0.5) -> np.ndarray:
    """``Vx3`` uint8 colours of ``mesh`` (object frame) from ``views``: ``(rgb HxWx3, intrinsics, cam_from_obj)``.

    Depth tests run at ``scale`` times the image size. Vertices no view sees are grey.
    """
    from showme.geometry.vertex_views import vertex_means

    mean, wsum = vertex_means(mesh, views, scale)
    out = np.full((len(mean), 3), 128.0)
    seen = wsum > 0
    out[seen] = mean[seen]
    return out.clip(0, 255).astype(np.uint8)


def turntable(mesh, colours: np.ndarray | None, count: int = 8, size: int = 240, elevation_deg: float = 20.0):
    """``count`` views of ``mesh`` around its vertical (object y) axis, as one ``size x (count*size) x 3`` image."""
    from showme.geometry.rotations import rotation_about_axis

    centre = mesh.bounds.mean(0)
    radius = float(np.linalg.norm(mesh.extents)) * 0.5
    f = size * 1.2
    intr = Intrinsics(f, f, size / 2, size / 2, size, size)
    dist = radius * 2.6
    tiles = []
    for k in range(count):
        yaw = 2 * np.pi * k / count
        R = rotation_about_axis([1, 0, 0], np.deg2rad(elevation_deg)) @ rotation_about_axis([0, 1, 0], yaw)
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = np.array([0, 0, dist]) - R @ centre
        tiles.append(_shade(mesh, colours, intr, T))
    return np.concatenate(tiles, axis=1)


def _shade(mesh, colours, intr: Intrinsics, cam_from_obj: np.ndarray) -> np.ndarray:
    from showme.geometry.raycast import cast_pixels

    ray, tri, _, _, dirs = cast_pixels(mesh, intr, cam_from_obj)
    img = np.full((intr.height * intr.width, 3), 255.0)
    if len(ray):
        shade = np.clip(np.abs(np.sum(mesh.face_normals[tri] * dirs[ray], axis=1)), 0.25, 1.0)
        if colours is None:
            base = np.full((len(ray), 3), 180.0)
        else:
            faces = mesh.faces[tri]
            base = colours[faces].astype(float).mean(1)
        img[ray] = base * (0.35 + 0.65 * shade[:, None])
    return img.reshape(intr.height, intr.width, 3).clip(0, 255).astype(np.uint8)
