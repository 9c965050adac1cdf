"""Hand-keypoint routes to the rigid transforms (metric scale): ``hand``, ``hand-median``,
``hand-fixed``, ``hand-smooth``.

All start from the MediaPipe detections of every frame (2-D keypoints and hand-centred 3-D
keypoints), run on a crop around the hand-object mask, cached per sequence and settings.

- ``hand``: PnP (warm-started from the previous frame) places each frame's 3-D keypoints in the
  camera; a rigid Procrustes (scale 1) of a reference frame's camera keypoints onto each frame's
  gives that frame's transform. The reference is the medoid frame (the one that fits the others
  best); the object frame is its camera frame.
- ``hand-median``: the same after a median filter over a sliding window of 5 frames on the 2-D and
  3-D keypoint sequences.
- ``hand-fixed``: one hand shape for the whole sequence (the grasp is rigid): the per-joint median
  of every frame's 3-D keypoints after aligning them to the first; each frame's transform is the
  PnP of that shape on its 2-D keypoints. The object frame is the shape's.
- ``hand-smooth``: ``hand-fixed`` followed by a robust smoother on SE(3) (outliers against a
  sliding median rejected, then Gaussian-weighted averaging of rotations and translations, gaps
  filled by interpolation).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np

from showme.data.joints_file import JointsFile
from showme.data.poses_file import PosesFile
from showme.data.sequence import Sequence
from showme.evaluate.hand import hand_length
from showme.geometry.pnp import solve_pnp
from showme.geometry.procrustes import umeyama
from showme.geometry.transforms import make_transform, transform_points
from showme.log import logger, progress
from showme.poses.base import PoseMethod, register
from showme.poses.detector import HandDetector, mask_roi
from showme.masks import MaskSettings, sleeve_shades_key
from showme.reuse import cache_path, cached
from showme.poses.smoothing import smooth_poses
from showme.settings import setting

#: an adult's mean hand length (the anthropometric one: the wrist crease to the tip of the middle finger,
#: the hand flat), metres: surveys give about 19.0-19.3 cm for men and 17.3-17.6 cm for women, each with
#: a standard deviation near 1 cm, so about 18.3 cm with both together
HAND_LENGTH_M = 0.183
#: the relative standard deviation of an adult's hand length about :data:`HAND_LENGTH_M` (men and women
#: together): the uncertainty of any metric scale taken from a hand of unknown size
HAND_LENGTH_REL_STD = 0.07
#: the relative error (one standard deviation) of the hand's own measurement of a model's metric scale, with
#: the person's true hand length given: the detector's keypoints, scaled to that length, placed against the
#: model (``hybrid``'s placement). Its keypoint proportions, not the person's, set the depth it finds: over
#: the 11 bench sequences whose SfM model is right, the root mean square of the log error is 0.060 with the
#: sequences' own masks and 0.072 with the background model's (``benchmarks/bench_scale.py --hybrid
#: poses_hybrid-rgb_hand_length_m-person.json``, docs/benchmarks.md, 2026-12-24), whatever the placement's
#: own spread says (0.02-0.2)
HAND_MEASURE_REL_STD = 0.07


@dataclass(frozen=True)
class DetectionSettings(MaskSettings):
    """What the keypoint detector runs on (shared by every hand method and the hybrid's hand cues); the
    masks place its crop."""

    owner: ClassVar[str] = "hand"
    hand: Literal["auto", "right", "left"] = setting("auto", "which hand holds the object")
    video: bool = setting(True, "MediaPipe's video mode (tracks the hand from frame to frame)")
    crop_size: int = setting(256, "side of the square crop around the mask, pixels")
    hand_length_m: float = setting(
        HAND_LENGTH_M, "the person's hand length (wrist to the middle fingertip), metres: the detector's 3-D "
        "keypoints are scaled to it, one factor for the sequence, and with them every metric scale taken from "
        "the hand. MediaPipe's own metric hand measures 14.2-17.4 cm on the bench whatever the hand (its true "
        "15.1-21.4 cm; correlation 0.37 over the 12 bench sequences); the default is an adult's mean (0: the "
        "detector's)")

    def detection(self) -> dict:
        """The detector's settings alone (the key of its cache; the hand length scales its output after it;
        ``sleeve_shades`` only when on: :func:`~showme.masks.sleeve_shades_key`)."""
        return {**{f.name: getattr(self, f.name) for f in fields(DetectionSettings)
                   if f.name not in ("hand_length_m", "sleeve_shades")}, **sleeve_shades_key(self.sleeve_shades)}


def scaled_to_hand_length(dets: dict[str, dict | None], frames: list[str], length_m: float) -> tuple[dict, dict]:
    """``dets`` with every frame's 3-D keypoints times one factor, so that the sequence's hand shape
    (:func:`fixed_shape`) measures ``length_m`` (:func:`hand_length`); ``length_m`` 0 leaves them. Returns
    the detections and what was done: the detector's length, the factor, the length used and its
    relative uncertainty (:data:`HAND_LENGTH_REL_STD` for the default, 0 for a length the user gave)."""
    shape = fixed_shape(dets, frames)
    detector = None if shape is None else hand_length(shape)
    if not length_m or not detector:
        return dets, {"source": "the detector's metric hand", "detector_length_m": detector, "factor": 1.0,
                      "length_m": detector, "rel_std": None}
    factor = float(length_m) / detector
    out = {f: (None if d is None else {**d, "world": np.asarray(d["world"]) * factor}) for f, d in dets.items()}
    default = abs(length_m - HAND_LENGTH_M) < 1e-12
    return out, {"source": "an adult's mean hand length" if default else "the hand length given",
                 "detector_length_m": detector, "factor": factor, "length_m": float(length_m),
                 "rel_std": HAND_LENGTH_REL_STD if default else 0.0}


@dataclass(frozen=True)
class MedianSettings(DetectionSettings):
    window: int = setting(5, "frames of the sliding median over the keypoints")


@dataclass(frozen=True)
class SmoothSettings(DetectionSettings):
    sigma_frames: float = setting(2.0, "Gaussian width of the SE(3) smoother, frames")
    window: int = setting(9, "frames of the sliding median that finds outliers")
    outlier_deg: float = setting(20.0, "rotation away from the sliding median that makes a frame an outlier, degrees")
    outlier_m: float = setting(0.05, "translation away from it that makes a frame an outlier, metres")


def detect_sequence(seq: Sequence, conf: DetectionSettings, work_dir: Path | None = None) -> dict[str, dict | None]:
    """Per frame: ``{"px": 21x2, "world": 21x3, "score": float}`` or ``None``; cached in ``work_dir``."""
    key = {"seq": seq.seq_id, "frames": seq.frame_ids, **conf.detection()}
    path = None if work_dir is None else cache_path(work_dir, "detections", key, ".json")

    def compute() -> dict[str, dict | None]:
        masks = conf.mask_source(seq)
        out: dict[str, dict | None] = {}
        hand = None if conf.hand == "auto" else conf.hand
        with HandDetector(video=conf.video, hand=hand) as det:
            for fid in progress(seq.frame_ids, f"detecting hand keypoints in {seq.seq_id}"):
                m = masks(fid)
                roi = mask_roi(m) if m is not None else None
                d = det.detect(seq.rgb(fid), roi=roi, crop_size=conf.crop_size)
                out[fid] = None if d is None else {"px": d.keypoints_px, "world": d.keypoints_world, "score": d.score}
        return out

    def load(p: Path) -> dict[str, dict | None]:
        data = json.loads(p.read_text())
        return {f: (None if d is None else {"px": np.asarray(d["px"]), "world": np.asarray(d["world"]),
                                             "score": d["score"]}) for f, d in data.items()}

    def save(dets: dict, p: Path) -> None:
        p.write_text(json.dumps({f: (None if d is None else {"px": np.asarray(d["px"]).tolist(),
                                                              "world": np.asarray(d["world"]).tolist(),
                                                              "score": d["score"]}) for f, d in dets.items()}))

    return cached(path, compute, load, save, "hand detections")


def median_filter_keypoints(dets: dict[str, dict | None], frames: list[str], window: int = 5) -> dict:
    """Sliding-window (``window`` frames, centred) median of the 2-D and 3-D keypoints; frames without
    a detection stay without one and are left out of their neighbours' windows."""
    out = {}
    half = window // 2
    for i, f in enumerate(frames):
        if dets.get(f) is None:
            out[f] = None
            continue
        near = [dets[g] for g in frames[max(0, i - half):i + half + 1] if dets.get(g) is not None]
        out[f] = {"px": np.median([d["px"] for d in near], axis=0),
                  "world": np.median([d["world"] for d in near], axis=0), "score": dets[f]["score"]}
    return out


def pnp_track(dets: dict, frames: list[str], K_of, points_of) -> dict[str, np.ndarray | None]:
    """Per frame, the ``cam_from_obj`` that projects ``points_of(detection)`` (21x3) onto the detection's
    2-D keypoints: PnP warm-started from the previous frame, restarted from scratch when that fails or
    puts the hand behind the camera; ``None`` without a detection or a solution."""
    out, prev = {}, None
    for f in frames:
        d = dets.get(f)
        if d is None:
            out[f] = None
            continue
        X = points_of(d)
        T = solve_pnp(X, d["px"], K_of(f), init_cam_from_obj=prev)
        if T is None or T[2, 3] <= 0:
            T = solve_pnp(X, d["px"], K_of(f))
        out[f] = T if T is not None and T[2, 3] > 0 else None
        prev = out[f] if out[f] is not None else prev
    return out


def camera_keypoints(dets: dict, frames: list[str], K_of) -> dict[str, np.ndarray | None]:
    """Each frame's 3-D keypoints placed in the camera by PnP (warm-started from the previous frame)."""
    poses = pnp_track(dets, frames, K_of, lambda d: d["world"])
    return {f: (None if T is None else transform_points(T, dets[f]["world"])) for f, T in poses.items()}


def procrustes_track(keypoints: dict[str, np.ndarray | None], frames: list[str],
                     candidates: int = 40) -> dict[str, np.ndarray | None]:
    """``cam_from_obj`` per frame: rigid Procrustes (scale 1) of a reference frame's camera keypoints onto
    each frame's. The reference is the medoid: among up to ``candidates`` evenly spaced detected frames,
    the one whose keypoints fit the others best (median Procrustes residual), so that one bad detection
    cannot be the reference."""
    have = [f for f in frames if keypoints.get(f) is not None]
    out = {f: None for f in frames}
    if not have:
        return out
    pool = [have[int(i)] for i in np.linspace(0, len(have) - 1, min(candidates, len(have)))]

    def residual(a, b):
        _, R, t = umeyama(keypoints[a], keypoints[b], with_scale=False)
        return float(np.sqrt(np.mean(np.sum((keypoints[a] @ R.T + t - keypoints[b]) ** 2, axis=1))))

    ref = min(pool, key=lambda a: np.median([residual(a, b) for b in pool if b != a] or [0.0]))
    X = keypoints[ref]
    for f in have:
        _, R, t = umeyama(X, keypoints[f], with_scale=False)
        out[f] = make_transform(R, t)
    return out


def fixed_shape(dets: dict, frames: list[str]) -> np.ndarray | None:
    """The sequence's one hand shape (21x3, metres): per-joint median of every frame's 3-D keypoints
    rigidly aligned to the first frame's, iterated once against the median."""
    W = [dets[f]["world"] for f in frames if dets.get(f) is not None]
    if not W:
        return None
    ref = W[0]
    for _ in range(2):
        aligned = []
        for X in W:
            s, R, t = umeyama(X, ref, with_scale=False)
            aligned.append(X @ R.T + t)
        ref = np.median(aligned, axis=0)
    return ref - ref.mean(0)


def fixed_shape_track(dets: dict, frames: list[str], K_of, shape: np.ndarray) -> dict[str, np.ndarray | None]:
    """``cam_from_obj`` per frame: PnP of the fixed shape on the frame's 2-D keypoints (warm-started)."""
    return pnp_track(dets, frames, K_of, lambda d: shape)


class _HandBase(PoseMethod):
    metric_scale = True
    Settings = DetectionSettings

    def detections(self, seq: Sequence, work_dir) -> tuple[dict, dict]:
        """The detections, their 3-D keypoints scaled to ``hand_length_m``, and what the scaling did
        (:func:`scaled_to_hand_length`)."""
        return scaled_to_hand_length(detect_sequence(seq, self.conf, work_dir), seq.frame_ids,
                                     self.conf.hand_length_m)

    def joints_file(self, seq: Sequence, work_dir) -> JointsFile:
        """The detector's keypoints in the camera frame (for ``showme evaluate hand``)."""
        dets, _ = self.detections(seq, work_dir)
        cam = camera_keypoints(dets, seq.frame_ids, lambda f: seq.intrinsics(f).K)
        return JointsFile(seq.seq_id, "mediapipe", cam,
                          {f: (None if d is None else d["px"]) for f, d in dets.items()},
                          settings=self.conf.detection())

    def _finish(self, seq: Sequence, poses: dict, dets: dict, hand_scale: dict, extra: dict | None = None
                ) -> PosesFile:
        n_det = sum(d is not None for d in dets.values())
        logger.info("%s [%s]: hand found in %d/%d frames, %d poses", seq.seq_id, self.name, n_det, len(dets),
                    sum(T is not None for T in poses.values()))
        return PosesFile(seq.seq_id, self.name, {f: poses.get(f) for f in seq.frame_ids}, True,
                         settings={"method": self.name, **self.conf.to_dict()},
                         info={"frames_with_hand": n_det, "hand_scale": hand_scale,
                               **(extra or {})})


@register
class Hand(_HandBase):
    name = "hand"
    summary = "hand keypoints per frame: PnP, then Procrustes onto a reference frame"

    def estimate(self, seq: Sequence, work_dir=None) -> PosesFile:
        dets, scale = self.detections(seq, work_dir)
        cam = camera_keypoints(dets, seq.frame_ids, lambda f: seq.intrinsics(f).K)
        return self._finish(seq, procrustes_track(cam, seq.frame_ids), dets, scale)


@register
class HandMedian(_HandBase):
    name = "hand-median"
    summary = "hand, after a sliding median over the keypoints"
    Settings = MedianSettings

    def estimate(self, seq: Sequence, work_dir=None) -> PosesFile:
        dets, scale = self.detections(seq, work_dir)
        dets = median_filter_keypoints(dets, seq.frame_ids, self.conf.window)
        cam = camera_keypoints(dets, seq.frame_ids, lambda f: seq.intrinsics(f).K)
        return self._finish(seq, procrustes_track(cam, seq.frame_ids), dets, scale)


@register
class HandFixed(_HandBase):
    name = "hand-fixed"
    summary = "one hand shape for the whole sequence, PnP per frame"

    def estimate(self, seq: Sequence, work_dir=None) -> PosesFile:
        dets, scale = self.detections(seq, work_dir)
        shape = fixed_shape(dets, seq.frame_ids)
        poses = {} if shape is None else fixed_shape_track(dets, seq.frame_ids, lambda f: seq.intrinsics(f).K, shape)
        return self._finish(seq, poses, dets, scale, {"hand_shape": None if shape is None else shape.tolist()})


@register
class HandSmooth(_HandBase):
    name = "hand-smooth"
    summary = "hand-fixed, then a robust SE(3) smoother"
    Settings = SmoothSettings

    def estimate(self, seq: Sequence, work_dir=None) -> PosesFile:
        dets, scale = self.detections(seq, work_dir)
        shape = fixed_shape(dets, seq.frame_ids)
        if shape is None:
            return self._finish(seq, {}, dets, scale)
        raw = fixed_shape_track(dets, seq.frame_ids, lambda f: seq.intrinsics(f).K, shape)
        smoothed, n_out = smooth_poses(raw, seq.frame_ids, sigma=self.conf.sigma_frames,
                                       window=self.conf.window, outlier_deg=self.conf.outlier_deg,
                                       outlier_m=self.conf.outlier_m)
        return self._finish(seq, smoothed, dets, scale, {"outliers_rejected": n_out,
                                                         "hand_shape": shape.tolist()})
