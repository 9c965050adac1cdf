"""The eikonal and smoothness terms of the grid SDF: known answers, drawn over the lattice or at points."""

import numpy as np
import torch

from showme.recon.grid import FieldGrid, Lattice, eikonal_smoothness


def _plane_grid(slope_left: float, slope_right: float) -> FieldGrid:
    """A 41^3 lattice over [-1, 1]^3 whose SDF is ``slope * x``: |grad| = slope_left for x < 0, slope_right
    for x > 0 (a distance field where the slope is 1)."""
    lat = Lattice((-1.0, -1.0, -1.0), 0.05, (41, 41, 41))
    x = lat.points()[..., 0]
    sdf = torch.where(x < 0, slope_left * x, slope_right * x)
    return FieldGrid(lat, sdf, torch.device("cpu"), colour=False)


def test_eikonal_is_zero_on_a_distance_field_and_known_where_the_slope_is_not_one():
    g = _plane_grid(1.0, 1.0)
    eik, lap = eikonal_smoothness(g, 2000, torch.Generator().manual_seed(0))
    assert float(eik.detach()) < 1e-8 and float(lap.detach()) < 1e-8
    g = _plane_grid(3.0, 3.0)  # (|grad| - 1)^2 = 4 everywhere near the zero level
    eik, _ = eikonal_smoothness(g, 2000, torch.Generator().manual_seed(0))
    assert abs(float(eik.detach()) - 4.0) < 1e-4


def test_eikonal_at_points_looks_where_the_points_are():
    """Slope 1 for x < 0, slope 3 for x > 0: at points just right of the surface the term is 4, at
    points just left of it 0, and drawn over the lattice it mixes both (only cells within 4 voxels of
    the zero level count)."""
    g = _plane_grid(1.0, 3.0)
    rng = np.random.default_rng(0)
    right = torch.from_numpy(np.c_[rng.uniform(0.06, 0.12, 500), rng.uniform(-0.8, 0.8, (500, 2))]).float()
    left = right * torch.tensor([-1.0, 1.0, 1.0])
    gen = torch.Generator().manual_seed(0)
    assert abs(float(eikonal_smoothness(g, 1000, gen, points=right)[0].detach()) - 4.0) < 1e-4
    assert float(eikonal_smoothness(g, 1000, gen, points=left)[0].detach()) < 1e-8
    mixed = float(eikonal_smoothness(g, 4000, gen)[0].detach())
    assert 0.5 < mixed < 3.5


def test_a_bad_regulariser_place_is_a_clear_error_when_the_method_is_made():
    import pytest

    from showme.errors import ShowmeError
    from showme.recon.base import get_method

    with pytest.raises(ShowmeError, match="sdf: setting 'reg_points' must be one of random, rays, not 'everywhere'"):
        get_method("sdf", {"stages": [[16, 2, 0.0]], "rays": 64, "refine_poses": False, "reg_points": "everywhere"})
