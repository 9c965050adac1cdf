"""Step 3: per-frame pose refinement by differentiable volume rendering of the scan (as in SHOWMe).

The scan is a voxel grid (:mod:`~showme.annotate.voxel_scan`, 128³ over its bounding box) with a fixed
density from the mesh and a colour initialised from its texture. Each frame gets a pose correction
over its input (ICP) pose: a rotation from a 2x3 matrix made orthonormal by Gram-Schmidt, about the
scan's centre, and a translation offset (cm). Rays through random hand-object pixels (``rays`` per
frame per iteration) are volume-rendered with trilinear look-ups, samples in a band around the
surface hit found by ray casting under the input pose.

Loss = masked RGB MSE (colours in [0, 1]; rays through the mask and through a ring just outside it
         where the target is black, rendered on black, so the silhouette counts on both sides)
       + λ_smooth · mean squared discrete Laplacian of the corrected trajectory (rotations in degrees,
         translations of the scan centre in cm; the neighbours are constants: stop-gradient)
       + λ_wd · mean squared corrections (weight decay).
The albedo is shaded by an order-2 spherical-harmonics irradiance of the normal in the camera frame,
9 coefficients shared by all frames (the lights are static with the camera; ``shading``), learnt with
the rest.
Adam, ``iterations`` steps, learning rates ``lr_appearance`` (the colour grid, as logits) and
``lr_pose``, both decayed exponentially to ``lr_final`` times their start by the last step (with
random rays the gradients are noisy, and a constant Adam step makes the poses random-walk). A small grid search over (λ_smooth, λ_wd) keeps the run with the lowest RGB loss on a
fixed set of evaluation rays. Finally, each frame keeps its input pose when the refined one does not
lower its own RGB loss.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from showme.annotate.voxel_scan import VoxelScan
from showme.log import logger
from showme.recon.shading import sh_shading


@dataclass
class RefineConfig:
    """Settings of the differentiable-rendering refinement (see the module docstring)."""

    resolution: int = 128
    iterations: int = 250
    rays: int = 500
    samples: int = 32
    band_m: float = 0.015
    lr_appearance: float = 0.05
    lr_pose: float = 5e-3
    lr_final: float = 0.01
    shading: bool = True
    lr_shading: float = 0.01
    grid: list = field(default_factory=lambda: [[1e-4, 1e-4], [3e-5, 1e-4], [3e-4, 1e-4], [1e-4, 1e-3]])
    pool: int = 4000
    ring_px: tuple = (3, 15)
    eval_rays: int = 1000
    device: str = "auto"
    seed: int = 0


@dataclass
class RayPool:
    """Per-frame hand-object pixels: ``uv`` ``Nx2``, observed ``rgb`` ``Nx3`` in [0, 1], ``near``/``far``
    sample band (m along the unit ray), ``frame`` ``N`` (index into the frame list); ``start``/``count``
    per frame."""

    uv: np.ndarray
    rgb: np.ndarray
    near: np.ndarray
    far: np.ndarray
    frame: np.ndarray
    start: np.ndarray
    count: np.ndarray


def build_ray_pool(mesh, frames, images, masks, K_of, poses, pool: int, band: float, seed: int = 0,
                   ring_px: tuple = (3, 15)) -> RayPool:
    """Pick up to ``pool`` pixels per frame in its mask and in a ring ``ring_px`` pixels outside it (the
    masked image is the target: black in the ring, so a misplaced silhouette costs on both sides; the
    first pixels outside the mask are left out, since a depth mask loses its edge pixels), and find their sample
    band by ray casting ``mesh`` under the input pose (a ray that misses it samples around the depth of
    the nearest pixel that hits; with no hit at all, around the scan centre's depth)."""
    import cv2

    rng = np.random.default_rng(seed)

    def disc(r):
        return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    centre = 0.5 * (mesh.vertices.min(0) + mesh.vertices.max(0))
    half = 0.5 * float(np.linalg.norm(mesh.vertices.max(0) - mesh.vertices.min(0)))
    uvs, rgbs, nears, fars, fr, start, count = [], [], [], [], [], [], []
    n = 0
    for k, fid in enumerate(frames):
        m = masks(fid)
        if m is None or not m.any():
            v, u = np.zeros(0, int), np.zeros(0, int)
        else:
            m8 = m.astype(np.uint8)
            ring = (cv2.dilate(m8, disc(ring_px[1])) > 0) & ~(cv2.dilate(m8, disc(ring_px[0])) > 0)
            v, u = np.nonzero(m | ring)
        if len(v) > pool:
            pick = rng.choice(len(v), pool, replace=False)
            v, u = v[pick], u[pick]
        img = images(fid)
        img = img * (m[..., None] > 0) if m is not None else img
        K = K_of(fid)
        P = poses[fid]
        d_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(len(u))], -1)
        d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
        R, t = P[:3, :3], P[:3, 3]
        o = -R.T @ t
        d = d_cam @ R  # R^T d per row
        s_c = float(np.linalg.norm(R @ centre + t))
        near = np.full(len(u), max(0.01, s_c - half))
        far = np.full(len(u), s_c + half)
        if len(u):
            tri, ray, loc = mesh.ray.intersects_id(np.broadcast_to(o, d.shape).copy(), d, multiple_hits=False,
                                                    return_locations=True)
            s_hit = np.linalg.norm(loc - o, axis=1)
            near[ray] = s_hit - band
            far[ray] = s_hit + band
            miss = np.setdiff1d(np.arange(len(u)), ray)
            if len(ray) and len(miss):  # a ray that misses samples around its nearest hit pixel's depth
                from scipy.spatial import cKDTree

                hit_uv = np.stack([u[ray], v[ray]], -1)
                _, j = cKDTree(hit_uv).query(np.stack([u[miss], v[miss]], -1))
                near[miss] = s_hit[j] - band
                far[miss] = s_hit[j] + band
        uvs.append(np.stack([u, v], -1).astype(np.float32))
        rgbs.append(img[v, u].astype(np.float32) / 255.0)
        nears.append(near), fars.append(far), fr.append(np.full(len(u), k))
        start.append(n), count.append(len(u))
        n += len(u)
    return RayPool(np.concatenate(uvs), np.concatenate(rgbs), np.concatenate(nears).astype(np.float32),
                   np.concatenate(fars).astype(np.float32), np.concatenate(fr), np.array(start), np.array(count))


def gram_schmidt(m):
    """``...x2x3`` rows -> ``...x3x3`` rotations (rows b1, b2, b1 x b2)."""
    import torch

    a1, a2 = m[..., 0, :], m[..., 1, :]
    b1 = a1 / a1.norm(dim=-1, keepdim=True)
    b2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = b2 / b2.norm(dim=-1, keepdim=True)
    return torch.stack([b1, b2, torch.cross(b1, b2, dim=-1)], -2)


class _Problem:
    """Tensors of one refinement: the grids, the input poses, the ray pool."""

    def __init__(self, vox: VoxelScan, frames, poses, K_of, pool: RayPool, centre, device, samples: int = 32):
        import torch

        self.torch, self.dev, self.samples = torch, device, samples
        f32 = dict(dtype=torch.float32, device=device)
        self.density = torch.as_tensor(vox.density, **f32)[None, None]
        c = np.clip(vox.colour, 1e-3, 1 - 1e-3)
        self.colour_init = torch.as_tensor(np.log(c / (1 - c)), **f32)[None]
        self.normals = torch.as_tensor(vox.normals, **f32)[None] if vox.normals is not None else None
        self.lo = torch.as_tensor(vox.lo, **f32)
        self.span = torch.as_tensor(vox.hi - vox.lo, **f32)
        P = np.stack([poses[f] for f in frames])
        self.R0 = torch.as_tensor(P[:, :3, :3], **f32)
        self.t0 = torch.as_tensor(P[:, :3, 3], **f32)
        self.centre = torch.as_tensor(centre, **f32)
        self.c0 = torch.einsum("fij,j->fi", self.R0, self.centre) + self.t0  # scan centre in each camera
        self.K = torch.as_tensor(np.stack([K_of(f) for f in frames]), **f32)
        self.pool = pool
        self.uv = torch.as_tensor(pool.uv, **f32)
        self.rgb = torch.as_tensor(pool.rgb, **f32)
        self.near = torch.as_tensor(pool.near, **f32)
        self.far = torch.as_tensor(pool.far, **f32)
        self.frame = torch.as_tensor(pool.frame, dtype=torch.long, device=device)
        self.F = len(frames)

    def corrected(self, r6, dt_cm):
        """Corrected ``R`` (Fx3x3) and ``t`` (Fx3) cam_from_obj, and the scan centre per camera (Fx3)."""
        dR = gram_schmidt(r6)
        R = dR @ self.R0
        c = self.c0 + dt_cm * 0.01
        t = c - self.torch.einsum("fij,j->fi", R, self.centre)
        return R, t, c

    def render(self, colour_logits, R, t, idx, jitter: bool, generator=None, sh=None):
        """Rendered RGB (Mx3) of pool rays ``idx`` under poses ``R, t``; with ``sh`` (9 coefficients)
        each sample's albedo is shaded by the order-2 spherical-harmonics irradiance of its normal
        in the camera frame."""
        torch = self.torch
        import torch.nn.functional as F

        f = self.frame[idx]
        K = self.K[f]
        uv = self.uv[idx]
        x = (uv[:, 0] - K[:, 0, 2]) / K[:, 0, 0]
        y = (uv[:, 1] - K[:, 1, 2]) / K[:, 1, 1]
        d_cam = torch.stack([x, y, torch.ones_like(x)], -1)
        d_cam = d_cam / d_cam.norm(dim=-1, keepdim=True)
        Rf, tf = R[f], t[f]
        d = torch.einsum("mji,mj->mi", Rf, d_cam)
        o = -torch.einsum("mji,mj->mi", Rf, tf)
        S = self.samples
        u = (torch.arange(S, device=self.dev, dtype=torch.float32) + 0.5) / S
        if jitter:
            u = u + (torch.rand((len(idx), S), device=self.dev, generator=generator) - 0.5) / S
        else:
            u = u.expand(len(idx), S)
        near, far = self.near[idx], self.far[idx]
        s = near[:, None] + (far - near)[:, None] * u
        pts = o[:, None] + s[..., None] * d[:, None]
        g = (2 * (pts - self.lo) / self.span - 1).reshape(1, 1, 1, -1, 3)
        sig = F.grid_sample(self.density, g, align_corners=True, padding_mode="zeros").reshape(len(idx), S)
        col = torch.sigmoid(F.grid_sample(colour_logits, g, align_corners=True, padding_mode="border")
                            .reshape(3, len(idx), S)).permute(1, 2, 0)
        if sh is not None and self.normals is not None:
            n = F.grid_sample(self.normals, g, align_corners=True, padding_mode="border").reshape(3, len(idx), S)
            n = torch.einsum("mij,jms->msi", Rf, n)
            n = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-6)
            col = col * sh_shading(n, sh)[..., None]
        delta = ((far - near) / S)[:, None]
        alpha = 1 - torch.exp(-sig * delta)
        trans = torch.cumprod(torch.cat([torch.ones_like(alpha[:, :1]), 1 - alpha[:, :-1] + 1e-7], 1), 1)
        w = alpha * trans
        return (w[..., None] * col).sum(1)


def _laplacian_loss(problem, R, c):
    """Mean squared discrete Laplacian of the corrected rotations (degrees) and scan centres (cm),
    neighbours detached."""
    import roma
    import torch

    if problem.F < 3:
        return torch.zeros((), device=problem.dev)
    Rp, Rc, Rn = R[:-2].detach(), R[1:-1], R[2:].detach()
    a = roma.rotmat_to_rotvec(Rp.transpose(1, 2) @ Rc)
    b = roma.rotmat_to_rotvec(Rc.transpose(1, 2) @ Rn)
    lap_r = torch.rad2deg(a - b)
    lap_t = (c[1:-1] - 0.5 * (c[:-2].detach() + c[2:].detach())) * 100.0
    return (lap_r ** 2).sum(-1).mean() + (lap_t ** 2).sum(-1).mean()


def _run(problem: _Problem, cfg: RefineConfig, lam_smooth: float, lam_wd: float, eval_idx):
    import torch

    gen = torch.Generator(device=problem.dev).manual_seed(cfg.seed)
    F_ = problem.F
    r6 = torch.zeros((F_, 2, 3), device=problem.dev)
    r6[:, 0, 0] = 1.0
    r6[:, 1, 1] = 1.0
    r6_init = r6.clone()
    r6.requires_grad_(True)
    dt = torch.zeros((F_, 3), device=problem.dev, requires_grad=True)
    colour = problem.colour_init.clone().requires_grad_(True)
    sh = torch.zeros(9, device=problem.dev)
    sh[0] = 1.0
    sh.requires_grad_(cfg.shading)
    groups = [{"params": [colour], "lr": cfg.lr_appearance}, {"params": [r6, dt], "lr": cfg.lr_pose}]
    if cfg.shading:
        groups.append({"params": [sh], "lr": cfg.lr_shading})
    opt = torch.optim.Adam(groups)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda it: cfg.lr_final ** (it / max(1, cfg.iterations - 1)))
    start = torch.as_tensor(problem.pool.start, device=problem.dev)
    count = torch.as_tensor(problem.pool.count, device=problem.dev)
    has = count > 0
    for it in range(cfg.iterations):
        pick = torch.floor(torch.rand((F_, cfg.rays), device=problem.dev, generator=gen) * count[:, None].clamp_min(1))
        idx = (start[:, None] + pick.long())[has].reshape(-1)
        R, t, c = problem.corrected(r6, dt)
        pred = problem.render(colour, R, t, idx, jitter=True, generator=gen, sh=sh)
        rgb_loss = ((pred - problem.rgb[idx]) ** 2).mean()
        wd = ((r6 - r6_init) ** 2).sum((1, 2)).mean() + (dt ** 2).sum(-1).mean()
        loss = rgb_loss + lam_smooth * _laplacian_loss(problem, R, c) + lam_wd * wd
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
    with torch.no_grad():
        R, t, c = problem.corrected(r6, dt)
        per_ray = ((problem.render(colour, R, t, eval_idx, jitter=False, sh=sh) - problem.rgb[eval_idx]) ** 2).mean(-1)
    return r6.detach(), dt.detach(), (colour.detach(), sh.detach()), per_ray  # appearance = (colour, shading)


@dataclass
class RefineResult:
    """Refined ``cam_from_obj`` per frame, the chosen (λ_smooth, λ_wd), the RGB loss of every grid
    point, per-frame losses before/after, the frames that kept their input pose, and the run time."""

    poses: dict
    chosen: list
    grid_losses: list
    frame_loss: dict
    kept_input: list
    seconds: float


def refine_poses(mesh, vox: VoxelScan, frames: list[str], poses: dict, images, masks, K_of,
                 cfg: RefineConfig | None = None) -> RefineResult:
    """Refine the ``poses`` (``cam_from_obj`` per frame id) of ``frames`` against their RGB ``images(fid)``
    (``HxWx3`` uint8) inside ``masks(fid)`` (``HxW`` bool); ``K_of(fid)`` is the ``3x3`` intrinsics.
    Frames without a pose or a mask are passed through unchanged."""
    import torch

    from showme.device import torch_device

    cfg = cfg or RefineConfig()
    t_start = time.time()
    dev = torch_device(cfg.device)
    use = [f for f in frames if poses.get(f) is not None]
    pool = build_ray_pool(mesh, use, images, masks, K_of, poses, cfg.pool, cfg.band_m, cfg.seed, tuple(cfg.ring_px))
    keep = pool.count > 0
    use = [f for f, k in zip(use, keep) if k]
    if len(use) < len(keep):
        pool = build_ray_pool(mesh, use, images, masks, K_of, poses, cfg.pool, cfg.band_m, cfg.seed, tuple(cfg.ring_px))
    if not use:
        return RefineResult(dict(poses), [], [], {}, list(frames), time.time() - t_start)
    centre = 0.5 * (mesh.vertices.min(0) + mesh.vertices.max(0))
    problem = _Problem(vox, use, poses, K_of, pool, centre, dev, cfg.samples)
    rng = np.random.default_rng(cfg.seed + 1)
    eval_idx = np.concatenate([s + rng.choice(n, min(n, cfg.eval_rays), replace=False)
                               for s, n in zip(pool.start, pool.count)])
    eval_idx_t = torch.as_tensor(eval_idx, device=dev)
    eval_frame = pool.frame[eval_idx]
    best, grid_losses = None, []
    for lam_s, lam_wd in cfg.grid:
        t0 = time.time()
        r6, dt, appearance, per_ray = _run(problem, cfg, float(lam_s), float(lam_wd), eval_idx_t)
        loss = float(per_ray.mean())
        grid_losses.append({"lambda_smooth": lam_s, "lambda_wd": lam_wd, "rgb_loss": loss,
                            "seconds": round(time.time() - t0, 1)})
        logger.info("refine: λ_smooth %g, λ_wd %g: RGB loss %.5f (%.0f s)", lam_s, lam_wd, loss, time.time() - t0)
        if best is None or loss < best[0]:
            best = (loss, (lam_s, lam_wd), r6, dt, appearance, per_ray)
    _, chosen, r6, dt, appearance, per_ray = best
    with torch.no_grad():
        R0, t0_ = problem.R0, problem.t0
        before = ((problem.render(appearance[0], R0, t0_, eval_idx_t, jitter=False, sh=appearance[1])
                   - problem.rgb[eval_idx_t]) ** 2).mean(-1)
        R, t, _ = problem.corrected(r6, dt)
    before, after = before.cpu().numpy(), per_ray.cpu().numpy()
    out = dict(poses)
    frame_loss, kept = {}, []
    R, t = R.cpu().numpy().astype(np.float64), t.cpu().numpy().astype(np.float64)
    for k, fid in enumerate(use):
        sel = eval_frame == k
        lb, la = float(before[sel].mean()), float(after[sel].mean())
        frame_loss[fid] = {"before": round(lb, 6), "after": round(la, 6)}
        if la < lb:
            P = np.eye(4)
            P[:3, :3], P[:3, 3] = R[k], t[k]
            out[fid] = P
        else:
            kept.append(fid)
    kept += [f for f in frames if f not in frame_loss]
    secs = time.time() - t_start
    logger.info("refine: %d frames in %.0f s, λ = %s; %d kept their input pose", len(use), secs, chosen, len(kept))
    return RefineResult(out, list(chosen), grid_losses, frame_loss, kept, secs)
