import numpy as np

from showme.data.intrinsics import SHOWME_INTRINSICS, showme_intrinsics
from showme.geometry.camera import backproject, depth_to_points, project


def test_project_backproject_round_trip(rng):
    K = SHOWME_INTRINSICS.K
    X = rng.uniform([-0.2, -0.1, 0.3], [0.2, 0.1, 1.0], size=(100, 3))
    uv, z = project(K, X)
    assert np.allclose(backproject(K, uv, z), X, atol=1e-12)


def test_behind_camera_is_nan():
    uv, _ = project(SHOWME_INTRINSICS.K, np.array([[0.0, 0.0, -1.0]]))
    assert np.all(np.isnan(uv))


def test_scaled_intrinsics_keep_rays():
    small = showme_intrinsics(640, 360)
    assert np.isclose(small.fx, SHOWME_INTRINSICS.fx / 2)
    # the ray through the centre of a big-image pixel block stays the same
    X = np.array([[0.05, -0.03, 0.5]])
    uv_big, _ = project(SHOWME_INTRINSICS.K, X)
    uv_small, _ = project(small.K, X)
    assert np.allclose((uv_big + 0.5) / 2 - 0.5, uv_small)


def test_depth_to_points_respects_mask():
    intr = showme_intrinsics(64, 36)
    depth = np.full((36, 64), 0.5)
    mask = np.zeros((36, 64), bool)
    mask[10:12, 20:25] = True
    pts = depth_to_points(depth, intr.K, mask)
    assert pts.shape == (10, 3) and np.allclose(pts[:, 2], 0.5)
