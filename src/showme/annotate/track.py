"""Step 2: rigid tracking of the scan through the depth video by robust ICP.

Each frame's masked depth cloud (camera frame) is registered onto the scan by point-to-plane ICP with
Tukey weights, pairing a frame point with its nearest scan point only when it is within the current
search radius (so the target is limited to points near the model: leftover arm or background pixels
drop out) and the scan normal there faces the camera (the frame sees only front surfaces). The search
radius shrinks from ``start_radius_m`` to ``final_radius_m``. Each frame starts from the previous
result (or its constant-velocity prediction when that fits better); the first frame from ``--init`` or from a global registration (FPFH + RANSAC, then ICP). When a
frame's fit is poor (few inliers: the hand left the picture, fast motion), it is re-initialised by
the global registration and the better fit kept; a frame without points is reported and skipped.
Without a previous pose, only a global fit with ``good_inlier_fraction`` inliers starts the track (a
symmetric object can fit a wrong pose fairly well); the frames before that first confident one are
then tracked backwards from it.

The result is ``cam_from_obj`` per frame (``null`` for skipped frames), written as the release's
``icp_res/<fid>/f_trans.txt`` (``obj_from_cam``) and as a poses file with per-frame fit statistics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from showme.geometry.clouds import (FitStats, ScanModel, estimate_normals, fit_stats, front_facing_pairs,
                                    voxel_downsample)
from showme.geometry.rotations import rotvec_to_matrix
from showme.geometry.transforms import invert, make_transform
from showme.log import logger


@dataclass
class TrackConfig:
    """Settings of the ICP tracker (distances in metres).

    Attributes:
        frame_voxel_m: voxel size the frame clouds are down-sampled to before ICP.
        start_radius_m, final_radius_m: the correspondence search radius, shrunk over the iterations.
        iterations: ICP iterations per frame.
        tukey_c_m: Tukey's constant for the point-to-plane residuals (the inlier scale).
        min_inlier_fraction: below this a frame is re-initialised by global registration.
        accept_inlier_fraction: below this (after both) the frame is skipped as not fitted.
        global_attempts: RANSAC rounds (new seeds) until a fit reaches ``good_inlier_fraction``.
        multistart: orientations of the multi-start search when RANSAC finds no good fit (0 = off).
        global_retry_frames: after a global registration, the next one is tried this many frames later
            at the earliest (each costs seconds); the frames between are tried from the last pose only.
        global_voxel_m: voxel size of the FPFH global registration (features over 5 voxels).
        fpfh_max_nn: neighbours at most of each FPFH descriptor (within its 5-voxel radius).
        ransac_iterations: RANSAC hypotheses of the global registration at most (it stops earlier at 0.999
            confidence).
        scan_samples: points sampled on the scan.
        icp_solver: ``own`` (each step pairs only front-facing scan points, one Gauss-Newton step per
            radius) or ``open3d`` (Open3D's point-to-plane ICP with its Tukey loss, ``icp_levels``
            radii of ``iterations / icp_levels`` steps each, without the front-facing check: a frame
            point then also pairs with the inside of a thin wall, docs/benchmarks.md).
    """

    frame_voxel_m: float = 0.0025
    start_radius_m: float = 0.02
    final_radius_m: float = 0.006
    iterations: int = 30
    tukey_c_m: float = 0.004
    min_inlier_fraction: float = 0.6
    global_voxel_m: float = 0.005
    fpfh_max_nn: int = 400
    ransac_iterations: int = 1000000
    global_attempts: int = 2
    global_retry_frames: int = 5
    good_inlier_fraction: float = 0.9
    multistart: int = 96
    accept_inlier_fraction: float = 0.5
    scan_samples: int = 60000
    seed: int = 0
    icp_solver: Literal["own", "open3d"] = "own"
    icp_levels: int = 5

    def __post_init__(self) -> None:
        if self.icp_solver not in ("own", "open3d"):
            raise ValueError(f"icp_solver must be own or open3d, not {self.icp_solver!r}")


def icp_point_to_plane(model: ScanModel, X_cam: np.ndarray, obj_from_cam: np.ndarray,
                       cfg: TrackConfig) -> tuple[np.ndarray, FitStats]:
    """Robust point-to-plane ICP of frame points ``X_cam`` (``Nx3``) onto the scan, from ``obj_from_cam``.

    Each iteration solves the Tukey-weighted linearised problem for a small motion ``(omega, v)``
    applied on the left (in the scan frame). Returns the refined ``obj_from_cam`` and its fit.
    """
    if cfg.icp_solver == "open3d":
        from showme.geometry.registration import icp_point_to_plane as open3d_icp
        from showme.geometry.registration import shrinking_radii

        radii, steps = shrinking_radii(cfg.start_radius_m, cfg.final_radius_m, cfg.iterations, cfg.icp_levels)
        T = open3d_icp(X_cam, model.open3d_cloud, obj_from_cam, radii, cfg.tukey_c_m or None, iterations=steps).transform
        return T, fit_stats(model, X_cam, T, cfg.final_radius_m)
    T = np.asarray(obj_from_cam, dtype=np.float64).copy()
    radii = np.geomspace(cfg.start_radius_m, cfg.final_radius_m, cfg.iterations)
    for radius in radii:
        Y, q, n, _ = front_facing_pairs(model, X_cam, T, radius)
        if len(Y) < 6:
            break
        r = np.einsum("ni,ni->n", n, Y - q)
        c = max(cfg.tukey_c_m, 0.0)
        w = np.where(np.abs(r) < c, (1 - (r / c) ** 2) ** 2, 0.0) if c > 0 else np.ones_like(r)
        if w.sum() < 6:
            w = np.ones_like(r)
        J = np.hstack([np.cross(Y, n), n])
        H = (J * w[:, None]).T @ J + 1e-9 * np.eye(6)
        g = (J * w[:, None]).T @ r
        delta = -np.linalg.solve(H, g)
        T = make_transform(rotvec_to_matrix(delta[:3]), delta[3:]) @ T
        if np.linalg.norm(delta[:3]) < 1e-6 and np.linalg.norm(delta[3:]) < 1e-7 and radius <= radii[-1] * 1.5:
            break
    return T, fit_stats(model, X_cam, T, cfg.final_radius_m)


def global_register(model: ScanModel, X_cam: np.ndarray, cfg: TrackConfig,
                    model_feats: tuple | None = None, target: float | None = None) -> tuple[np.ndarray, FitStats]:
    """``obj_from_cam`` of a frame cloud with no initial guess.

    Candidates: FPFH + RANSAC (``cfg.global_attempts`` rounds with new seeds), then, when none reaches
    ``target`` inliers (default ``cfg.good_inlier_fraction``), a multi-start search: the cloud's
    centroid on the scan's centre in ``cfg.multistart`` uniformly spread orientations, each a coarse
    ICP on a subsample with a wide radius. The best few are refined by the full ICP; the one with the
    most inliers wins. ``model_feats`` caches the scan's (points, features).
    """
    from showme.geometry.registration import fpfh_features, ransac_registration

    target = cfg.good_inlier_fraction if target is None else target
    v = cfg.global_voxel_m
    if model_feats is None:
        model_feats = scan_features(model, v, cfg.fpfh_max_nn)
    mp, mf = model_feats
    src = voxel_downsample(X_cam, v)
    src_n = estimate_normals(src, k=16, towards=np.zeros(3))
    sf = fpfh_features(src, src_n, 5 * v, cfg.fpfh_max_nn)
    best, best_stats = np.eye(4), FitStats(0.0, float("inf"), len(X_cam))
    for attempt in range(cfg.global_attempts):
        T0 = ransac_registration(src, sf, mp, mf, inlier_dist=1.5 * v, iterations=cfg.ransac_iterations,
                                 seed=cfg.seed + attempt).transform
        T, st = icp_point_to_plane(model, X_cam, T0, cfg)
        if st.inliers > best_stats.inliers:
            best, best_stats = T, st
        if best_stats.inliers >= target:
            return best, best_stats
    if cfg.multistart <= 0:
        return best, best_stats
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(cfg.seed)
    sub = X_cam[rng.choice(len(X_cam), size=min(800, len(X_cam)), replace=False)]
    coarse = TrackConfig(**{**cfg.__dict__, "start_radius_m": 0.06, "final_radius_m": 0.01, "iterations": 20})
    rots = Rotation.random(cfg.multistart, random_state=cfg.seed).as_matrix()
    scored = []
    c = sub.mean(0)
    for R in rots:
        T0 = make_transform(R, model.centre - R @ c)
        T, st = icp_point_to_plane(model, sub, T0, coarse)
        scored.append((st.inliers, T))
    scored.sort(key=lambda x: -x[0])
    for _, T0 in scored[:5]:
        T, st = icp_point_to_plane(model, X_cam, T0, cfg)
        if st.inliers > best_stats.inliers:
            best, best_stats = T, st
    return best, best_stats


def scan_features(model: ScanModel, voxel: float, max_nn: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """The scan down-sampled to ``voxel`` with its FPFH descriptors over 5 voxels (at most ``max_nn``
    neighbours; normals from the nearest samples)."""
    from showme.geometry.registration import fpfh_features

    pts = voxel_downsample(model.points, voxel)
    _, j = model.tree.query(pts, workers=-1)
    return pts, fpfh_features(pts, model.normals[j], 5 * voxel, max_nn)


@dataclass
class TrackResult:
    """``cam_from_obj`` per frame (``None`` when skipped), per-frame fit statistics and notes."""

    poses: dict
    stats: dict
    skipped: dict


def track_sequence(model: ScanModel, clouds, frames: list[str], cfg: TrackConfig | None = None,
                   init_cam_from_obj: np.ndarray | None = None) -> TrackResult:
    """Track the scan through ``frames``; ``clouds(fid)`` gives the frame's ``Nx3`` camera-frame
    hand-object points (``None`` or empty when it has none). See the module docstring."""
    from showme.log import progress

    cfg = cfg or TrackConfig()
    poses, stats, skipped = {}, {}, {}
    prev = None if init_cam_from_obj is None else invert(np.asarray(init_cam_from_obj, dtype=np.float64))
    feats = None
    prev2 = None
    since_global = cfg.global_retry_frames
    for fid in progress(frames, "ICP tracking", total=len(frames)):
        since_global += 1
        X = clouds(fid)
        if X is None or len(X) < 30:
            poses[fid] = None
            skipped[fid] = "no hand-object depth points"
            prev2 = None
            continue
        X = voxel_downsample(np.asarray(X, dtype=np.float64), cfg.frame_voxel_m)
        how = "previous frame" if prev is not None else "global registration"
        if prev is not None:
            T, st = icp_point_to_plane(model, X, prev, cfg)
            if prev2 is not None and st.inliers < cfg.good_inlier_fraction:  # constant-velocity prediction
                Tv, sv = icp_point_to_plane(model, X, prev @ invert(prev2) @ prev, cfg)
                if sv.inliers > st.inliers:
                    T, st, how = Tv, sv, "constant velocity"
        else:
            T, st = np.eye(4), FitStats(0.0, float("inf"), len(X))
        if st.inliers < cfg.min_inlier_fraction and since_global >= cfg.global_retry_frames:
            since_global = 0
            if feats is None:
                feats = scan_features(model, cfg.global_voxel_m, cfg.fpfh_max_nn)
            Tg, sg = global_register(model, X, cfg, feats)
            if sg.inliers > st.inliers:
                T, st, how = Tg, sg, "global registration"
        anchor = cfg.accept_inlier_fraction if prev is not None else cfg.good_inlier_fraction
        if st.inliers < anchor:  # without a previous pose only a confident global fit starts the track
            poses[fid] = None
            skipped[fid] = f"no fit (inlier fraction {st.inliers:.2f})"
            continue
        poses[fid] = invert(T)
        stats[fid] = {**st.to_json(), "init": how}
        prev2 = prev if how != "global registration" else None
        prev = T
    # frames not fitted before a good one (hard first views) are tracked backwards from it
    nxt = None
    for fid in reversed(frames):
        if poses.get(fid) is not None:
            nxt = invert(poses[fid])
            continue
        if nxt is None or not skipped.get(fid, "").startswith("no fit"):
            continue
        X = voxel_downsample(np.asarray(clouds(fid), dtype=np.float64), cfg.frame_voxel_m)
        T, st = icp_point_to_plane(model, X, nxt, cfg)
        if st.inliers >= cfg.accept_inlier_fraction:
            poses[fid] = invert(T)
            stats[fid] = {**st.to_json(), "init": "next frame (backwards)"}
            skipped.pop(fid)
            nxt = T
    n_ok = sum(p is not None for p in poses.values())
    logger.info("ICP tracking: %d/%d frames posed%s", n_ok, len(frames),
                f", skipped: {', '.join(list(skipped)[:6])}{' ...' if len(skipped) > 6 else ''}" if skipped else "")
    return TrackResult(poses, stats, skipped)
