"""Corrections of the camera poses, optimised jointly with the surface (BARF-style).

A view's pose becomes ``cam_from_obj * C(xi)`` (:mod:`showme.geometry.corrections`:
a rotation about the object's centre, then a shift in object sizes), starting
at zero. The shared gauge (moving every camera and the surface together) is
removed after every step (the views' mean correction is subtracted), and a
small quadratic prior pulls every correction towards zero.

Two parametrisations:

- ``knot_spacing <= 1``: one correction per view, rows of a sparse table, so
  that an optimiser step moves only the views that the batch drew rays from
  (with a dense Adam every view moved at every step, carried by its
  momentum: a random walk that raised the error of good poses).
- ``knot_spacing = k > 1``: the views are frames of one video, in order, and
  the correction is a piecewise-linear function of the frame index with a
  knot every ``k`` views. Stage-1 errors are drift, smooth over time (on the
  bench sequences a 5-frame Gaussian follows all but 8% of the rotation
  error, ``benchmarks/bench_pose_drift.py``), and each knot pools the rays of about ``2k`` views,
  so its gradient is far less noisy than one view's, and no view-to-view
  jitter can be added.
"""

from __future__ import annotations

import math

import numpy as np


def hat_weights(num_views: int, spacing: int) -> np.ndarray:
    """``V x K`` linear-interpolation weights of views ``0..V-1`` on knots every ``spacing`` views
    (``K = ceil((V - 1) / spacing) + 1``; each row sums to 1)."""
    K = int(math.ceil(max(num_views - 1, 0) / spacing)) + 1
    W = np.zeros((num_views, K))
    u = np.arange(num_views) / spacing
    k0 = np.minimum(np.floor(u).astype(int), K - 1)
    f = u - k0
    W[np.arange(num_views), k0] = 1 - f
    nxt = np.minimum(k0 + 1, K - 1)
    W[np.arange(num_views), nxt] += f
    return W


class PoseCorrections:
    """Learnable 6-vectors applied on the left of the input ``Vx4x4`` poses (per view, or on time knots)."""

    def __init__(self, poses: np.ndarray, device, enabled: bool = True, centre=(0.0, 0.0, 0.0), scale: float = 1.0,
                 knot_spacing: int = 1):
        import torch

        self.base = torch.as_tensor(np.asarray(poses), dtype=torch.float32, device=device)
        self.centre = torch.as_tensor(np.asarray(centre), dtype=torch.float32, device=device)
        self.scale = float(scale)
        self.enabled = enabled
        V = len(poses)
        self.sparse = int(knot_spacing) <= 1 or V <= 2
        if self.sparse:
            # zeros given, so that no random initialisation draws from torch's generator
            self.table = torch.nn.Embedding(V, 6, sparse=True, _weight=torch.zeros(V, 6, device=device))
            self.table.weight.requires_grad_(enabled)
            self.weights = None
        else:
            self.weights = torch.as_tensor(hat_weights(V, int(knot_spacing)), dtype=torch.float32, device=device)
            self.knots = torch.zeros(self.weights.shape[1], 6, device=device, requires_grad=enabled)

    @property
    def xi(self):
        """``Vx6`` corrections (rotation vector, shift in object sizes)."""
        return self.table.weight if self.sparse else self.weights @ self.knots

    def parameters(self):
        """The learnable tensors: a sparse table's weight (for ``torch.optim.SparseAdam``) or the knots (Adam)."""
        if not self.enabled:
            return []
        return [self.table.weight] if self.sparse else [self.knots]

    def optimizer(self, lr: float):
        """The optimiser that fits this parametrisation."""
        import torch

        return (torch.optim.SparseAdam if self.sparse else torch.optim.Adam)(self.parameters(), lr=lr)

    def remove_gauge(self) -> None:
        """Subtract the views' mean correction from every view (after each step). Moving every camera
        by one correction, with the surface following, leaves the images unchanged: the mean is the
        gauge, and pinning it to zero keeps the optimisation from wandering along it (a wander that
        is not exactly uniform over the views turns into relative error)."""
        import torch

        if not self.enabled:
            return
        with torch.no_grad():
            if self.sparse:
                self.table.weight -= self.table.weight.mean(0, keepdim=True)
            else:
                self.knots -= (self.weights @ self.knots).mean(0, keepdim=True)

    def corrections(self, idx):
        return self.table(idx) if self.sparse else self.weights[idx] @ self.knots

    def rotation_translation(self, idx):
        """``(R, t)`` of views ``idx`` (``Mx3x3``, ``Mx3``), differentiable in the corrections."""
        from showme.geometry.corrections import corrected_poses

        R0, t0 = self.base[idx, :3, :3], self.base[idx, :3, 3]
        if not self.enabled:
            return R0, t0
        return corrected_poses(R0, t0, self.corrections(idx), self.centre, self.scale)

    def prior(self, idx):
        """Mean squared correction (radians and object sizes): of the views ``idx`` (those of a batch) for
        per-view corrections, of all knots otherwise."""
        import torch

        if not self.enabled:
            return torch.zeros((), device=self.base.device)
        if self.sparse:
            return (self.table(torch.unique(idx)) ** 2).sum(-1).mean()
        return (self.knots ** 2).sum(-1).mean()

    def refined(self) -> np.ndarray:
        """``Vx4x4`` numpy refined poses."""
        import torch

        with torch.no_grad():
            R, t = self.rotation_translation(torch.arange(len(self.base), device=self.base.device))
        out = np.tile(np.eye(4), (len(self.base), 1, 1))
        out[:, :3, :3] = R.cpu().numpy()
        out[:, :3, 3] = t.cpu().numpy()
        return out
