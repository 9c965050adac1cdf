"""Depth and label images of meshes by ray casting (trimesh + embree, CPU).

Used to render segmentation masks from registered GT meshes (the SHOWMe
release ships none) and to make small test sequences.
"""

from __future__ import annotations

import numpy as np

from showme.geometry.camera import Intrinsics


def pixel_rays(intr: Intrinsics, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Unit ray directions ``(H*W)x3`` in the camera frame through the pixel centres,
    and the pixel grid ``(H*W)x2`` (u, v), row-major."""
    u, v = np.meshgrid(np.arange(0, intr.width, stride), np.arange(0, intr.height, stride))
    uv = np.stack([u.ravel(), v.ravel()], axis=-1).astype(np.float64)
    d = np.stack([(uv[:, 0] - intr.cx) / intr.fx, (uv[:, 1] - intr.cy) / intr.fy, np.ones(len(uv))], axis=-1)
    return d / np.linalg.norm(d, axis=1, keepdims=True), uv


def cast_pixels(mesh, intr: Intrinsics, cam_from_obj: np.ndarray):
    """The first hit of each pixel's ray on ``mesh`` (object frame) seen by one camera.

    Returns ``pixel`` (indices into the row-major ``H*W`` pixels that hit), ``tri`` (the face hit),
    ``points`` (``Kx3`` hit points, object frame), the camera centre (``3``, object frame) and every
    pixel's unit ray direction in the object frame (``(H*W)x3``).
    """
    dirs_cam, _ = pixel_rays(intr)
    T = np.linalg.inv(np.asarray(cam_from_obj, dtype=np.float64))  # obj_from_cam
    origin = T[:3, 3]
    dirs = dirs_cam @ T[:3, :3].T
    if len(mesh.faces) == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)), origin, dirs
    tri, pixel, points = mesh.ray.intersects_id(np.broadcast_to(origin, dirs.shape).copy(), dirs,
                                                multiple_hits=False, return_locations=True)
    return pixel, tri, points, origin, dirs


def render_depth_labels(
    meshes: list[tuple["object", int]],
    intr: Intrinsics,
    cam_from_obj: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast labelled meshes seen by one camera.

    Args:
        meshes: ``(trimesh.Trimesh, label)`` pairs in the object frame (metres);
            labels are small positive integers (1 hand, 2 object, 3 arm).
        intr: the camera; cam_from_obj: ``4x4`` pose.
    Returns:
        depth ``HxW`` float32 metres along the optical axis (0 where nothing is
        hit) and labels ``HxW`` uint8 (0 background), nearest surface wins.
    """
    import trimesh

    parts, labels = [], []
    for mesh, label in meshes:
        parts.append(mesh)
        labels.append(np.full(len(mesh.faces), label, dtype=np.uint8))
    # one mesh is cast as it is, so that its ray intersector (and the BVH it builds) is made once for all the
    # views of it (a concatenation is a new mesh each call)
    scene = parts[0] if len(parts) == 1 else trimesh.util.concatenate(parts)
    face_label = np.concatenate(labels)
    ray_idx, tri_idx, locs, _, _ = cast_pixels(scene, intr, cam_from_obj)
    T = np.asarray(cam_from_obj, dtype=np.float64)
    depth = np.zeros(intr.height * intr.width, dtype=np.float64)
    lab = np.zeros(intr.height * intr.width, dtype=np.uint8)
    if len(ray_idx):
        z = locs @ T[2, :3] + T[2, 3]  # depth along the optical axis
        depth[ray_idx] = z
        lab[ray_idx] = face_label[tri_idx]
    return depth.reshape(intr.height, intr.width).astype(np.float32), lab.reshape(intr.height, intr.width)
