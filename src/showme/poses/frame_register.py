"""Frames an SfM model left out, registered against its 3-D points after the mapping and the merge.

COLMAP's incremental mapper registers a frame into the model it is building when enough of the frame's
keypoints match points that model has triangulated; a frame whose matched points went into another model
(a texture-poor object's SfM breaks into pieces) stays out of both, and the merge of the pieces
(:mod:`showme.poses.model_merge`) places only whole models. Here every frame the merged model lacks is
tried again: its verified matches (COLMAP's database) to the frames the model registers give 2-D keypoint
/ 3-D point pairs, the points of each merged piece mapped into the model's frame; a pose from them
(LO-RANSAC and refinement, ``pycolmap.estimate_and_refine_absolute_pose``) is kept when enough pairs
agree and its rotation turns from its neighbours' in time as the model itself turns. The frames kept in
one round lend their agreeing pairs to the next, so a gap fills from its ends.

Poses are ``cam_from_obj`` (``4x4``) in the model's units; ``members`` are (reconstruction,
``base_from_member`` similarity ``4x4``) pairs, the model's own first with the identity.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from showme.geometry.rotations import consecutive_turns, geodesic_distance
from showme.geometry.transforms import make_transform


@dataclass
class RegisterConfig:
    """When a left-out frame's pose from the model's points is kept."""

    # 2-D/3-D pairs within max_error_px of the pose: fewer than the mapper's 30 (the jump rule below guards
    # the rest); on the bench 12 registered 80 frames of four sequences, 20 registered 46 (docs/benchmarks.md)
    min_inliers: int = 12
    min_inlier_ratio: float = 0.25  # of the frame's pairs
    max_error_px: float = 4.0  # reprojection error of an agreeing pair, pixels
    # the frame's rotation against its nearest registered neighbour in time, degrees, on top of three times
    # the model's median turn per frame times the frames between them
    max_jump_deg: float = 10.0
    rounds: int = 20  # rounds of registration (each lends its frames' pairs to the next)
    seed: int = 0

    def to_dict(self) -> dict:
        return asdict(self)

    def __post_init__(self):
        if self.min_inliers < 4:
            raise ValueError(f"min_inliers={self.min_inliers} must be 4 or more (a pose needs 4 pairs)")
        if not 0.0 <= self.min_inlier_ratio <= 1.0:
            raise ValueError(f"min_inlier_ratio={self.min_inlier_ratio} must be within 0-1")
        for key in ("max_error_px", "max_jump_deg"):
            if not getattr(self, key) > 0:
                raise ValueError(f"{key}={getattr(self, key)} must be > 0")
        if self.rounds < 1:
            raise ValueError(f"rounds={self.rounds} must be 1 or more")


def member_points(members: list[tuple[object, np.ndarray]], poses: dict[str, np.ndarray]
                  ) -> dict[str, np.ndarray]:
    """Frame id -> ``Kx3`` array over the frame's keypoints (the database's order): the 3-D point, in the
    base model's frame, that the keypoint observes in the first member registering the frame (the one
    whose pose the merged model kept), NaN where it observes none. Only frames of ``poses``."""
    out: dict[str, np.ndarray] = {}
    for rec, S in members:
        S = np.asarray(S, float)
        for image in rec.images.values():
            fid = Path(image.name).stem
            if not image.has_pose or fid in out or fid not in poses:
                continue
            X = np.full((len(image.points2D), 3), np.nan)
            for k, p in enumerate(image.points2D):
                if p.has_point3D():
                    X[k] = rec.points3D[p.point3D_id].xyz
            out[fid] = X @ S[:3, :3].T + S[:3, 3]
    return out


def _verified_pairs(db) -> dict[int, list[int]]:
    """Image id -> the image ids it has verified (inlier) matches with."""
    import pycolmap

    pair_ids, counts = db.read_two_view_geometry_num_inliers()
    out: dict[int, list[int]] = {}
    for pid, n in zip(pair_ids, counts):
        if n <= 0:
            continue
        a, b = pycolmap.pair_id_to_image_pair(pid)
        out.setdefault(a, []).append(b)
        out.setdefault(b, []).append(a)
    return out


def _neighbour_limit(fid: str, index: dict[str, int], poses: dict[str, np.ndarray], rate: float,
                     jump_deg: float) -> list[tuple[np.ndarray, float]]:
    """The registered frames nearest to ``fid`` in time, one each side: (their rotation ``3x3``, the largest
    turn to it in degrees that :class:`RegisterConfig`'s jump rule allows)."""
    i = index[fid]
    before = [(index[f], f) for f in poses if index[f] < i]
    after = [(index[f], f) for f in poses if index[f] > i]
    out = []
    for side in (max(before, default=None), min(after, default=None)):
        if side is not None:
            out.append((np.asarray(poses[side[1]])[:3, :3], jump_deg + 3.0 * rate * abs(side[0] - i)))
    return out


def model_turn_rate(poses: dict[str, np.ndarray], index: dict[str, int]) -> float:
    """Median rotation per frame (degrees) between the model's frames consecutive in time."""
    fs = sorted(poses, key=index.__getitem__)
    if len(fs) < 2:
        return 0.0
    steps, gaps = consecutive_turns(np.stack([np.asarray(poses[f])[:3, :3] for f in fs]), [index[f] for f in fs])
    return float(np.median(steps / gaps))


def register_left_out_frames(db_path: str | Path, members: list[tuple[object, np.ndarray]],
                             poses: dict[str, np.ndarray], frame_ids: list[str], cfg: RegisterConfig
                             ) -> tuple[dict[str, np.ndarray], dict]:
    """The frames of ``frame_ids`` (time order) that ``poses`` (the merged model) lacks, registered against
    the points of ``members`` as the module says.

    Returns the new poses (frame id -> ``cam_from_obj``, the model's units) and what happened: ``tried``,
    ``registered``, ``rounds``, and per refusal reason a count (``refused``)."""
    import pycolmap

    index = {f: i for i, f in enumerate(frame_ids)}
    poses = {f: np.asarray(T) for f, T in poses.items() if f in index}
    points = member_points(members, poses)
    rate = model_turn_rate(poses, index)
    db = pycolmap.Database.open(str(db_path))
    try:
        images = {Path(im.name).stem: im for im in db.read_all_images()}
        id_to_frame = {im.image_id: f for f, im in images.items()}
        linked = _verified_pairs(db)
        cameras = dict(members[0][0].cameras.items()) if members else {}  # the model's own (refined focal lengths)
        missing = [f for f in frame_ids if f not in poses and f in images]
        keypoints = {f: np.asarray(db.read_keypoints(images[f].image_id))[:, :2] for f in missing}
        est = pycolmap.AbsolutePoseEstimationOptions()
        est.ransac.max_error = cfg.max_error_px
        est.ransac.random_seed = cfg.seed
        refine = pycolmap.AbsolutePoseRefinementOptions()
        refine.refine_focal_length = False
        refine.refine_extra_params = False
        added: dict[str, np.ndarray] = {}
        reasons: dict[str, str] = {}  # the last refusal of each frame not registered
        inlier_matches: dict[tuple[int, int], np.ndarray] = {}  # a pair's, read once for every round

        def matches(a: int, b: int) -> np.ndarray:
            if (a, b) not in inlier_matches:
                inlier_matches[a, b] = np.asarray(db.read_two_view_geometry(a, b).inlier_matches)
            return inlier_matches[a, b]
        rounds = 0
        for rounds in range(1, cfg.rounds + 1):
            found = {}
            registered = {**poses, **added}  # a round's frames join after it
            for f in missing:
                if f in added:
                    continue
                image = images[f]
                X = np.full((len(keypoints[f]), 3), np.nan)
                for other_id in linked.get(image.image_id, []):
                    g = id_to_frame.get(other_id)
                    if g not in points:
                        continue
                    m = matches(image.image_id, other_id)
                    if not len(m):
                        continue
                    Xg = points[g][m[:, 1]]
                    ok = ~np.isnan(Xg[:, 0]) & np.isnan(X[m[:, 0], 0])
                    X[m[ok, 0]] = Xg[ok]
                have = ~np.isnan(X[:, 0])
                if have.sum() < cfg.min_inliers:
                    reasons[f] = "too few pairs"
                    continue
                camera = cameras.get(image.camera_id) or db.read_camera(image.camera_id)
                res = pycolmap.estimate_and_refine_absolute_pose(keypoints[f][have].astype(float), X[have], camera,
                                                                 est, refine)
                if res is None:
                    reasons[f] = "no pose"
                    continue
                inl = np.asarray(res["inlier_mask"], bool)
                n = int(inl.sum())
                if n < cfg.min_inliers or n < cfg.min_inlier_ratio * have.sum():
                    reasons[f] = "too few agree"
                    continue
                M = np.asarray(res["cam_from_world"].matrix())
                T = make_transform(M[:3, :3], M[:3, 3])
                if any(np.degrees(geodesic_distance(R[None], T[None, :3, :3]))[0] > limit
                       for R, limit in _neighbour_limit(f, index, registered, rate, cfg.max_jump_deg)):
                    reasons[f] = "rotation jumps"
                    continue
                Xf = np.full_like(X, np.nan)
                Xf[np.flatnonzero(have)[inl]] = X[have][inl]
                found[f] = (T, Xf)
            if not found:
                break
            for f, (T, Xf) in found.items():
                added[f] = T
                points[f] = Xf
    finally:
        db.close()
    refused: dict[str, int] = {}
    for f, why in reasons.items():
        if f not in added:
            refused[why] = refused.get(why, 0) + 1
    return added, {"tried": len(missing), "registered": len(added), "rounds": rounds, "refused": refused,
                   "settings": cfg.to_dict()}
