"""Silhouette coherence: camera poses checked, and optionally refined, against the hand-object masks.

Without depth, on an object with little texture or a symmetric one, SfM can register frames with
wrong poses (a model whose sides were matched onto each other, a model of the still background).
The masks are a cue SfM does not use, and the hand makes the silhouettes asymmetric even where the
object is not. With the right poses, every pixel of a frame's mask sees a ray that meets the visual
hull of the other frames (silhouette coherence, as in Hernández, Schmitt & Cipolla, PAMI 2007); a
wrong pose carves the hull away where the other frames need it, and its own rays miss their hull.

For a ray ``r`` of frame ``i`` through a mask pixel,

    c(r) = soft max over points x on r of  (the quantile-lowest over frames v != i of D_v(pi_v(x)))

where ``D_v`` is frame ``v``'s signed distance image (:mod:`showme.masks.distance`, pixels at the
working resolution ``max_side``, > 0 inside its mask) and ``pi_v`` its projection, the points spread
over the hand-object's depth range (:func:`object_extent`): ``c(r) >= 0`` when the ray meets the hull,
``quantile`` of the frames allowed to disagree (one wrong mask or pose does not carve alone), and
``-c(r)`` is by how many pixels it misses.

- :func:`miss_shares`: per frame, the share of its mask rays that miss the others' hull by more than
  ``miss_px``: what ``hybrid``'s RGB-only route checks its SfM frames and models with.
- :func:`refine_by_coherence`: every frame's pose corrected at once to make the frames coherent (a
  Cauchy penalty on the misses, priors on the corrections); an option, not a default: from a start a
  few degrees off every frame it brings the poses closer to the truth, but from the RGB-only route's
  poses on the bench it made the silhouettes agree with wrong poses (docs/poses.md).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from showme.log import logger


@dataclass
class SilhouetteConfig:
    """Settings of :func:`miss_shares` and :func:`refine_by_coherence` (pixels at the working resolution)."""

    max_side: int = 320  # masks resampled so that their longer side is at most this many pixels
    samples: int = 48  # points per ray over the hand-object's depth range
    quantile: float = 0.05  # share of the carving frames allowed to disagree
    softness_px: float = 0.5  # width of the soft maximum along a ray
    miss_px: float = 1.0  # a ray misses the hull when c(r) < -miss_px
    check_rays: int = 48  # rays per frame of miss_shares
    check_carvers: int = 64  # frames (spread over the video) the check carves with
    iterations: int = 400  # steps of refine_by_coherence
    views_per_step: int = 8  # frames whose rays one step draws
    rays_per_view: int = 96
    carving_views: int = 48  # frames each step's rays are checked against
    robust_px: float = 2.0  # width of the Cauchy penalty
    lr: float = 0.01  # Adam step, radians and object sizes
    sigma_step_deg: float = 0.5  # prior on a correction's change from one frame to the next
    sigma_deg: float = 30.0  # prior on a correction's size
    min_frames: int = 12  # fewer frames with a mask: nothing checked or refined
    # refine_by_coherence keeps its poses only when they bring the misfit under this: masks that no poses
    # make agree are too rough to pull the poses with (None: no limit)
    max_end_misfit: float | None = None
    seed: int = 0

    def to_dict(self) -> dict:
        return asdict(self)

    def __post_init__(self):
        if not 0.0 <= self.quantile < 0.5:
            raise ValueError(f"quantile={self.quantile} must be in [0, 0.5)")
        for key in ("max_side", "samples", "check_rays", "check_carvers", "views_per_step", "rays_per_view",
                    "carving_views", "min_frames"):
            if getattr(self, key) < 1:
                raise ValueError(f"{key}={getattr(self, key)} must be a positive count")
        if self.iterations < 0:
            raise ValueError(f"iterations={self.iterations} must be >= 0")
        if self.max_end_misfit is not None and not self.max_end_misfit >= 0:
            raise ValueError(f"max_end_misfit={self.max_end_misfit} must be >= 0 (or None: no limit)")


class Frames:
    """The frames' signed distance images at the working resolution, their mask pixels and their
    cameras (torch, on ``device``)."""

    def __init__(self, masks: list[np.ndarray], Ks: np.ndarray, max_side: int, device):
        import torch

        from showme.masks.distance import signed_distance_image

        H, W = masks[0].shape
        f = max(1, int(math.ceil(max(H, W) / max_side)))
        h, w = H // f, W // f
        self.device = device
        small = [m[:h * f, :w * f].reshape(h, f, w, f).mean(axis=(1, 3)) >= 0.5 for m in masks]
        sdt = np.stack([signed_distance_image(m, margin=64) for m in small])
        self.sdt = torch.from_numpy(sdt)[:, None].to(device)  # F,1,h,w
        K = np.array(Ks, dtype=np.float64)
        K[:, :2, :2] /= f
        K[:, :2, 2] = (K[:, :2, 2] + 0.5) / f - 0.5  # pixel centres at integers at both resolutions
        self.K = torch.as_tensor(K, dtype=torch.float32, device=device)
        self.Kinv = torch.linalg.inv(self.K)
        self.inside = [np.argwhere(m)[:, ::-1].astype(np.float32) for m in small]  # (u, v)

    def distances(self, views, R, t, X):
        """Signed distances (``len(views) x N``, pixels) of points ``X`` (``Nx3``, object frame) in
        frames ``views`` with poses ``R`` / ``t`` (``Vx3x3``, ``Vx3``); behind a camera counts as inside."""
        import torch

        from showme.masks.distance import sample_at_projections

        d, z, _ = sample_at_projections(self.sdt[views], self.K[views], R, t, X)
        return torch.where(z > 1e-6, d, torch.full_like(d, 64.0))


def object_extent(poses: np.ndarray, Ks: np.ndarray, masks: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """The hand-object's centre (object frame, m: the point nearest to the rays through the masks'
    centroids, with a small pull towards the object origin's median depth on the cameras' mean axis)
    and radius (m: the masks' 95th-percentile pixel distance from their centroid at the centre's
    depth, median over frames, times 1.25)."""
    from showme.geometry.camera import nearest_point_equations

    origins, dirs, rays = [], [], []
    for T, K, m in zip(poses, Ks, masks):
        uv = np.argwhere(m)[:, ::-1].astype(float)
        c = uv.mean(0)
        R, t = T[:3, :3], T[:3, 3]
        d = R.T @ np.linalg.solve(K, [c[0], c[1], 1.0])
        origins.append(-R.T @ t)
        dirs.append(d / np.linalg.norm(d))
        rays.append((uv, c, K))
    A, b = nearest_point_equations(np.array(origins), np.array(dirs))
    # a small pull towards the point at the object origin's median depth on the mean ray, so that
    # cameras without baseline (a model of the still background) still get a centre
    o = -np.einsum("nji,nj->ni", poses[:, :3, :3], poses[:, :3, 3])
    d = np.einsum("nji,j->ni", poses[:, :3, :3], [0.0, 0.0, 1.0])
    p0 = (o + d * np.median(poses[:, 2, 3])).mean(0)
    eps = 1e-3 * np.trace(A) / 3
    centre = np.linalg.solve(A + eps * np.eye(3), b + eps * p0)
    radii = [np.percentile(np.linalg.norm(uv - c, axis=1), 95) * (T[:3, :3] @ centre + T[:3, 3])[2] / K[0, 0]
             for T, (uv, c, K) in zip(poses, rays)]
    return centre, 1.25 * float(np.median(radii))


def _spread(frames: np.ndarray, n: int) -> np.ndarray:
    """At most ``n`` of ``frames``, evenly spread over them."""
    return frames[np.unique(np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int))]


def _setup(poses, Ks, masks, cfg: SilhouetteConfig, device):
    """The frames with a mask, their :class:`Frames`, and the hand-object's centre (tensor) and radius."""
    import torch

    from showme.device import torch_device

    has_mask = np.array([m is not None and bool(np.any(m)) for m in masks])
    seen = np.flatnonzero(has_mask)
    if len(seen) < cfg.min_frames:
        return seen, None, None, None
    dev = device or torch_device()
    blank = np.zeros_like(masks[seen[0]])
    fr = Frames([m if h else blank for m, h in zip(masks, has_mask)], Ks, cfg.max_side, dev)
    centre, radius = object_extent(np.asarray(poses)[seen], np.asarray(Ks)[seen], [masks[i] for i in seen])
    return seen, fr, torch.as_tensor(centre, dtype=torch.float32, device=dev), radius


def miss_shares(poses: np.ndarray, Ks: np.ndarray, masks: list[np.ndarray | None], cfg: SilhouetteConfig,
                device=None) -> np.ndarray:
    """Per frame (``F``, NaN where the mask is missing or empty, all NaN with fewer than ``min_frames``
    masks), the share of ``check_rays`` rays through its mask that miss the hull of the others
    (``check_carvers`` frames spread over the video) by more than ``miss_px``; poses ``Fx4x4``
    cam_from_obj (any consistent scale), intrinsics ``Fx3x3``."""
    import torch

    out = np.full(len(poses), np.nan)
    seen, fr, centre, radius = _setup(poses, Ks, masks, cfg, device)
    if fr is None:
        return out
    rng = np.random.default_rng(cfg.seed)
    P = torch.as_tensor(np.asarray(poses), dtype=torch.float32, device=fr.device)
    carvers = torch.as_tensor(_spread(seen, cfg.check_carvers), device=fr.device)
    with torch.no_grad():
        for s in range(0, len(seen), 16):
            views = seen[s:s + 16]
            uv = torch.stack([torch.as_tensor(fr.inside[k][rng.integers(0, len(fr.inside[k]), cfg.check_rays)],
                                              device=fr.device) for k in views])
            c = _coherence(fr, P[:, :3, :3], P[:, :3, 3], views, uv, carvers, centre, radius, cfg.samples,
                           cfg.quantile, cfg.softness_px)
            out[views] = (c < -cfg.miss_px).float().mean(1).cpu().numpy()
    return out


def _rays(fr: Frames, k: int, R, t, uv, centre, radius: float, samples: int):
    """Points (``rays x samples x 3``, object frame) along the rays of frame ``k``'s pixels ``uv``."""
    import torch

    d_cam = torch.cat([uv, torch.ones_like(uv[:, :1])], dim=-1) @ fr.Kinv[k].T  # z = 1
    d = d_cam @ R  # object frame (R^T d), depth-scaled
    o = -(R.T @ t)
    zc = (R @ centre + t)[2]
    depth = zc - radius + 2 * radius * (torch.arange(samples, device=uv.device) + 0.5) / samples
    return o + d[:, None] * depth[None, :, None]


def _coherence(fr: Frames, R, t, rays_from, uv, carvers, centre, radius: float, samples: int, quantile: float,
               softness: float):
    """``c(r)`` (``len(rays_from) x rays``, pixels) of rays through pixels ``uv`` of frames ``rays_from``
    against the ``quantile`` hull of the frames ``carvers`` other than the ray's own."""
    import torch

    X = torch.stack([_rays(fr, int(k), R[k], t[k], uv[j], centre, radius, samples) for j, k in enumerate(rays_from)])
    shape = X.shape[:3]
    d = fr.distances(carvers, R[carvers], t[carvers], X.reshape(-1, 3)).reshape(len(carvers), *shape)
    own = carvers[:, None] == torch.as_tensor(rays_from, device=d.device)[None, :]
    d = d.masked_fill(own[:, :, None, None], float("inf"))
    q = torch.kthvalue(d, 1 + int(quantile * (len(carvers) - 1)), dim=0).values
    return softness * torch.logsumexp(q / softness, dim=-1)


def refine_by_coherence(poses: np.ndarray, Ks: np.ndarray, masks: list[np.ndarray | None], cfg: SilhouetteConfig,
                        device=None) -> tuple[np.ndarray, dict]:
    """Every frame's pose (``Fx4x4``, frame order) corrected at once so that each frame's mask rays
    meet the hull of the others: per step, rays of ``views_per_step`` random frames against a random
    ``carving_views`` of the others, the Cauchy misfit, plus priors on the corrections' change from
    frame to frame (``sigma_step_deg``) and their size (``sigma_deg``); Adam, the step cosine-decayed
    to a tenth, the frames' mean correction removed after each step (the gauge)."""
    import torch

    from showme.geometry.corrections import corrected_poses

    poses = np.array(poses, dtype=np.float64)
    info = {"settings": cfg.to_dict()}
    seen, fr, centre, radius = _setup(poses, Ks, masks, cfg, device)
    if fr is None or cfg.iterations == 0:
        info["skipped"] = f"{len(seen)} frame(s) with a mask" if fr is None else "no iterations"
        return poses, info
    dev = fr.device
    has_mask = np.zeros(len(poses), bool)
    has_mask[seen] = True
    P = torch.as_tensor(poses, dtype=torch.float32, device=dev)
    R0, t0 = P[:, :3, :3], P[:, :3, 3]
    F_ = len(poses)
    xi = torch.zeros(F_, 6, device=dev, requires_grad=True)
    opt = torch.optim.Adam([xi], lr=cfg.lr)
    rng = np.random.default_rng(cfg.seed)
    s_step, s_size = math.radians(cfg.sigma_step_deg), math.radians(cfg.sigma_deg)
    n_views, n_carve = min(cfg.views_per_step, len(seen)), min(cfg.carving_views, len(seen))
    free = torch.as_tensor(has_mask, device=dev)[:, None].float()

    def draw(px, n):
        return torch.as_tensor(px[rng.integers(0, len(px), n)], device=dev)

    def misfit(R, t, views, carvers, uv):
        c = _coherence(fr, R, t, views, uv, carvers, centre, radius, cfg.samples, cfg.quantile, cfg.softness_px)
        return torch.log1p((torch.relu(-c) / cfg.robust_px) ** 2)

    check_views = _spread(seen, cfg.check_carvers)
    check_carvers = torch.as_tensor(check_views, device=dev)
    check_uv = torch.stack([draw(fr.inside[k], cfg.check_rays) for k in check_views])
    with torch.no_grad():
        before = float(misfit(R0, t0, check_views, check_carvers, check_uv).mean())
    for it in range(cfg.iterations):
        for g in opt.param_groups:
            g["lr"] = cfg.lr * (0.1 + 0.45 * (1 + math.cos(math.pi * it / cfg.iterations)))
        views = rng.choice(seen, n_views, replace=False)
        carvers = torch.as_tensor(np.sort(rng.choice(seen, n_carve, replace=False)), device=dev)
        uv = torch.stack([draw(fr.inside[k], cfg.rays_per_view) for k in views])
        R, t = corrected_poses(R0, t0, xi * free, centre, radius)
        data = misfit(R, t, views, carvers, uv).mean()
        step = ((xi[1:] - xi[:-1]) ** 2).sum(-1).mean() / s_step ** 2 if F_ > 1 else xi.sum() * 0
        loss = data + (step + (xi ** 2).sum(-1).mean() / s_size ** 2) / F_
        opt.zero_grad()
        loss.backward()
        opt.step()
        with torch.no_grad():
            xi -= (xi * free).sum(0, keepdim=True) / free.sum()
    with torch.no_grad():
        R, t = corrected_poses(R0, t0, xi * free, centre, radius)
        after = float(misfit(R, t, check_views, check_carvers, check_uv).mean())
    rough = cfg.max_end_misfit is not None and after > cfg.max_end_misfit
    kept = after < before and not rough
    rot = np.degrees(np.linalg.norm(xi.detach().cpu().numpy()[seen, :3], axis=1))
    info.update(misfit_before=before, misfit_after=after, kept=kept, median_correction_deg=float(np.median(rot)),
                max_correction_deg=float(rot.max()))
    if rough:
        info["skipped"] = (f"the masks still disagree after it (misfit {after:.3f} > {cfg.max_end_misfit}): too rough "
                           "to refine with")
    logger.info("silhouette coherence: misfit %.3f -> %.3f (%s), corrections median %.1f°, max %.1f°", before,
                after, "kept" if kept else "not kept", info["median_correction_deg"], info["max_correction_deg"])
    if not kept:
        return poses, info
    out = np.tile(np.eye(4), (F_, 1, 1))
    out[:, :3, :3], out[:, :3, 3] = R.cpu().numpy(), t.cpu().numpy()
    return out, info
