"""Per-vertex means of images over the posed views that see each vertex of a mesh.

A vertex counts in a view when it is in front of the camera, faces it (weight: the cosine between its
normal and the view ray, at least 0.2) and is not hidden (its depth within 1% of the mesh's depth image
at that pixel, ray cast with embree). The images may hold any channels: colours, label votes.
"""

from __future__ import annotations

import numpy as np

from showme.geometry.camera import Intrinsics


def depth_image(mesh, intr: Intrinsics, cam_from_obj: np.ndarray) -> np.ndarray:
    from showme.geometry.raycast import render_depth_labels

    depth, _ = render_depth_labels([(mesh, 1)], intr, cam_from_obj)
    return depth


def vertex_means(mesh, views: list[tuple[np.ndarray, Intrinsics, np.ndarray]], scale: float = 0.5
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex of ``mesh`` (object frame), the weighted mean of the images of ``views`` (``(image HxWxC,
    intrinsics, cam_from_obj)``; any ``C`` channels: colours, label votes) at the pixels it projects to
    in the views that see it, and the sum of its weights (``V``; 0: no view sees it). Returns ``VxC``
    float means (0 where unseen) and the weights.

    Depth tests run at ``scale`` times the image size."""
    V = np.asarray(mesh.vertices, float)
    N = np.asarray(mesh.vertex_normals, float)
    acc = None
    wsum = np.zeros(len(V))
    for img, intr, T in views:
        img = img if img.ndim == 3 else img[:, :, None]
        if acc is None:
            acc = np.zeros((len(V), img.shape[2]))
        h, w = img.shape[:2]
        small = intr.scaled(max(1, int(w * scale)), max(1, int(h * scale)))
        depth = depth_image(mesh, small, T)
        Xc = V @ T[:3, :3].T + T[:3, 3]
        z = Xc[:, 2]
        front = z > 1e-6
        u = small.fx * Xc[:, 0] / np.where(front, z, 1) + small.cx
        v = small.fy * Xc[:, 1] / np.where(front, z, 1) + small.cy
        ui, vi = np.floor(u).astype(int), np.floor(v).astype(int)
        inside = front & (ui >= 0) & (vi >= 0) & (ui < small.width) & (vi < small.height)
        idx = np.nonzero(inside)[0]
        d = depth[vi[idx], ui[idx]]
        visible = (d > 0) & (np.abs(z[idx] - d) < 0.01 * d + 1e-4)
        idx = idx[visible]
        ray = -Xc[idx] / np.linalg.norm(Xc[idx], axis=1, keepdims=True)
        cos = np.sum((N[idx] @ T[:3, :3].T) * ray, axis=1)
        keep = cos > 0.2
        idx, cos = idx[keep], cos[keep]
        U = np.clip((u[idx] / scale).astype(int), 0, w - 1)
        Vv = np.clip((v[idx] / scale).astype(int), 0, h - 1)
        acc[idx] += cos[:, None] * img[Vv, U].astype(float)
        wsum[idx] += cos
    if acc is None:
        return np.zeros((len(V), 3)), wsum
    seen = wsum > 0
    acc[seen] /= wsum[seen, None]
    return acc, wsum
