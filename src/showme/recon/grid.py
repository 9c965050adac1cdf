"""Voxel grids of an SDF and a spherical-harmonics colour, stored sparsely (only touched cells update).

Values live on the vertices of a regular lattice over a box (cubic cells of
side ``voxel``); a point's value is the trilinear interpolation of its cell's
8 corners. The tables are :class:`~showme.recon.row_tables.RowTable` s, whose
gradient is the rows looked up, so an optimiser step (:class:`~showme.recon.row_tables.RowAdam`)
only touches the cells that rays reached: a sparse voxel grid in effect, with dense indexing. The
SDF is positive outside.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from showme.recon.row_tables import RowTable

SH_C0 = 0.28209479177387814
SH_C1 = 0.4886025119029199


@dataclass(frozen=True)
class Lattice:
    """Vertex lattice of ``dims`` = ``(I, J, K)`` vertices at ``lo + voxel * (i, j, k)``."""

    lo: tuple
    voxel: float
    dims: tuple

    @classmethod
    def over_box(cls, lo, hi, resolution: int) -> "Lattice":
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        voxel = float(np.max(hi - lo)) / resolution
        dims = tuple(int(n) + 1 for n in np.maximum(1, np.ceil((hi - lo) / voxel - 1e-9)))
        return cls(tuple(lo.tolist()), voxel, dims)

    @property
    def count(self) -> int:
        return int(np.prod(self.dims))

    @property
    def hi(self) -> np.ndarray:
        return np.asarray(self.lo) + self.voxel * (np.asarray(self.dims) - 1)

    def points(self):
        """``IxJxKx3`` float32 torch tensor of the vertex positions."""
        import torch

        axes = [torch.arange(n, dtype=torch.float32) * self.voxel + self.lo[i] for i, n in enumerate(self.dims)]
        return torch.stack(torch.meshgrid(*axes, indexing="ij"), dim=-1)


def corner_indices(lat: Lattice, x, with_grad: bool = True):
    """For ``Mx3`` points: ``Mx8`` flat corner indices, ``Mx8`` trilinear weights, ``Mx8x3`` weight gradients
    (per unit length; ``None`` without ``with_grad``), and an ``M`` bool "inside the lattice" flag."""
    import torch

    lo = torch.as_tensor(lat.lo, dtype=x.dtype, device=x.device)
    dims = torch.as_tensor(lat.dims, device=x.device)
    q = (x - lo) / lat.voxel
    inside = ((q >= 0) & (q <= (dims - 1).to(q.dtype))).all(-1)
    q = torch.minimum(q.clamp_min(0), (dims - 1).to(q.dtype) - 1e-4)
    i0 = q.floor().long()
    f = q - i0.to(q.dtype)
    offs = torch.tensor([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)], device=x.device)
    # the corners' flat indices: the cell's first corner plus each corner's fixed offset
    strides = torch.as_tensor([lat.dims[1] * lat.dims[2], lat.dims[2], 1], device=x.device)
    flat = (i0 * strides).sum(-1, keepdim=True) + (offs * strides).sum(-1)[None]
    # per corner and axis, the weight f or 1 - f (o = 1 or 0), as arithmetic: its backward is cheaper
    # than torch.where's, and the products below than prod's, when the points carry gradients (poses)
    o = offs[None].to(q.dtype)
    sgn = o * 2 - 1
    w_axes = (1 - o) + sgn * f[:, None, :]  # M,8,3
    wx, wy, wz = w_axes.unbind(-1)
    w = wx * wy * wz
    if not with_grad:
        return flat, w, None, inside
    g = torch.stack([sgn[..., 0] * wy * wz, sgn[..., 1] * wx * wz, sgn[..., 2] * wx * wy], dim=-1) / lat.voxel
    return flat, w, g, inside


class FieldGrid:
    """An SDF table (``N x 1``) and a colour table (``N x colour_dim``) on one lattice: ``12`` for a
    degree-1 SH colour of the view direction (RGB-major, :func:`sh_colour`), ``3`` for albedo logits."""

    def __init__(self, lat: Lattice, sdf_init, device, colour: bool = True, colour_dim: int = 12):
        import torch

        self.lat = lat
        self.device = device
        sdf_init = torch.as_tensor(sdf_init, dtype=torch.float32).reshape(-1, 1)
        if len(sdf_init) != lat.count:
            raise ValueError(f"{len(sdf_init)} SDF values for a lattice of {lat.count} vertices")
        self.sdf = RowTable(sdf_init.to(device))
        self.colour = None
        if colour:
            self.colour = RowTable(torch.zeros(lat.count, int(colour_dim), device=device))

    def query(self, x, with_grad: bool = False, with_colour: bool = False):
        """``Mx3`` points -> dict with ``sdf`` (M), ``grad`` (Mx3, when asked), ``sh`` (M x colour_dim), ``inside`` (M)."""
        flat, w, g, inside = corner_indices(self.lat, x, with_grad=with_grad)
        vals = self.sdf(flat)[..., 0]  # M,8
        out = {"sdf": (vals * w).sum(-1), "inside": inside}
        if with_grad:
            out["grad"] = (vals[..., None] * g).sum(1)
        if with_colour and self.colour is not None:
            out["sh"] = (self.colour(flat) * w[..., None]).sum(1)
        return out

    def sdf_nograd(self, x):
        """``Mx3`` points -> ``M`` SDF values without gradients (fast dense trilinear lookup)."""
        import torch
        import torch.nn.functional as F

        with torch.no_grad():
            vol = self.sdf.weight.view(1, 1, *self.lat.dims)
            lo = torch.as_tensor(self.lat.lo, dtype=x.dtype, device=x.device)
            n = torch.as_tensor(self.lat.dims, dtype=x.dtype, device=x.device) - 1
            g = ((x - lo) / self.lat.voxel) / n * 2 - 1
            g = g.flip(-1).reshape(1, -1, 1, 1, 3)
            return F.grid_sample(vol, g, mode="bilinear", padding_mode="border", align_corners=True).reshape(-1)

    def sdf_volume(self) -> np.ndarray:
        """``IxJxK`` numpy SDF values."""
        return self.sdf.weight.detach()[:, 0].reshape(self.lat.dims).cpu().numpy()

    def resampled(self, lat: Lattice) -> "FieldGrid":
        """The same fields on another lattice (trilinear), e.g. a finer one."""
        import torch

        pts = lat.points().reshape(-1, 3).to(self.device)
        sdf, cols = [], []
        with torch.no_grad():
            for s in range(0, len(pts), 262144):
                q = self.query(pts[s:s + 262144], with_colour=True)
                sdf.append(q["sdf"])
                if "sh" in q:
                    cols.append(q["sh"])
        new = FieldGrid(lat, torch.cat(sdf), self.device, colour=self.colour is not None,
                        colour_dim=self.colour.weight.shape[1] if self.colour is not None else 12)
        if cols:
            with torch.no_grad():
                new.colour.weight.copy_(torch.cat(cols))
        return new


def sh_colour(sh, dirs):
    """Degree-1 SH colour: ``Mx12`` coefficients (RGB-major, 4 each) and ``Mx3`` unit view directions -> ``Mx3`` in 0..1."""
    import torch

    basis = torch.stack([torch.full_like(dirs[:, 0], SH_C0), -SH_C1 * dirs[:, 1], SH_C1 * dirs[:, 2],
                         -SH_C1 * dirs[:, 0]], dim=-1)  # M,4
    return torch.sigmoid((sh.reshape(-1, 3, 4) * basis[:, None, :]).sum(-1))


def eikonal_smoothness(grid: FieldGrid, count: int, generator=None, points=None):
    """Regularisers on ``count`` lattice vertices near the surface: ``(|grad| - 1)^2`` and a Laplacian, both means.

    The vertices are drawn uniformly over the lattice, or, with ``points`` (``Px3``, object frame, e.g.
    where the batch's rays meet the surface), the vertices nearest ``count`` of those points, so that
    the cells the rendering moves are the ones kept distance-like. Finite differences on the SDF
    table itself (no double back-propagation).
    """
    import torch

    I, J, K = grid.lat.dims
    dev = grid.device
    if points is not None and len(points):
        pick = torch.randint(0, len(points), (count,), device=dev, generator=generator)
        q = (points[pick].detach() - torch.as_tensor(grid.lat.lo, dtype=points.dtype, device=dev)) / grid.lat.voxel
        ijk = torch.minimum(q.round().long().clamp_min(1), torch.as_tensor([I - 2, J - 2, K - 2], device=dev))
    else:
        ijk = torch.stack([torch.randint(1, max(I - 1, 2), (count,), device=dev, generator=generator),
                           torch.randint(1, max(J - 1, 2), (count,), device=dev, generator=generator),
                           torch.randint(1, max(K - 1, 2), (count,), device=dev, generator=generator)], -1)

    # the 7 stencil points in one table look-up
    steps = torch.as_tensor([(0, 0, 0), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)], device=dev)
    q = torch.minimum((ijk[None] + steps[:, None]).clamp_min(0), torch.as_tensor([I - 1, J - 1, K - 1], device=dev))
    c, xp, xm, yp, ym, zp, zm = grid.sdf(((q[..., 0] * J + q[..., 1]) * K + q[..., 2]).reshape(-1))[:, 0].reshape(7, -1)
    near = c.detach().abs() < 4 * grid.lat.voxel
    if not near.any():
        return c.sum() * 0, c.sum() * 0
    h = grid.lat.voxel
    grad = torch.stack([xp - xm, yp - ym, zp - zm], -1) / (2 * h)
    eik = ((grad.norm(dim=-1) - 1) ** 2)[near].mean()
    lap = (((xp + xm + yp + ym + zp + zm - 6 * c) / h) ** 2)[near].mean() * h
    return eik, lap
