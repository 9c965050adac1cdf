"""``sdf``: an implicit surface by NeuS-style volume rendering of a grid SDF and colour, in the spirit of HHOR.

It starts from a visual hull computed at the final resolution, with the tolerance whose silhouettes
best match the masks (``alpha_init="auto"``: strict for exact masks, a few views' disagreement
allowed for estimated ones), redistanced so that the eikonal term does not move it, and optimises
one fine stage (a coarse stage would blur the hull that exact silhouettes give). Colour is an albedo
per point times one order-2 SH irradiance of the camera-frame normal shared by all frames
(``colour_model="shaded"``, :mod:`showme.recon.shading`), since the camera and the lights are static
while the hand-object turns; the colour loss then also shapes the normals.

Per ray: a coarse pass (no gradients) over the box finds the first surface crossing (or the closest
approach); ``fine_samples`` sections within ``window_voxels`` of it are rendered with NeuS's
unbiased opacity ``alpha_i = max((Phi(s f_i) - Phi(s f_i+1)) / Phi(s f_i), 0)`` (``Phi`` the
logistic, ``s`` learned). Losses: L1 colour on hand-object rays, binary cross-entropy between
accumulated opacity and the mask, eikonal and smoothness on the grid, taken where the batch's rays
meet the surface (``reg_points="rays"``: the cells the rendering moves).

Carving what no silhouette carves (a hull is too fat in concavities and where no view is edge-on)
needs the colour to reach behind the hull's surface: a wide window (12 voxels each side), the hull
redistanced over as wide a band, a wide opacity transition at the start (``init_sharpness``, then
learned), and a large SDF step cosine-decayed to a tenth (``lr_decay``) so the surface settles.

Rays are drawn background/hand/object from 35/35/30% to 10/10/80% over training. The camera poses
are refined (corrections piecewise linear in the frame order, a knot every ``pose_knot_frames``
views, since stage-1 errors are drift; :mod:`showme.recon.pose_refine`) in a pose pass before the
carving: ``pose_pass_iterations`` with a narrow window, a sharp start and small steps
(``pose_pass``), so that the poses do not absorb the moving surface; then the carving stage with
the poses frozen and a constant step (``carving_after_pass``). The refined poses are written beside
the mesh. The measurements behind these choices: docs/recon.md and docs/benchmarks.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

from showme.recon.base import register
from showme.recon.optimise import Batch, GridSurfaceMethod, GridSurfaceSettings
from showme.settings import redefault, setting


@dataclass(frozen=True)
class SdfSettings(GridSurfaceSettings):
    owner: ClassVar[str] = "sdf"
    stages: list = redefault(GridSurfaceSettings, "stages", [[192, 700, 0.0]])
    colour_model: Literal["view_sh", "shaded"] = redefault(GridSurfaceSettings, "colour_model", "shaded")
    init_redistance: bool = redefault(GridSurfaceSettings, "init_redistance", True)
    alpha_init: float | Literal["auto"] = redefault(GridSurfaceSettings, "alpha_init", "auto")
    rays: int = redefault(GridSurfaceSettings, "rays", 1024)
    window_voxels: float = redefault(GridSurfaceSettings, "window_voxels", 12.0)
    lr_sdf: float = redefault(GridSurfaceSettings, "lr_sdf", 0.15)
    lr_decay: float = redefault(GridSurfaceSettings, "lr_decay", 0.1)
    w_eikonal: float = redefault(GridSurfaceSettings, "w_eikonal", 1.0)
    reg_points: Literal["random", "rays"] = redefault(GridSurfaceSettings, "reg_points", "rays")
    init_band_voxels: float = redefault(GridSurfaceSettings, "init_band_voxels", 12.0)
    refine_poses: bool = redefault(GridSurfaceSettings, "refine_poses", True,
                                   "refine the camera poses (in a pose pass before the carving)")
    lr_pose: float = redefault(GridSurfaceSettings, "lr_pose", 3e-5)
    pose_knot_frames: int = redefault(GridSurfaceSettings, "pose_knot_frames", 10)
    fine_samples: int = setting(40, "NeuS sections rendered per ray")
    lr_sharpness: float = setting(0.02, "learning rate of the opacity transition's sharpness")
    init_sharpness: float = setting(0.5, "the opacity transition's start, per voxel (then learned)")
    w_mask: float = setting(0.5, "weight of the mask loss")
    pose_pass_iterations: int = setting(500, "iterations of the pose pass (0: no pass)")
    pose_pass: dict = setting({"fine_samples": 16, "window_voxels": 4.0, "lr_sdf": 0.05, "lr_decay": 1.0,
                               "w_eikonal": 0.1, "reg_points": "random", "init_sharpness": 2.0},
                              "settings of the pose pass (a narrow window, a sharp start, small SDF steps)")
    carving_after_pass: dict = setting({"lr_decay": 1.0}, "settings of the carving stages after a pose pass (a "
                                                          "stage's own overrides win)")

    def check(self) -> None:
        super().check()
        for key in ("pose_pass", "carving_after_pass"):
            self.check_overrides(key, getattr(self, key), exclude=("stages", "pose_pass", "carving_after_pass"))


@register
class NeuSGrid(GridSurfaceMethod):
    name = "sdf"
    summary = "NeuS-style volume rendering of a grid SDF that also refines the camera poses"
    times_its_render = True
    Settings = SdfSettings
    presets = {
        # no pose refinement (exact poses need none); one stage of 1000 (the pose pass's 500 + 700 are measured
        # against 1000 + 1000, not the carving alone)
        "fixed": {"refine_poses": False, "stages": [[192, 1000, 0.0]]},
        # the carving after the pose pass with the configuration's step decay (to a tenth), not a constant step
        "decay": {"carving_after_pass": {}},
        # what `showme run` uses (benchmarks/bench_run.py): one stage of 400 iterations with the pose pass's
        # narrow window and small steps, the poses refined in it (1000 before 2026-12-23: F@5mm 34.0 against
        # 33.8 there, at 0.56 of the time; docs/benchmarks.md)
        "video": {**SdfSettings().pose_pass, "init_band_voxels": 4.0, "pose_pass_iterations": 0,
                  "stages": [[192, 400, 0.0]]},
    }

    def stage_plan(self) -> list:
        """With ``refine_poses``, a pose pass first: ``pose_pass_iterations`` at the first stage's
        resolution and blur with the ``pose_pass`` settings (a narrow window, a sharp start and small
        SDF steps, so that the surface stays near the hull while the poses move); the stages after it
        carve with the poses frozen (:meth:`pose_stage_count`), with the ``carving_after_pass``
        settings. ``pose_pass_iterations`` 0: no pass, the poses refined in the stages themselves
        (``pose_stages``)."""
        plan = super().stage_plan()
        if self.has_pose_pass:
            after = dict(self.conf.carving_after_pass)
            plan = [(res, iters, blur, {**after, **own}) for res, iters, blur, own in plan]
            plan.insert(0, (plan[0][0], self.conf.pose_pass_iterations, plan[0][2],
                            dict(self.conf.pose_pass)))
        return plan

    @property
    def has_pose_pass(self) -> bool:
        return self.conf.refine_poses and self.conf.pose_pass_iterations > 0

    def pose_stage_count(self, plan: list) -> int:
        """With a pose pass and ``pose_stages`` None, the pass alone refines the poses."""
        if self.conf.pose_stages is None and self.has_pose_pass:
            return 1
        return super().pose_stage_count(plan)

    def begin_stage(self, changed: bool) -> None:
        """A stage with other settings starts from its own ``init_sharpness``."""
        import torch

        if changed:
            with torch.no_grad():
                self.log_s.fill_(math.log(float(self.stage.init_sharpness) / self.grid.lat.voxel))

    def extra_setup(self) -> None:
        import torch

        # inverse width of the opacity transition, metres^-1 (log, learned)
        self.log_s = torch.tensor(math.log(float(self.stage.init_sharpness) / self.grid.lat.voxel), device=self.device, requires_grad=True)

    def extra_parameter_groups(self) -> list:
        return [{"params": [self.log_s], "lr": self.stage.lr_sharpness}]

    def _weights(self, o, d, te):
        """NeuS weights ``MxS`` of the sections between the ``Mx(S+1)`` depths ``te`` along rays ``o + t d``,
        and the sections' mid-points ``MxSx3``."""
        import torch

        M = len(o)
        xe = o[:, None] + te[..., None] * d[:, None]
        fe = self.grid.query(xe.reshape(-1, 3))["sdf"].reshape(M, te.shape[1])
        cdf = torch.sigmoid(fe * self.log_s.exp())
        alpha = ((cdf[:, :-1] - cdf[:, 1:]) / cdf[:, :-1].clamp_min(1e-6)).clamp(0, 1)
        trans = torch.cumprod(torch.cat([torch.ones(M, 1, device=o.device), 1 - alpha + 1e-7], 1), 1)[:, :-1]
        return alpha * trans, 0.5 * (xe[:, 1:] + xe[:, :-1])

    def render_loss(self, b: Batch, progress: float) -> dict:
        import torch
        import torch.nn.functional as F

        o, d = b.o, b.d
        n_f = int(self.stage.fine_samples)
        M = len(o)
        prof = self.profile
        with torch.no_grad(), prof.section("window (marching)"):
            t_mid, half = self.render_window(b)  # around the first crossing, else the closest approach
            jitter = (torch.rand(M, 1, device=o.device) - 0.5) * (2 * half / n_f)
            te = t_mid[:, None] + torch.linspace(-half, half, n_f + 1, device=o.device)[None] + jitter
        with prof.section("field and colour"):
            w, xm = self._weights(o, d, te)
            dirs = d[:, None].expand(-1, n_f, -1).reshape(-1, 3)
            rots = b.R[:, None].expand(-1, n_f, -1, -1).reshape(-1, 3, 3)
            col = self.colour_at(xm.reshape(-1, 3), dirs, rots).reshape(M, n_f, 3)
        with prof.section("loss"):
            opacity = w.sum(1).clamp(1e-4, 1 - 1e-4)
            rgb = (w[..., None] * col).sum(1)
            mask = b.mask
            fg = mask > 0
            l_rgb = (rgb[fg] - b.rgb[fg]).abs().mean() if fg.any() else rgb.sum() * 0
            l_mask = F.binary_cross_entropy(opacity, mask)
        return {"rgb": l_rgb, "mask": self.stage.w_mask * l_mask}
