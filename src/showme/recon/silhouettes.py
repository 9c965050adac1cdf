"""Silhouette distance fields: how far a 3D point is inside or outside each view's mask.

Each view's mask becomes a signed distance image (pixels, positive inside the
hand-object silhouette, zero on the pixel boundary) sampled bilinearly at the
projection of a point, then turned into metres by ``z / f``. The robust
visual hull and the initialisation of the optimised methods read it.
"""

from __future__ import annotations

import numpy as np

from showme.masks.distance import signed_distance_image
from showme.recon.views import View


class SilhouetteStack:
    """All views' signed distance images and cameras, on one torch device.

    ``distances(points)`` gives ``VxM`` signed metric distances (``+inf`` where
    a view does not see the point: behind the camera or outside the image).
    """

    def __init__(self, views: list[View], device=None):
        import torch

        from showme.device import torch_device

        self.device = device or torch_device()
        sizes = {v.size for v in views}
        if len(sizes) != 1:
            raise ValueError(f"views of different sizes {sorted(sizes)} cannot share one stack")
        self.width, self.height = sizes.pop()
        sdt = np.stack([signed_distance_image(v.mask) for v in views])
        self.sdt = torch.from_numpy(sdt)[:, None].to(self.device)  # V,1,H,W
        P = np.stack([v.cam_from_obj for v in views])
        self.R = torch.from_numpy(P[:, :3, :3]).float().to(self.device)
        self.t = torch.from_numpy(P[:, :3, 3]).float().to(self.device)
        K = np.stack([v.K for v in views])
        self.K = torch.from_numpy(K).float().to(self.device)
        self.focal = self.K[:, 0, 0] * 0.5 + self.K[:, 1, 1] * 0.5

    def __len__(self) -> int:
        return self.sdt.shape[0]

    def distances(self, points, chunk: int = 32768):
        """``Mx3`` points (object frame; numpy or torch) -> ``VxM`` float32 signed distances, metres."""
        import torch
        import torch.nn.functional as F

        X = torch.as_tensor(points, dtype=torch.float32, device=self.device)
        out = []
        for s in range(0, X.shape[0], chunk):
            x = X[s:s + chunk]
            Xc = torch.einsum("vij,mj->vmi", self.R, x) + self.t[:, None]  # V,M,3
            z = Xc[..., 2]
            zs = z.clamp_min(1e-9)
            u = self.K[:, None, 0, 0] * Xc[..., 0] / zs + self.K[:, None, 0, 2]
            v = self.K[:, None, 1, 1] * Xc[..., 1] / zs + self.K[:, None, 1, 2]
            gx = (u + 0.5) / self.width * 2 - 1
            gy = (v + 0.5) / self.height * 2 - 1
            grid = torch.stack([gx, gy], dim=-1)[:, None]  # V,1,M,2
            d = F.grid_sample(self.sdt, grid, mode="bilinear", padding_mode="border", align_corners=False)[:, 0, 0]
            seen = (z > 1e-6) & (gx.abs() <= 1) & (gy.abs() <= 1)
            d = d * zs / self.focal[:, None]
            out.append(torch.where(seen, d, torch.full_like(d, float("inf"))))
        return torch.cat(out, dim=1)
