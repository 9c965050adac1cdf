"""``hybrid``: SfM where it registers, the hand where it does not, in one metric frame.

1. Run ``sfm`` (every model it makes, not only the largest), ``hand-fixed`` (metric, the frames the
   hand is seen in) and ``hand-smooth`` (the same smoothed, gaps filled).
2. Place every SfM model in the ``hand-fixed`` frame with a similarity fitted on the frames both
   have (rotation from the orientation offsets; scale from the sensor depth at the model's keypoints
   when the sequence has depth (``sfm``'s ``info.depth_scales``; ``scale_from: hand`` ignores it),
   else from the hand's metric depth against the depth of the model's 3-D points, see
   :func:`robust_model_alignment`), dropping frames that disagree by more than ``outlier_factor``
   times the median; a model with fewer than ``min_shared`` such
   frames, or whose rotations disagree with the hand's by more than ``max_model_rot_deg`` (median),
   is dropped (the largest model is always kept: it is the backbone; when the hand cannot place it
   the result has no metric scale). This is what puts the pieces of a broken SfM run into one frame,
   with metric scale.
3. Each frame takes the pose of the largest model that registers it. In the gaps between SfM frames
   the hand's motion is used, anchored at both ends: with ``E = T_sfm T_hand^-1`` at the last SfM
   frame before and the first after, the frame's pose is ``interp(E_before, E_after) T_hand``.
   Frames with neither come from the smoother's interpolation.
4. A light robust smoothing (the ``hand-smooth`` smoother, ``sigma`` frames) over the result removes
   the jumps where the sources meet.
"""

from __future__ import annotations

import numpy as np

from showme.data.poses_file import PosesFile
from showme.data.sequence import Sequence
from showme.geometry.rotations import geodesic_distance, matrix_to_rotvec, rotvec_to_matrix
from showme.geometry.trajectory import apply_alignment_to_poses
from showme.geometry.transforms import camera_center, make_sim3, make_transform
from showme.log import logger
from showme.poses.base import PoseMethod, register
from showme.poses.smoothing import smooth_poses


def robust_model_alignment(model: dict, hand: dict, object_centre=None, outlier_factor: float = 3.0,
                           min_shared: int = 4, depth_scale: float | None = None):
    """Sim(3) (4x4) taking a model's frame to the hand frame, or ``None``; and the frames used.

    The hand's camera positions are noisy (its depth is off by 10-30% frame to frame), so a
    least-squares fit on camera centres gets the scale wrong. Instead: the rotation is the mean of
    the per-frame orientation offsets, frames more than ``outlier_factor`` times the median away
    dropped; the scale is ``depth_scale`` when given (from the sensor depth), else the median over
    frames of the hand's metric depth over the depth of the
    model's ``object_centre`` (the median of its 3-D points, which lie on the hand and object) in
    that frame (falling back to a sphere fit of the camera centres when the centre is unknown);
    the translation matches the centroids of the camera centres.
    """
    from showme.geometry.rotations import project_to_rotation

    shared = [f for f in model if hand.get(f) is not None]
    if len(shared) < min_shared:
        return None, []
    M = np.stack([model[f] for f in shared])
    H = np.stack([hand[f] for f in shared])
    src, dst = camera_center(M), camera_center(H)
    # per-frame offset: hand_c2w @ model_c2w^T maps model-frame directions to hand-frame ones
    offsets = np.einsum("nji,njk->nik", H[:, :3, :3], M[:, :3, :3])
    keep = np.ones(len(shared), bool)
    for _ in range(3):
        R = project_to_rotation(offsets[keep].sum(0))
        dev = np.rad2deg(geodesic_distance(offsets, np.broadcast_to(R, offsets.shape)))
        new = dev <= max(outlier_factor * np.median(dev[keep]), 5.0)
        if np.array_equal(new, keep) or new.sum() < min_shared:
            break
        keep = new
    hand_depth = H[keep][:, 2, 3]
    if depth_scale is not None:
        s = float(depth_scale)
    elif object_centre is not None:
        z_model = (M[keep][:, :3, :3] @ np.asarray(object_centre, float) + M[keep][:, :3, 3])[:, 2]
        ok = z_model > 1e-9
        if ok.sum() < min_shared:
            return None, []
        s = float(np.median(hand_depth[ok] / z_model[ok]))
    else:
        _, radius = fit_sphere(camera_center(np.stack(list(model.values()))))
        if not np.isfinite(radius) or radius < 1e-9:
            return None, []
        s = float(np.median(hand_depth)) / radius
    if not s > 0:
        return None, []
    t = dst[keep].mean(0) - s * R @ src[keep].mean(0)
    return make_sim3(s, R, t), [f for f, k in zip(shared, keep) if k]


def fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares sphere (centre, radius) through ``Nx3`` points (algebraic fit); radius NaN when degenerate."""
    A = np.hstack([2 * points, np.ones((len(points), 1))])
    b = np.sum(points**2, axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    centre = sol[:3]
    r2 = sol[3] + centre @ centre
    return centre, float(np.sqrt(r2)) if r2 > 0 else float("nan")


def _interp_correction(Ea: np.ndarray, Eb: np.ndarray, u: float) -> np.ndarray:
    R = Ea[:3, :3] @ rotvec_to_matrix(u * matrix_to_rotvec(Ea[:3, :3].T @ Eb[:3, :3]))
    return make_transform(R, (1 - u) * Ea[:3, 3] + u * Eb[:3, 3])


@register
class Hybrid(PoseMethod):
    name = "hybrid"
    metric_scale = True
    default_conf = {"masks": "auto", "sleeve_rgb": None, "hand": "auto", "sfm": {}, "outlier_factor": 3.0,
                    "min_shared": 4, "max_model_rot_deg": 25.0, "sigma_frames": 1.0, "scale_from": "auto"}

    def estimate(self, seq: Sequence, work_dir=None) -> PosesFile:
        c = self.conf
        common = {"masks": c["masks"], "sleeve_rgb": c["sleeve_rgb"]}
        from showme.poses.run import estimate_poses

        sfm, _ = estimate_poses(seq, "sfm", None if work_dir is None else work_dir / "poses_sfm.json",
                                {**common, **c["sfm"]})
        hand = estimate_poses(seq, "hand-smooth", None if work_dir is None else work_dir / "poses_hand-smooth.json",
                              {**common, "hand": c["hand"]})[0].poses
        # the models are placed with the frames where the hand was really seen (not gap-filled ones)
        seen = estimate_poses(seq, "hand-fixed", None if work_dir is None else work_dir / "poses_hand-fixed.json",
                              {**common, "hand": c["hand"]})[0].poses
        models = [{f: T for f, T in sfm.poses.items() if T is not None}]
        models += [{f: np.asarray(T) for f, T in m.items()} for m in sfm.info.get("other_models", [])]
        centres = list(sfm.info.get("object_centres") or []) + [None] * len(models)
        depth_scales = list(sfm.info.get("depth_scales") or []) + [None] * len(models)
        if c["scale_from"] == "hand":
            depth_scales = [None] * len(depth_scales)
        placed = {}
        used = []
        metric = True
        for k, m in enumerate(models):
            if not m:
                continue
            S, frames = robust_model_alignment(m, seen, centres[k], c["outlier_factor"], c["min_shared"],
                                               depth_scales[k])
            if S is None:
                if k == 0:  # the largest model is the backbone even when the hand cannot place it
                    S, frames, metric = np.eye(4), [], False
                else:
                    continue
            aligned = apply_alignment_to_poses(m, S)
            rot = [np.rad2deg(geodesic_distance(aligned[f][:3, :3], seen[f][:3, :3])) for f in frames]
            disagreement = float(np.median(rot)) if rot else None
            if k > 0 and (disagreement is None or disagreement > c["max_model_rot_deg"]):
                continue
            used.append({"model": k, "frames": len(m), "shared": len(frames),
                         "scale": float(np.cbrt(np.linalg.det(S[:3, :3]))),
                         "median_rot_disagreement_deg": disagreement})
            for f, T in aligned.items():
                placed.setdefault(f, T)
        frames = seq.frame_ids
        out: dict[str, np.ndarray | None] = {f: placed.get(f) for f in frames}
        sfm_idx = [i for i, f in enumerate(frames) if f in placed]
        n_gap = 0
        for i, f in enumerate(frames):
            if out[f] is not None or hand.get(f) is None:
                continue
            before = [j for j in sfm_idx if j < i and hand.get(frames[j]) is not None]
            after = [j for j in sfm_idx if j > i and hand.get(frames[j]) is not None]
            corr = []
            for j in (before[-1:] + after[:1]):
                corr.append((j, placed[frames[j]] @ np.linalg.inv(hand[frames[j]])))
            if not corr:
                out[f] = hand[f]
            elif len(corr) == 1:
                out[f] = corr[0][1] @ hand[f]
            else:
                (a, Ea), (b, Eb) = corr
                out[f] = _interp_correction(Ea, Eb, (i - a) / (b - a)) @ hand[f]
            n_gap += 1
        smoothed, n_out = smooth_poses(out, frames, sigma=c["sigma_frames"], window=5, outlier_deg=30.0,
                                       outlier_m=0.1)
        logger.info("%s [hybrid]: %d SfM model(s) placed (%d frames), %d frames from the hand, %d outliers",
                    seq.seq_id, len(used), len(placed), n_gap, n_out)
        return PosesFile(seq.seq_id, self.name, smoothed, metric, settings={"method": self.name, **c},
                         info={"models_used": used, "sfm_frames": len(placed), "hand_frames": n_gap,
                               "sfm_model_sizes": sfm.info.get("model_sizes", []),
                               "sfm_failure": sfm.info.get("failure"), "outliers_rejected": n_out})
