"""The depth masks' parts against plain reference computations: the holes they fill, the sleeve colour's
distance."""

import numpy as np

from showme.masks.depth import SleeveModel, arm_mask, fill_small_holes


def test_fill_small_holes_fills_enclosed_holes_up_to_the_area_only():
    m = np.zeros((40, 60), bool)
    m[5:35, 5:55] = True
    m[10:12, 10:12] = False    # enclosed, 4 px: filled
    m[20:25, 20:25] = False    # enclosed, 25 px: kept at max_area 10
    m[0:40, 57:60] = False     # the border's background stays
    m[15, 5:8] = False         # a notch open to the outside (touches the background around): kept
    out = fill_small_holes(m, 10)
    assert out[10:12, 10:12].all() and not out[20:25, 20:25].any()
    assert not out[15, 5:8].any() and not out[:, 57:].any()
    assert (out | ~m).all() and (out & ~m).sum() == 4  # only ever adds, and just that hole
    assert fill_small_holes(m, 25)[20:25, 20:25].all()
    assert np.array_equal(fill_small_holes(np.zeros((8, 8), bool), 5), np.zeros((8, 8), bool))


def test_sleeve_distance_is_the_mahalanobis_distance_of_the_chromaticity():
    rng = np.random.default_rng(1)
    sleeve = SleeveModel.from_pixels(rng.normal([190, 40, 130], 8, (500, 3)).clip(0, 255).astype(np.float32))
    rgb = rng.integers(0, 256, (30, 40, 3)).astype(np.uint8)
    s = rgb.astype(np.float64).sum(-1)
    c = rgb[..., :2] / np.maximum(s, 1)[..., None] - sleeve.mean
    ref = np.sqrt(np.einsum("...i,ij,...j->...", c, np.linalg.inv(sleeve.cov), c))
    ref = np.where(s >= sleeve.min_sum, ref, np.inf)
    got = sleeve.mahalanobis(rgb)
    assert got.shape == (30, 40)
    np.testing.assert_allclose(got[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-5)
    assert np.array_equal(np.isinf(got), np.isinf(ref))
    # the arm is found among the foreground's pixels alone, as from the whole image's distances
    fg = np.zeros((30, 40), bool)
    fg[5:25, 8:30] = True
    rgb[10:20, 10:20] = (190, 40, 130)
    arm = arm_mask(rgb, fg, sleeve, 3.0, min_area=20)
    assert arm[10:20, 10:20].all() and not arm[~fg].any()
