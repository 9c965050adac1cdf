import numpy as np
import pytest
import torch

from showme.errors import ShowmeError
from showme.masks.distance import signed_distance_image
from showme.recon.silhouettes import SilhouetteStack
from showme.recon.vh import VisualHull, find_box, hull_values, robust_hull_field, robust_hull_fields
from showme.recon.views import View, ViewSet

from .conftest import RADIUS, box_surface_distance


def test_signed_distance_image_is_zero_on_the_pixel_boundary():
    m = np.zeros((20, 30), bool)
    m[5:15, 10:20] = True
    d = signed_distance_image(m)
    assert d[10, 15] == pytest.approx(4.5)       # 5 pixels from the nearest outside pixel centre
    assert d[10, 9] == pytest.approx(-0.5) and d[10, 10] == pytest.approx(0.5)
    assert (d[m] > 0).all() and (d[~m] < 0).all()


def test_signed_distance_image_is_scipys_exact_transform_and_the_same_every_call():
    from scipy.ndimage import distance_transform_edt

    rng = np.random.default_rng(3)
    for k in range(6):
        m = np.zeros((180, 320), bool)
        for _ in range(3):  # blobs of several sizes, one touching the border
            r0, c0 = rng.integers(0, 150), rng.integers(0, 290)
            m[r0:r0 + rng.integers(3, 60), c0:c0 + rng.integers(3, 90)] = True
        m[rng.random(m.shape) > 0.995] ^= True
        d = signed_distance_image(m, margin=400)  # no clipping: every pixel exact
        ref = np.where(m, distance_transform_edt(m) - 0.5, -(distance_transform_edt(~m) - 0.5)).astype(np.float32)
        assert np.array_equal(d, ref)
        assert all(np.array_equal(d, signed_distance_image(m, margin=400)) for _ in range(3))
    full = np.ones((40, 60), bool)  # no outside pixel at all
    assert np.array_equal(signed_distance_image(full), (distance_transform_edt(full) - 0.5).astype(np.float32))


def test_vh_reconstructs_a_sphere(sphere_views):
    res = VisualHull({"resolution": 96}).reconstruct(sphere_views, None)
    r = np.linalg.norm(res.mesh.vertices, axis=1)
    assert abs(np.median(r) - RADIUS) < 0.0015
    assert np.percentile(np.abs(r - RADIUS), 95) < 0.006  # a hull of 24 views bulges a little
    assert res.info["alpha"] == 3 and res.info["beta"] == 6  # N/8, N/4


def test_strict_vh_reconstructs_a_box(box_views):
    res = VisualHull({"resolution": 96, "alpha": 0}).reconstruct(box_views, None)
    d = box_surface_distance(res.mesh.vertices)
    assert np.median(d) < 0.0015 and np.percentile(d, 95) < 0.006
    assert np.allclose(res.mesh.bounds, [[-0.04, -0.03, -0.025], [0.04, 0.03, 0.025]], atol=0.004)


def test_hull_values_are_the_kth_smallest_view_distance(sphere_views):
    from showme.recon.vh import OUT_OF_VIEW, hull_values_per_alpha

    stack = SilhouetteStack(sphere_views.views)
    pts = torch.from_numpy(np.random.default_rng(0).uniform(-0.12, 0.12, (4000, 3))).float()
    d = stack.distances(pts)
    seen = torch.isfinite(d).sum(0)
    for alpha, val in zip((0, 1, 3), hull_values_per_alpha(stack, pts, [0, 1, 3], beta=2)):
        k = alpha + 1
        ref = torch.kthvalue(d, k, dim=0).values
        ok = (seen >= max(2, k)) & torch.isfinite(ref)
        assert torch.equal(val, torch.where(ok, ref, torch.full_like(ref, OUT_OF_VIEW)))


def test_vh_keeps_a_point_outside_one_silhouette_only_when_alpha_allows(sphere_views):
    views = [View(v.fid, v.K, v.cam_from_obj, v.classes.copy()) for v in sphere_views.views]
    point = np.array([[0.0, 0.0, 0.0]])
    views[0].classes[:] = 0
    views[0].classes[:2, :2] = 2  # view 0 now says: nothing here (but its mask is not empty)
    stack = SilhouetteStack(views, torch.device("cpu"))
    strict = float(hull_values(stack, point, alpha=0, beta=1)[0])
    tolerant = float(hull_values(stack, point, alpha=1, beta=1)[0])
    assert strict < 0 < tolerant
    assert tolerant == pytest.approx(RADIUS, abs=0.005)  # the field is a distance to the silhouette, metres


def test_hull_fields_of_several_tolerances_are_each_the_field_alone(sphere_views):
    # one view's mask cut in half, so that the tolerances give different hulls
    views = [View(v.fid, v.K, v.cam_from_obj, v.classes.copy()) for v in sphere_views.views]
    views[0].classes[:, : views[0].classes.shape[1] // 2] = 0
    stack = SilhouetteStack(views, torch.device("cpu"))
    lo, hi = find_box(stack, ViewSet("shape", views), 3, 6)
    alphas = [0, 1, 3]
    together = robust_hull_fields(stack, lo, hi, 64, 16, alphas, 6)
    for alpha, f in zip(alphas, together):
        alone = robust_hull_field(stack, lo, hi, 64, 16, alpha, 6)
        assert f.values.shape == alone.values.shape and f.voxel == alone.voxel
        assert np.allclose(f.values, alone.values, atol=1e-6)
    assert (together[0].values > 0).sum() < (together[1].values > 0).sum()  # the cut view carves the strict hull


def test_vh_errors_when_the_silhouettes_do_not_intersect(sphere_views):
    views = [View(v.fid, v.K, v.cam_from_obj, v.classes.copy()) for v in sphere_views.views]
    for v in views[::2]:  # half the views see the shape elsewhere in the image
        v.classes = np.roll(v.classes, 50, axis=1)
    with pytest.raises(ShowmeError, match="no common volume"):
        VisualHull({"resolution": 64, "alpha": 0}).reconstruct(ViewSet("x", views), None)


def test_vh_box_stays_bounded_when_silhouettes_touch_the_image_border():
    import trimesh

    from .conftest import render_views

    # so close that the sphere overflows every image: nothing carves the points beyond the border
    views = render_views(trimesh.creation.icosphere(subdivisions=3, radius=RADIUS), 24, with_rgb=False,
                         distance=0.12)
    assert all(v.mask[0].any() or v.mask[-1].any() or v.mask[:, 0].any() for v in views.views)
    res = VisualHull({"resolution": 64}).reconstruct(views, None)
    size = np.ptp(np.array(res.info["box"]), axis=0).max()
    assert 2 * RADIUS <= size < 6 * RADIUS
    r = np.linalg.norm(res.mesh.vertices, axis=1)
    assert np.percentile(r, 5) > RADIUS - 0.004  # the sphere itself is not carved
