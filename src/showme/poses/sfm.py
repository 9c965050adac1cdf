"""``sfm``: COLMAP structure-from-motion (pycolmap, CPU SIFT) on the hand-object pixels.

- images are contrast-normalised (CLAHE on the lightness) so that dark, low-contrast frames still
  give features; SIFT runs only inside the hand-object masks (pycolmap's ``mask_path``), dilated a
  little (``band_filter``: the dilation's band keeps only its pixels that move); with masks from the static-background model (``static_filter: auto``; ``true`` forces it),
  only the mask pixels that move are kept (:mod:`showme.masks.moving`): static background inside an
  estimated mask would pull the poses towards the camera's own (null) motion;
  ``contour_erode_px`` erodes the masks first (off by default): a keypoint on the occluding contour is
  no fixed point of the surface (measured in docs/benchmarks.md);
- COLMAP runs on one thread (``num_threads: 1``): with several, its RANSAC and mapper change their
  models from run to run, by up to 30-48 points of relative pose quality under ``hybrid-rgb`` on the
  bench (docs/benchmarks.md); on one, two runs give the same poses. SIFT's extraction runs on all cores
  (the features are the same; the image ids are renumbered to a one-thread run's,
  :func:`~showme.poses.features.colmap_db.renumber_images`);
- one shared pinhole camera with the known intrinsics, fixed (one camera per frame when the sequence
  has per-frame intrinsics);
- ``features``: COLMAP's SIFT (``sift``) or a learned backend (:mod:`showme.poses.features`);
  ``auto`` (the default) is SIFT on a video and ALIKED + LightGlue on a static multi-camera scene
  (:func:`sfm_features`). A learned backend's keypoints (inside the undilated masks) and matches (at most ``max_matches_per_pair`` a pair) go into
  COLMAP's database; a pair counts when COLMAP's verification finds ``verify_min_inliers`` inliers
  within ``verify_max_error_px`` making ``verify_min_inlier_ratio`` of its matches: between distant
  frames a learned matcher's mutual nearest neighbours are mostly wrong, and at 4 px a fundamental
  matrix fits most of them;
- ``tracks``: optical-flow point tracks through the video (:mod:`showme.poses.features.tracks`) added
  to the database's keypoints and matches, every pair verified again (``on``; ``auto``: only when the
  features alone register under :data:`AUTO_TRACKS_SHARE` of the frames, the mapper then run again);
- exhaustive matching for short sequences (up to ``exhaustive_max_frames``), else sequential matching
  with ``overlap`` neighbours (plus quadratic overlap) and loop pairs: frames further apart whose
  orientations from the hand (``hand-fixed``, cached beside the poses file) agree within
  ``loop_max_rot_deg`` (``loop_prior: hand``), every such pair (``loop_pairs: -1``) or the ``N`` a
  frame that look most alike by a bag of words built from the sequence's own descriptors
  (:mod:`showme.poses.features.retrieval`; COLMAP's vocabulary-tree loop detection needs a file from
  the internet). By appearance alone (``loop_prior: none``, or every pair) the sides of a symmetric
  object pair up: matched exhaustively, the textured can's 300 frames made one model 178° off;
- ``all_pairs_fallback`` (SIFT, sequential matching): when the largest model registers under
  :data:`AUTO_TRACKS_SHARE` of the frames, every other pair is matched too (on a copy of the database)
  and the mapper runs again; that model wins when it registers more frames and its rotations agree
  with the hand's within ``fold_max_rot_deg`` (a symmetric object's sides matched across fold the
  model onto itself, which the hand's gate on the loop pairs otherwise keeps out);
- incremental mapping with several models allowed (``mapper: incremental``, the default), or
  COLMAP's global mapper (GLOMAP: rotation averaging, then positions; ``global``), or the global
  one when the incremental one leaves frames out (``both``); the largest model wins; frames it does
  not register are ``null``; a last robust bundle adjustment of every model (``robust_ba_px``);
- ``merge_models``: a later model that shares frames with the largest is placed into it by the 3-D points
  both triangulated from the shared frames' keypoints (:mod:`showme.poses.model_merge`; COLMAP starts a
  new model where it cannot extend the current one, and the new one may register some of its frames);
- ``register_left_out``: each frame the merged model still lacks registered against its 3-D points by
  its verified matches to the frames it has, kept when enough pairs agree and its rotation does not jump
  from its neighbours' in time (:mod:`showme.poses.frame_register`; a frame whose matched points went
  into another of COLMAP's models stays out of both);
- ``silhouette_refine`` (``auto``: with hand-object masks, when the largest model, merged, registers at
  least ``silhouette_min_share`` of the frames): the largest model's poses corrected so that every frame's mask
  rays meet the visual hull of the other frames (:func:`showme.poses.silhouette.refine_by_coherence`).
  A texture-poor object's keypoints follow its shading, which slides over the surface as it turns under
  a light fixed to the camera, and bend the model by a few degrees that the tracks allow; the masks do
  not slide (on the bench: the bleach cleanser 60.9% -> 92.6% @(5cm & 10°), docs/benchmarks.md). Masks
  that the refined poses still do not make agree (``silhouette.max_end_misfit``: the background model's
  on a user's video) are too rough to refine with: the poses are left as mapped.
  The scale is unknown (``metric_scale: false``); the other models are kept
  in the poses file's ``info`` (for the hybrid method).
A failed reconstruction (no model) is a poses file with every frame ``null`` and the reason in
``info.failure``, not an exception.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, ClassVar, Literal

import numpy as np

from showme.data.poses_file import PosesFile
from showme.data.sequence import Sequence
from showme.errors import ShowmeError
from showme.geometry.rotations import geodesic_distance, robust_rotation_offset
from showme.geometry.transforms import make_transform
from showme.log import logger, progress
from showme.outputs import write_text
from showme.poses.ba_covariance import focal_std
from showme.poses.base import PoseMethod, register
from showme.poses.model_merge import model_poses
from showme.poses.features.backends import build as build_backend
from showme.poses.features.backends import BACKENDS, get_backend
from showme.masks import MaskSettings, sleeve_shades_key
from showme.masks.moving import moving_mask
from showme.settings import setting
from showme.threads import BackgroundCall

#: the feature backend of ``sfm`` unless told otherwise (:data:`showme.poses.features.backends.BACKENDS`,
#: or ``auto``: :func:`sfm_features`)
DEFAULT_FEATURES = "auto"
#: ``auto``'s backend on a video (many frames, small steps between them) and on a static multi-camera scene
VIDEO_FEATURES = "sift"
RIG_FEATURES = "aliked+lightglue"


#: SIFT's settings for dark, low-contrast real images (the Robovision scenes; preset ``real-dark``): more
#: and weaker features, stronger contrast normalisation, looser initialisation
REAL_DARK_CONF = {"features": "sift", "masks": "none", "max_num_features": 8192, "peak_threshold": 0.002,
                  "clahe_clip": 4.0, "init_min_num_inliers": 50, "abs_pose_min_num_inliers": 15}
#: the mapper's thresholds for an imported video (preset ``video``, what ``showme run`` uses): at most 300
#: frames spread over it, so the steps between frames are larger than at 30 fps and an image shares fewer
#: inliers with the model (on the 60-frame test video COLMAP's defaults, 100 / 30, broke it into three
#: models of 19, 19 and 13 frames)
VIDEO_SFM = {"init_min_num_inliers": 50, "abs_pose_min_num_inliers": 15}


def eroded_mask(mask: np.ndarray, px: int) -> np.ndarray:
    """``HxW`` uint8 0/1: the pixels of ``mask`` at least ``px`` pixels inside its edge (a disc of radius
    ``px`` eroded away; ``px`` 0: the mask as it is). A keypoint on the occluding contour is no fixed point
    of the surface: it slides over the surface as the object turns (``contour_erode_px``)."""
    import cv2

    mask = np.asarray(mask, bool).astype(np.uint8)
    if px <= 0:
        return mask
    # the frame's own edge is no contour: OpenCV's default border leaves it alone
    return cv2.erode(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * px + 1,) * 2))


def dilated_mask(mask: np.ndarray, kernel: np.ndarray, grey: np.ndarray | None = None,
                 t: int | None = None) -> np.ndarray:
    """``HxW`` uint8 0/1: ``mask`` dilated by ``kernel``; with ``grey`` (``T x H x W`` uint8 frames) and
    ``t`` (the frame's index), the band the dilation adds keeps only its pixels that move
    (:func:`showme.masks.moving.moving_mask`), the mask itself is kept whole."""
    import cv2

    mask = np.asarray(mask, bool)
    grown = cv2.dilate(mask.astype(np.uint8), kernel) > 0
    if t is not None and grey is not None:
        grown = mask | moving_mask(grey, t, grown & ~mask)
    return grown.astype(np.uint8)


def _unpacked(packed: tuple[np.ndarray, tuple[int, int]] | None) -> np.ndarray | None:
    """``HxW`` bool mask from ``(np.packbits(mask), (H, W))``, or ``None``."""
    if packed is None:
        return None
    bits, shape = packed
    return np.unpackbits(bits, count=shape[0] * shape[1]).reshape(shape).astype(bool)


def robust_adjustment(rec, scale_px: float, refine_focal: bool, num_threads: int) -> None:
    """One bundle adjustment of the COLMAP reconstruction ``rec`` (in place) with a Cauchy loss of scale
    ``scale_px`` pixels on the reprojection errors, the principal point and distortion held (the focal
    length too unless ``refine_focal``)."""
    pycolmap = _import_pycolmap()
    opts = pycolmap.BundleAdjustmentOptions()
    opts.refine_focal_length = bool(refine_focal)
    opts.refine_principal_point = False
    opts.refine_extra_params = False
    opts.print_summary = False
    opts.ceres.loss_function_type = pycolmap.LossFunctionType.CAUCHY
    opts.ceres.loss_function_scale = float(scale_px)
    opts.ceres.solver_options.num_threads = num_threads
    pycolmap.bundle_adjustment(rec, opts)


def is_static_rig(seq: Sequence) -> bool:
    """Whether ``seq`` is a static multi-camera scene (per-frame intrinsics, and neither masks, depth nor a
    ``seg/`` folder): a few calibrated views around a still object, not a video of a hand turning it."""
    return (seq.has_per_frame_intrinsics and not seq.has_masks and not seq.has_depth
            and not (seq.path / "seg").is_dir())


def sfm_mask_source(seq: Sequence, masks: str) -> str:
    """The mask source ``sfm`` uses: ``auto`` on a static multi-camera scene (:func:`is_static_rig`) is
    ``none``, since nothing moves there to segment; otherwise the source asked for
    (:class:`~showme.masks.MaskSource` resolves ``auto``)."""
    if masks == "auto" and is_static_rig(seq):
        return "none"
    return masks


def sfm_features(seq: Sequence, features: str) -> str:
    """The feature backend ``sfm`` uses: ``auto`` is :data:`RIG_FEATURES` on a static multi-camera scene
    (wide baselines between a few views, where SIFT's matches do not chain) and :data:`VIDEO_FEATURES`
    on a video; otherwise the backend asked for."""
    if features != "auto":
        return features
    return RIG_FEATURES if is_static_rig(seq) else VIDEO_FEATURES


#: the silhouette refinement's settings over :class:`~showme.poses.silhouette.SilhouetteConfig`'s: two thirds
#: of the rays, samples and carving frames a step (a third of the time; on the bleach cleanser 92.6% @(5cm & 10°)
#: against 88.7% with the check's settings), and the refined poses kept only when they bring the misfit under
#: 0.04 (the bench's own masks: 0.0001-0.028 after it; `bench_run.py`'s video with the background model's masks:
#: 0.36 -> 0.31, and refined there its rotation error went from 2.48° to 4.07°; the power drill's background
#: masks with the sleeve's shades removed, a fifth of the drill cut away with the sleeve's colour: 0.56 -> 0.062,
#: corrections of 11° median that took its sfm to 15.6% @(5cm & 10°), 100% unrefined; docs/benchmarks.md,
#: 2026-12-24)
SFM_SILHOUETTE = {"rays_per_view": 64, "samples": 32, "carving_views": 32, "max_end_misfit": 0.04}
#: unless ``silhouette.iterations`` is set, the refinement takes enough steps for each frame's rays to be drawn
#: this many times on average (from 291 frames on: SilhouetteConfig's 400 steps, its cap), and at least
#: :data:`SILHOUETTE_MIN_ITERATIONS`
SILHOUETTE_DRAWS_PER_FRAME = 11.0
SILHOUETTE_MIN_ITERATIONS = 100


#: ``tracks: auto`` adds the point tracks when the features alone register fewer than this share of the frames;
#: ``all_pairs_fallback`` matches every pair when the sequential and loop pairs register fewer
AUTO_TRACKS_SHARE = 0.95


#: median absolute Laplacian (grey levels, after the contrast normalisation) of a frame with ordinary
#: texture: the synthetic bench frames measure 14-17 on the hand-object, the dark real Robovision scenes 3.5-3.8
REFERENCE_TEXTURE = 12.0


def texture_strength(rgb: np.ndarray, mask: np.ndarray | None = None) -> float:
    """The median absolute Laplacian of the grey levels of ``rgb`` (``HxWx3`` uint8) on ``mask`` (``HxW``
    bool; ``None``: every pixel): how strong the image's local contrast is, what SIFT's DoG peaks scale with."""
    import cv2

    lap = np.abs(cv2.Laplacian(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), cv2.CV_32F))
    vals = lap[mask] if mask is not None and mask.any() else lap.ravel()
    return float(np.median(vals))


def contrast_factor(strength: float, floor: float = 0.6) -> float:
    """How much the SIFT and mapper thresholds are lowered for an image of ``strength``
    (:func:`texture_strength`): ``strength / REFERENCE_TEXTURE`` within ``[floor, 1]``."""
    return float(np.clip(strength / REFERENCE_TEXTURE, floor, 1.0))


def normalise_contrast(rgb: np.ndarray, clip: float = 3.0) -> np.ndarray:
    """CLAHE on the lightness channel (``HxWx3`` uint8 in and out)."""
    import cv2

    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB)
    lab[..., 0] = cv2.createCLAHE(clipLimit=clip, tileGridSize=(8, 8)).apply(lab[..., 0])
    return cv2.cvtColor(lab, cv2.COLOR_LAB2RGB)


def _database_descriptors(db: Path, names: list[str]) -> list[np.ndarray]:
    """The descriptors COLMAP's extraction wrote into ``db`` for each of ``names`` (``N x 128`` uint8 for
    SIFT; an image not in the database gives an empty array)."""
    pycolmap = _import_pycolmap()
    database = pycolmap.Database.open(str(db))
    try:
        ids = {image.name: image.image_id for image in database.read_all_images()}
        return [np.asarray(database.read_descriptors(ids[n]).data) if n in ids else np.zeros((0, 128), np.uint8)
                for n in names]
    finally:
        database.close()


def _import_pycolmap():
    try:
        import pycolmap
    except ImportError as e:
        raise ShowmeError(f"pycolmap is not installed ({e})", None, "run scripts/setup.sh (pycolmap==4.2.1)") from None
    try:  # COLMAP's per-image INFO lines would drown showme's own progress: keep warnings and errors
        pycolmap.logging.minloglevel = int(pycolmap.logging.WARNING)
    except (AttributeError, TypeError, ValueError):
        pass
    return pycolmap


def model_tracks(rec, max_points: int = 4000, min_track: int = 3) -> dict:
    """A model's 3-D points and their observations as arrays, for a later joint bundle adjustment.

    Keeps the ``max_points`` points with the longest tracks (at least ``min_track`` observations).
    Returns ``{"xyz": Px3 (model units), "obs_frame": O (frame ids, str), "obs_point": O (index into
    xyz), "obs_uv": Ox2 (pixels)}``.
    """
    items = [(pid, p) for pid, p in rec.points3D.items() if p.track.length() >= min_track]
    items.sort(key=lambda kv: -kv[1].track.length())
    items = items[:max_points]
    xyz = np.array([p.xyz for _, p in items], float).reshape(-1, 3)
    frames, point, uv = [], [], []
    for k, (_, p) in enumerate(items):
        for el in p.track.elements:
            image = rec.images[el.image_id]
            frames.append(Path(image.name).stem)
            point.append(k)
            uv.append(image.points2D[el.point2D_idx].xy)
    return {"xyz": xyz, "obs_frame": np.array(frames, dtype=str), "obs_point": np.array(point, np.int32),
            "obs_uv": np.array(uv, float).reshape(-1, 2)}


def save_tracks(path: Path, tracks: list[dict]) -> None:
    """Every model's :func:`model_tracks` in one ``.npz`` (keys ``m<k>_<name>``, models in the poses
    file's order: the largest first)."""
    np.savez_compressed(path, num_models=len(tracks),
                        **{f"m{k}_{name}": v for k, t in enumerate(tracks) for name, v in t.items()})


def load_tracks(path: Path) -> list[dict]:
    """The inverse of :func:`save_tracks`."""
    with np.load(path) as z:
        return [{name: z[f"m{k}_{name}"] for name in ("xyz", "obs_frame", "obs_point", "obs_uv")}
                for k in range(int(z["num_models"]))]


def depth_scale(seq: Sequence, rec, step: int = 3, max_points: int = 400) -> float | None:
    """Metres per model unit: the median, over the observations of the model's 3-D points in every
    ``step``-th registered frame, of the sensor depth at the keypoint over the point's depth in the
    model's camera frame. ``None`` when too few observations have a depth."""
    ratios = []
    images = sorted(rec.images.values(), key=lambda im: im.name)
    for image in images[::step]:
        if not image.has_pose:
            continue
        d = seq.depth(Path(image.name).stem)
        if d is None:
            continue
        M = np.asarray(image.cam_from_world().matrix())
        obs = [p for p in image.points2D if p.has_point3D()][:max_points]
        for p in obs:
            z = float(M[2, :3] @ np.asarray(rec.points3D[p.point3D_id].xyz) + M[2, 3])
            u, v = int(round(p.xy[0])), int(round(p.xy[1]))
            if z > 1e-9 and 0 <= v < d.shape[0] and 0 <= u < d.shape[1] and d[v, u] > 0:
                ratios.append(d[v, u] / z)
    return float(np.median(ratios)) if len(ratios) >= 20 else None


@dataclass(frozen=True)
class SfmSettings(MaskSettings):
    owner: ClassVar[str] = "sfm"
    normalise: bool = setting(True, "CLAHE on the lightness before the features")
    max_num_features: int = setting(4096, "features per frame at most")
    peak_threshold: float = setting(0.0033, "SIFT's peak threshold (scaled by each image's contrast)")
    mask_dilate_px: int = setting(7, "dilation of SIFT's masks, pixels (learned backends use the mask itself)")
    contour_erode_px: int = setting(0, "the mask eroded by this many pixels before the features (then SIFT's "
                                       "dilation): a keypoint on the occluding contour is no fixed surface point")
    band_filter: bool = setting(False, "the dilation's band keeps only the pixels that move (the still background "
                                 "beside the object is left out; measured: better on the sphere, worse on the "
                                 "texture-poor can)")
    exhaustive_max_frames: int = setting(60, "exhaustive matching up to this many frames, else sequential")
    overlap: int = setting(12, "sequential matching: neighbours each side (plus quadratic overlap)")
    loop_pairs: int = setting(-1, "beyond exhaustive_max_frames, loop pairs further apart than the overlap: -1 (the "
                              "default) every pair that loop_prior allows; N > 0 the N a frame that look most "
                              "alike among them (retrieval over the sequence's own descriptors); 0 none")
    loop_prior: Literal["hand", "none"] = setting(
        "hand", "loop pairs only between frames whose rough orientations from the hand (hand-fixed) agree within "
        "loop_max_rot_deg (none: by appearance alone; a symmetric object then gets false loops)")
    loop_max_rot_deg: float = setting(60.0, "loop_prior hand: largest rotation between a loop pair's frames by the "
                                            "hand, degrees (its own rotations are 10-30° off)")
    hand: Literal["auto", "right", "left"] = setting("auto", "which hand holds the object (loop_prior hand)")
    min_model_size: int = setting(3, "frames of the smallest model kept")
    num_threads: int = setting(1, "COLMAP's threads, SIFT's extraction apart (all cores; the same features): 1, the "
                                  "same models on every run; -1, all cores, faster, but the models change from run "
                                  "to run")
    seed: int = setting(0, "random seed of COLMAP and of the match subsets")
    clahe_clip: float = setting(3.0, "CLAHE clip limit")
    domain_size_pooling: bool = setting(False, "SIFT's domain-size pooling")
    estimate_affine_shape: bool = setting(False, "SIFT's affine shape estimation")
    guided_matching: bool = setting(False, "COLMAP's guided matching")
    init_min_num_inliers: int = setting(100, "inliers of the initial pair (scaled by the contrast)")
    abs_pose_min_num_inliers: int = setting(30, "inliers to register a frame (scaled by the contrast)")
    min_num_matches: int = setting(15, "matches of a pair that the mapper uses")
    refine_focal: bool = setting(False, "bundle adjustment refines the focal length (guessed intrinsics)")
    mapper: Literal["incremental", "global", "both"] = setting(
        "incremental", "COLMAP's incremental mapper, the global one (GLOMAP), or the global one where the "
        "incremental one leaves frames out")
    static_filter: Literal["auto", True, False] = setting(
        "auto", "keep only the mask pixels that move (auto: with masks from the background model)")
    features: str = setting(DEFAULT_FEATURES, "feature backend: auto (" + VIDEO_FEATURES + " on a video, "
                            + RIG_FEATURES + " on a static multi-camera scene), " + ", ".join(BACKENDS))
    extractor: dict = setting({}, "the learned extractor's settings over the backend's")
    matcher: dict = setting({}, "the learned matcher's settings over the backend's")
    verify_max_error_px: float = setting(2.0, "learned backends: epipolar error of an inlier, pixels")
    verify_min_inliers: int = setting(30, "learned backends: inliers of a verified pair")
    verify_min_inlier_ratio: float = setting(0.5, "learned backends: inliers over matches of a verified pair (0-1)")
    max_matches_per_pair: int = setting(200, "learned backends: matches written per pair (a seeded subset; 0: all)")
    contrast_adapt: bool = setting(True, "scale the thresholds with each image's contrast")
    tracks: Literal["auto", "on", "off"] = setting(
        "off", "optical-flow point tracks added to the feature matches (auto: on a video when the features "
        "alone register under 95% of the frames; never on a static multi-camera scene)")
    tracker: dict = setting({}, "the point tracker's settings over its defaults (showme.poses.features.tracks)")
    all_pairs_fallback: bool = setting(
        True, "SIFT, sequential matching: when the largest model registers under 95% of the frames, every other "
        "pair is matched too and the mapper runs again; its model wins when it registers more frames and turns "
        "as the hand does (fold_max_rot_deg)")
    robust_ba_px: float = setting(
        0.5, "a last bundle adjustment of every model with a Cauchy loss of this scale, pixels (0: none): "
        "COLMAP's global adjustments use squared errors, which a few wrong observations bend")
    silhouette_refine: Literal["auto", "on", "off"] = setting(
        "auto", "the largest model's poses refined for silhouette coherence with the hand-object masks "
        "(showme.poses.silhouette: every frame's mask rays meet the visual hull of the others; auto: with "
        "masks, when the model registers at least silhouette_min_share of the frames): the features of a "
        "texture-poor object follow its shading, which slides over the surface, and bend the model")
    silhouette_min_share: float = setting(0.5, "silhouette_refine auto: the least share of the frames (0-1) the "
                                               "largest model registers, after the merge (the hull needs views "
                                               "from around the object; the bench's cube merged to 257 of 300 "
                                               "frames is refined, its sphere at 128 is not)")
    silhouette_passes: int = setting(2, "passes of the silhouette refinement, each from the poses the last one "
                                        "kept (a second one took the bench's bleach cleanser 92.6 -> 99.3%)")
    silhouette: dict = setting(dict(SFM_SILHOUETTE), "settings of the silhouette refinement over SilhouetteConfig's "
                               "(showme.poses.silhouette)")
    merge_models: bool = setting(
        True, "a later model that shares frames with the largest placed into it by their shared 3-D points "
        "(showme.poses.model_merge; COLMAP starts a new model where it cannot extend the current one, and the "
        "new one may register some of the same frames)")
    merge: dict = setting({}, "settings of the model merge over MergeConfig's (showme.poses.model_merge)")
    register_left_out: bool = setting(
        True, "the frames the merged model lacks registered against its 3-D points by their verified matches, "
        "a rotation that jumps from its neighbours' in time refused (showme.poses.frame_register; a frame whose "
        "matched points went into another of COLMAP's models stays out of both)")
    register: dict = setting({}, "settings of that registration over RegisterConfig's "
                                 "(showme.poses.frame_register)")
    fold_max_rot_deg: float = setting(
        40.0, "all_pairs_fallback: the largest model from every pair is kept only when its rotations agree with "
        "the hand's within this (median, degrees; with loop_prior hand): a symmetric object's sides matched "
        "across fold the model onto itself")

    def check(self) -> None:
        if self.features not in BACKENDS and self.features != "auto":
            self.fail("features", "one of auto, " + ", ".join(BACKENDS), f"e.g. --set features={DEFAULT_FEATURES}")
        if self.silhouette_passes < 1:
            self.fail("silhouette_passes", "1 or more", "e.g. --set silhouette_passes=2 (silhouette_refine=off: none)")
        if not 0.0 <= self.silhouette_min_share <= 1.0:
            self.fail("silhouette_min_share", "within 0-1", "e.g. --set silhouette_min_share=0.5")
        from showme.poses.silhouette import SilhouetteConfig

        self.check_config("silhouette", SilhouetteConfig)
        from showme.poses.model_merge import MergeConfig

        self.check_config("merge", MergeConfig)
        from showme.poses.frame_register import RegisterConfig

        self.check_config("register", RegisterConfig)
        if not 0.0 <= self.verify_min_inlier_ratio <= 1.0:
            self.fail("verify_min_inlier_ratio", "within 0-1", "e.g. --set verify_min_inlier_ratio=0.5")
        if self.max_matches_per_pair < 0:
            self.fail("max_matches_per_pair", "0 or more", "e.g. --set max_matches_per_pair=200 (0: all)")
        if self.loop_pairs < -1 or (self.loop_pairs == -1 and self.loop_prior == "none"):
            self.fail("loop_pairs", "0 or more, or -1 (every pair the hand's orientations allow, with loop_prior hand)",
                      "e.g. --set loop_pairs=20 (or raise exhaustive_max_frames to match every pair)")
        from showme.poses.features.tracks import TrackSettings

        TrackSettings.from_dict(self.tracker)  # unknown keys, wrong types and gaps under 2: one-line errors


@register
class StructureFromMotion(PoseMethod):
    name = "sfm"
    summary = "COLMAP structure-from-motion on the hand-object pixels (SIFT or a learned backend); scale unknown"
    metric_scale = False
    Settings = SfmSettings
    presets = {"real-dark": REAL_DARK_CONF, "video": VIDEO_SFM}

    def estimate(self, seq: Sequence, work_dir=None) -> PosesFile:
        import cv2

        pycolmap = _import_pycolmap()
        c = self.conf
        backend = get_backend(sfm_features(seq, c.features))
        # the extractor and matcher settings are checked here, before any frame is prepared
        components = None if backend.name == "sift" else build_backend(backend, c.extractor, c.matcher)
        work = Path(work_dir or ".") / f"sfm_{seq.seq_id}"
        if work.exists():
            shutil.rmtree(work)
        img_dir, mask_dir = work / "images", work / "masks"
        img_dir.mkdir(parents=True)
        mask_dir.mkdir()
        masks = c.mask_source(seq, sfm_mask_source(seq, c.masks))
        # SIFT's masks are dilated (its keypoints need the silhouette's edge); a learned backend keeps
        # the keypoints on the hand-object itself: one on the band around it sits on the static background
        dilate_px = c.mask_dilate_px if backend.name == "sift" else 0
        kernel = np.ones((2 * dilate_px + 1,) * 2, np.uint8)
        static_filter = c.static_filter
        if static_filter == "auto":  # estimated masks from the static-background model cover some background
            static_filter = masks.source == "background"
        # the band that the dilation adds around the mask is partly still background: its keypoints do not
        # move with the object and pull the poses towards the camera's own (null) motion (on the bench's
        # sphere they made the largest model turn the wrong way); band_filter keeps only the band's pixels
        # that move. Off by default: it also drops the silhouette-edge keypoints a texture-poor object lives
        # on (docs/benchmarks.md, 2026-12-17: hybrid-rgb on the uniform can 27.4% -> 7.3%)
        band_filter = c.band_filter and dilate_px > 0
        grey = None
        if (static_filter or band_filter) and masks.source != "none":
            grey = np.stack([cv2.cvtColor(seq.rgb(f), cv2.COLOR_RGB2GRAY) for f in seq.frame_ids])
        use_tracks = c.tracks == "on"
        # auto: on a video (not a static multi-camera scene), the tracks are added when the features alone
        # register under AUTO_TRACKS_SHARE of the frames
        fallback_tracks = c.tracks == "auto" and not is_static_rig(seq)
        if (use_tracks or fallback_tracks) and masks.source == "none":
            # over the whole frame they would follow the still background
            if use_tracks:
                logger.warning("%s [sfm]: point tracks need hand-object masks (masks: none): left out", seq.seq_id)
            use_tracks = fallback_tracks = False
        names, factors, track_grey, track_masks = [], [], [], []
        # the hand-object masks as the source gives them, bit-packed, for the silhouette refinement after the
        # mapping (a background model's mask costs a GrabCut a frame: computed once)
        keep_masks = c.silhouette_refine != "off" and masks.source != "none"
        packed_masks: dict[str, tuple[np.ndarray, tuple[int, int]]] = {}
        timings = {}
        t0 = time.perf_counter()
        for i, fid in enumerate(progress(seq.frame_ids, f"preparing {seq.seq_id} for SfM")):
            rgb = seq.rgb(fid)
            if c.normalise:
                rgb = normalise_contrast(rgb, c.clahe_clip)
            name = f"{fid}.png"
            cv2.imwrite(str(img_dir / name), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            m = masks(fid)
            if m is not None and keep_masks:
                packed_masks[fid] = (np.packbits(np.asarray(m, bool)), m.shape)
            if m is not None and static_filter:
                m = moving_mask(grey, i, m)
            if use_tracks or fallback_tracks:
                track_grey.append(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
                track_masks.append(None if m is None else m.astype(bool))
            if m is not None:
                m = eroded_mask(m, c.contour_erode_px)
                m = dilated_mask(m, kernel, grey, i if band_filter else None) * np.uint8(255)
                cv2.imwrite(str(mask_dir / f"{name}.png"), m)
            factors.append(contrast_factor(texture_strength(rgb, None if m is None else m > 0))
                           if c.contrast_adapt else 1.0)
            names.append(name)
        # dark, low-contrast frames (a dim room, machine-vision cameras): SIFT's peak threshold and the
        # mapper's inlier counts lowered with the local contrast, and twice the features, as the settings
        # these need (see REAL_DARK_CONF); the mapper follows the median frame
        seq_factor = float(np.median(factors)) if factors else 1.0
        timings["prepare_s"] = time.perf_counter() - t0
        db = work / "database.db"
        if backend.name == "sift":
            pairing = self._sift_database(seq, db, img_dir, mask_dir, names, dict(zip(names, factors)),
                                          masks.source != "none", timings, work_dir)
        else:
            pairing = self._learned_database(seq, backend, components, db, img_dir, mask_dir, names, work_dir,
                                             masks.source, timings)
        if use_tracks:
            pairing = self._add_tracks(seq, db, names, track_grey, track_masks, backend.name == "sift", pairing,
                                       work, timings)
        t0 = time.perf_counter()
        recs, pairing_used = self._map(seq, db, img_dir, work / "models", len(names), seq_factor, pairing)
        timings["mapping_s"] = time.perf_counter() - t0
        largest = max((r.num_reg_images() for r in recs.values()), default=0)
        all_pairs = None
        if (c.all_pairs_fallback and backend.name == "sift" and len(names) > c.exhaustive_max_frames
                and largest < AUTO_TRACKS_SHARE * len(names)):
            # the sequential and loop pairs left frames out (a texture-poor object whose sides come back
            # further apart than the hand's gate lets pairs through): every pair, on a copy of the database
            all_pairs = self._all_pairs(seq, db, img_dir, work, names, seq_factor, pairing, largest, work_dir,
                                        timings)
            if all_pairs is not None:
                db, recs, pairing_used = all_pairs
                largest = max((r.num_reg_images() for r in recs.values()), default=0)
        if fallback_tracks and largest < AUTO_TRACKS_SHARE * len(names):
            # auto: the descriptors left frames out (a texture-poor object), so the point tracks are added
            # and the mapper runs again; the model that registers more frames wins
            logger.info("%s [sfm]: %d/%d frames registered from the features alone: adding point tracks",
                        seq.seq_id, largest, len(names))
            pairing_tracks = self._add_tracks(seq, db, names, track_grey, track_masks, backend.name == "sift",
                                              pairing, work, timings)
            t0 = time.perf_counter()
            recs2, pairing2 = self._map(seq, db, img_dir, work / "models_tracks", len(names), seq_factor,
                                        pairing_tracks)
            timings["mapping_tracks_s"] = time.perf_counter() - t0
            if max((r.num_reg_images() for r in recs2.values()), default=0) > largest:
                recs, pairing_used, use_tracks = recs2, pairing2, True
        pairing = pairing_used
        del track_grey, track_masks
        if c.robust_ba_px > 0 and recs:
            t0 = time.perf_counter()
            for rec in recs.values():
                robust_adjustment(rec, c.robust_ba_px, c.refine_focal, c.num_threads)
            timings["robust_ba_s"] = time.perf_counter() - t0
        # the models, largest first (a stable sort: ties keep COLMAP's order)
        recs = sorted((r for r in (recs or {}).values() if r.num_reg_images() > 0), key=lambda r: r.num_reg_images(),
                      reverse=True)
        merged = None
        if c.merge_models and len(recs) > 1:
            # a later model that shares frames with the largest (COLMAP started it where it could not extend
            # the first) placed into the largest's frame by their shared 3-D points, then refined as one below
            t0 = time.perf_counter()
            merged = self._merged(seq, recs)
            timings["merge_s"] = time.perf_counter() - t0
        registered = None
        if c.register_left_out and recs:
            t0 = time.perf_counter()
            merged, registered = self._left_out_registered(seq, db, recs, merged)
            timings["register_s"] = time.perf_counter() - t0
        models, centres, depth_scales, cameras, focal_stds, tracks = [], [], [], [], [], []
        for i, rec in enumerate(recs):
            if merged is not None and i in merged["models"][1:]:
                continue  # inside the largest model now
            pts = np.array([p.xyz for p in rec.points3D.values()]) if len(rec.points3D) else np.zeros((0, 3))
            models.append(merged["poses"] if merged is not None and i == 0 else model_poses(rec))
            centres.append(np.median(pts, axis=0).tolist() if len(pts) else None)
            depth_scales.append(depth_scale(seq, rec) if seq.has_depth else None)
            cameras.append([list(map(float, cam.params)) for cam in rec.cameras.values()])
            focal_stds.append([focal_std(rec, cid) for cid in rec.cameras.keys()] if c.refine_focal else None)
            tracks.append(model_tracks(rec))
        save_tracks(work / "tracks.npz", tracks)
        refined = None
        if models and self._refines_by_silhouettes(masks.source, len(models[0]), len(names)):
            t0 = time.perf_counter()
            models[0], refined = self._silhouette_refined(seq, models[0], lambda f: _unpacked(packed_masks.get(f)))
            timings["silhouette_refine_s"] = time.perf_counter() - t0
        info = {"pairing": pairing, "num_models": len(models), "model_sizes": [len(m) for m in models],
                "object_centres": centres,  # median of each model's 3-D points (hand-object pixels only)
                "depth_scales": depth_scales,  # metres per model unit, from the sensor depth (None without depth)
                "cameras": cameras,  # per model: the PINHOLE params fx, fy, cx, cy of each camera after mapping
                # with refine_focal, per model: each camera's (sigma_fx, sigma_fy) in pixels from the
                # bundle adjustment (showme.poses.ba_covariance; None where it cannot be estimated)
                "focal_std": focal_stds,
                "tracks_file": f"{work.name}/tracks.npz",  # beside the poses file: points and observations
                "other_models": [{f: T.tolist() for f, T in m.items()} for m in models[1:]],
                "features": backend.name, "point_tracks": use_tracks, "mask_source": masks.source,
                "all_pairs": all_pairs is not None,  # the model came from matching every pair (all_pairs_fallback)
                # the later models placed into the largest (merge_models): sizes, shared frames, point pairs
                "merged_models": None if merged is None else merged["tried"],
                # the frames the merged model lacked, registered against its points (register_left_out)
                "left_out_registered": registered,
                "contrast_factor": round(seq_factor, 3),  # the thresholds' scale (1: ordinary contrast)
                # the largest model's silhouette refinement (misfit before / after, corrections), or None
                "silhouette_refine": refined,
                "timings": {k: round(v, 2) for k, v in timings.items()}}  # seconds per step
        if not models:
            info["failure"] = "no model: too few features or matches (texture-less object, or bad masks)"
            logger.warning("%s [sfm]: %s", seq.seq_id, info["failure"])
            best = {}
        else:
            best = models[0]
            logger.info("%s [sfm]: %d model(s), the largest registers %d/%d frames", seq.seq_id, len(models),
                        len(best), len(names))
        return PosesFile(seq.seq_id, self.name, {f: best.get(f) for f in seq.frame_ids}, False,
                         settings={"method": self.name, **c.to_dict(), "mask_source": masks.source}, info=info)

    def _merged(self, seq: Sequence, recs: list) -> dict | None:
        """The models of ``recs`` (largest first) that :func:`showme.poses.model_merge.merge_into_largest` places
        into the first: ``poses`` (frame id -> ``cam_from_obj``, the first model's units), ``models`` (the indices
        merged, 0 first), ``tried`` (one entry per model that shares a frame with it) and ``members`` (the
        merged models as (reconstruction, ``base_from_member``)); ``None`` when none is placed."""
        from showme.poses.model_merge import MergeConfig, merge_into_largest

        poses, used, tried, members = merge_into_largest(recs, MergeConfig(**self.conf.merge))
        tried = [t for t in tried if t["shared_frames"] > 0]
        if len(used) < 2:
            return None
        logger.info("%s [sfm]: %d model(s) placed into the largest, which now registers %d frames", seq.seq_id,
                    len(used) - 1, len(poses))
        return {"poses": poses, "models": used, "tried": tried, "members": members}

    def _left_out_registered(self, seq: Sequence, db: Path, recs: list, merged: dict | None
                             ) -> tuple[dict | None, dict]:
        """``merged`` (:meth:`_merged`'s, or ``None`` for the largest of ``recs`` alone) with the frames it lacks
        registered against its points (:func:`showme.poses.frame_register.register_left_out_frames`, the
        verified matches of the database ``db``), and what that registration did."""
        from showme.poses.frame_register import RegisterConfig, register_left_out_frames

        if merged is None:
            merged = {"poses": model_poses(recs[0]), "models": [0], "tried": None, "members": [(recs[0], np.eye(4))]}
        added, info = register_left_out_frames(db, merged["members"], merged["poses"], list(seq.frame_ids),
                                               RegisterConfig(**self.conf.register))
        info.pop("settings", None)
        if not added:
            return (merged if merged["tried"] is not None else None), info
        logger.info("%s [sfm]: %d left-out frame(s) registered against the largest model's points", seq.seq_id,
                    len(added))
        return {**merged, "poses": {**merged["poses"], **added}}, info

    def _refines_by_silhouettes(self, mask_source: str, registered: int, num_frames: int) -> bool:
        """Whether the largest model (``registered`` of ``num_frames`` frames) is refined for silhouette
        coherence (``silhouette_refine``)."""
        c = self.conf
        if c.silhouette_refine == "off" or mask_source == "none":
            return False
        return c.silhouette_refine == "on" or registered >= c.silhouette_min_share * num_frames

    def _silhouette_refined(self, seq: Sequence, model: dict, masks: Callable[[str], np.ndarray | None]
                            ) -> tuple[dict, dict]:
        """``model`` (frame -> ``cam_from_obj``, the model's units) with every pose corrected so that the
        frames' hand-object masks (``masks``: frame -> ``HxW`` bool or ``None``) agree
        (:func:`showme.poses.silhouette.refine_by_coherence`), and what the refinement did."""
        from showme.poses.silhouette import SilhouetteConfig, refine_by_coherence

        frames = [f for f in seq.frame_ids if f in model]
        cfg = SilhouetteConfig(**self.conf.silhouette)
        if "iterations" not in self.conf.silhouette:
            # each step draws rays from views_per_step frames: a short video needs fewer steps for every
            # frame to be drawn as often as a 300-frame one is in 400
            need = int(np.ceil(SILHOUETTE_DRAWS_PER_FRAME * len(frames) / cfg.views_per_step))
            cfg.iterations = min(cfg.iterations, max(SILHOUETTE_MIN_ITERATIONS, need))
        start = np.stack([model[f] for f in frames])
        Ks, frame_masks = np.stack([seq.intrinsics(f).K for f in frames]), [masks(f) for f in frames]
        # passes: each starts again from the poses the last one kept (the object's extent measured anew, the
        # step size high again); one pass of 400 steps leaves part of a bend in (on the bench a second pass
        # took the bleach cleanser 92.6 -> 99.3%, a pass of twice the steps 98.0%)
        P, passes = start, []
        for _ in range(self.conf.silhouette_passes):
            refined, info = refine_by_coherence(P, Ks, frame_masks, cfg)
            passes.append(info)
            if not info.get("kept"):
                break
            P = refined
        info = {k: v for k, v in passes[0].items() if k not in ("settings", "median_correction_deg",
                                                                "max_correction_deg")}
        kept = [i for i in passes if i.get("kept")]
        info.update(kept=bool(kept), passes=len(kept))
        if kept:
            info["misfit_after"] = kept[-1]["misfit_after"]
            info.pop("skipped", None)
            rot = np.degrees(geodesic_distance(start[:, :3, :3], P[:, :3, :3]))
            info.update(median_correction_deg=float(np.median(rot)), max_correction_deg=float(rot.max()))
        logger.info("%s [sfm]: silhouette refinement of %d frames: %s", seq.seq_id, len(frames),
                    f"kept ({len(kept)} pass(es))" if kept else info.get("skipped", "not kept"))
        return {f: make_transform(P[i][:3, :3], P[i][:3, 3]) for i, f in enumerate(frames)}, info

    def _map(self, seq: Sequence, db: Path, img_dir: Path, models_dir: Path, num_frames: int, seq_factor: float,
             pairing: str) -> tuple[dict, str]:
        """COLMAP's mapper (incremental, global, or both) over the verified pairs of ``db``: its models by id,
        and the pairing label (with the global mapper named when its model won)."""
        pycolmap = _import_pycolmap()
        c = self.conf
        opts = pycolmap.IncrementalPipelineOptions()
        # refine_focal: the intrinsics are a guess (a user's video): bundle adjustment refines the focal length
        opts.ba_refine_focal_length = bool(c.refine_focal)
        opts.ba_refine_principal_point = False
        opts.ba_refine_extra_params = False
        opts.multiple_models = True
        opts.min_model_size = c.min_model_size
        opts.num_threads = c.num_threads
        opts.random_seed = c.seed
        opts.min_num_matches = c.min_num_matches
        opts.mapper.init_min_num_inliers = max(15, int(round(c.init_min_num_inliers * seq_factor)))
        opts.mapper.abs_pose_min_num_inliers = max(10, int(round(c.abs_pose_min_num_inliers * seq_factor)))
        recs = {}
        if c.mapper in ("incremental", "both"):
            logger.info("%s: incremental mapping of %d frames (%s matching)", seq.seq_id, num_frames, pairing)
            recs = dict(pycolmap.incremental_mapping(db, img_dir, models_dir, opts) or {})
        if c.mapper == "global" or (c.mapper == "both" and max((r.num_reg_images() for r in recs.values()),
                                                                     default=0) < num_frames):
            # global SfM (GLOMAP: rotation averaging, then positions): it needs no chain of three-view
            # tracks from one image to the next, which a ring of widely spaced cameras does not have
            gopts = pycolmap.GlobalPipelineOptions()
            gopts.num_threads = c.num_threads
            gopts.random_seed = c.seed
            gopts.min_num_matches = c.min_num_matches
            gopts.mapper.bundle_adjustment.refine_focal_length = bool(c.refine_focal)
            gopts.mapper.bundle_adjustment.refine_extra_params = False
            gopts.mapper.global_positioning.use_gpu = False
            gopts.mapper.bundle_adjustment.ceres.use_gpu = False
            logger.info("%s: global mapping of %d frames", seq.seq_id, num_frames)
            grecs = pycolmap.global_mapping(db, img_dir, models_dir.with_name(models_dir.name + "_global"), gopts) or {}
            best_inc = max((r.num_reg_images() for r in recs.values()), default=0)
            best_glob = max((r.num_reg_images() for r in grecs.values()), default=0)
            if best_glob > best_inc:
                recs = dict(grecs)
                pairing += ", global mapper"
        return recs, pairing

    def _all_pairs(self, seq: Sequence, db: Path, img_dir: Path, work: Path, names: list[str], seq_factor: float,
                   pairing: str, registered: int, work_dir, timings: dict):
        """``all_pairs_fallback``: every pair SIFT-matched on a copy of ``db`` (``database_all.db``; the pairs
        already there kept) and the mapper run on it. Returns ``(db, models, pairing)`` of the copy when its
        largest model registers more than ``registered`` frames and agrees with the hand's rotations
        (:meth:`_fold_disagreement`), else ``None``. Its seconds go to ``timings`` (``all_pairs_*``)."""
        pycolmap = _import_pycolmap()
        c = self.conf
        logger.info("%s [sfm]: %d/%d frames registered from the sequential and loop pairs: matching every pair",
                    seq.seq_id, registered, len(names))
        t0 = time.perf_counter()
        db_all = work / "database_all.db"
        shutil.copyfile(db, db_all)
        pycolmap.match_exhaustive(db_all, matching_options=self._sift_matching(), device=pycolmap.Device.cpu)
        timings["all_pairs_match_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        recs, label = self._map(seq, db_all, img_dir, work / "models_all", len(names), seq_factor,
                                pairing + ", every pair")
        timings["all_pairs_mapping_s"] = time.perf_counter() - t0
        best = max(recs.values(), key=lambda r: r.num_reg_images(), default=None)
        if best is None or best.num_reg_images() <= registered:
            logger.info("%s [sfm]: every pair registers %d frames: the first model kept", seq.seq_id,
                        0 if best is None else best.num_reg_images())
            return None
        disagreement = self._fold_disagreement(seq, names, best, work_dir)
        if disagreement is not None and disagreement > c.fold_max_rot_deg:
            logger.info("%s [sfm]: every pair's model (%d frames) turns otherwise than the hand (%.0f°, median): "
                        "the first model kept", seq.seq_id, best.num_reg_images(), disagreement)
            return None
        logger.info("%s [sfm]: every pair's model registers %d frames (hand disagreement %s)", seq.seq_id,
                    best.num_reg_images(), "unknown" if disagreement is None else f"{disagreement:.1f}°")
        return db_all, recs, label

    def _sift_matching(self):
        """COLMAP's SIFT matching options of every SIFT match ``sfm`` makes: on the CPU, ``num_threads``,
        ``guided_matching``."""
        match = _import_pycolmap().FeatureMatchingOptions()
        match.use_gpu = False
        match.num_threads = self.conf.num_threads
        match.guided_matching = self.conf.guided_matching
        return match

    def _fold_disagreement(self, seq: Sequence, names: list[str], rec, work_dir) -> float | None:
        """The median angle (degrees) between a model's camera rotations, turned into the hand's frame by
        their robust mean offset, and the hand's (``hand-fixed``, as the loop pairs use it); ``None``
        without the hand's gate (``loop_prior: none``) or with fewer than 4 frames both have."""
        hand = self._hand_rotations(seq, names, work_dir)
        if hand is None:
            return None
        model = {f: T[:3, :3] for f, T in model_poses(rec).items()}
        both = [(model[n[:-4]], h) for n, h in zip(names, hand) if h is not None and n[:-4] in model]
        if len(both) < 4:
            return None
        _, kept, dev = robust_rotation_offset(np.stack([m for m, _ in both]), np.stack([h for _, h in both]))
        return float(np.median(dev[kept]))

    def _hand_fixed(self, seq: Sequence, work_dir) -> PosesFile:
        """``hand-fixed``'s poses of ``seq``, cached in ``work_dir`` as ``poses_hand-fixed.json``."""
        from showme.poses.run import estimate_poses

        c = self.conf
        hand_file = None if work_dir is None else Path(work_dir) / "poses_hand-fixed.json"
        return estimate_poses(seq, "hand-fixed", hand_file,
                              {**c.mask_settings(), "hand": c.hand})[0]

    def _start_hand_rotations(self, seq: Sequence, work_dir) -> None:
        """Start :meth:`_hand_rotations`' detection on a thread of its own (:class:`BackgroundCall`) when the
        loop pairs will want it (``loop_prior: hand``, ``loop_pairs`` not 0); :meth:`_hand_rotations` waits
        for it. The detections do not depend on the thread they run on."""
        c = self.conf
        memo = self.__dict__.setdefault("_hand_memo", {})
        if c.loop_prior == "hand" and c.loop_pairs != 0 and seq.seq_id not in memo:
            memo[seq.seq_id] = BackgroundCall(self._hand_fixed, seq, work_dir, name=f"hand-{seq.seq_id}")

    def _hand_rotations(self, seq: Sequence, names: list[str], work_dir) -> list | None:
        """Each frame's rotation (3x3, ``cam_from_obj``) from ``hand-fixed`` (``None`` where the hand was not
        seen), cached in ``work_dir`` as ``poses_hand-fixed.json``; ``None`` with ``loop_prior: none``."""
        c = self.conf
        if c.loop_prior != "hand":
            return None
        memo = self.__dict__.setdefault("_hand_memo", {})  # without work_dir, one detection per sequence
        if seq.seq_id not in memo:
            memo[seq.seq_id] = self._hand_fixed(seq, work_dir)
        if isinstance(memo[seq.seq_id], BackgroundCall):  # started by _start_hand_rotations
            memo[seq.seq_id] = memo[seq.seq_id].result()
        hand = memo[seq.seq_id]
        return [None if hand.poses.get(n[:-4]) is None else np.asarray(hand.poses[n[:-4]])[:3, :3] for n in names]

    def _add_tracks(self, seq: Sequence, db: Path, names: list[str], grey: list[np.ndarray],
                    masks: list[np.ndarray | None], sift: bool, pairing: str, work: Path, timings: dict) -> str:
        """Optical-flow point tracks (:mod:`showme.poses.features.tracks`) through the prepared frames,
        their matches added to the database's for every pair :func:`image_pairs` makes, then every pair
        verified again; returns the pairing label with the tracks named. The tracks are saved as
        ``work/point_tracks.npz``."""
        from showme.poses.features.colmap_db import add_tracks, image_pairs, verify
        from showme.poses.features.tracks import TrackSettings, track_frames

        c = self.conf
        t0 = time.perf_counter()
        tracks = track_frames(grey, masks, TrackSettings.from_dict(c.tracker))
        tracks.save(work / "point_tracks.npz")
        timings["track_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        pairs = image_pairs(len(names), c.exhaustive_max_frames, c.overlap)
        gained = add_tracks(db, names, tracks, pairs, min_matches=c.verify_min_inliers)
        # the descriptor matches of COLMAP's SIFT are judged as COLMAP's own matcher judges them (4 px, 15
        # inliers); the learned route's with its stricter thresholds
        if sift:
            verified = verify(db, 4.0, 15, num_threads=c.num_threads, seed=c.seed)
        else:
            verified = verify(db, c.verify_max_error_px, c.verify_min_inliers, num_threads=c.num_threads,
                              seed=c.seed, min_inlier_ratio=c.verify_min_inlier_ratio)
        timings["track_verify_s"] = time.perf_counter() - t0
        counts = [len(k) for k in tracks.keypoints]
        logger.info("%s [sfm]: %d point tracks, %d points per frame (median), %d pairs gained matches, %d verified",
                    seq.seq_id, tracks.num_tracks, int(np.median(counts)) if counts else 0, gained, verified)
        return pairing + ", point tracks"

    def _sift_database(self, seq: Sequence, db: Path, img_dir: Path, mask_dir: Path, names: list[str],
                       factors: dict[str, float], use_masks: bool, timings: dict, work_dir=None) -> str:
        """COLMAP's SIFT extraction and matching into ``db``, each image's thresholds scaled by its
        ``factors[name]`` (:func:`contrast_factor`); returns the pairing used."""
        from showme.poses.features.colmap_db import pairing_label, renumber_images

        pycolmap = _import_pycolmap()
        c = self.conf
        sift = pycolmap.SiftExtractionOptions()
        sift.domain_size_pooling = c.domain_size_pooling
        sift.estimate_affine_shape = c.estimate_affine_shape
        ext = pycolmap.FeatureExtractionOptions()
        ext.sift = sift
        # all cores: each image's features do not depend on the threads, and the image ids, which do (and
        # which the mapper's choices follow), are made a one-thread run's below
        ext.num_threads = -1
        ext.use_gpu = False
        per_frame = seq.has_per_frame_intrinsics
        groups = [[n] for n in names] if per_frame else [names]
        t0 = time.perf_counter()
        for group in groups:
            # the threshold of the group's median frame (per frame when each frame has its own camera)
            factor = float(np.median([factors[n] for n in group]))
            sift.peak_threshold = c.peak_threshold * factor
            sift.max_num_features = c.max_num_features * (2 if factor < 1.0 else 1)
            ext.sift = sift
            intr = seq.intrinsics(group[0][:-4])
            reader = pycolmap.ImageReaderOptions()
            reader.camera_model = "PINHOLE"
            reader.camera_params = f"{intr.fx},{intr.fy},{intr.cx},{intr.cy}"
            if use_masks:
                reader.mask_path = str(mask_dir)
            pycolmap.extract_features(db, img_dir, image_names=group,
                                      camera_mode=pycolmap.CameraMode.PER_IMAGE if per_frame
                                      else pycolmap.CameraMode.SINGLE,
                                      reader_options=reader, extraction_options=ext, device=pycolmap.Device.cpu)
        if not per_frame:  # one call over every frame (per frame, each call writes one image: in order)
            renumber_images(db, names)
        timings["extract_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        match = self._sift_matching()
        if len(names) <= c.exhaustive_max_frames:
            pycolmap.match_exhaustive(db, matching_options=match, device=pycolmap.Device.cpu)
        else:
            pair = pycolmap.SequentialPairingOptions()
            pair.overlap = c.overlap
            pair.quadratic_overlap = True
            pair.loop_detection = False
            # the hand's rotations for the loop pairs' gate are detected on the second core while COLMAP
            # matches the sequential pairs on one (pycolmap releases Python's lock while it matches)
            self._start_hand_rotations(seq, work_dir)
            pycolmap.match_sequential(db, matching_options=match, pairing_options=pair, device=pycolmap.Device.cpu)
            loops = self._loop_pairs(seq, names, lambda: _database_descriptors(db, names), work_dir, timings)
            if loops:
                pair_file = db.with_name("loop_pairs.txt")
                write_text(pair_file, "".join(f"{names[i]} {names[j]}\n" for i, j in loops))
                imported = pycolmap.ImportedPairingOptions()
                imported.match_list_path = pair_file
                pycolmap.match_image_pairs(db, matching_options=match, pairing_options=imported,
                                           device=pycolmap.Device.cpu)
            if c.loop_pairs:
                logger.info("%s [sfm]: %d loop pairs", seq.seq_id, len(loops))
        timings["match_s"] = time.perf_counter() - t0 - timings.get("loop_prior_s", 0.0)  # the hand apart
        return pairing_label(len(names), c.exhaustive_max_frames, c.overlap, c.loop_pairs, c.loop_prior)

    def _loop_pairs(self, seq: Sequence, names: list[str], descriptors: Callable[[], list[np.ndarray]],
                    work_dir, timings: dict) -> list[tuple[int, int]]:
        """Pairs beyond the sequential ones (:mod:`showme.poses.features.retrieval`) between frames whose
        hand orientations agree (``loop_prior: hand``; the ``hand-fixed`` poses, cached in ``work_dir``
        as ``poses_hand-fixed.json``; the seconds spent waiting for it, when it ran beside the sequential
        matching, in ``timings["loop_prior_s"]``); none for a sequence short
        enough to be matched exhaustively. ``descriptors()`` gives each frame's descriptors: called only
        when the pairs are ranked by appearance (``loop_pairs > 0``)."""
        from showme.poses.features.retrieval import allowed_pairs, loop_pairs, orientation_agrees

        c = self.conf
        if len(names) <= c.exhaustive_max_frames or c.loop_pairs == 0:
            return []
        allowed = None
        if c.loop_prior == "hand":
            t0 = time.perf_counter()
            allowed = orientation_agrees(self._hand_rotations(seq, names, work_dir), c.loop_max_rot_deg)
            timings["loop_prior_s"] = time.perf_counter() - t0
        if c.loop_pairs < 0:  # every pair the hand's gate allows (the settings check asks for the gate)
            return allowed_pairs(allowed, c.overlap)
        return loop_pairs(descriptors(), c.loop_pairs, min_gap=c.overlap, allowed=allowed, seed=c.seed)

    def _learned_database(self, seq: Sequence, backend, components, db: Path, img_dir: Path, mask_dir: Path,
                          names: list[str], work_dir, mask_source: str, timings: dict) -> str:
        """The backend's features and matches (cached beside the work folder) written into ``db`` and
        verified by COLMAP; returns the pairing used."""
        from showme.poses.features.colmap_db import capped_matches, image_pairs, pairing_label, verify, write_database
        from showme.poses.features.run import extract_features, match_features

        c = self.conf
        extractor, matcher = components
        cache = Path(work_dir or ".") / f"features_{seq.seq_id}"
        key = {"images": {k: getattr(c, k) for k in ("normalise", "clahe_clip", "mask_dilate_px", "static_filter",
                                                     "masks", "sleeve_rgb")}, "mask_source": mask_source,
               **sleeve_shades_key(c.sleeve_shades)}
        t0 = time.perf_counter()
        feats = extract_features(extractor, img_dir, mask_dir if mask_source != "none" else None, names, cache, key,
                                 c.max_num_features)
        timings["extract_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        pairs = image_pairs(len(names), c.exhaustive_max_frames, c.overlap)
        pairs = sorted(set(pairs) | set(self._loop_pairs(seq, names, lambda: [f.descriptors for f in feats],
                                                          work_dir, timings)))
        matches = match_features(matcher, feats, names, pairs, cache, extractor)
        timings["match_s"] = time.perf_counter() - t0 - timings.get("loop_prior_s", 0.0)  # the hand apart
        t0 = time.perf_counter()
        fids = [n[:-4] for n in names]
        write_database(db, names, [seq.intrinsics(f) for f in fids], feats,
                       capped_matches(matches, c.max_matches_per_pair, c.seed),
                       shared_camera=not seq.has_per_frame_intrinsics, min_matches=c.verify_min_inliers)
        verified = verify(db, c.verify_max_error_px, c.verify_min_inliers, num_threads=c.num_threads,
                          seed=c.seed, min_inlier_ratio=c.verify_min_inlier_ratio)
        timings["verify_s"] = time.perf_counter() - t0
        logger.info("%s [sfm %s]: %d keypoints per frame (median), %d pairs matched, %d verified", seq.seq_id,
                    backend.name, int(np.median([len(f) for f in feats])) if feats else 0, len(pairs), verified)
        return f"{pairing_label(len(names), c.exhaustive_max_frames, c.overlap, c.loop_pairs, c.loop_prior)}, {backend.name}"
