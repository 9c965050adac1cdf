"""SfM models that share frames, placed into the largest one's frame.

COLMAP's incremental mapper, allowed several models, starts a new model where it cannot extend the
current one, and a later model may register some of the same frames (on the bench's texture-poor can:
a model of frames 0-135 and 239-299, and one of 131-227 that shares frames 131-135 with it). The shared
frames' keypoints are the same in both models (one database), so a keypoint that both models
triangulated gives one 3-D point in each: those pairs fix the similarity between the two models' frames
(scale, rotation, translation), estimated robustly (LO-RANSAC, ``pycolmap.estimate_sim3d_robust``).
A placement counts when enough pairs agree and the shared frames' camera rotations agree after it; the
merged model is then refined as one (the silhouette refinement of :mod:`showme.poses.sfm`).

Poses are ``cam_from_obj`` (``4x4``) in the target model's units; a similarity ``S`` (``4x4``, ``x ->
s R x + t``) maps a source model's points into the target's.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from showme.geometry.rotations import geodesic_distance
from showme.geometry.trajectory import apply_alignment_to_poses
from showme.geometry.transforms import make_transform


@dataclass
class MergeConfig:
    """When a model is placed into the largest one."""

    min_shared_frames: int = 2  # frames both models register
    min_inliers: int = 15  # 3-D point pairs within max_error of the similarity
    # of the pairs: the largest model is often bent where a later one takes over (its last frames are
    # where it could not go on), so few of the shared points agree (the bench's cube: 26 of 319)
    min_inlier_ratio: float = 0.05
    max_error: float = 0.05  # inlier distance, as a share of the target's points' median spread
    max_rot_deg: float = 5.0  # the shared frames' camera rotations after the placement, median disagreement
    seed: int = 0

    def to_dict(self) -> dict:
        return asdict(self)

    def __post_init__(self):
        for key in ("min_shared_frames", "min_inliers"):
            if getattr(self, key) < 1:
                raise ValueError(f"{key}={getattr(self, key)} must be a positive count")
        if not 0.0 <= self.min_inlier_ratio <= 1.0:
            raise ValueError(f"min_inlier_ratio={self.min_inlier_ratio} must be within 0-1")
        for key in ("max_error", "max_rot_deg"):
            if not getattr(self, key) > 0:
                raise ValueError(f"{key}={getattr(self, key)} must be > 0")


def model_poses(rec) -> dict[str, np.ndarray]:
    """Frame id (the image name's stem) -> ``cam_from_obj`` of every image ``rec`` registers."""
    out = {}
    for image in rec.images.values():
        if image.has_pose:
            M = np.asarray(image.cam_from_world().matrix())
            out[Path(image.name).stem] = make_transform(M[:3, :3], M[:3, 3])
    return out


def shared_points(src, tgt, tgt_from_member: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """3-D points of ``src`` and of ``tgt`` that one keypoint of a frame both register observes:
    ``(Nx3 in src's units, Nx3 in tgt's, mapped by tgt_from_member when given)``."""
    by_name = {im.name: im for im in tgt.images.values() if im.has_pose}
    A, B = [], []
    for image in src.images.values():
        other = by_name.get(image.name)
        if not image.has_pose or other is None:
            continue
        for p, q in zip(image.points2D, other.points2D):
            if p.has_point3D() and q.has_point3D():
                A.append(src.points3D[p.point3D_id].xyz)
                B.append(tgt.points3D[q.point3D_id].xyz)
    A, B = np.reshape(A, (-1, 3)), np.reshape(B, (-1, 3))
    if tgt_from_member is not None and len(B):
        B = B @ tgt_from_member[:3, :3].T + tgt_from_member[:3, 3]
    return A, B


def _median_rotation_gap(a: dict[str, np.ndarray], b: dict[str, np.ndarray], frames: list[str]) -> float:
    """Median angle (degrees) between the camera rotations of ``a`` and ``b`` over ``frames``."""
    Ra = np.stack([a[f][:3, :3] for f in frames])
    Rb = np.stack([b[f][:3, :3] for f in frames])
    return float(np.degrees(np.median(geodesic_distance(Ra, Rb))))


def place(src, members: list[tuple[object, np.ndarray]], base_poses: dict[str, np.ndarray], cfg: MergeConfig
          ) -> tuple[np.ndarray | None, dict]:
    """The similarity (``4x4``) that maps the model ``src`` into the frame of a merged model whose parts are
    ``members`` (reconstruction, base_from_member), and what decided it (``reason`` when it is ``None``).
    ``base_poses``: the merged model's poses (frame id -> ``cam_from_obj``)."""
    import pycolmap

    src_poses = model_poses(src)
    shared = sorted(set(src_poses) & set(base_poses))
    info: dict = {"frames": len(src_poses), "shared_frames": len(shared)}
    if len(shared) < cfg.min_shared_frames:
        return None, {**info, "reason": f"{len(shared)} frame(s) shared"}
    pairs = [shared_points(src, rec, S) for rec, S in members]
    A = np.concatenate([p[0] for p in pairs])
    B = np.concatenate([p[1] for p in pairs])
    info["point_pairs"] = len(A)
    if len(A) < cfg.min_inliers:
        return None, {**info, "reason": f"{len(A)} shared 3-D point(s)"}
    spread = float(np.median(np.linalg.norm(B - np.median(B, axis=0), axis=1)))
    ransac = pycolmap.RANSACOptions()
    ransac.max_error = cfg.max_error * max(spread, 1e-12)
    ransac.random_seed = cfg.seed
    found = pycolmap.estimate_sim3d_robust(A, B, ransac)
    if found is None:
        return None, {**info, "reason": "no similarity fits the shared points"}
    inliers = int(found["num_inliers"])
    info["inliers"] = inliers
    if inliers < cfg.min_inliers or inliers < cfg.min_inlier_ratio * len(A):
        return None, {**info, "reason": f"{inliers} of {len(A)} shared points agree"}
    S = np.eye(4)
    S[:3] = np.asarray(found["tgt_from_src"].matrix())
    gap = _median_rotation_gap(apply_alignment_to_poses(src_poses, S), base_poses, shared)
    info["shared_rot_gap_deg"] = round(gap, 3)
    if gap > cfg.max_rot_deg:
        return None, {**info, "reason": f"the shared frames' rotations disagree by {gap:.1f}° after it"}
    return S, info


def merge_into_largest(recs: list, cfg: MergeConfig
                       ) -> tuple[dict[str, np.ndarray], list[int], list[dict], list[tuple[object, np.ndarray]]]:
    """The models ``recs`` (COLMAP reconstructions, largest first) that can be placed into the first one,
    merged with it, each placed against every model merged before it (a model may share frames only with
    one merged in an earlier round).

    Returns the merged poses (frame id -> ``cam_from_obj`` in the first model's units; a frame both
    register keeps the pose of the model merged first), the indices of ``recs`` merged (0 first), one
    entry per model tried (``model`` index, ``merged``, and :func:`place`'s figures or reason) and the
    merged models as (reconstruction, ``base_from_member`` similarity), in the order of the indices.
    """
    if not recs:
        return {}, [], [], []
    merged = model_poses(recs[0])
    members: list[tuple[object, np.ndarray]] = [(recs[0], np.eye(4))]
    used, tried = [0], {}
    grown = True
    while grown:
        grown = False
        for i in range(1, len(recs)):
            if i in used:
                continue
            S, info = place(recs[i], members, merged, cfg)
            tried[i] = {"model": i, "merged": S is not None, **info}
            if S is None:
                continue
            placed = apply_alignment_to_poses(model_poses(recs[i]), S)
            tried[i]["added"] = sum(f not in merged for f in placed)
            for f, T in placed.items():
                merged.setdefault(f, T)
            members.append((recs[i], S))
            used.append(i)
            grown = True
    return merged, used, [tried[i] for i in sorted(tried)], members
