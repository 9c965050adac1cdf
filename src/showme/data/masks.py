"""Label masks rendered from the registered GT meshes (the release has no masks).

Each frame's hand-object scan (``homesh``) is ray-cast with the frame's GT
pose; a pixel is ``object`` where the registered object scan is hit at the
same depth (within ``object_tol_m``), ``hand`` elsewhere on the scan.
Without an object scan every scan pixel is labelled ``hand`` (the union is
what silhouette-based reconstruction needs); the arm is not in the scans.

A point-cloud reference (imported multi-view scenes) has no surface to ray
cast; its silhouette is the set of pixels its points project to, closed by a
dilation of the splats and a filling of the holes (labelled ``object``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from showme.data import layout as L
from showme.data.sequence import Sequence, open_sequence
from showme.data.writer import SequenceWriter
from showme.errors import ShowmeError
from showme.geometry.raycast import render_depth_labels
from showme.log import progress


def render_frame_labels(seq: Sequence, fid: str, ho_mesh, obj_mesh=None, object_tol_m: float = 0.005) -> np.ndarray:
    """``HxW`` uint8 labels of frame ``fid`` (which must have a GT pose)."""
    T = seq.gt_pose(fid)
    if T is None:
        raise ShowmeError(f"frame {fid} has no GT pose", seq.path / L.POSES_DIR, "skip the frame")
    intr = seq.intrinsics(fid)
    depth, lab = render_depth_labels([(ho_mesh, L.LABEL_HAND)], intr, T)
    if obj_mesh is not None:
        d_obj, l_obj = render_depth_labels([(obj_mesh, L.LABEL_OBJECT)], intr, T)
        is_obj = (l_obj > 0) & (lab > 0) & (np.abs(d_obj - depth) <= object_tol_m)
        lab[is_obj] = L.LABEL_OBJECT
    return lab


def splat_cloud_labels(seq: Sequence, fid: str, points: np.ndarray, radius_px: int = 3) -> np.ndarray:
    """``HxW`` uint8 silhouette (``object`` label) of a point cloud ``Nx3`` (scan frame, metres) in frame ``fid``."""
    import cv2
    from scipy.ndimage import binary_fill_holes

    from showme.geometry.camera import project
    from showme.geometry.transforms import transform_points

    T = seq.gt_pose(fid)
    if T is None:
        raise ShowmeError(f"frame {fid} has no GT pose", seq.path / L.POSES_DIR, "skip the frame")
    intr = seq.intrinsics(fid)
    uv, z = project(intr.K, transform_points(T, points))
    ok = (z > 0) & np.isfinite(uv).all(1)
    ui = np.round(uv[ok]).astype(int)
    ok2 = (ui[:, 0] >= 0) & (ui[:, 0] < intr.width) & (ui[:, 1] >= 0) & (ui[:, 1] < intr.height)
    m = np.zeros((intr.height, intr.width), np.uint8)
    m[ui[ok2, 1], ui[ok2, 0]] = 1
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1, 2 * radius_px + 1))
    m = cv2.dilate(m, k)
    m = binary_fill_holes(m > 0).astype(np.uint8)
    m = cv2.erode(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px - 1, 2 * radius_px - 1)))
    return (m * L.LABEL_OBJECT).astype(np.uint8)


def render_gt_masks(sequence: str | Path | Sequence, overwrite: bool = False) -> list[Path]:
    """Write ``masks/<id>.png`` for every frame with a GT pose (ray-cast from a mesh scan, splatted from a
    point-cloud one); existing masks are kept unless ``overwrite``."""
    seq = sequence if isinstance(sequence, Sequence) else open_sequence(sequence)
    ho = seq.ho_mesh()
    obj = seq.obj_mesh().mesh if seq.has_mesh("obj") and ho.is_mesh else None
    writer = SequenceWriter(seq.path)
    written = []
    for fid in progress(seq.frame_ids, f"rendering masks of {seq.seq_id}"):
        out = L.mask_path(seq.path, fid)
        if out.is_file() and not overwrite:
            continue
        if seq.gt_pose(fid) is None:
            continue
        labels = (render_frame_labels(seq, fid, ho.mesh, obj) if ho.is_mesh
                  else splat_cloud_labels(seq, fid, ho.vertices))
        written.append(writer.write_mask(fid, labels))
    return written
