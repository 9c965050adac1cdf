"""Silhouette distance fields: how far a 3D point is inside or outside each view's mask.

Each view's mask becomes a signed distance image (pixels, positive inside the
hand-object silhouette, zero on the pixel boundary) sampled bilinearly at the
projection of a point, then turned into metres by ``z / f``. The robust
visual hull and the initialisation of the optimised methods read it.
"""

from __future__ import annotations

import numpy as np

from showme.masks.distance import sample_at_projections, signed_distance_image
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

        X = torch.as_tensor(points, dtype=torch.float32, device=self.device)
        out = []
        for s in range(0, X.shape[0], chunk):
            d, z, in_image = sample_at_projections(self.sdt, self.K, self.R, self.t, X[s:s + chunk])
            seen = (z > 1e-6) & in_image
            d = d * z.clamp_min(1e-9) / self.focal[:, None]
            out.append(torch.where(seen, d, torch.full_like(d, float("inf"))))
        return torch.cat(out, dim=1)
