"""The camera-frame shading model, the hull field's redistancing, the time knots of the pose corrections
(known answers)."""

import numpy as np
import pytest
import torch

from showme.recon.optimise import redistance
from showme.recon.shading import sh_shading, unshaded_coeffs


def test_unshaded_coefficients_give_an_irradiance_of_one():
    n = torch.nn.functional.normalize(torch.randn(50, 3), dim=-1)
    assert torch.allclose(sh_shading(n, unshaded_coeffs("cpu")), torch.ones(50))


def test_first_order_coefficients_are_a_directional_term():
    n = torch.nn.functional.normalize(torch.randn(50, 3), dim=-1)
    c = torch.zeros(9)
    c[0], c[1], c[2], c[3] = 0.3, 0.2, -0.5, 0.1  # constant, y, z, x
    expected = 0.3 + 0.2 * n[:, 1] - 0.5 * n[:, 2] + 0.1 * n[:, 0]
    assert torch.allclose(sh_shading(n, c), expected, atol=1e-6)


def test_redistance_turns_a_scaled_distance_into_a_distance():
    voxel = 0.01
    ax = np.arange(-20, 21) * voxel
    X, Y, Z = np.meshgrid(ax, ax, ax, indexing="ij")
    dist = np.sqrt(X ** 2 + Y ** 2 + Z ** 2) - 0.1  # sphere of radius 0.1
    d = redistance(3.0 * dist, voxel, band_voxels=4.0)
    band = np.abs(dist) < 2 * voxel
    assert np.abs(d[band] - dist[band]).max() < 0.1 * voxel
    assert np.all(np.sign(d) == np.sign(dist))  # the zero level and topology are kept
    assert np.abs(d).max() <= 4 * voxel + 1e-7


@pytest.mark.parametrize("model", ["view_sh", "shaded"])
def test_both_colour_models_reconstruct_a_box(box_views, model):
    from showme.recon.base import get_method

    from .conftest import box_surface_distance

    conf = {"stages": [[64, 200, 0.0]], "rays": 1024, "log_every": 1000, "refine_poses": False,
            "colour_model": model, "fine_samples": 16}
    res = get_method("sdf", conf).reconstruct(box_views, None)
    d = box_surface_distance(res.mesh.vertices)
    assert np.median(d) < 0.002 and np.percentile(d, 90) < 0.006


def test_hat_weights_interpolate_between_knots():
    from showme.recon.pose_refine import hat_weights

    W = hat_weights(11, 4)  # knots at views 0, 4, 8, 12
    assert W.shape == (11, 4)
    assert np.allclose(W.sum(1), 1.0)
    assert np.allclose(W[0], [1, 0, 0, 0]) and np.allclose(W[4], [0, 1, 0, 0])
    assert np.allclose(W[6], [0, 0.5, 0.5, 0]) and np.allclose(W[10], [0, 0, 0.5, 0.5])
    assert np.allclose(hat_weights(5, 1), np.eye(5))
