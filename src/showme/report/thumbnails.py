"""A reconstruction drawn over a few frames of its sequence, seen from the poses it was made with.

The mesh is ray-cast (embree, CPU) with each frame's pose and intrinsics at a reduced size,
shaded by its normals (head light), and blended over the frame; a strip of a few frames makes one
PNG, each tile cropped about the mesh. Where the overlay sits off the hand-object, the poses or the
surface are wrong; a tile showing the whole frame means the mesh is not in view.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def shaded_overlay(rgb: np.ndarray, mesh, intr, cam_from_obj: np.ndarray, alpha: float = 0.65,
                   colour=(80, 200, 255)) -> tuple[np.ndarray, np.ndarray]:
    """``rgb`` (``HxWx3`` uint8, the size of ``intr``) with ``mesh`` (object frame, metres) shaded over it,
    and the ``HxW`` boolean image of the pixels the mesh covers."""
    from showme.geometry.raycast import cast_pixels

    ray, tri, _, _, dirs = cast_pixels(mesh, intr, cam_from_obj)
    out = rgb.astype(np.float32).reshape(-1, 3).copy()
    covered = np.zeros(len(out), bool)
    if len(ray):
        shade = np.clip(np.abs(np.sum(mesh.face_normals[tri] * dirs[ray], axis=1)), 0.15, 1.0)[:, None]
        out[ray] = (1 - alpha) * out[ray] + alpha * shade * np.asarray(colour, np.float32)[None]
        covered[ray] = True
    return np.clip(out, 0, 255).astype(np.uint8).reshape(rgb.shape), covered.reshape(rgb.shape[:2])


def crop_square(img: np.ndarray, covered: np.ndarray, size: int, margin: float = 1.5) -> np.ndarray:
    """A ``size`` x ``size`` crop of ``img`` about the covered pixels (``margin`` x their extent); the whole
    frame, letterboxed, when nothing is covered (so a missing mesh shows as missing)."""
    from PIL import Image

    h, w = covered.shape
    if covered.any():
        ys, xs = np.nonzero(covered)
        cy, cx = (ys.min() + ys.max()) / 2, (xs.min() + xs.max()) / 2
        half = max(16.0, margin * max(ys.max() - ys.min(), xs.max() - xs.min()) / 2)
    else:
        cy, cx, half = h / 2, w / 2, max(h, w) / 2
    y0, x0 = int(round(cy - half)), int(round(cx - half))
    side = int(round(2 * half))
    canvas = np.full((side, side, 3), 255, np.uint8)
    ys0, xs0 = max(0, y0), max(0, x0)
    ys1, xs1 = min(h, y0 + side), min(w, x0 + side)
    if ys1 > ys0 and xs1 > xs0:
        canvas[ys0 - y0:ys1 - y0, xs0 - x0:xs1 - x0] = img[ys0:ys1, xs0:xs1]
    return np.asarray(Image.fromarray(canvas).resize((size, size), Image.BILINEAR))


def overlay_strip(seq, mesh_path: str | Path, poses: dict[str, np.ndarray | None], path: str | Path,
                  count: int = 3, width: int = 480, tile: int = 220) -> Path | None:
    """Render ``mesh_path`` over ``count`` evenly spaced posed frames of ``seq`` (at ``width`` pixels), each
    cropped about the mesh to a ``tile`` x ``tile`` square; ``None`` when no frame has a pose."""
    import trimesh
    from PIL import Image

    from showme.data.meshes import load_geometry

    geom = load_geometry(mesh_path, units="none")  # in the units of its poses
    mesh = trimesh.Trimesh(geom.vertices, geom.faces, process=False)
    frames = [f for f in seq.frame_ids if poses.get(f) is not None]
    if not frames:
        return None
    picks = [frames[int(round(i))] for i in np.linspace(0, len(frames) - 1, count)]
    tiles = []
    for fid in dict.fromkeys(picks):
        rgb = seq.rgb(fid)
        intr = seq.intrinsics(fid)
        h = int(round(rgb.shape[0] * width / rgb.shape[1]))
        small = np.asarray(Image.fromarray(rgb).resize((width, h), Image.BILINEAR))
        img, covered = shaded_overlay(small, mesh, intr.scaled(width, h), poses[fid])
        tiles.append(crop_square(img, covered, tile))
    from showme.data.images import write_png

    return write_png(Path(path), np.concatenate(tiles, axis=1))
