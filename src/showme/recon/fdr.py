"""``fdr``: fast differentiable surface rendering of a sparse-grid SDF, in the spirit of Toussaint et al. (3DV 2022).

Starts from the visual hull. Per ray, a coarse pass finds the first surface
crossing (refined by the secant rule); the rendered point is made
differentiable in the SDF by implicit differentiation,
``x = x0 - d (f(x0) - f0) / (n . d)``, and coloured by degree-1 spherical
harmonics. Silhouettes enter through the ray's closest approach to the
surface: ``BCE(logistic(-f_min / tau), mask)`` on the rays whose hit/miss
disagrees with the mask. Coarse to fine: the grid is subdivided and the
image pyramid sharpened (Gaussian blur of the colour targets) stage by stage.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from showme.recon.base import register
from showme.recon.optimise import Batch, GridSurfaceMethod, GridSurfaceSettings
from showme.settings import redefault, setting


@dataclass(frozen=True)
class FdrSettings(GridSurfaceSettings):
    owner: ClassVar[str] = "fdr"
    coarse_samples: int = redefault(GridSurfaceSettings, "coarse_samples", 96)
    w_mask: float = setting(1.0, "weight of the silhouette loss")
    tau_voxels: float = setting(0.5, "width of the silhouette's logistic, voxels")


@register
class FastDiffRendering(GridSurfaceMethod):
    name = "fdr"
    summary = "fast differentiable surface rendering of a sparse-grid SDF, from the visual hull"
    Settings = FdrSettings

    def render_loss(self, b: Batch, progress: float) -> dict:
        import torch
        import torch.nn.functional as F

        o, d, hit, t_hit, t_min = b.o, b.d, b.hit, b.t_hit, b.t_min
        M = len(o)
        mask = b.mask
        target = b.rgb
        losses = {}
        sel = hit & (mask > 0)
        if sel.any():
            x0 = (o[sel] + t_hit[sel, None] * d[sel]).detach()
            q = self.grid.query(x0, with_grad=True)
            n = q["grad"].detach()
            nd = (n * d[sel]).sum(-1)
            nd = torch.where(nd.abs() < 0.1, torch.full_like(nd, -0.1), nd)
            x = x0 - d[sel] * ((q["sdf"] - q["sdf"].detach()) / nd)[:, None]
            col = self.colour_at(x, d[sel], b.R[sel])
            losses["rgb"] = (col - target[sel]).abs().mean()
        else:
            losses["rgb"] = torch.zeros((), device=o.device)
        # silhouette: rays whose hit/miss disagrees with the mask, through their closest approach
        wrong = ~sel
        if wrong.any():
            xm = (o[wrong] + t_min[wrong, None] * d[wrong]).detach()
            f_min = self.grid.query(xm)["sdf"]
            tau = self.stage.tau_voxels * self.grid.lat.voxel
            losses["mask"] = self.stage.w_mask * F.binary_cross_entropy_with_logits(
                -f_min / tau, mask[wrong], reduction="sum") / M
        else:
            losses["mask"] = torch.zeros((), device=o.device)
        return losses
