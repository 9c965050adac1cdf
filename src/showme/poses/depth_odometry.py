"""RGB-D odometry: the hand-object's motion between frames from its depth (and colour), no scan needed.

For sequences with a depth sensor (SHOWMe and the synthetic data have one). Each frame's
hand-object pixels (the stage-1 mask chain), eroded away from the silhouette edge (mixed depth
there), are back-projected with their grey level. Frames are registered to a keyframe by a robust
Gauss-Newton over a small motion applied to the frame's points, with two kinds of residuals:

- geometric: point-to-plane distances to the keyframe's cloud (down-sampled to ``voxel_m``, PCA
  normals, KD-tree pairs within a radius shrinking from ``start_radius_m`` to ``final_radius_m``,
  Tukey weights of width ``tukey_m``), divided by ``sigma_geom_m``;
- photometric: the keyframe image's grey level at the point's projection minus the point's own
  (bilinear, with the Sobel gradient for the Jacobian; Huber weights of width ``huber_grey``),
  divided by ``sigma_grey``.

The photometric term is off by default (``photometric``): in our measurements the point-to-plane
term alone registered every frame of the round, flat and texture-less bench objects to about 0.1°
per link, and the grey levels, whose shading changes as the object turns under a light that stays
with the camera, pulled the links off by up to 0.5° (a bias that the chain accumulates). It is
there for scenes where depth alone is ambiguous. Each frame starts from the
constant-velocity prediction; the keyframe moves on when the frame's inlier fraction drops under
``keyframe_inliers`` or it has turned ``keyframe_deg`` away, which keeps the drift to one error per
keyframe, not per frame. A frame that does not register (inliers under ``accept_inliers``) is
skipped, and the next one is tried from the last good pose.

Loop closures: when the object turns round and shows the camera the same side again, a keyframe is
also registered to the earlier keyframes (at least ``loop_min_gap`` keyframes back) that the track
puts within ``loop_max_deg`` of it, at most ``loop_per_key`` of them; a registration with at least
``loop_inliers`` inliers that moves the track's relative pose by less than ``loop_max_correction_deg``
is kept (these start with a wider search radius, ``loop_start_radius_m``: the drift is larger than
a frame's motion, and the clouds' centroids are put together first). The links and the loops are the edges of a pose graph
(:func:`showme.poses.joint_ba.joint_bundle_adjust` solves it with the other observations).

The result is one relative motion per registered frame: ``cam_k_from_cam_f`` to its keyframe ``k``
(so ``T_f = inv(M) T_k`` for the ``cam_from_obj`` poses), with its inlier fraction; the chained
absolute track (the first registered frame's camera axes, its origin at the hand-object's centroid
there) serves as an initial trajectory.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np
from scipy.spatial import cKDTree

from showme.data.sequence import Sequence
from showme.geometry.camera import depth_to_points
from showme.geometry.clouds import ScanModel, estimate_normals, fit_stats, front_facing_pairs, voxel_downsample
from showme.geometry.rotations import geodesic_distance, project_to_rotation, rotvec_to_matrix
from showme.geometry.transforms import invert, make_transform
from showme.log import logger, progress


@dataclass
class OdometryConfig:
    """Settings (metres, degrees). ``min_points``: a frame with fewer down-sampled points is skipped;
    ``accept_inliers``: a registration below this inlier fraction is not kept. ``solver``: ``own``
    (the Gauss-Newton of the module docstring, pairs with front-facing keyframe normals only, one step
    per radius) or ``open3d`` (Open3D's point-to-plane ICP with its Tukey loss over ``icp_levels``
    radii, without the front-facing check; geometric residuals only, so not with ``photometric``):
    faster, a little less precise on the round objects (docs/benchmarks.md)."""

    voxel_m: float = 0.003
    erode_px: int = 2
    max_depth_m: float = 1.5
    max_points: int = 3000
    keyframe_inliers: float = 0.8
    keyframe_deg: float = 5.0
    accept_inliers: float = 0.5
    min_points: int = 60
    iterations: int = 25
    start_radius_m: float = 0.015
    final_radius_m: float = 0.005
    tukey_m: float = 0.004
    sigma_geom_m: float = 0.001
    sigma_grey: float = 0.1
    huber_grey: float = 0.05
    photometric: bool = False
    loop_min_gap: int = 8
    loop_max_deg: float = 8.0
    loop_per_key: int = 2
    loop_inliers: float = 0.85
    loop_max_correction_deg: float = 8.0
    loop_start_radius_m: float = 0.03
    solver: Literal["own", "open3d"] = "own"
    icp_levels: int = 5

    def __post_init__(self) -> None:
        if self.solver not in ("own", "open3d"):
            raise ValueError(f"solver must be own or open3d, not {self.solver!r}")
        if self.solver == "open3d" and self.photometric:
            raise ValueError("solver open3d has no photometric term: use solver own with photometric")

    def to_dict(self) -> dict:
        return asdict(self)


def grey(rgb: np.ndarray) -> np.ndarray:
    """``HxW`` float grey level in [0, 1] of an ``HxWx3`` uint8 image, lightly blurred."""
    import cv2

    g = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0
    return cv2.GaussianBlur(g, (5, 5), 1.0)


@dataclass
class RGBDFrame:
    """One frame for the odometry: ``points`` Nx3 (camera, m) with their ``grey`` levels N, the
    keyframe structures ``model`` (down-sampled cloud with normals), ``image`` HxW grey with its
    Sobel gradients ``gx``, ``gy`` (per pixel), and ``K``."""

    points: np.ndarray
    grey: np.ndarray
    model: ScanModel
    image: np.ndarray
    gx: np.ndarray
    gy: np.ndarray
    K: np.ndarray


def rgbd_frame(rgb: np.ndarray, depth: np.ndarray, mask: np.ndarray, K: np.ndarray, cfg: OdometryConfig
               ) -> RGBDFrame | None:
    """The frame's hand-object points (the mask eroded by ``erode_px``, valid depth up to
    ``max_depth_m``, at most ``max_points`` spread evenly) and its keyframe structures; ``None``
    with fewer than ``min_points`` points."""
    import cv2

    m = mask.astype(np.uint8)
    if cfg.erode_px > 0:
        m = cv2.erode(m, np.ones((2 * cfg.erode_px + 1,) * 2, np.uint8))
    m = (m > 0) & np.isfinite(depth) & (depth > 0) & (depth < cfg.max_depth_m)
    v, u = np.nonzero(m)
    if len(v) < cfg.min_points:
        return None
    img = grey(rgb)
    X = depth_to_points(depth, K, m)  # row-major, same order as np.nonzero
    cloud = voxel_downsample(X, cfg.voxel_m)
    if len(cloud) < cfg.min_points:
        return None
    tree = cKDTree(cloud)
    model = ScanModel(cloud, estimate_normals(cloud, k=12, towards=np.zeros(3), tree=tree), tree)
    pick = np.linspace(0, len(v) - 1, min(cfg.max_points, len(v))).astype(int)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    return RGBDFrame(X[pick], img[v[pick], u[pick]], model, img, gx, gy, np.asarray(K, float))


def _rigid(T: np.ndarray) -> np.ndarray:
    """``T`` with its rotation block projected back onto SO(3) (products of many poses drift off it,
    and the constant-velocity prediction amplifies the drift)."""
    return make_transform(project_to_rotation(T[:3, :3]), T[:3, 3])


def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    h, w = img.shape
    u0 = np.clip(np.floor(u).astype(int), 0, w - 2)
    v0 = np.clip(np.floor(v).astype(int), 0, h - 2)
    a, b = u - u0, v - v0
    return ((1 - a) * (1 - b) * img[v0, u0] + a * (1 - b) * img[v0, u0 + 1] + (1 - a) * b * img[v0 + 1, u0]
            + a * b * img[v0 + 1, u0 + 1])


def rgbd_align(key: RGBDFrame, frame: RGBDFrame, key_from_frame: np.ndarray, cfg: OdometryConfig
               ) -> tuple[np.ndarray, float]:
    """The ``cam_key_from_cam_frame`` (4x4) that fits ``frame``'s points onto ``key`` (geometric and
    photometric residuals, module docstring), from ``key_from_frame``; and the inlier fraction
    (points within ``final_radius_m`` of the keyframe cloud, front-facing)."""
    X, c = frame.points, frame.grey
    if cfg.solver == "open3d":
        from showme.geometry.registration import icp_point_to_plane, shrinking_radii

        radii, steps = shrinking_radii(cfg.start_radius_m, cfg.final_radius_m, cfg.iterations, cfg.icp_levels)
        T = icp_point_to_plane(X, key.model.open3d_cloud, key_from_frame, radii, cfg.tukey_m,
                               iterations=steps).transform
        return T, fit_stats(key.model, X, T, cfg.final_radius_m).inliers
    T = np.asarray(key_from_frame, float).copy()
    K = key.K
    h, w = key.image.shape
    for radius in np.geomspace(cfg.start_radius_m, cfg.final_radius_m, cfg.iterations):
        Y, q, n, _ = front_facing_pairs(key.model, X, T, radius)
        H = np.zeros((6, 6))
        g = np.zeros(6)
        if len(Y) >= 6:
            r = np.einsum("ni,ni->n", n, Y - q)
            wgt = np.where(np.abs(r) < cfg.tukey_m, (1 - (r / cfg.tukey_m) ** 2) ** 2, 0.0)
            J = np.hstack([np.cross(Y, n), n])
            H += (J * wgt[:, None]).T @ J / cfg.sigma_geom_m**2
            g += (J * wgt[:, None]).T @ r / cfg.sigma_geom_m**2
        if cfg.photometric:
            Yall = X @ T[:3, :3].T + T[:3, 3]
            z = Yall[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = K[0, 0] * Yall[:, 0] / z + K[0, 2]
                v = K[1, 1] * Yall[:, 1] / z + K[1, 2]
            vis = (z > 1e-3) & (u >= 0) & (u < w - 1) & (v >= 0) & (v < h - 1)
            if vis.sum() >= 6:
                Yv, uv_u, uv_v = Yall[vis], u[vis], v[vis]
                rp = _bilinear(key.image, uv_u, uv_v) - c[vis]
                gu, gv = _bilinear(key.gx, uv_u, uv_v), _bilinear(key.gy, uv_u, uv_v)
                zv = Yv[:, 2]
                # d(grey)/dY = [gu, gv] d(pi)/dY; dY/d(omega) = -[Y]x, dY/dv = I
                dY = np.stack([gu * K[0, 0] / zv, gv * K[1, 1] / zv,
                               -(gu * K[0, 0] * Yv[:, 0] + gv * K[1, 1] * Yv[:, 1]) / zv**2], axis=1)
                J = np.hstack([np.cross(Yv, dY), dY])
                a = np.abs(rp)
                wgt = np.where(a <= cfg.huber_grey, 1.0, cfg.huber_grey / np.maximum(a, 1e-12))
                H += (J * wgt[:, None]).T @ J / cfg.sigma_grey**2
                g += (J * wgt[:, None]).T @ rp / cfg.sigma_grey**2
        if not np.any(H):
            break
        delta = -np.linalg.solve(H + 1e-6 * np.trace(H) / 6 * np.eye(6), g)
        T = make_transform(rotvec_to_matrix(delta[:3]), delta[3:]) @ T
        if np.linalg.norm(delta[:3]) < 1e-6 and np.linalg.norm(delta[3:]) < 1e-7:
            break
    return T, fit_stats(key.model, X, T, cfg.final_radius_m).inliers


@dataclass
class OdometryResult:
    """Per frame ``(keyframe id, cam_k_from_cam_f 4x4, inlier fraction)`` or ``None``; the loop
    closures ``[(earlier keyframe id, keyframe id, cam_i_from_cam_j 4x4, inlier fraction), ...]``;
    and the chained ``cam_from_obj`` track (object frame: the first registered frame's camera axes,
    its origin at that frame's hand-object centroid)."""

    links: dict[str, tuple[str, np.ndarray, float] | None]
    loops: list[tuple[str, str, np.ndarray, float]]
    track: dict[str, np.ndarray | None]
    info: dict


def depth_odometry(seq: Sequence, masks, cfg: OdometryConfig | None = None, frames: list[str] | None = None
                   ) -> OdometryResult:
    """Register every frame of ``seq`` with depth to its keyframe (module docstring). ``masks`` is a
    callable ``frame id -> HxW bool or None`` (a :class:`~showme.masks.MaskSource`)."""
    cfg = cfg or OdometryConfig()
    frames = frames or seq.frame_ids
    links: dict[str, tuple[str, np.ndarray, float] | None] = {f: None for f in frames}
    track: dict[str, np.ndarray | None] = {f: None for f in frames}
    key_id = key = None
    key_pose = None  # cam_from_obj of the keyframe
    prev_pose = prev2_pose = None
    n_key = n_skip = 0
    keyframes: list[tuple[str, RGBDFrame]] = []
    for f in progress(frames, f"RGB-D odometry of {seq.seq_id}"):
        d, m = seq.depth(f), masks(f)
        cur = None if d is None or m is None or not np.any(m) else \
            rgbd_frame(seq.rgb(f), d, m, seq.intrinsics(f).K, cfg)
        if cur is None:
            n_skip += 1
            continue
        if key is None:
            key_id, key, key_pose = f, cur, np.eye(4)
            keyframes.append((f, cur))
            links[f], track[f] = (f, np.eye(4), 1.0), np.eye(4)
            prev_pose, prev2_pose, n_key = np.eye(4), None, 1
            continue
        # constant-velocity prediction of this frame's pose, as the keyframe-from-frame start
        pred = prev_pose if prev2_pose is None else _rigid((prev_pose @ invert(prev2_pose)) @ prev_pose)
        M, inl = rgbd_align(key, cur, key_pose @ invert(pred), cfg)
        if inl < cfg.accept_inliers and prev2_pose is not None:
            M1, inl1 = rgbd_align(key, cur, key_pose @ invert(prev_pose), cfg)
            if inl1 > inl:
                M, inl = M1, inl1
        logger.debug("%s: keyframe %s, inliers %.2f", f, key_id, inl)
        if inl < cfg.accept_inliers:
            n_skip += 1
            prev2_pose = None
            continue
        M = _rigid(M)
        pose = _rigid(invert(M) @ key_pose)
        links[f], track[f] = (key_id, M, inl), pose
        prev2_pose, prev_pose = prev_pose, pose
        turned = float(np.rad2deg(geodesic_distance(M[:3, :3], np.eye(3))))
        if inl < cfg.keyframe_inliers or turned > cfg.keyframe_deg:
            key_id, key, key_pose = f, cur, pose
            keyframes.append((f, cur))
            n_key += 1
    loops = loop_closures(keyframes, track, cfg)
    if keyframes:  # the object frame's origin at the first cloud's centroid (so T[2, 3] is the object's depth)
        shift = make_transform(np.eye(3), keyframes[0][1].points.mean(0))
        track = {f: (None if T is None else T @ shift) for f, T in track.items()}
    info = {"frames": len(frames), "registered": sum(v is not None for v in links.values()), "keyframes": n_key,
            "loops": len(loops), "skipped": n_skip, "settings": cfg.to_dict()}
    logger.info("%s: RGB-D odometry registered %d/%d frames (%d keyframes, %d loop closures)", seq.seq_id,
                info["registered"], len(frames), n_key, len(loops))
    return OdometryResult(links, loops, track, info)


def save_odometry(path: Path, res: OdometryResult) -> None:
    """``res`` as one ``.npz`` (links, loops, track, info), so that a rerun with the same settings can
    read it back (:func:`load_odometry`)."""
    frames = list(res.links)
    have = [f for f in frames if res.links[f] is not None]
    np.savez_compressed(
        path, frames=np.array(frames, dtype=str), linked=np.array(have, dtype=str),
        link_key=np.array([res.links[f][0] for f in have], dtype=str),
        link_M=np.array([res.links[f][1] for f in have]).reshape(-1, 4, 4),
        link_inliers=np.array([res.links[f][2] for f in have], float),
        loop_a=np.array([lp[0] for lp in res.loops], dtype=str), loop_b=np.array([lp[1] for lp in res.loops], dtype=str),
        loop_M=np.array([lp[2] for lp in res.loops]).reshape(-1, 4, 4),
        loop_inliers=np.array([lp[3] for lp in res.loops], float),
        tracked=np.array([f for f in frames if res.track[f] is not None], dtype=str),
        track=np.array([res.track[f] for f in frames if res.track[f] is not None]).reshape(-1, 4, 4),
        info=np.array(json.dumps(res.info)))


def load_odometry(path: Path) -> OdometryResult:
    """The inverse of :func:`save_odometry`."""
    with np.load(path) as z:
        frames = [str(f) for f in z["frames"]]
        links = {f: None for f in frames}
        for f, k, M, i in zip(z["linked"], z["link_key"], z["link_M"], z["link_inliers"]):
            links[str(f)] = (str(k), M, float(i))
        loops = [(str(a), str(b), M, float(i)) for a, b, M, i in zip(z["loop_a"], z["loop_b"], z["loop_M"],
                                                                      z["loop_inliers"])]
        track = {f: None for f in frames}
        for f, T in zip(z["tracked"], z["track"]):
            track[str(f)] = T
        return OdometryResult(links, loops, track, json.loads(str(z["info"])))


def loop_closures(keyframes: list[tuple[str, RGBDFrame]], track: dict, cfg: OdometryConfig
                  ) -> list[tuple[str, str, np.ndarray, float]]:
    """Registrations of each keyframe to earlier ones the track puts close to it (module docstring)."""
    out = []
    wide = replace(cfg, start_radius_m=cfg.loop_start_radius_m, iterations=2 * cfg.iterations)
    for j in range(len(keyframes)):
        fj, Kj = keyframes[j]
        cands = []
        for i in range(0, j - cfg.loop_min_gap + 1):
            fi = keyframes[i][0]
            pred = _rigid(track[fi] @ invert(track[fj]))  # cam_i_from_cam_j
            ang = float(np.rad2deg(geodesic_distance(pred[:3, :3], np.eye(3))))
            if ang < cfg.loop_max_deg:
                cands.append((ang, i, pred))
        for _, i, pred in sorted(cands, key=lambda c: c[0])[:cfg.loop_per_key]:
            fi, Ki = keyframes[i]
            # drift moves the prediction by centimetres: start with the two clouds' centroids together
            pred = pred.copy()
            pred[:3, 3] += Ki.model.points.mean(0) - (Kj.points @ pred[:3, :3].T + pred[:3, 3]).mean(0)
            M, inl = rgbd_align(Ki, Kj, pred, wide)
            moved = float(np.rad2deg(geodesic_distance(M[:3, :3], pred[:3, :3])))
            if inl >= cfg.loop_inliers and moved < cfg.loop_max_correction_deg:
                out.append((fi, fj, _rigid(M), inl))
    return out


__all__ = ["OdometryConfig", "OdometryResult", "RGBDFrame", "depth_odometry", "load_odometry", "rgbd_align",
           "rgbd_frame", "save_odometry"]
