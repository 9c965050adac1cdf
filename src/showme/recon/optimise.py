"""The shared machinery of the optimised surfaces (``fdr``, ``sdf``): set-up from the visual hull,
coarse-to-fine stages, batches of rays, regularisers, Ctrl-C, mesh extraction.

A method subclasses :class:`GridSurfaceMethod` and implements
:meth:`~GridSurfaceMethod.render_loss` for one batch of rays.
"""

from __future__ import annotations

import math
import time
from contextlib import nullcontext
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np

from showme.log import logger
from showme.recon.base import ReconMethod, ReconResult
from showme.recon.grid import FieldGrid, Lattice, eikonal_smoothness, sh_colour
from showme.recon.hull_alpha import select_alpha
from showme.recon.mesh_extract import field_to_mesh
from showme.recon.pose_refine import PoseCorrections
from showme.recon.profile import Profile
from showme.recon.rays import RaySampler, box_intersection, pixel_rays
from showme.recon.row_tables import RowAdam
from showme.recon.shading import sh_shading, unshaded_coeffs
from showme.recon.silhouettes import SilhouetteStack
from showme.recon.views import ViewSet
from showme.settings import Settings, setting
from showme.recon.vh import VisualHull, find_box, robust_hull_field


def march_to_surface(grid: FieldGrid, o, d, near, far, samples: int):
    """Coarse march (no gradients) of ``M`` rays through the box: ``(hit, t_hit, t_min)``.

    ``hit``: the ray enters the surface (SDF from > 0 to <= 0); ``t_hit``: the
    first crossing, refined by the secant rule (meaningless where not hit);
    ``t_min``: the sample of smallest SDF (the ray's closest approach).
    """
    import torch

    with torch.no_grad():
        M = len(o)
        tc = near[:, None] + (far - near)[:, None] * torch.linspace(0, 1, samples, device=o.device)[None]
        fc = grid.sdf_nograd((o[:, None] + tc[..., None] * d[:, None]).reshape(-1, 3)).reshape(M, samples)
        cross = (fc[:, :-1] > 0) & (fc[:, 1:] <= 0)
        hit = cross.any(1)
        j = cross.float().argmax(1)
        f0 = torch.gather(fc, 1, j[:, None])[:, 0]
        f1 = torch.gather(fc, 1, (j + 1).clamp_max(samples - 1)[:, None])[:, 0]
        step = (far - near) / (samples - 1)
        t_hit = torch.gather(tc, 1, j[:, None])[:, 0] + step * f0 / (f0 - f1).clamp_min(1e-9)
        t_min = torch.gather(tc, 1, fc.argmin(1)[:, None])[:, 0]
    return hit, t_hit, t_min


def redistance(field: np.ndarray, voxel: float, band_voxels: float = 4.0) -> np.ndarray:
    """A distance-like ``IxJxK`` field (any positive scale, e.g. the hull's kth silhouette distance) made
    closer to a signed distance: ``f / |grad f|`` (first-order distance to the zero level) within
    ``band_voxels`` of it, clipped to +-``band_voxels`` voxels beyond. Signs, hence the surface's
    topology and cell crossings, are kept."""
    f = np.asarray(field, dtype=np.float64)
    g = np.linalg.norm(np.stack(np.gradient(f, voxel)), axis=0)
    band = band_voxels * voxel
    d = np.where(g > 0.05, f / np.maximum(g, 0.05), np.sign(f) * band)
    return np.clip(d, -band, band).astype(np.float32)


class Batch:
    """One batch of rays that enter the box: origins/directions (object frame), box entry/exit, targets,
    view ids, and the coarse march's ``hit`` / ``t_hit`` / ``t_min`` (:func:`march_to_surface`)."""

    def __init__(self, **kw):
        self.__dict__.update(kw)


@dataclass(frozen=True)
class GridSurfaceSettings(Settings):
    """Settings shared by the grid-SDF methods; a stage's overrides (a fourth element of a ``stages``
    entry) are any of them but ``stages``."""

    owner: ClassVar[str] = "grid surface"
    stages: list = setting([[64, 400, 4.0], [128, 600, 2.0], [192, 600, 0.0]],
                           "[resolution, iterations, blur_px] per stage, coarse to fine, optionally with a fourth "
                           "element: a dict of settings that replace these for that stage")
    rays: int = setting(2048, "rays per batch")
    coarse_samples: int = setting(64, "steps of the coarse march that finds the first surface crossing")
    lr_sdf: float = setting(0.05, "the SDF's learning rate, voxels per step")
    lr_colour: float = setting(0.05, "the colour's learning rate")
    w_eikonal: float = setting(0.1, "weight of the eikonal term")
    w_smooth: float = setting(0.01, "weight of the smoothness (Laplacian) term")
    reg_points: Literal["random", "rays"] = setting(
        "random", "where the eikonal and smoothness terms are taken: random lattice vertices, or near the batch's "
        "surface crossings")
    lr_decay: float = setting(1.0, "the SDF and colour learning rates cosine-decayed over each stage to this fraction")
    alpha_init: float | Literal["auto"] = setting(
        0.0, "the initial hull's alpha as a fraction of the views, or auto (the tolerance whose hull best "
        "reprojects onto the masks)")
    refine_poses: bool = setting(False, "refine the camera poses")
    lr_pose: float = setting(1e-3, "the pose corrections' learning rate (cosine-decayed)")
    views_per_batch: int = setting(32, "views a batch's rays come from when the poses are refined")
    pose_stages: int | None = setting(None, "stages that refine the poses (null: all but the last)")
    w_pose_prior: float = setting(1.0, "weight of the prior that keeps the poses near their start")
    log_every: int = setting(200, "iterations between log lines")
    seed: int = setting(0, "random seed")
    device: str = setting("auto", "torch device: auto (a GPU when there is one), cpu, cuda...")
    init_redistance: bool = setting(False, "the initial hull field made a first-order signed distance")
    init_band_voxels: float = setting(4.0, "the band of that redistancing, voxels")
    colour_model: Literal["view_sh", "shaded"] = setting(
        "view_sh", "view_sh: a degree-1 SH colour of the view direction per point; shaded: an albedo per point "
        "times one irradiance of the camera-frame normal shared by all frames")
    lr_shading: float = setting(0.01, "the shared irradiance's learning rate (shaded)")
    shading_normal_grad: bool = setting(True, "the colour loss reaches the SDF through the normals (shaded)")
    pose_knot_frames: int = setting(1, "1: a pose correction per view; k > 1: piecewise linear in the frame order, "
                                       "a knot every k views")
    window_voxels: float = setting(4.0, "half-width of a ray's window around its first crossing, voxels")

    def check(self) -> None:
        for entry in self.stages:
            ok = (isinstance(entry, list) and len(entry) in (3, 4)
                  and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in entry[:3])
                  and (len(entry) == 3 or isinstance(entry[3], dict)))
            if not ok:
                self.fail("stages", "a list of [resolution, iterations, blur_px] (and an optional dict)",
                          "e.g. --set 'stages=[[192, 1000, 0.0]]'")
            if len(entry) == 4:
                self.check_overrides("stages", entry[3], exclude=("stages",))


class GridSurfaceMethod(ReconMethod):
    """Base of the grid-SDF methods (:class:`GridSurfaceSettings`).

    Stages run coarse to fine (:meth:`stage_plan`); ``self.stage`` is the settings of the stage that
    runs (the method's ``conf`` with the stage's overrides, a new object per stage), read by the
    per-batch code; ``self.conf`` never changes.
    """

    needs_rgb = True
    Settings = GridSurfaceSettings

    # ------------------------------------------------------------------ set-up
    def setup(self, views: ViewSet):
        import torch

        from showme.device import torch_device

        self.device = torch_device(self.stage.device)
        torch.manual_seed(self.stage.seed)
        self.views = views
        stack = SilhouetteStack(views.views, self.device)
        # the box from the paper's robust hull (tolerant of bad views), the start from a stricter one
        alpha, beta = VisualHull().thresholds(len(views))
        self.lo, self.hi = find_box(stack, views, alpha, beta)
        self.size = float(np.max(self.hi - self.lo))
        res0 = int(self.conf.stages[0][0])
        if self.stage.alpha_init == "auto":
            alpha0, self.alpha_scores = select_alpha(stack, views, self.lo, self.hi, beta)
        else:
            alpha0, self.alpha_scores = int(len(views) * float(self.stage.alpha_init)), None
        hull = robust_hull_field(stack, self.lo, self.hi, res0, min(32, res0), alpha0, beta)
        self.alpha0 = alpha0
        del stack
        lat = Lattice(tuple(hull.lo.tolist()), hull.voxel, tuple(hull.values.shape))
        if self.stage.init_redistance:
            init = redistance(-hull.values, hull.voxel, band_voxels=float(self.stage.init_band_voxels))
        else:
            init = np.clip(-hull.values, -4 * hull.voxel, 4 * hull.voxel)
        shaded = self.stage.colour_model == "shaded"
        self.grid = FieldGrid(lat, torch.from_numpy(init), self.device, colour_dim=3 if shaded else 12)
        self.shading = unshaded_coeffs(self.device).requires_grad_(shaded)
        self.sampler = RaySampler(views.views, seed=self.stage.seed,
                                  views_per_batch=self.stage.views_per_batch if self.stage.refine_poses else None)
        self.images = torch.from_numpy(np.stack([v.rgb for v in views.views])).to(self.device)  # V,H,W,3 uint8
        self.classes = torch.from_numpy(np.stack([v.classes for v in views.views])).to(self.device)
        self.K = torch.from_numpy(views.intrinsics()).float().to(self.device)
        self.poses = PoseCorrections(views.poses(), self.device, enabled=self.stage.refine_poses,
                                     centre=(self.lo + self.hi) / 2, scale=self.size,
                                     knot_spacing=self.stage.pose_knot_frames)
        self.targets = self.images
        self.extra_setup()

    def extra_setup(self) -> None:
        """Hook: method-specific parameters."""

    def extra_parameter_groups(self) -> list:
        """Hook: method-specific dense parameters as Adam groups (``{"params": [...], "lr": ...}``)."""
        return []

    def set_blur(self, sigma_px: float) -> None:
        """Colour targets of the image-pyramid level (Gaussian blur of ``sigma_px``; 0: the frames)."""
        import cv2
        import torch

        if sigma_px <= 0:
            self.targets = self.images
            return
        blurred = [cv2.GaussianBlur(v.rgb, (0, 0), sigma_px) for v in self.views.views]
        self.targets = torch.from_numpy(np.stack(blurred)).to(self.device)

    def batch(self, progress: float) -> Batch:
        import torch

        vuv = torch.from_numpy(self.sampler.sample(self.stage.rays, progress)).to(self.device)
        vi, u, v = vuv[:, 0], vuv[:, 1], vuv[:, 2]
        R, t = self.poses.rotation_translation(vi)
        uv = torch.stack([u, v], -1).float()
        o, d = pixel_rays(self.K[vi], R, t, uv)
        near, far = box_intersection(o, d, self.grid.lat.lo, self.grid.lat.hi)
        keep = far > near + 1e-6  # rays that miss the box carry no information
        vi, u, v, o, d, near, far, R = vi[keep], u[keep], v[keep], o[keep], d[keep], near[keep], far[keep], R[keep]
        rgb = self.targets[vi, v, u].float() / 255.0
        cls = self.classes[vi, v, u]
        hit, t_hit, t_min = march_to_surface(self.grid, o, d, near, far, self.stage.coarse_samples)
        return Batch(o=o, d=d, R=R, near=near, far=far, rgb=rgb, mask=(cls > 0).float(), cls=cls, view=vi,
                     hit=hit, t_hit=t_hit, t_min=t_min)

    def colour_at(self, x, d, R):
        """``Mx3`` colours (0..1) of points ``x`` (``Mx3``, object frame) seen along unit ``d`` (``Mx3``) by
        cameras of rotation ``R`` (``Mx3x3``, cam_from_obj), under the ``colour_model``."""
        import torch

        if self.stage.colour_model != "shaded":
            return sh_colour(self.grid.query(x, with_colour=True)["sh"], d)
        q = self.grid.query(x, with_grad=True, with_colour=True)
        n = q["grad"] if self.stage.shading_normal_grad else q["grad"].detach()
        n = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-6)
        n_cam = (R @ n[..., None])[..., 0]
        return torch.sigmoid(q["sh"]) * sh_shading(n_cam, self.shading).clamp_min(0)[:, None]

    def regulariser_points(self, b: Batch):
        """Where the eikonal and smoothness terms are taken (``reg_points``): ``None``, random
        lattice vertices; ``rays``, ``Mx3`` points within ``window_voxels`` of the batch's first
        surface crossings (closest approaches where a ray misses), the cells the rendering moves."""
        import torch

        if self.stage.reg_points == "random":
            return None
        t_mid, half = self.render_window(b)
        t = t_mid + (torch.rand(len(t_mid), device=t_mid.device) * 2 - 1) * half
        return b.o + t[:, None] * b.d

    def stage_plan(self) -> list[tuple[int, int, float, dict]]:
        """The stages to run: ``(resolution, iterations, blur_px, overrides)``; ``overrides`` replace
        keys of the configuration for that stage. The base plan is ``stages`` with no overrides (a
        fourth element of a ``stages`` entry, a dict, gives them)."""
        return [(int(s[0]), int(s[1]), float(s[2]), dict(s[3]) if len(s) > 3 else {}) for s in self.conf.stages]

    def pose_stage_count(self, plan: list) -> int:
        """How many stages of ``plan``, from the first, refine the poses (``pose_stages``; None: all
        but the last, unless there is only one)."""
        if self.conf.pose_stages is None:
            return max(1, len(plan) - 1)
        return self.conf.pose_stages

    def begin_stage(self, changed: bool) -> None:
        """Hook at the start of every stage after the first; ``changed``: its configuration differs
        from the previous stage's."""

    def render_window(self, b: Batch):
        """Each ray's window: its centre depth ``M`` (the first surface crossing, else the closest
        approach) and its half-width (metres, ``window_voxels`` voxels)."""
        import torch

        t_mid = torch.where(b.hit, b.t_hit, b.t_min)
        return t_mid, float(self.stage.window_voxels) * self.grid.lat.voxel

    # ------------------------------------------------------------------ loop
    #: render_loss times its own parts (window, field and colour, loss) in ``self.profile``
    times_its_render = False

    def render_loss(self, b: Batch, progress: float) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    def reconstruct(self, views: ViewSet, work_dir) -> ReconResult:
        import torch

        t0 = time.time()
        stages = self.stage_plan()
        self.stage = self.conf.replace(stages[0][3])
        self.profile = Profile()
        with self.profile.section("setup (views, hull)"):
            self.setup(views)
        self.profile.cuda = getattr(self.device, "type", "") == "cuda"
        total = sum(int(s[1]) for s in stages)
        done, interrupted, history = 0, False, []
        gen = torch.Generator(device=self.device).manual_seed(self.conf.seed)
        # poses are refined in the first stages and frozen for the last one (unless there is only one)
        pose_stages = self.pose_stage_count(stages)
        pose_iters = max(1, sum(int(s[1]) for s in stages[:pose_stages]))
        try:
            for si, (res, iters, blur, overrides) in enumerate(stages):
                if si > 0:
                    self.grid = self.grid.resampled(Lattice.over_box(self.lo, self.hi, int(res)))
                    previous, self.stage = self.stage, self.conf.replace(overrides)
                    self.begin_stage(self.stage != previous)
                self.set_blur(float(blur))
                vox = self.grid.lat.voxel
                decay = float(self.stage.lr_decay)  # each stage's own (sdf: 1 in the pose pass)
                opt = RowAdam([
                    {"params": [self.grid.sdf], "lr": self.stage.lr_sdf * vox},
                    {"params": [self.grid.colour], "lr": self.stage.lr_colour}])
                refine_now = self.poses.enabled and si < pose_stages
                opt_pose = self.poses.optimizer(self.stage.lr_pose) if refine_now else None
                groups = self.extra_parameter_groups()
                if self.shading.requires_grad:
                    groups.append({"params": [self.shading], "lr": self.stage.lr_shading})
                opt_dense = torch.optim.Adam(groups) if groups else None
                logger.info("%s: %s stage %d/%d: %s lattice, %d iterations, blur %.1f px", views.sequence,
                            self.name, si + 1, len(stages), "x".join(map(str, self.grid.lat.dims)), iters, blur)
                for it in range(int(iters)):
                    progress = done / max(total, 1)
                    if refine_now:  # cosine decay over the pose-refining stages (BARF-like schedule)
                        for g in opt_pose.param_groups:
                            g["lr"] = self.stage.lr_pose * 0.5 * (1 + math.cos(math.pi * min(done, pose_iters) / pose_iters))
                    if decay != 1.0:  # cosine from lr_sdf / lr_colour to decay times them over the stage
                        c = decay + (1 - decay) * 0.5 * (1 + math.cos(math.pi * it / max(int(iters) - 1, 1)))
                        opt.param_groups[0]["lr"] = self.stage.lr_sdf * vox * c
                        opt.param_groups[1]["lr"] = self.stage.lr_colour * c
                    prof = self.profile
                    with prof.section("rays"):
                        b = self.batch(progress)
                    with prof.section("field and colour") if not self.times_its_render else nullcontext():
                        losses = self.render_loss(b, progress)
                    with prof.section("regularisers"):
                        eik, lap = eikonal_smoothness(self.grid, int(self.stage.rays), gen, self.regulariser_points(b))
                        loss = (sum(losses.values()) + self.stage.w_eikonal * eik + self.stage.w_smooth * lap
                                + self.stage.w_pose_prior * self.poses.prior(b.view))
                    with prof.section("backward"):
                        for o in (opt, opt_dense, opt_pose):
                            if o is not None:
                                o.zero_grad(set_to_none=True)
                        for p in self.poses.parameters():  # frozen stages: no gradient piles up
                            p.grad = None
                        loss.backward()
                    with prof.section("optimiser"):
                        for o in (opt, opt_dense, opt_pose):
                            if o is not None:
                                o.step()
                        if opt_pose is not None:
                            self.poses.remove_gauge()
                    done += 1
                    if it % int(self.stage.log_every) == 0 or it == iters - 1:
                        row = {k: round(float(v.detach()), 5) for k, v in losses.items()}
                        row.update(stage=si + 1, iteration=it, eikonal=round(float(eik.detach()), 4))
                        history.append(row)
                        logger.info("%s: %s %d/%d %s", views.sequence, self.name, done, total,
                                    " ".join(f"{k}={v}" for k, v in row.items() if k not in ("stage", "iteration")))
        except KeyboardInterrupt:
            interrupted = True
            logger.warning("%s: %s interrupted after %d/%d iterations; extracting the surface so far",
                           views.sequence, self.name, done, total)
        with self.profile.section("mesh extraction"):
            mesh = field_to_mesh(-self.grid.sdf_volume(), np.asarray(self.grid.lat.lo), self.grid.lat.voxel)
        refined = None
        info = {"iterations": done, "box": [self.lo.tolist(), self.hi.tolist()], "history": history,
                "alpha_init_views": self.alpha0, "alpha_iou": self.alpha_scores,
                "seconds_optimising": round(time.time() - t0, 2)}
        if self.profile.enabled:
            info["profile_s"] = self.profile.table()
        if self.poses.enabled:
            P = self.poses.refined()
            refined = {v.fid: P[i] for i, v in enumerate(views.views)}
            info["pose_correction_deg_median"] = float(np.degrees(np.median(
                np.linalg.norm(self.poses.xi.detach()[:, :3].cpu().numpy(), axis=1))))
        return ReconResult(mesh, info=info, refined_poses=refined, interrupted=interrupted)
