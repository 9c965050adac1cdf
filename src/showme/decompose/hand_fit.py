"""The parametric hand fitted to a reconstructed hand-object surface.

1. **Keypoints**: the detector's 2-D keypoints of every frame, triangulated through the stage-1 poses
   (re-weighted by their reprojection error, so the frames the detector gets wrong count little),
   then the hand's 21 keypoints fitted to them (Procrustes, then pose and shape by L-BFGS:
   :func:`showme.annotate.hand_fit.fit_hand_keypoints`).
2. **Surface**: the objective of the annotation pipeline's registration, but on a surface whose object
   part is unknown: the mean squared distance from the surface points near the hand (within
   ``near_m`` of the keypoint fit, so the object's points do not pull the hand onto the object) to the
   hand surface, plus the reverse term (each hand point to its nearest surface point, truncated at
   ``reverse_cap_m``: the hand's side against the object is not on the surface), plus the 2-D keypoint
   reprojection over the frames (each error in metres at the keypoint's depth, soft-L1 beyond
   ``reproj_scale_px``), plus a penetration term against the object part when it is known
   (:func:`penetration`), all by L-BFGS from the keypoint fit.

Units: metres; the surface and the poses must be metric (:func:`showme.decompose.pipeline` rescales
SfM poses first).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from showme.log import logger


@dataclass
class SurfaceFitConfig:
    """Settings of the surface stage (metres, pixels).

    Attributes:
        near_m: surface points within this distance of the current hand make the data term (0: every
            point given, when they are the hand's alone, as from label masks).
        reverse_weight, reverse_cap_m: weight of the hand-to-surface term and its truncation.
        reproj_weight: weight of the 2-D keypoint term (its errors in metres at the keypoint's depth).
        reproj_scale_px: soft-L1 width of a keypoint's reprojection error.
        penetration_weight: weight of the squared depth of hand points inside the object part.
        hand_samples: points on the hand surface that stand for it.
        surface_samples: points of the reconstructed surface near the hand, at most.
        iterations: L-BFGS iterations (in three restarts that refresh the nearest-point pairings).
        pose_prior, shape_prior: weights of the squared pose (radians) and shape parameters.
    """

    near_m: float = 0.012
    reverse_weight: float = 1.0
    reverse_cap_m: float = 0.008
    reproj_weight: float = 0.05
    reproj_scale_px: float = 6.0
    penetration_weight: float = 10.0
    hand_samples: int = 6000
    surface_samples: int = 20000
    iterations: int = 90
    pose_prior: float = 1e-6
    shape_prior: float = 1e-6
    seed: int = 0


@dataclass
class FrameKeypoints:
    """The detector's 2-D keypoints of the frames where it found the hand: ``uv`` ``Fx21x2`` pixels,
    ``score`` ``F``, intrinsics ``K`` ``Fx3x3`` and ``cam_from_obj`` ``Fx4x4`` (metres)."""

    uv: np.ndarray
    score: np.ndarray
    K: np.ndarray
    poses: np.ndarray

    def __len__(self) -> int:
        return len(self.uv)


def triangulated_keypoints(frames: FrameKeypoints, min_views: int = 5) -> np.ndarray | None:
    """The 21 keypoints in the object frame (``21x3``, the poses' units) from every frame's detection;
    ``None`` when a keypoint has fewer than ``min_views`` detections."""
    from showme.poses.hybrid import triangulate_keypoints

    return triangulate_keypoints(frames.poses, frames.uv, frames.K, min_views=min_views)


def penetration(points, object_points: np.ndarray, object_normals: np.ndarray, tree: cKDTree):
    """Per point (``Nx3`` torch), the squared depth under the object part's surface (0 outside): the
    signed distance along the outward normal of its nearest object point (``object_points`` /
    ``object_normals`` ``Mx3``, ``tree`` over the points)."""
    import torch

    _, j = tree.query(points.detach().numpy(), workers=-1)
    q = torch.as_tensor(object_points[j])
    n = torch.as_tensor(object_normals[j])
    depth = torch.relu(-((points - q) * n).sum(-1))
    return depth ** 2


def fit_to_surface(model, params, surface_pts: np.ndarray, frames: FrameKeypoints | None, cfg: SurfaceFitConfig,
                   object_part: tuple[np.ndarray, np.ndarray] | None = None, mirror: bool = False) -> dict:
    """Refine ``params`` (pose, shape, rotation vector, translation; torch, in place) on the surface
    objective (module docstring). ``surface_pts`` ``Nx3`` samples of the reconstruction (m); ``frames``
    the 2-D keypoints (or ``None``); ``object_part`` the object's points and outward normals for the
    penetration term; ``mirror``: a left hand (the model's x mirrored). Returns the terms before and
    after (mm², px) and the seconds."""
    import torch

    from showme.annotate.hand_fit import _lbfgs, _rigid, opt_zero, surface_sampler

    t0 = time.perf_counter()
    pose, shape, g, t = params
    flip = torch.tensor([-1.0 if mirror else 1.0, 1.0, 1.0], dtype=torch.float64)
    rng = np.random.default_rng(cfg.seed)
    fsel, bary = surface_sampler(model, pose, shape, cfg.hand_samples, rng)

    def placed():
        V, kp = model.forward(pose, shape)
        return _rigid(g, t, V * flip), _rigid(g, t, kp * flip)

    def hand_points(V):
        return (bary[:, :, None] * V[fsel]).sum(1)

    surf_tree = cKDTree(surface_pts)
    obj_tree = None if object_part is None or not len(object_part[0]) else cKDTree(object_part[0])
    if frames is not None and len(frames):
        Kt, Tt = torch.as_tensor(frames.K), torch.as_tensor(frames.poses)
        uv = torch.as_tensor(frames.uv)
        wts = torch.as_tensor(np.clip(frames.score, 0.05, 1.0))
    state = {}

    def near_points():
        """The surface points near the current hand (the data term's; all of them with ``near_m`` 0),
        at most ``surface_samples``."""
        if cfg.near_m > 0:
            with torch.no_grad():
                S = hand_points(placed()[0]).numpy()
            d, _ = cKDTree(S).query(surface_pts, workers=-1)
            idx = np.flatnonzero(d < cfg.near_m)
        else:
            idx = np.arange(len(surface_pts))
        if len(idx) > cfg.surface_samples:
            idx = np.sort(rng.choice(idx, cfg.surface_samples, replace=False))
        state["P"] = torch.as_tensor(surface_pts[idx])

    def terms():
        V, kp = placed()
        S = hand_points(V)
        P = state["P"]
        out = {}
        if len(P):
            _, j = cKDTree(S.detach().numpy()).query(P.numpy(), workers=-1)
            out["data"] = ((P - S[torch.as_tensor(j)]) ** 2).sum(-1).mean()
        else:
            out["data"] = S.sum() * 0
        _, k = surf_tree.query(S.detach().numpy(), workers=-1)
        rev = ((S - torch.as_tensor(surface_pts[k])) ** 2).sum(-1)
        out["reverse"] = torch.clamp(rev, max=cfg.reverse_cap_m ** 2).mean()
        if frames is not None and len(frames):
            Xc = torch.einsum("fij,kj->fki", Tt[:, :3, :3], kp) + Tt[:, None, :3, 3]
            z = Xc[..., 2].clamp_min(1e-3)
            proj = torch.einsum("fij,fkj->fki", Kt, Xc)
            e_px = ((proj[..., :2] / proj[..., 2:].clamp_min(1e-6) - uv) ** 2).sum(-1)
            c = cfg.reproj_scale_px
            robust = 2 * c * c * (torch.sqrt(1 + e_px / (c * c)) - 1)  # soft-L1, px²
            scale = (z / Kt[:, None, 0, 0]) ** 2  # px² -> m² at the keypoint's depth
            out["reproj"] = (wts[:, None] * robust * scale.detach()).sum() / (wts.sum() * kp.shape[0])
            state["reproj_px"] = float(torch.sqrt(e_px.detach()).median())
        if obj_tree is not None:
            out["penetration"] = penetration(S, object_part[0], object_part[1], obj_tree).mean()
        return out

    def total(tm):
        return (tm["data"] + cfg.reverse_weight * tm["reverse"] + cfg.reproj_weight * tm.get("reproj", 0.0)
                + cfg.penetration_weight * tm.get("penetration", 0.0)
                + cfg.pose_prior * (pose ** 2).sum() + cfg.shape_prior * (shape ** 2).sum())

    def report():
        with torch.no_grad():
            tm = terms()
        out = {k: round(float(v) * 1e6, 4) for k, v in tm.items()}  # mm²
        if "reproj_px" in state:
            out["reproj_median_px"] = round(state["reproj_px"], 2)
        return out

    near_points()
    before = report()
    params_list = [pose, shape, g, t]

    def closure():
        opt_zero(params_list)
        loss = total(terms())
        loss.backward()
        return loss

    for _ in range(3):
        near_points()
        _lbfgs(params_list, closure, max(1, cfg.iterations // 3))
    near_points()
    after = report()
    seconds = time.perf_counter() - t0
    logger.info("hand fit to the surface: data %.2f -> %.2f mm², %d surface points near the hand, %.1f s",
                before["data"], after["data"], len(state["P"]), seconds)
    return {"before_mm2": before, "after_mm2": after, "near_points": int(len(state["P"])), "seconds": round(seconds, 2)}


def placed_hand(model, params, mirror: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The hand's vertices ``Vx3`` and 21 keypoints ``21x3`` in the object frame (m) for ``params``."""
    import torch

    from showme.annotate.hand_fit import _rigid

    pose, shape, g, t = params
    flip = torch.tensor([-1.0 if mirror else 1.0, 1.0, 1.0], dtype=torch.float64)
    with torch.no_grad():
        V, kp = model.forward(pose, shape)
        return _rigid(g, t, V * flip).numpy(), _rigid(g, t, kp * flip).numpy()
