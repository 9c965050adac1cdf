"""Per-view corrections of the camera poses, optimised jointly with the surface (BARF-style).

A view's pose becomes ``cam_from_obj * C(xi)``, where ``C`` rotates by
``xi[:3]`` (rotation vector) about the object's centre ``c`` and then shifts
by ``xi[3:] * scale`` (object frame; ``scale`` is the object's size so both
parts are of the same order), starting at zero. Rotating about the object
rather than the camera keeps the two parts from trading off. The shared
gauge (moving every camera and the surface together) is held by a small
quadratic prior that pulls every correction towards zero.
"""

from __future__ import annotations

import numpy as np


class PoseCorrections:
    """``V`` learnable 6-vectors applied on the left of the input ``Vx4x4`` poses."""

    def __init__(self, poses: np.ndarray, device, enabled: bool = True, centre=(0.0, 0.0, 0.0), scale: float = 1.0):
        import torch

        self.base = torch.as_tensor(np.asarray(poses), dtype=torch.float32, device=device)
        self.centre = torch.as_tensor(np.asarray(centre), dtype=torch.float32, device=device)
        self.scale = float(scale)
        self.xi = torch.zeros(len(poses), 6, device=device, requires_grad=enabled)
        self.enabled = enabled

    def parameters(self):
        return [self.xi] if self.enabled else []

    def rotation_translation(self, idx):
        """``(R, t)`` of views ``idx`` (``Mx3x3``, ``Mx3``), differentiable in the corrections."""
        import roma

        R0, t0 = self.base[idx, :3, :3], self.base[idx, :3, 3]
        if not self.enabled:
            return R0, t0
        xi = self.xi[idx]
        dR = roma.rotvec_to_rotmat(xi[:, :3])
        c = self.centre[None, :, None]
        shift = (c - dR @ c)[..., 0] + xi[:, 3:] * self.scale  # object frame
        return R0 @ dR, (R0 @ shift[..., None])[..., 0] + t0

    def prior(self):
        """Mean squared correction (radians and object sizes)."""
        import torch

        if not self.enabled:
            return torch.zeros((), device=self.base.device)
        return (self.xi ** 2).sum(-1).mean()

    def refined(self) -> np.ndarray:
        """``Vx4x4`` numpy refined poses."""
        import torch

        with torch.no_grad():
            R, t = self.rotation_translation(torch.arange(len(self.base), device=self.base.device))
        out = np.tile(np.eye(4), (len(self.base), 1, 1))
        out[:, :3, :3] = R.cpu().numpy()
        out[:, :3, 3] = t.cpu().numpy()
        return out
