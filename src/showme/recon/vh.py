"""``vh``: the robust visual hull of the paper, coarse to fine, with a sub-pixel surface.

Rule (paper): a point is kept when at least beta of the N views see it (it
projects inside the image) and it falls outside the silhouette in at most
alpha of them (defaults alpha = N/8, beta = N/4).

The decision is made continuous: for each point, the views that see it give
signed distances to their silhouette boundary (metres, > 0 inside); the
(alpha+1)-th smallest of them is > 0 exactly when at most alpha views put the
point outside. That value is a distance-like field whose zero level is the
robust hull with sub-pixel placement. It is evaluated on a vertex lattice
coarse to fine: each level interpolates the previous one and re-evaluates
only the vertices within a cell diagonal of the surface; then marching cubes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from showme.errors import ShowmeError
from showme.log import logger
from showme.recon.base import ReconMethod, ReconResult, register
from showme.recon.bounds import centroid_rays_box, occupied_box
from showme.recon.grid import Lattice
from showme.recon.mesh_extract import field_to_mesh
from showme.recon.silhouettes import SilhouetteStack
from showme.recon.views import ViewSet
from showme.settings import Settings, setting

OUT_OF_VIEW = -1.0e3  # field value of points seen by fewer than beta views


@dataclass
class HullField:
    """A field on a vertex lattice: ``values[i, j, k]`` at ``lo + voxel * (i, j, k)`` (> 0 inside)."""

    values: np.ndarray
    lo: np.ndarray
    voxel: float

    @property
    def hi(self) -> np.ndarray:
        return self.lo + self.voxel * (np.array(self.values.shape) - 1)


def hull_values(stack: SilhouetteStack, points, alpha: int, beta: int, unseen_outside: bool = False):
    """``M`` torch values of the robust-hull field at ``Mx3`` points.

    ``unseen_outside``: a view that does not see a point (outside its image) counts as putting it
    outside the silhouette, instead of abstaining (used to bound the region: see :func:`find_box`).
    """
    return hull_values_per_alpha(stack, points, [alpha], beta, unseen_outside)[0]


def hull_values_per_alpha(stack: SilhouetteStack, points, alphas: list[int], beta: int,
                          unseen_outside: bool = False) -> list:
    """:func:`hull_values` for each tolerance of ``alphas`` (a list of ``M`` torch values each), from
    one evaluation of the views' distances at the points."""
    import torch

    d = stack.distances(points)  # V,M
    if unseen_outside:
        d = torch.where(torch.isfinite(d), d, torch.full_like(d, OUT_OF_VIEW))
    seen = torch.isfinite(d).sum(0)
    ks = [min(alpha + 1, d.shape[0]) for alpha in alphas]
    # the k-th smallest distance over the views for every k at once: the k_max smallest, sorted (exactly
    # kthvalue's values, several times faster for the few views a tolerance allows)
    smallest = d.amin(0, keepdim=True) if max(ks) == 1 else \
        torch.topk(d, max(ks), dim=0, largest=False, sorted=True).values
    out = []
    for k in ks:
        val = smallest[k - 1]
        out.append(torch.where((seen >= max(beta, k)) & torch.isfinite(val), val, torch.full_like(val, OUT_OF_VIEW)))
    return out


def robust_hull_field(stack: SilhouetteStack, lo: np.ndarray, hi: np.ndarray, resolution: int, coarse: int,
                      alpha: int, beta: int, unseen_outside: bool = False) -> HullField:
    """The hull field over the box ``lo..hi`` with ``resolution`` cells along its longest side."""
    return robust_hull_fields(stack, lo, hi, resolution, coarse, [alpha], beta, unseen_outside)[0]


def robust_hull_fields(stack: SilhouetteStack, lo: np.ndarray, hi: np.ndarray, resolution: int, coarse: int,
                       alphas: list[int], beta: int, unseen_outside: bool = False) -> list[HullField]:
    """:func:`robust_hull_field` for each tolerance of ``alphas``, the distances of each level
    evaluated once at the union of the fields' bands (the bands of nearby tolerances mostly
    coincide); each field has the values it would have alone."""
    import torch
    import torch.nn.functional as F

    levels = max(0, int(round(math.log2(max(resolution, coarse) / coarse))))
    voxel_fine = float(np.max(hi - lo)) / resolution
    cells_coarse = np.maximum(1, np.ceil((hi - lo) / (voxel_fine * 2 ** levels))).astype(int)
    voxel = voxel_fine * 2 ** levels
    shape = tuple(int(c) + 1 for c in cells_coarse)
    pts = Lattice(tuple(np.asarray(lo, float).tolist()), voxel, shape).points().reshape(-1, 3).to(stack.device)
    fields = [v.reshape(shape) for v in hull_values_per_alpha(stack, pts, alphas, beta, unseen_outside)]
    for _ in range(levels):
        up = tuple(2 * (n - 1) + 1 for n in fields[0].shape)
        fields = [F.interpolate(v[None, None], size=up, mode="trilinear", align_corners=True)[0, 0] for v in fields]
        voxel /= 2
        bands = [v.abs() < math.sqrt(3) * voxel for v in fields]  # interpolation error bound
        union = bands[0].clone()
        for b in bands[1:]:
            union |= b
        cells = union.nonzero()
        if len(cells):
            p = cells.float() * voxel + torch.as_tensor(lo, dtype=torch.float32, device=fields[0].device)
            for v, b, new in zip(fields, bands, hull_values_per_alpha(stack, p, alphas, beta, unseen_outside)):
                own = b[cells[:, 0], cells[:, 1], cells[:, 2]]
                c = cells[own]
                v[c[:, 0], c[:, 1], c[:, 2]] = new[own]
    return [HullField(v.cpu().numpy(), np.asarray(lo, dtype=np.float64), voxel) for v in fields]


def find_box(stack: SilhouetteStack, views: ViewSet, alpha: int, beta: int, coarse: int = 48, grow: int = 2,
             margin: float = 0.05):
    """The occupied box of a coarse robust hull, starting from the centroid-ray cube, grown (at most
    ``grow`` times, by 1.6) while the hull touches it.

    Here a view that does not see a point counts against it: otherwise, when silhouettes touch the
    image border, the points beyond it (seen by few views, carved by none) would reach out of any box.
    The box is then grown by ``margin`` of its size for the parts that leave the image in a few views.
    A hull that still touches the box is cut by it (poses that disagree, objects often out of view).
    """
    lo, hi = centroid_rays_box(views.views)
    for attempt in range(grow + 1):
        f = robust_hull_field(stack, lo, hi, coarse, coarse, alpha, beta, unseen_outside=True)
        occ = f.values > 0
        if not occ.any():
            raise ShowmeError("the silhouettes have no common volume under these poses", None,
                              "check that the poses belong to the frames (cam_from_obj) and the masks are right, "
                              "or raise --alpha")
        touches = occ[[0, -1]].any() or occ[:, [0, -1]].any() or occ[:, :, [0, -1]].any()
        if not touches:
            a, b = occupied_box(occ, f.lo, f.voxel, margin_voxels=2)
            return a - margin * (b - a), b + margin * (b - a)
        if attempt < grow:
            c, h = (lo + hi) / 2, (hi - lo) / 2 * 1.6
            lo, hi = c - h, c + h
    logger.warning("%s: the hull reaches the edge of its %.3f box (silhouettes touching the image border, "
                   "or poses that disagree); it is cut there", views.sequence, float(np.max(hi - lo)))
    return occupied_box(occ, f.lo, f.voxel, margin_voxels=2)


@dataclass(frozen=True)
class VhSettings(Settings):
    owner: ClassVar[str] = "vh"
    resolution: int = setting(256, "cells along the longest side of the box")
    coarse: int = setting(32, "first level of the coarse-to-fine")
    alpha: int | None = setting(None, "views that may put a kept point outside their silhouette (null: N/8)")
    beta: int | None = setting(None, "views that must see a kept point (null: N/4)")
    min_component: float = setting(0.1, "connected pieces smaller than this fraction of the largest are dropped")
    device: str = setting("auto", "torch device: auto (a GPU when there is one), cpu, cuda...")


@register
class VisualHull(ReconMethod):
    name = "vh"
    summary = "the robust visual hull of the paper, coarse to fine"
    needs_rgb = False
    Settings = VhSettings
    presets = {"strict": {"alpha": 0}}  # every view's silhouette must hold a kept point

    def thresholds(self, n: int) -> tuple[int, int]:
        a = self.conf.alpha
        b = self.conf.beta
        alpha = int(n // 8) if a is None else int(a)
        beta = int(n // 4) if b is None else int(b)
        return alpha, beta

    def field(self, views: ViewSet, stack: SilhouetteStack | None = None) -> HullField:
        from showme.device import torch_device

        stack = stack or SilhouetteStack(views.views, torch_device(self.conf.device))
        alpha, beta = self.thresholds(len(views))
        lo, hi = find_box(stack, views, alpha, beta)
        logger.info("%s: visual hull over a box of %s (alpha=%d, beta=%d, %d views)", views.sequence,
                    np.round(hi - lo, 4).tolist(), alpha, beta, len(views))
        return robust_hull_field(stack, lo, hi, int(self.conf.resolution), int(self.conf.coarse), alpha, beta)

    def reconstruct(self, views: ViewSet, work_dir) -> ReconResult:
        f = self.field(views)
        mesh = field_to_mesh(f.values, f.lo, f.voxel, self.conf.min_component)
        alpha, beta = self.thresholds(len(views))
        return ReconResult(mesh, info={"alpha": alpha, "beta": beta, "voxel": f.voxel,
                                       "box": [f.lo.tolist(), f.hi.tolist()]})
