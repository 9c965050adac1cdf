"""Hand-pose metrics on 21 keypoints (camera frame, metres in, mm out)."""

from __future__ import annotations

import numpy as np

from showme.geometry.procrustes import umeyama

PCK_THRESHOLDS_MM = tuple(range(1, 101))


#: the 21 keypoints along the middle finger's ray (wrist, its base, its joints, its tip; MediaPipe's order)
MIDDLE_RAY = (0, 9, 10, 11, 12)


def hand_length(keypoints: np.ndarray) -> float:
    """The hand length (metres) of 21 3-D keypoints (``21x3``): summed along the middle finger's ray, so
    that a bent finger measures as a straight one."""
    k = np.asarray(keypoints, float)[list(MIDDLE_RAY)]
    return float(np.linalg.norm(np.diff(k, axis=0), axis=1).sum())


def gt_hand_length(joints: dict[str, np.ndarray], every: int = 30) -> float | None:
    """The person's hand length (metres, :func:`hand_length`) from GT keypoints (frame id -> ``21x3``): the
    median over every ``every``-th frame (sorted by id); ``None`` without keypoints. The one number an RGB
    video cannot show, which a user who measured their hand gives as ``hand_length_m``."""
    if not joints:
        return None
    return float(np.median([hand_length(joints[f]) for f in sorted(joints)[::every]]))


def root_aligned_errors(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Per-joint errors (``...x21``, input units) after moving both wrists (joint 0) to the origin."""
    return np.linalg.norm((pred - pred[..., :1, :]) - (gt - gt[..., :1, :]), axis=-1)


def procrustes_aligned_errors(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Per-joint errors (``21``) after a similarity Procrustes of ``pred`` onto ``gt``."""
    s, R, t = umeyama(pred, gt, with_scale=True)
    return np.linalg.norm(pred @ (s * R).T + t - gt, axis=-1)


def evaluate_hand(pred: dict[str, np.ndarray | None], gt: dict[str, np.ndarray]) -> dict:
    """MPJPE, PA-MPJPE (mm), PCK@30mm, the PCK curve 1..100 mm and its AUC (%), detection rate (%).

    Errors are averaged over the GT frames where a hand was detected;
    frames without a detection are counted in ``detection_rate`` (not dropped silently).
    """
    frames = sorted(gt)
    detected = [f for f in frames if pred.get(f) is not None]
    n = len(frames)
    base = {"num_frames": n, "num_detected": len(detected),
            "detection_rate": 100.0 * len(detected) / n if n else 0.0}
    if not detected:
        return {**base, "mpjpe_mm": None, "pa_mpjpe_mm": None, "pck_30mm": 0.0, "auc_0_100mm": 0.0,
                "pck_curve": {str(t): 0.0 for t in PCK_THRESHOLDS_MM}}
    P = np.stack([np.asarray(pred[f], dtype=np.float64) for f in detected])
    G = np.stack([np.asarray(gt[f], dtype=np.float64) for f in detected])
    e_root = root_aligned_errors(P, G) * 1e3
    e_pa = np.stack([procrustes_aligned_errors(p, g) for p, g in zip(P, G)]) * 1e3
    curve = {str(t): float(np.mean(e_root <= t) * 100) for t in PCK_THRESHOLDS_MM}
    return {
        **base,
        "mpjpe_mm": float(e_root.mean()),
        "pa_mpjpe_mm": float(e_pa.mean()),
        "pck_30mm": curve["30"],
        "auc_0_100mm": float(np.mean(list(curve.values()))),
        "pck_curve": curve,
        "per_frame_mpjpe_mm": {f: float(e) for f, e in zip(detected, e_root.mean(1))},
    }
