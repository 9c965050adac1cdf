"""Keypoints and matches computed outside COLMAP, written into its database, then verified by COLMAP.

:func:`write_database` writes one camera per frame (per-frame intrinsics) or one shared camera (all
PINHOLE, fixed), one image per frame, its keypoints (shifted by half a pixel: COLMAP puts the centre of
the top-left pixel at ``(0.5, 0.5)``) and the raw matches of each pair; :func:`verify` runs COLMAP's
geometric verification (RANSAC on the essential / fundamental matrix / homography), which writes the
two-view geometries the mappers read. :func:`renumber_images` gives the images of a many-thread
SIFT extraction the ids a one-thread run gives.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from showme.poses.features.base import Features


def unique_matches(m: np.ndarray) -> np.ndarray:
    """``m`` (``Mx2`` indices) with each keypoint of either image in one match at most (the first kept):
    COLMAP's two-view solvers abort the process on repeated correspondences."""
    m = np.asarray(m, np.int64).reshape(-1, 2)
    if len(m) == 0:
        return m
    _, first0 = np.unique(m[:, 0], return_index=True)
    m = m[np.sort(first0)]
    _, first1 = np.unique(m[:, 1], return_index=True)
    return m[np.sort(first1)]


def capped_matches(matches: dict[tuple[int, int], np.ndarray], max_per_pair: int,
                   seed: int = 0) -> dict[tuple[int, int], np.ndarray]:
    """At most ``max_per_pair`` matches of each pair (a seeded random subset, in their order; ``0``: all).
    A learned matcher gives hundreds of matches between neighbouring frames, many times what the
    mapper needs: the subset keeps every pair's geometry and tracks and takes a share of the outliers
    out with the rest."""
    if max_per_pair <= 0:
        return matches
    rng = np.random.default_rng(seed)
    return {kl: (m[np.sort(rng.choice(len(m), max_per_pair, replace=False))] if len(m) > max_per_pair else m)
            for kl, m in matches.items()}


def write_database(db_path: Path, names: list[str], intrinsics: list, features: list[Features],
                   matches: dict[tuple[int, int], np.ndarray], shared_camera: bool,
                   min_matches: int = 15) -> dict[str, int]:
    """Write a new COLMAP database at ``db_path``; returns the image id of each name.

    ``names[k]``: the image file name of frame ``k``; ``intrinsics[k]``: its
    :class:`~showme.data.intrinsics.Intrinsics` (``fx fy cx cy``, pixels); ``features[k]``: its keypoints;
    ``matches[(k, l)]``: ``Mx2`` indices into ``features[k]`` and ``features[l]`` (made one-to-one by
    :func:`unique_matches`; a pair with fewer than ``min_matches`` is not written: the verification
    could not pass it).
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
                # known intrinsics: without the prior flag COLMAP verifies every pair with a fundamental
                # matrix only (UNCALIBRATED), never the essential matrix of the calibrated camera
                camera.has_prior_focal_length = True
                camera_id = db.write_camera(camera)
            image_id = db.write_image(pycolmap.Image(name=name, camera_id=camera_id))
            db.write_keypoints(image_id, np.ascontiguousarray(f.keypoints + 0.5, np.float32).reshape(-1, 2))
            ids.append(image_id)
        for (k, l), m in matches.items():
            m = unique_matches(m)
            if len(m) >= max(1, min_matches):
                db.write_matches(ids[k], ids[l], np.ascontiguousarray(m, np.uint32).reshape(-1, 2))
    finally:
        db.close()
    return dict(zip(names, ids))


def database_rows(db_path: Path) -> dict[str, list[tuple]]:
    """Every table of the database at ``db_path`` (SQLite's own ``sqlite_sequence`` apart) as its rows
    with their rowids, in rowid order: two databases with equal rows give a mapper the same input."""
    import sqlite3

    con = sqlite3.connect(str(db_path))
    try:
        tables = [t for (t,) in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        return {t: con.execute(f"SELECT rowid, * FROM {t} ORDER BY rowid").fetchall()
                for t in tables if t != "sqlite_sequence"}
    finally:
        con.close()


def renumber_images(db_path: Path, names: list[str]) -> bool:
    """Give the images of the database at ``db_path`` (and their frames) the ids ``1..N`` in the order of
    ``names``, the ids a one-thread extraction of ``names`` writes; returns whether any id changed.

    COLMAP's extraction on several threads computes the same keypoints and descriptors (each image on
    its own) but writes each image as it finishes, so its ids depend on the timing, and the mappers'
    choices (the first pair among equals, the order of registration) follow the ids. Only for a
    database fresh from extraction: one image per frame, no matches yet (checked).
    """
    import sqlite3

    con = sqlite3.connect(str(db_path))
    try:
        with con:
            ids = dict(con.execute("SELECT name, image_id FROM images"))
            if sorted(ids) != sorted(names):
                raise ValueError(f"{db_path}: its images are not the {len(names)} named")
            if con.execute("SELECT COUNT(*) FROM matches").fetchone()[0]:
                raise ValueError(f"{db_path}: already matched; renumber only after the extraction")
            image_new = {ids[n]: k + 1 for k, n in enumerate(names)}
            frame_of = dict(con.execute("SELECT data_id, frame_id FROM frame_data"))
            if len(frame_of) != len(names) or set(frame_of) != set(image_new):
                raise ValueError(f"{db_path}: not one frame per image")
            if all(old == new for old, new in image_new.items()) and all(f == d for d, f in frame_of.items()):
                return False
            frame_new = {frame_of[old]: new for old, new in image_new.items()}  # frame k holds image k
            con.execute("CREATE TEMP TABLE remap (old INTEGER PRIMARY KEY, new INTEGER)")

            def apply(mapping: dict, columns: list[tuple[str, str]]) -> None:
                con.execute("DELETE FROM remap")
                con.executemany("INSERT INTO remap VALUES (?, ?)", mapping.items())
                shift = max(mapping) + len(mapping) + 1  # through ids above all: a permutation meets no taken key
                for table, col in columns:
                    con.execute(f"UPDATE {table} SET {col} = {shift} + (SELECT new FROM remap WHERE old = {table}.{col})")
                    con.execute(f"UPDATE {table} SET {col} = {col} - {shift}")

            apply(image_new, [("images", "image_id"), ("keypoints", "image_id"), ("descriptors", "image_id"),
                              ("frame_data", "data_id")])
            apply(frame_new, [("frames", "frame_id"), ("frame_data", "frame_id")])
            # frame_data has no integer key: its rows again in the order a one-thread run inserts them
            rows = con.execute("SELECT * FROM frame_data ORDER BY frame_id").fetchall()
            con.execute("DELETE FROM frame_data")
            con.executemany(f"INSERT INTO frame_data VALUES ({', '.join('?' * len(rows[0]))})", rows)
        return True
    finally:
        con.close()


def verify(db_path: Path, max_error_px: float = 4.0, min_num_inliers: int = 15, num_threads: int = -1,
           seed: int = 0, min_inlier_ratio: float = 0.0) -> int:
    """COLMAP's geometric verification of every matched pair (RANSAC threshold ``max_error_px``; a pair
    passes with at least ``min_num_inliers`` inliers making at least ``min_inlier_ratio`` of its
    matches); returns the number of verified pairs."""
    import pycolmap

    two_view = pycolmap.TwoViewGeometryOptions()
    two_view.min_num_inliers = int(min_num_inliers)
    two_view.min_inlier_ratio = float(min_inlier_ratio)
    two_view.ransac.max_error = float(max_error_px)
    two_view.ransac.random_seed = int(seed)
    verifier = pycolmap.GeometricVerifierOptions()
    verifier.num_threads = int(num_threads)
    pycolmap.geometric_verification(str(db_path), verifier_options=verifier, two_view_geometry_options=two_view)
    db = pycolmap.Database.open(str(db_path))
    try:  # a pair that failed has no geometry, or one without inliers (num_verified_image_pairs counts it)
        _, geometries = db.read_two_view_geometries()
        return sum(1 for g in geometries if int(g.config) >= 2 and len(g.inlier_matches) > 0)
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


def pairing_label(num_frames: int, exhaustive_max_frames: int, overlap: int, loop_pairs: int = 0,
                  loop_prior: str = "none") -> str:
    """How :func:`image_pairs` (and COLMAP's own matchers in ``sfm``, with ``loop_pairs`` retrieved pairs
    a frame, gated by the ``loop_prior``'s orientations) pair ``num_frames`` frames, in words."""
    if num_frames <= exhaustive_max_frames:
        return "exhaustive"
    gate = " among frames the hand sees alike" if loop_prior == "hand" else ""
    loops = (f", {loop_pairs} loop pairs a frame by retrieval{gate}" if loop_pairs > 0
             else f", every loop pair{gate}" if loop_pairs < 0 else "")
    return f"sequential (overlap {overlap}, quadratic{loops})"


def add_tracks(db_path: Path, names: list[str], tracks, pairs: list[tuple[int, int]], min_matches: int = 15) -> int:
    """Append the points of ``tracks`` (:class:`~showme.poses.features.tracks.Tracks`, frame ``k`` the
    image ``names[k]``) to the keypoints already in the database at ``db_path``, and their matches for
    each of ``pairs`` (frame indices) to the pair's matches; every two-view geometry is cleared, so
    that :func:`verify` judges each pair's matches together. A pair with fewer than ``min_matches``
    track matches and none before gets none. Returns the number of pairs that gained matches.

    COLMAP's SIFT keypoints have six columns (position and affine shape): a track point is written as a
    circular one (``x, y, 1, 0, 0, 1``) in that case; learned keypoints have two.
    """
    import pycolmap

    db = pycolmap.Database.open(str(db_path))
    try:
        ids = {im.name: im.image_id for im in db.read_all_images()}
        image_ids = [ids[n] for n in names]
        offsets = []
        for k, image_id in enumerate(image_ids):
            old = db.read_keypoints(image_id) if db.exists_keypoints(image_id) else np.zeros((0, 2), np.float32)
            old = np.asarray(old, np.float32).reshape(len(old), -1) if len(old) else np.zeros((0, 2), np.float32)
            kp = np.asarray(tracks.keypoints[k], np.float32) + 0.5
            cols = old.shape[1] if len(old) else 2
            new = np.zeros((len(kp), cols), np.float32)
            new[:, :2] = kp
            if cols == 6:
                new[:, 2], new[:, 5] = 1.0, 1.0
            offsets.append(len(old))
            merged = np.ascontiguousarray(np.vstack([old, new]) if len(old) else new, np.float32)
            if db.exists_keypoints(image_id):
                db.update_keypoints(image_id, merged)
            else:
                db.write_keypoints(image_id, merged)
        # every pair's matches read, the table cleared, then written again with the tracks' (rewriting
        # one pair in place fails COLMAP's uniqueness constraint)
        pair_ids, old_matches = db.read_all_matches()
        existing = {}
        for pid, m in zip(pair_ids, old_matches):
            a, b = pycolmap.pair_id_to_image_pair(pid)
            existing[(int(a), int(b))] = np.asarray(m, np.int64).reshape(-1, 2)
        gained = 0
        for k, l in pairs:
            m = tracks.matches(k, l)
            a, b = image_ids[k], image_ids[l]
            if len(m) == 0:
                continue
            m = m + np.array([offsets[k], offsets[l]], np.int64)
            if a > b:
                a, b, m = b, a, m[:, ::-1]
            old = existing.get((a, b), np.zeros((0, 2), np.int64))
            if len(old) == 0 and len(m) < min_matches:
                continue
            existing[(a, b)] = unique_matches(np.vstack([old, m]))
            gained += 1
        db.clear_matches()
        for (a, b), m in existing.items():
            db.write_matches(a, b, np.ascontiguousarray(m, np.uint32))
        db.clear_two_view_geometries()
    finally:
        db.close()
    return gained
