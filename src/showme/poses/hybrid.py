"""``hybrid``: one metric trajectory from every cue the sequence has.

With depth (``depth: auto`` and the sequence has it, as SHOWMe and the synthetic data do; ``off``
forces the RGB-only route):

1. The RGB-D odometry of :mod:`showme.poses.depth_odometry` (the hand-object's depth points
   registered frame to keyframe, plus loop closures) is the backbone: metric, and it does not care
   whether the object has texture.
2. ``sfm``'s models (all of them) and then the hand (``hand-smooth``) are placed in its frame and
   fill the frames it could not register (a frame without depth, an empty mask). They are run only
   when there are such frames or the refinement uses them (``rgb_cues: auto``); ``always`` runs them
   regardless (their placement is then in the poses file's ``info``).
3. A light robust smoothing, then the joint refinement: a pose graph over the odometry's links and
   loop closures with a smooth-motion prior (:mod:`showme.poses.joint_ba`).

Without depth (the RGB-only route, the paper's setting):

1. Run ``sfm`` (every model it makes, not only the largest), ``hand-fixed`` (metric, the frames the
   hand is seen in) and ``hand-smooth`` (the same smoothed, gaps filled).
2. Place every SfM model in the ``hand-fixed`` frame with a similarity fitted on the frames both
   have (rotation from the orientation offsets; scale from the sensor depth at the model's keypoints
   when the route uses depth (``sfm``'s ``info.depth_scales``; ``scale_from``: ``hand`` never,
   ``depth`` whenever the sequence has it), else from the hand's metric depth against the depth of the
   model's 3-D points, the hand's size a prior (``hand_length_m``), see :func:`robust_model_alignment`;
   ``info.scale`` gives the source and its estimated error), dropping frames that disagree by more
   than ``outlier_factor`` times the median; a model with fewer than ``min_shared`` such
   frames, or whose rotations disagree with the hand's by more than ``max_model_rot_deg`` (median),
   is dropped. The largest model is the backbone and kept even when the hand cannot place it (the
   result then has no metric scale), unless its rotations disagree with the hand's by more than
   ``max_backbone_rot_deg``: a wrong model (a symmetric object's sides folded together). This is
   what puts the pieces of a broken SfM run into one frame, with metric scale. Then the silhouette
   check (``silhouette_check``, :mod:`showme.poses.silhouette`): a model whose frames' mask rays miss
   the visual hull of its other frames too often (``max_model_miss``, median share) is dropped unless
   the hand's poses miss as often (the misses are then the masks'), and a piece of a model cut off by
   a jump of its rotation (``max_frame_jump_deg``) whose frames miss (``max_frame_miss``) goes: the
   hand does not see a wrong model whose frames it missed, the silhouettes of the hand and object do.
3. Each frame takes the pose of the largest model that registers it. In the gaps between SfM frames
   the hand's motion is used, anchored at both ends: with ``E = T_sfm T_hand^-1`` at the last SfM
   frame before and the first after, the frame's pose is ``interp(E_before, E_after) T_hand``.
   Frames with neither come from the smoother's interpolation.
4. A light robust smoothing (the ``hand-smooth`` smoother, ``sigma`` frames) over the result removes
   the jumps where the sources meet; ``silhouette_refine`` (off) then corrects every pose for
   silhouette coherence (:func:`showme.poses.silhouette.refine_by_coherence`); ``sfm`` refines its
   largest model so by default (its frames only: the hand's frames among them made the silhouettes agree
   with wrong poses).
5. Optionally, the joint refinement (``ba_sources``, below): one bundle adjustment over every
   frame's pose, the placed
   models' 3-D points (their SfM observations), the 21 hand keypoints as points fixed in the object
   frame (the detector's 2-D keypoints as observations) and a smooth-motion prior. It ties the SfM
   pieces to each other through the hand and gives the frames SfM missed the hand plus the motion.
   Skipped when the hand could not place the largest model (no metric frame for the keypoints).

``ba_sources`` chooses the observations of the refinement (``sfm``, ``hand``, ``odometry``); ``auto``
is ``odometry`` with depth and none (no refinement) without: on ``--preset bench``
(``benchmarks/bench_poses.py``, figures in docs/poses.md) adding SfM's and the hand's
observations to the odometry lowered the accuracy, and without the odometry the adjustment of SfM +
hand lowered the relative pose quality of the RGB-only route, so step 5 of the RGB-only route is
there to be asked for (``--set 'ba_sources=["sfm","hand"]'``), not a default.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np

from showme.data.poses_file import PosesFile
from showme.data.sequence import Sequence
from showme.data.summary import features_label
from showme.geometry.rotations import (consecutive_turns, geodesic_distance, matrix_to_rotvec, robust_rotation_offset,
                                       rotvec_to_matrix)
from showme.geometry.trajectory import apply_alignment_to_poses
from showme.geometry.transforms import camera_center, make_sim3, make_transform
from showme.reuse import cache_path, cached
from showme.log import logger
from showme.errors import ShowmeError
from showme.poses.base import PoseMethod, register
from showme.poses.hand import HAND_LENGTH_M, HAND_MEASURE_REL_STD
from showme.poses.depth_odometry import OdometryConfig, depth_odometry, load_odometry, save_odometry
from showme.masks import MaskSettings, sleeve_shades_key
from showme.poses.joint_ba import JointBAConfig, Observations, joint_bundle_adjust
from showme.poses.sfm import VIDEO_SFM, SfmSettings, load_tracks
from showme.poses.silhouette import SilhouetteConfig, miss_shares, refine_by_coherence
from showme.poses.smoothing import smooth_poses
from showme.settings import setting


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
    shared = [f for f in model if hand.get(f) is not None]
    if len(shared) < min_shared:
        return None, []
    M = np.stack([model[f] for f in shared])
    H = np.stack([hand[f] for f in shared])
    src, dst = camera_center(M), camera_center(H)
    # per-frame offset: hand_c2w @ model_c2w^T maps model-frame directions to hand-frame ones
    R, keep, _ = robust_rotation_offset(M[:, :3, :3], H[:, :3, :3], outlier_factor, min_shared)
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


def depth_ratio_spread(model: dict, hand: dict, object_centre, frames: list[str], chunks: int = 5) -> float | None:
    """The relative standard error of :func:`robust_model_alignment`'s scale from the hand's depth: the
    per-frame ratios (the hand's metric depth over the model's object centre's) of ``frames``, cut into
    ``chunks`` runs of consecutive frames (the hand's errors persist over neighbouring frames, so a run
    counts once), the spread of the runs' log medians over the square root of their count; ``None``
    without the centre or with too few frames."""
    if object_centre is None or len(frames) < 2 * chunks:
        return None
    M = np.stack([model[f] for f in frames])
    z = (M[:, :3, :3] @ np.asarray(object_centre, float) + M[:, :3, 3])[:, 2]
    hz = np.array([hand[f][2, 3] for f in frames])
    ok = (z > 1e-9) & (hz > 0)
    if ok.sum() < 2 * chunks:
        return None
    logs = np.log(hz[ok] / z[ok])
    meds = [np.median(part) for part in np.array_split(logs, chunks)]
    return float(np.std(meds, ddof=1) / np.sqrt(chunks))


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


def triangulate_keypoints(poses: np.ndarray, uv: np.ndarray, K: np.ndarray, min_views: int = 5) -> np.ndarray | None:
    """Each of the J keypoints in the object frame (``Jx3``, m) from its 2-D detections ``uv``
    (``F x J x 2``, NaN where missing) in frames of known ``cam_from_obj`` ``poses`` (``Fx4x4``) and
    intrinsics ``K`` (``Fx3x3``): linear triangulation, then two rounds re-weighted by the
    reprojection error (Cauchy, 8 px). ``None`` when a keypoint has fewer than ``min_views``."""
    P = np.einsum("nij,njk->nik", K, poses[:, :3, :])  # F x 3 x 4
    out = []
    for j in range(uv.shape[1]):
        ok = np.all(np.isfinite(uv[:, j]), axis=1)
        if ok.sum() < min_views:
            return None
        Pj, x = P[ok], uv[ok, j]
        w = np.ones(len(x))
        for _ in range(3):
            A = np.concatenate([(x[:, :1] * Pj[:, 2] - Pj[:, 0]) * w[:, None],
                                (x[:, 1:] * Pj[:, 2] - Pj[:, 1]) * w[:, None]])
            X = np.linalg.svd(A)[2][-1]
            X = X[:3] / X[3]
            proj = np.einsum("nij,j->ni", Pj, np.append(X, 1.0))
            err = np.linalg.norm(proj[:, :2] / proj[:, 2:] - x, axis=1)
            w = 1.0 / (1.0 + (err / 8.0) ** 2)
        out.append(X)
    return np.stack(out)


#: a further model of a given ``sfm_file`` is used when its camera's fx and fy are within this share of
#: the sequence's intrinsics
GIVEN_FOCAL_TOL = 0.02


@dataclass(frozen=True)
class HybridSettings(MaskSettings):
    owner: ClassVar[str] = "hybrid"
    hand: Literal["auto", "right", "left"] = setting("auto", "which hand holds the object")
    hand_length_m: float = setting(HAND_LENGTH_M, "the person's hand length (wrist to the middle fingertip), "
                                                  "metres: the metric scale without depth comes from it (the "
                                                  "default is an adult's mean, +-7%; see `showme methods hand`)")
    sfm: dict = setting({}, "settings of the sfm run (e.g. --set sfm.features=xfeat)")
    sfm_file: str = setting("", "a poses file of `sfm` on this sequence to use instead of running sfm (`showme "
                                "run` passes its intrinsics stage's when it kept that run's focal length); its "
                                "models whose focal length is not the sequence's are left out (empty: run sfm)")
    outlier_factor: float = setting(3.0, "frames whose SfM-to-hand offset is this many times the median away are "
                                         "left out of a model's placement")
    min_shared: int = setting(4, "frames an SfM model must share with the reference to be placed")
    max_model_rot_deg: float = setting(25.0, "a further SfM model whose rotations disagree by more is dropped, degrees")
    max_backbone_rot_deg: float = setting(
        40.0, "the largest SfM model too is dropped when its rotations disagree with the hand's by more (median), "
        "degrees: a wrong model of a symmetric object (right ones disagree by 7-19 on the bench)")
    sigma_frames: float = setting(1.0, "Gaussian width of the final smoothing, frames")
    gap_interp_max: int = setting(
        10, "RGB-only route: a gap of at most this many frames between the largest SfM model's frames takes "
            "the poses interpolated between its two ends (the object's own motion) instead of a smaller "
            "model's poses or the hand's motion, both placed by the hand, whose error is larger than what the "
            "object moves over a short gap; on the bench 86.5 -> 88.0% @(5cm & 10deg) with the scale from the "
            "depth, the same from 10 to 300 (0: off)")
    scale_from: Literal["auto", "hand", "depth"] = setting(
        "auto", "SfM's scale from the sensor depth (depth: whenever the sequence has it) or from the hand (hand); "
        "auto: the depth when the route uses it, so depth=off is RGB only, as a phone video")
    depth: Literal["auto", "on", "off"] = setting("auto", "the RGB-D odometry backbone (auto: when there is depth)")
    odometry: dict = setting({}, "settings of the RGB-D odometry (OdometryConfig)")
    joint_ba: bool = setting(True, "the joint refinement (a pose graph, or a bundle adjustment)")
    ba: dict = setting({}, "settings of the joint refinement (JointBAConfig)")
    ba_sources: Literal["auto"] | list[Literal["sfm", "hand", "odometry"]] = setting(
        "auto", "observations of the refinement (auto: odometry with depth, none without)")
    rgb_cues: Literal["auto", "always"] = setting("auto", "run SfM and the hand also when the odometry needs "
                                                          "no filling (always)")
    silhouette_check: Literal["auto", "off"] = setting(
        "auto", "the RGB-only route checks SfM's frames against the masks' visual hull (auto: when the frames "
        "have masks) and drops the models and frames that disagree")
    max_model_miss: float = setting(0.2, "an SfM model is dropped when its frames' mask rays miss its other frames' "
                                         "hull this often (median share; on the bench 0-0.17 for the models kept, "
                                         "0.98 for the one dropped, a 13-frame model of the sphere)")
    max_frame_miss: float = setting(0.2, "an SfM frame is dropped when its mask rays miss its model's hull this "
                                         "often (share; right frames at most 0.19 on the bench)")
    max_frame_jump_deg: float = setting(
        10.0, "the silhouette check cuts a model where its rotation jumps by more than this (plus three times its "
              "median turn per frame times the frames between): a piece apart from the largest is dropped when "
              "most of its frames miss (a fold, a flip), the largest keeps its frames that miss (their misses are "
              "their masks'), degrees")
    silhouette_refine: bool = setting(False, "refine every frame's pose for silhouette coherence after the "
                                             "smoothing (RGB-only route; off: sfm refines its own model so, and over "
                                             "the hand's frames too it made the silhouettes agree with wrong poses: "
                                             "the sugar box 92.6% -> 41.9%, docs/benchmarks.md)")
    silhouette: dict = setting({}, "settings of the silhouette check and refinement (SilhouetteConfig)")

    def check(self) -> None:
        from dataclasses import fields as dc_fields

        sfm_keys = {f.name for f in dc_fields(SfmSettings)}
        unknown = sorted(set(self.sfm) - sfm_keys)
        if unknown:
            self.fail("sfm", f"a dict of sfm settings ({', '.join(unknown)} is not one)",
                      "see `showme methods sfm`")
        SfmSettings.from_dict(self.sfm)
        for key, cfg in (("odometry", OdometryConfig), ("ba", JointBAConfig), ("silhouette", SilhouetteConfig)):
            self.check_config(key, cfg)


@register
class Hybrid(PoseMethod):
    name = "hybrid"
    summary = "one metric trajectory from every cue: RGB-D odometry, SfM models and the hand, then a joint refinement"
    metric_scale = True
    Settings = HybridSettings
    presets = {
        "rgb": {"depth": "off"},  # the RGB-only route (SfM + hand), as in the paper
        "noba": {"joint_ba": False},  # the odometry backbone without the pose graph
        "depthmasks": {"masks": "depth"},  # masks from the depth segmentation (the real release ships none)
        # the choices behind the defaults
        "photometric": {"odometry": {"photometric": True}},  # grey levels in the odometry
        "fullba": {"ba_sources": ["sfm", "hand", "odometry"]},  # SfM and the hand in the pose graph too
        "rgb-ba": {"depth": "off", "ba_sources": ["sfm", "hand"]},  # the RGB-only route, adjusted
        "video": {"sfm": VIDEO_SFM},  # what `showme run` uses: sfm's thresholds for an imported video
    }

    def _given_sfm(self, seq: Sequence):
        """``sfm_file`` read (an ``sfm`` poses file of ``seq``), with its further models whose cameras' focal
        lengths are not the sequence's (within :data:`GIVEN_FOCAL_TOL`) left out: a run with the focal
        length free gives each model its own, and only the largest one's was checked when it was kept."""
        from showme.data.poses_file import read_poses

        path = Path(self.conf.sfm_file)
        if not path.is_file():
            raise ShowmeError("hybrid: the sfm_file setting names no file", path,
                              "give the poses file of an sfm run on this sequence, or leave sfm_file empty")
        pf = read_poses(path, expected_sequence=seq.seq_id)
        if pf.method != "sfm":
            raise ShowmeError(f"hybrid: sfm_file holds the poses of {pf.method!r}, not of sfm", path,
                              "give the poses file of an sfm run, or leave sfm_file empty")
        intr = seq.intrinsics()
        cams = list(pf.info.get("cameras") or [])
        others = list(pf.info.get("other_models") or [])

        def focal_ok(k: int) -> bool:
            params = [cam[:2] for cam in cams[k]] if k < len(cams) else []
            return bool(params) and all(abs(fx / intr.fx - 1) <= GIVEN_FOCAL_TOL and abs(fy / intr.fy - 1)
                                        <= GIVEN_FOCAL_TOL for fx, fy in params)

        if not focal_ok(0):
            logger.warning("%s [hybrid]: the largest model of %s has another focal length than the sequence's "
                           "intrinsics (%.1f px)", seq.seq_id, path, intr.fx)
        keep = [k for k in range(1, len(others) + 1) if focal_ok(k)]
        if len(keep) < len(others):
            logger.info("%s [hybrid]: %d further model(s) of %s left out: their focal length is not the "
                        "sequence's", seq.seq_id, len(others) - len(keep), path)
            info = dict(pf.info)
            info["other_models"] = [others[k - 1] for k in keep]
            for key in ("object_centres", "depth_scales", "cameras", "focal_std", "model_sizes"):
                if isinstance(info.get(key), list) and len(info[key]) == len(others) + 1:
                    info[key] = [info[key][0]] + [info[key][k] for k in keep]
            pf = PosesFile(pf.sequence, pf.method, pf.poses, pf.metric_scale, settings=pf.settings, info=info)
        return pf, path

    def estimate(self, seq: Sequence, work_dir=None) -> PosesFile:
        c = self.conf
        common = c.mask_settings()
        hand_conf = {**common, "hand": c.hand, "hand_length_m": c.hand_length_m}
        from showme.poses.run import estimate_poses

        def cached(method, conf):
            return estimate_poses(seq, method, None if work_dir is None else work_dir / f"poses_{method}.json", conf)

        use_depth = c.depth == "on" or (c.depth == "auto" and seq.has_depth)
        if use_depth and not seq.has_depth:
            raise ShowmeError("hybrid: depth=on but the sequence has no depth", seq.path,
                              "give the depth (--depth-root) or use --set depth=off")
        odo = None
        if use_depth:
            odo = self._odometry(seq, work_dir)
            if odo.info["registered"] < 2:
                logger.warning("%s [hybrid]: the RGB-D odometry registered %d frame(s); going on without it",
                               seq.seq_id, odo.info["registered"])
                odo = None
        sources = c.ba_sources
        if sources == "auto":  # measured: without the odometry the adjustment of SfM + hand lowered the
            sources = ["odometry"] if odo is not None else []  # quality; with it, SfM and hand pulled it off
        sources = list(sources) if c.joint_ba else []
        frames = seq.frame_ids
        # SfM and the hand fill the odometry's gaps: with none to fill and neither in the adjustment,
        # they are not run (minutes per sequence) unless rgb_cues=always
        rgb_cues = (c.rgb_cues == "always" or odo is None or any(odo.track.get(f) is None for f in frames)
                    or bool({"sfm", "hand"} & set(sources)))
        if rgb_cues:
            if c.sfm_file:
                sfm, sfm_path = self._given_sfm(seq)
            else:
                sfm, sfm_path = cached("sfm", {**common, "hand": c.hand, **c.sfm})  # its loop pairs use the hand
            hand = cached("hand-smooth", hand_conf)[0].poses
            # the models are placed with the frames where the hand was really seen (not gap-filled ones)
            seen_pf = cached("hand-fixed", hand_conf)[0]
            seen = seen_pf.poses
        else:
            sfm = sfm_path = seen_pf = None
            hand, seen = {}, {}
            logger.info("%s [hybrid]: the RGB-D odometry registered every frame; SfM and the hand are not needed",
                        seq.seq_id)
        reference = odo.track if odo is not None else seen
        sfm_info = sfm.info if sfm is not None else {}
        models = [{f: T for f, T in sfm.poses.items() if T is not None}] if sfm is not None else []
        models += [{f: np.asarray(T) for f, T in m.items()} for m in sfm_info.get("other_models", [])]
        centres = list(sfm_info.get("object_centres") or []) + [None] * len(models)
        depth_scales = list(sfm_info.get("depth_scales") or []) + [None] * len(models)
        if c.scale_from == "hand" or (c.scale_from == "auto" and not use_depth):
            depth_scales = [None] * len(depth_scales)
        placed, used, sims, metric, dropped = self._place_models(models, reference, centres, depth_scales,
                                                                 backbone_free=odo is None)
        check = None
        if odo is None and c.silhouette_check == "auto" and placed:
            owner = {}
            for u in used:
                for f in models[u["model"]]:
                    owner.setdefault(f, u["model"])
            placed, check = self._silhouette_check(seq, placed, owner, hand)
            for k in check.get("models_dropped", []):
                sims.pop(k["model"], None)
                if k["model"] == 0 and not metric:  # the unplaced backbone gone: the hand's metric frame is left
                    metric = True
        n_interp = 0
        if odo is not None:
            # the odometry is the backbone; SfM and then the hand (both placed in its frame) fill its gaps
            out = {f: odo.track.get(f) for f in frames}
            n_sfm = sum(1 for f in frames if out[f] is None and f in placed)
            for f in frames:
                if out[f] is None and f in placed:
                    out[f] = placed[f]
            n_gap = self._fill_gaps(out, self._hand_in(reference=out, hand=hand), frames) if rgb_cues else 0
        else:
            out = {f: placed.get(f) for f in frames}
            n_sfm = len(placed)
            if c.gap_interp_max > 0 and 0 in sims:  # the backbone's short gaps: its own motion across them
                backbone = [f for f in frames if f in models[0] and f in placed]
                n_interp = self._interpolate_short_gaps(out, frames, backbone, c.gap_interp_max)
            n_gap = self._fill_gaps(out, hand, frames)
        smoothed, n_out = smooth_poses(out, frames, sigma=c.sigma_frames, window=5, outlier_deg=30.0,
                                       outlier_m=0.1)
        refined = None
        if odo is None and c.silhouette_refine and all(smoothed.get(f) is not None for f in frames):
            masks = self._masks(seq, frames)
            P, refined = refine_by_coherence(np.stack([smoothed[f] for f in frames]),
                                             np.stack([seq.intrinsics(f).K for f in frames]), masks,
                                             SilhouetteConfig(**c.silhouette))
            smoothed = {f: P[i] for i, f in enumerate(frames)}
        logger.info("%s [hybrid]: %s, %d SfM model(s) placed (%d frames from SfM), %d frames interpolated across "
                    "the largest model's short gaps, %d frames from the hand, %d outliers", seq.seq_id,
                    "RGB-D odometry backbone" if odo is not None else "SfM backbone", len(used), n_sfm, n_interp,
                    n_gap, n_out)
        info = {"backbone": "rgbd-odometry" if odo is not None else "sfm", "models_used": used,
                "models_dropped": dropped,
                "sfm_frames": n_sfm, "hand_frames": n_gap,
                # frames in the largest model's gaps of at most gap_interp_max frames, interpolated across them
                "interpolated_frames": n_interp, "sfm_model_sizes": sfm_info.get("model_sizes", []),
                "sfm_failure": sfm_info.get("failure"), "sfm_features": features_label(sfm_info) if "features" in sfm_info else None,
                "outliers_rejected": n_out, "rgb_cues_run": rgb_cues, "silhouette_check": check,
                "silhouette_refine": refined,
                "odometry": None if odo is None else odo.info,
                "scale": self._scale_info(odo, metric, sims, models, reference, centres, depth_scales, seen_pf)}
        if sources and metric and all(smoothed.get(f) is not None for f in frames):
            tracks_file = sfm_info.get("tracks_file")
            tracks = None
            if tracks_file and (sfm_path.parent / tracks_file).is_file():
                tracks = load_tracks(sfm_path.parent / tracks_file)
            shape = None if odo is not None or seen_pf is None else seen_pf.info.get("hand_shape")
            smoothed, info["joint_ba"] = self._joint_ba(seq, smoothed, sims, tracks, shape, odo, hand_conf, work_dir,
                                                        set(sources))
        return PosesFile(seq.seq_id, self.name, smoothed, metric, settings={"method": self.name, **c.to_dict()}, info=info)

    def _scale_info(self, odo, metric: bool, sims: dict, models: list, reference: dict, centres: list,
                    depth_scales: list, seen_pf) -> dict:
        """Where the poses' metric scale comes from and its estimated relative error (one standard
        deviation): the sensor depth; or the hand, whose size is a prior (``hand_length_m``: an adult's
        mean, :data:`showme.poses.hand.HAND_LENGTH_REL_STD`, unless the user gave the length) combined with
        the error of the hand's own measurement (:data:`showme.poses.hand.HAND_MEASURE_REL_STD`) and the
        spread of the backbone's placement (:func:`depth_ratio_spread`)."""
        if odo is not None:
            return {"source": "sensor depth (the RGB-D odometry)", "rel_std": None}
        if not metric:
            return {"source": None, "rel_std": None}
        k = 0 if 0 in sims else (min(sims) if sims else None)
        if k is not None and depth_scales[k] is not None:
            return {"source": "sensor depth (at the SfM model's points)", "rel_std": None}
        hand_scale = (seen_pf.info.get("hand_scale") if seen_pf is not None else None) or {}
        prior = hand_scale.get("rel_std")
        fit = None
        if k is not None:
            frames = [f for f in models[k] if reference.get(f) is not None]
            fit = depth_ratio_spread(models[k], reference, centres[k], frames)
        parts = [v for v in (prior, HAND_MEASURE_REL_STD, fit) if v is not None]
        return {"source": f"the hand ({hand_scale.get('source', 'the detector')}, "
                          f"{100 * (hand_scale.get('length_m') or 0):.1f} cm)" if hand_scale else "the hand",
                "rel_std": float(np.sqrt(sum(v * v for v in parts))) if parts else None,
                "rel_std_hand_size": prior, "rel_std_measure": HAND_MEASURE_REL_STD, "rel_std_fit": fit,
                "hand_scale": hand_scale or None,
                "model": k}

    def _odometry(self, seq: Sequence, work_dir):
        """The RGB-D odometry, cached in ``work_dir`` (``odometry_<hash>.npz``, keyed by the sequence's
        frames and the mask and odometry settings)."""
        c = self.conf
        cfg = OdometryConfig(**c.odometry)
        key = {"seq": seq.seq_id, "frames": seq.frame_ids, "masks": c.masks, "sleeve": c.sleeve_rgb,
               "odometry": cfg.to_dict(), **sleeve_shades_key(c.sleeve_shades)}
        path = None if work_dir is None else cache_path(work_dir, "odometry", key, ".npz")
        return cached(path, lambda: depth_odometry(seq, c.mask_source(seq), cfg), load_odometry,
                      lambda odo, tmp: save_odometry(tmp, odo), f"{seq.seq_id} odometry cache")

    def _place_models(self, models, reference, centres, depth_scales, backbone_free: bool):
        """Each SfM model's similarity into the ``reference`` track's frame (see the module docstring)."""
        c = self.conf
        placed, used, sims, metric, dropped = {}, [], {}, True, []
        for k, m in enumerate(models):
            if not m:
                continue
            S, frames = robust_model_alignment(m, reference, centres[k], c.outlier_factor, c.min_shared,
                                               depth_scales[k])
            if S is None:
                if k == 0 and backbone_free:  # the largest model is the backbone even when the hand cannot place it
                    S, frames, metric = np.eye(4), [], False
                else:
                    continue
            aligned = apply_alignment_to_poses(m, S)
            rot = [np.rad2deg(geodesic_distance(aligned[f][:3, :3], reference[f][:3, :3])) for f in frames]
            disagreement = float(np.median(rot)) if rot else None
            if k > 0 and (disagreement is None or disagreement > c.max_model_rot_deg):
                continue
            if k == 0 and disagreement is not None and disagreement > c.max_backbone_rot_deg:
                # the largest model turns otherwise than the hand says: a wrong model (a symmetric object's
                # sides folded onto each other, or still background tracked); the other models and the
                # hand take its frames
                logger.warning("hybrid: the largest SfM model (%d frames) disagrees with the hand by %.0f° "
                               "(median): left out", len(m), disagreement)
                dropped.append({"model": k, "frames": len(m), "median_rot_disagreement_deg": disagreement})
                continue
            used.append({"model": k, "frames": len(m), "shared": len(frames),
                         "scale": float(np.cbrt(np.linalg.det(S[:3, :3]))),
                         "median_rot_disagreement_deg": disagreement})
            sims[k] = S
            for f, T in aligned.items():
                placed.setdefault(f, T)
        return placed, used, sims, metric, dropped

    def _masks(self, seq: Sequence, frames: list[str]) -> list:
        src = self.conf.mask_source(seq)
        return [src(f) for f in frames]

    def _silhouette_check(self, seq: Sequence, placed: dict, owner: dict,
                          hand: dict | None = None) -> tuple[dict, dict]:
        """``placed`` without the SfM models and frames whose masks disagree with the visual hull of the
        model's other frames (:func:`showme.poses.silhouette.miss_shares`; a model's own frames, since the
        models' placements by the hand differ by centimetres): a model is dropped when the median share
        of its frames' mask rays that miss the hull is over ``max_model_miss``, a frame when its share
        is over ``max_frame_miss``; models with fewer than ``min_frames`` masked frames are not checked.

        With ``hand`` (the poses that would replace a dropped model's, ``cam_from_obj`` by frame), a model
        over ``max_model_miss`` is kept when the hand's poses of its frames miss their own hull as often or
        more: then the misses are the masks' (estimated masks that overlap the background miss any poses'
        hull; on the bench's drill with the background model's masks the GT poses miss 0.23, SfM's 0.23,
        the hand's 0.27), and the silhouettes do not say that the model is the wrong one.
        Returns the frames kept and what was checked and dropped."""
        c = self.conf
        cfg = SilhouetteConfig(**c.silhouette)
        frames = [f for f in seq.frame_ids if f in placed]
        masks = dict(zip(frames, self._masks(seq, frames)))
        models_dropped, models_kept, frames_dropped, checked, medians, frames_kept = [], [], [], 0, {}, 0
        for k in sorted({owner.get(f) for f in frames} - {None}):
            fs = [f for f in frames if owner.get(f) == k]
            miss = self._miss(seq, fs, placed, masks, cfg)
            ok = np.isfinite(miss)
            if not ok.any():
                continue
            checked += int(ok.sum())
            medians[int(k)] = float(np.median(miss[ok]))
            if medians[int(k)] > c.max_model_miss:
                alt = self._miss(seq, [f for f in fs if hand is not None and hand.get(f) is not None], hand or {},
                                 masks, cfg)
                alt = float(np.median(alt[np.isfinite(alt)])) if np.isfinite(alt).any() else None
                if alt is not None and alt >= medians[int(k)]:
                    models_kept.append({"model": int(k), "frames": len(fs), "median_miss": medians[int(k)],
                                        "hand_median_miss": alt})
                else:
                    models_dropped.append({"model": int(k), "frames": len(fs), "median_miss": medians[int(k)],
                                           "hand_median_miss": alt})
                    frames_dropped += fs
                    continue
            # the model cut where its rotation jumps (a fold, a flip): a piece other than the largest goes
            # when most of its frames miss; the largest keeps its frames that miss (their motion is the
            # model's: the misses are their masks')
            pieces = self._continuous_pieces(fs, [int(f) for f in fs], placed, c.max_frame_jump_deg)
            main = max(range(len(pieces)), key=lambda p: len(pieces[p]))
            for p, piece in enumerate(pieces):
                over = [i for i in piece if np.isfinite(miss[i]) and miss[i] > c.max_frame_miss]
                part = miss[piece][np.isfinite(miss[piece])]
                if p != main and part.size and np.median(part) > c.max_frame_miss:
                    frames_dropped += [fs[i] for i in piece]
                else:
                    frames_kept += len(over)
        gone = set(frames_dropped)
        if gone:
            logger.warning("%s [hybrid]: the silhouettes disagree with %d SfM model(s) and %d frame(s) in all: "
                           "left out", seq.seq_id, len(models_dropped), len(gone))
        return {f: T for f, T in placed.items() if f not in gone}, {
            "frames_checked": checked, "median_miss_by_model": medians, "models_dropped": models_dropped,
            # over max_model_miss, but the hand's poses miss as often: the masks' misses, not the model's
            "models_kept_over_the_hand": models_kept,
            # over max_frame_miss, but turned as their model's neighbours say (within max_frame_jump_deg)
            "frames_kept_by_their_motion": int(frames_kept),
            "frames_dropped": len(gone) - sum(d["frames"] for d in models_dropped)}

    @staticmethod
    def _continuous_pieces(fs: list[str], index: list[int], placed: dict, jump_deg: float) -> list[list[int]]:
        """One model's frames (``fs``, in time order, with frame indices ``index``) cut into the
        pieces (positions into ``fs``) over which its rotation turns continuously: a cut between consecutive
        frames whose relative rotation is over ``jump_deg`` plus three times the model's median rotation per
        frame times the frames between them."""
        if not fs:
            return []
        steps, gaps = consecutive_turns(np.stack([np.asarray(placed[f])[:3, :3] for f in fs]), index)
        rate = float(np.median(steps / gaps)) if len(steps) else 0.0
        pieces = [[0]]
        for i in range(1, len(fs)):
            if steps[i - 1] > jump_deg + 3.0 * rate * gaps[i - 1]:
                pieces.append([])
            pieces[-1].append(i)
        return pieces

    @staticmethod
    def _miss(seq: Sequence, fs: list[str], poses: dict, masks: dict, cfg: SilhouetteConfig) -> np.ndarray:
        """:func:`miss_shares` of frames ``fs`` at ``poses`` against their own hull (NaN where not checked)."""
        if not fs:
            return np.zeros(0)
        return miss_shares(np.stack([np.asarray(poses[f]) for f in fs]), np.stack([seq.intrinsics(f).K for f in fs]),
                           [masks[f] for f in fs], cfg)

    @staticmethod
    def _hand_in(reference: dict, hand: dict) -> dict:
        """The hand track moved into the reference track's frame (a rigid fit on the frames both have)."""
        from showme.geometry.trajectory import align_trajectory

        ref = {f: T for f, T in reference.items() if T is not None}
        if not ref:
            return hand
        al = align_trajectory({f: T for f, T in hand.items() if T is not None and f in ref}, ref, with_scale=False)
        return apply_alignment_to_poses(hand, al.matrix)

    @staticmethod
    def _interpolate_short_gaps(out: dict, frames: list[str], have: list[str], max_gap: int) -> int:
        """Each frame of ``out`` in a gap of at most ``max_gap`` frames between two frames of ``have`` (the
        backbone model's) takes the pose interpolated between the gap's two ends (rotation along the
        geodesic, translation linearly), whatever it had; returns how many."""
        index = {f: i for i, f in enumerate(frames)}
        ends = sorted(index[f] for f in have)
        n = 0
        for a, b in zip(ends[:-1], ends[1:]):
            if 1 <= b - a - 1 <= max_gap:
                Pa, Pb = out[frames[a]], out[frames[b]]
                for i in range(a + 1, b):
                    out[frames[i]] = _interp_correction(Pa, Pb, (i - a) / (b - a))
                    n += 1
        return n

    @staticmethod
    def _fill_gaps(out: dict, hand: dict, frames: list[str]) -> int:
        """Frames of ``out`` still ``None`` take the hand's motion, anchored to ``out`` at both ends of
        the gap (module docstring, step 3); returns how many."""
        have = [i for i, f in enumerate(frames) if out[f] is not None]
        anchors = {i: out[frames[i]] for i in have}
        n_gap = 0
        for i, f in enumerate(frames):
            if out[f] is not None or hand.get(f) is None:
                continue
            before = [j for j in have if j < i and hand.get(frames[j]) is not None]
            after = [j for j in have if j > i and hand.get(frames[j]) is not None]
            corr = [(j, anchors[j] @ np.linalg.inv(hand[frames[j]])) for j in (before[-1:] + after[:1])]
            if not corr:
                out[f] = hand[f]
            elif len(corr) == 1:
                out[f] = corr[0][1] @ hand[f]
            else:
                (a, Ea), (b, Eb) = corr
                out[f] = _interp_correction(Ea, Eb, (i - a) / (b - a)) @ hand[f]
            n_gap += 1
        return n_gap

    def _joint_ba(self, seq: Sequence, poses: dict, sims: dict, tracks: list | None, shape, odo,
                  hand_conf: dict, work_dir, sources: set) -> tuple[dict, dict]:
        """:func:`joint_bundle_adjust` over every frame: the placed models' points, the hand keypoints
        and, with depth, the odometry's links and loop closures."""
        from showme.poses.hand import DetectionSettings, detect_sequence

        frames = seq.frame_ids
        index = {f: i for i, f in enumerate(frames)}
        conf = JointBAConfig(**self.conf.ba)
        sf, sp, suv, pts = [], [], [], []
        n_pts = 0
        for k, S in sorted(sims.items()):
            if tracks is None or k >= len(tracks) or "sfm" not in sources:
                continue
            tr = tracks[k]
            n = min(len(tr["xyz"]), conf.max_points_per_model)
            keep = (tr["obs_point"] < n) & np.isin(tr["obs_frame"], list(index))
            sf.append(np.array([index[f] for f in tr["obs_frame"][keep]], int))
            sp.append(tr["obs_point"][keep] + n_pts)
            suv.append(tr["obs_uv"][keep])
            pts.append(tr["xyz"][:n] @ S[:3, :3].T + S[:3, 3])
            n_pts += n
        Ks = np.stack([seq.intrinsics(f).K for f in frames])
        P0 = np.stack([poses[f] for f in frames])
        hand_uv = np.full((len(frames), 21, 2), np.nan)
        if "hand" in sources:
            dets = detect_sequence(seq, DetectionSettings.from_dict(hand_conf), work_dir)
            for i, f in enumerate(frames):
                if dets.get(f) is not None and dets[f]["score"] >= conf.min_hand_score:
                    hand_uv[i] = dets[f]["px"]
        if "hand" in sources:
            shape = triangulate_keypoints(P0, hand_uv, Ks) if shape is None else np.asarray(shape)
        if shape is None or "hand" not in sources:  # (too few detections to place the keypoints)
            shape, hand_uv = np.zeros((21, 3)), np.full_like(hand_uv, np.nan)
        li, lj, lM = [], [], []
        if odo is not None and "odometry" in sources:
            for f, link in odo.links.items():
                if link is not None and link[0] != f:
                    li.append(index[link[0]]), lj.append(index[f]), lM.append(link[1])
            for a, b, M, _ in odo.loops:
                li.append(index[a]), lj.append(index[b]), lM.append(M)
        obs = Observations(np.concatenate(sf) if sf else np.zeros(0, int),
                           np.concatenate(sp) if sp else np.zeros(0, int),
                           np.concatenate(suv) if suv else np.zeros((0, 2)),
                           np.concatenate(pts) if pts else np.zeros((0, 3)), hand_uv, shape, Ks,
                           np.array(li, int), np.array(lj, int), np.stack(lM) if lM else np.zeros((0, 4, 4)))
        refined, _, info = joint_bundle_adjust(P0, obs, conf)
        return {f: refined[i] for i, f in enumerate(frames)}, info
