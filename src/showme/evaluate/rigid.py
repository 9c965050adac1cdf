"""Rigid-transform metrics: per-frame errors after trajectory alignment,
detection rate, and relative pose quality over pairs of frames.

Poses are ``cam_from_obj`` (4x4). A method with unknown scale (SfM) is
aligned to GT with a similarity on camera centres, a metric one with a rigid
transform (``docs/metrics.md`` §2).
"""

from __future__ import annotations

import numpy as np

from showme.geometry.rotations import geodesic_distance
from showme.geometry.trajectory import align_trajectory, apply_alignment_to_poses
from showme.geometry.transforms import camera_center

#: (translation metres, rotation degrees, key) of the relative pose quality thresholds.
REL_POSE_THRESHOLDS = ((0.02, 4.0, "2cm_4deg"), (0.05, 10.0, "5cm_10deg"), (0.10, 20.0, "10cm_20deg"))


def relative_pose_errors(
    est: np.ndarray, gt: np.ndarray, scale: float = 1.0, rows: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Errors of the relative motions ``T_j T_i^-1`` against ``G_j G_i^-1`` for all ordered pairs.

    Args:
        est, gt: ``Nx4x4`` ``cam_from_obj`` poses of the same frames.
        scale: the similarity scale that maps the estimate's units to GT's
            (the relative rotation is alignment-invariant; the relative
            translation, expressed in camera j, is multiplied by ``scale``).
        rows: indices ``j`` to compute (default all), to bound memory.
    Returns:
        rotation errors (radians) and translation errors (GT units), each
        ``len(rows) x N``: entry ``[k, i]`` is the pair ``(i, rows[k])``.
    """
    R, G = est[:, :3, :3], gt[:, :3, :3]
    c, g = camera_center(est), camera_center(gt)
    D = np.einsum("nji,njk->nik", R, G)  # R_i^T G_i
    rows = np.arange(len(est)) if rows is None else np.asarray(rows)
    F = D.reshape(len(D), 9)
    # trace(R_i R_j^T G_j G_i^T) = <D_i, D_j>_F
    cos = (F[rows] @ F.T - 1.0) / 2.0
    rot = np.arccos(np.clip(cos, -1.0, 1.0))
    # || s (c_i - c_j) - D_j (g_i - g_j) ||
    Dj = D[rows]
    Dg = np.einsum("kab,ib->kia", Dj, g)
    b = scale * c[rows] - np.einsum("kab,kb->ka", Dj, g[rows])
    trans = np.linalg.norm(scale * c[None] - Dg - b[:, None, :], axis=-1)
    return rot, trans


def relative_pose_quality(
    est: dict[str, np.ndarray | None],
    gt: dict[str, np.ndarray],
    scale: float = 1.0,
    max_pairs: int | None = None,
    seed: int = 0,
    chunk: int = 256,
) -> dict:
    """% of ordered GT frame pairs whose relative motion is within each threshold.

    A pair with a frame that has no estimate counts as wrong. All
    ``N(N-1)`` pairs are used unless ``max_pairs`` is smaller, in which case a
    seeded random subset of that many ordered pairs is drawn (the result says so).
    """
    frames = sorted(gt)
    n = len(frames)
    total = n * (n - 1)
    has = np.array([est.get(f) is not None for f in frames])
    out = {key: 0.0 for _, _, key in REL_POSE_THRESHOLDS}
    info = {"pairs_total": total, "pairs_evaluated": total, "subset": False, "seed": None}
    if total == 0:
        return {**out, **info}
    eye = np.eye(4)
    E = np.stack([np.asarray(est[f], dtype=np.float64) if est.get(f) is not None else eye for f in frames])
    Gm = np.stack([np.asarray(gt[f], dtype=np.float64) for f in frames])
    counts = np.zeros(len(REL_POSE_THRESHOLDS))
    if max_pairs is not None and max_pairs < total:
        rng = np.random.default_rng(seed)
        flat = rng.choice(total, size=max_pairs, replace=False)
        j = flat // (n - 1)
        i = flat % (n - 1)
        i = i + (i >= j)  # skip the diagonal
        Ra, Ga = E[:, :3, :3], Gm[:, :3, :3]
        c, g = camera_center(E), camera_center(Gm)
        for start in range(0, len(j), 65536):
            jj, ii = j[start:start + 65536], i[start:start + 65536]
            Q_est = Ra[jj] @ np.swapaxes(Ra[ii], -1, -2)
            Q_gt = Ga[jj] @ np.swapaxes(Ga[ii], -1, -2)
            rot = geodesic_distance(Q_est, Q_gt)
            t_est = scale * np.einsum("kab,kb->ka", Ra[jj], c[ii] - c[jj])
            t_gt = np.einsum("kab,kb->ka", Ga[jj], g[ii] - g[jj])
            trans = np.linalg.norm(t_est - t_gt, axis=1)
            valid = has[ii] & has[jj]
            for k, (tt, rr, _) in enumerate(REL_POSE_THRESHOLDS):
                counts[k] += np.count_nonzero(valid & (trans <= tt) & (rot <= np.deg2rad(rr)))
        denom = max_pairs
        info.update(pairs_evaluated=int(max_pairs), subset=True, seed=seed)
    else:
        idx = np.nonzero(has)[0]
        Es, Gs = E[idx], Gm[idx]
        for start in range(0, len(idx), chunk):
            rows = np.arange(start, min(start + chunk, len(idx)))
            rot, trans = relative_pose_errors(Es, Gs, scale, rows)
            rot[np.arange(len(rows)), rows] = np.inf  # the diagonal (i == j) is not a pair
            for k, (tt, rr, _) in enumerate(REL_POSE_THRESHOLDS):
                counts[k] += np.count_nonzero((trans <= tt) & (rot <= np.deg2rad(rr)))
        denom = total
    for k, (_, _, key) in enumerate(REL_POSE_THRESHOLDS):
        out[key] = float(100.0 * counts[k] / denom)
    return {**out, **info}


def evaluate_rigid(
    est: dict[str, np.ndarray | None],
    gt: dict[str, np.ndarray],
    metric_scale: bool,
    max_pairs: int | None = None,
    seed: int = 0,
) -> dict:
    """Rotation / translation errors after alignment, detection rate, relative pose quality.

    Args:
        est: frame id -> estimated ``cam_from_obj`` (or None); frames not in
            ``gt`` are ignored.
        gt: frame id -> GT ``cam_from_obj``.
        metric_scale: the estimate is in metres (rigid alignment) or not (similarity).
    Returns:
        ``rot_err_deg`` / ``trans_err_m`` (means over estimated frames, with
        medians), ``detection_rate`` (%), ``rel_pose_quality`` (% per
        threshold key), the ``alignment`` used and per-frame errors.
    """
    frames = sorted(gt)
    est = {f: est.get(f) for f in frames}
    estimated = [f for f in frames if est[f] is not None]
    alignment = align_trajectory(est, gt, with_scale=not metric_scale)
    aligned = apply_alignment_to_poses({f: est[f] for f in estimated}, alignment.matrix)
    per_frame = {}
    rot_errs, trans_errs = [], []
    if estimated:
        A = np.stack([aligned[f] for f in estimated])
        G = np.stack([gt[f] for f in estimated])
        rot_errs = np.rad2deg(geodesic_distance(A[:, :3, :3], G[:, :3, :3]))
        trans_errs = np.linalg.norm(camera_center(A) - camera_center(G), axis=1)
        per_frame = {f: {"rot_err_deg": float(r), "trans_err_m": float(t)}
                     for f, r, t in zip(estimated, rot_errs, trans_errs)}
    rpq = relative_pose_quality(est, gt, scale=alignment.scale, max_pairs=max_pairs, seed=seed)
    pairs = {k: rpq.pop(k) for k in ("pairs_total", "pairs_evaluated", "subset", "seed")}
    n = len(frames)
    return {
        "rot_err_deg": float(np.mean(rot_errs)) if len(rot_errs) else None,
        "rot_err_deg_median": float(np.median(rot_errs)) if len(rot_errs) else None,
        "trans_err_m": float(np.mean(trans_errs)) if len(trans_errs) else None,
        "trans_err_m_median": float(np.median(trans_errs)) if len(trans_errs) else None,
        "detection_rate": 100.0 * len(estimated) / n if n else 0.0,
        "rel_pose_quality": rpq,
        "pairs": pairs,
        "num_frames": n,
        "num_estimated": len(estimated),
        "metric_scale": bool(metric_scale),
        "alignment": alignment.to_json(),
        "per_frame": per_frame,
    }
