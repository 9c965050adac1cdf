"""Keypoints and matches computed outside COLMAP, written into its database, then verified by COLMAP.

:func:`write_database` writes one camera per frame (per-frame intrinsics) or one shared camera (all
PINHOLE, fixed), one image per frame, its keypoints (shifted by half a pixel: COLMAP puts the centre of
the top-left pixel at ``(0.5, 0.5)``) and the raw matches of each pair; :func:`verify` runs COLMAP's
geometric verification (RANSAC on the essential / fundamental matrix / homography), which writes the
two-view geometries the mappers read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from showme.poses.features.base import Features


def write_database(db_path: Path, names: list[str], intrinsics: list, features: list[Features],
                   matches: dict[tuple[int, int], np.ndarray], shared_camera: bool) -> dict[str, int]:
    """Write a new COLMAP database at ``db_path``; returns the image id of each name.

    ``names[k]``: the image file name of frame ``k``; ``intrinsics[k]``: its
    :class:`~showme.data.intrinsics.Intrinsics` (``fx fy cx cy``, pixels); ``features[k]``: its keypoints;
    ``matches[(k, l)]``: ``Mx2`` indices into ``features[k]`` and ``features[l]``.
    """
    import pycolmap

    db_path = Path(db_path)
    if db_path.exists():
        db_path.unlink()
    db = pycolmap.Database.open(str(db_path))
    try:
        ids, camera_id = [], None
        for name, K, f in zip(names, intrinsics, features):
            if camera_id is None or not shared_camera:
                w, h = f.image_size
                camera = pycolmap.Camera(model="PINHOLE", width=int(w), height=int(h),
                                         params=[float(K.fx), float(K.fy), float(K.cx), float(K.cy)])
                camera_id = db.write_camera(camera)
            image_id = db.write_image(pycolmap.Image(name=name, camera_id=camera_id))
            db.write_keypoints(image_id, np.ascontiguousarray(f.keypoints + 0.5, np.float32).reshape(-1, 2))
            ids.append(image_id)
        for (k, l), m in matches.items():
            if len(m):
                db.write_matches(ids[k], ids[l], np.ascontiguousarray(m, np.uint32).reshape(-1, 2))
    finally:
        db.close()
    return dict(zip(names, ids))


def verify(db_path: Path, max_error_px: float = 4.0, min_num_inliers: int = 15, num_threads: int = -1,
           seed: int = 0) -> int:
    """COLMAP's geometric verification of every matched pair; returns the number of verified pairs."""
    import pycolmap

    two_view = pycolmap.TwoViewGeometryOptions()
    two_view.min_num_inliers = int(min_num_inliers)
    two_view.ransac.max_error = float(max_error_px)
    two_view.ransac.random_seed = int(seed)
    verifier = pycolmap.GeometricVerifierOptions()
    verifier.num_threads = int(num_threads)
    pycolmap.geometric_verification(str(db_path), verifier_options=verifier, two_view_geometry_options=two_view)
    db = pycolmap.Database.open(str(db_path))
    try:
        return int(db.num_verified_image_pairs())
    finally:
        db.close()


def image_pairs(num_frames: int, exhaustive_max_frames: int, overlap: int, quadratic: bool = True) -> list[tuple[int, int]]:
    """The frame pairs to match: all of them for short sequences (up to ``exhaustive_max_frames``), else
    each frame with its ``overlap`` successors, and with ``quadratic``, the successors at 2, 4, 8, ...
    frames (COLMAP's sequential pairing with quadratic overlap, loop detection off)."""
    n = num_frames
    if n <= exhaustive_max_frames:
        return [(i, j) for i in range(n) for j in range(i + 1, n)]
    pairs = set()
    for i in range(n):
        for d in range(1, overlap + 1):
            if i + d < n:
                pairs.add((i, i + d))
        if quadratic:
            for k in range(overlap):
                d = 2 ** k
                if d > overlap and i + d < n:
                    pairs.add((i, i + d))
    return sorted(pairs)
