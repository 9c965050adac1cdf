import numpy as np

from showme.data.intrinsics import SHOWME_INTRINSICS
from showme.geometry.camera import project
from showme.geometry.pnp import solve_pnp
from showme.geometry.rotations import rotation_about_axis
from showme.geometry.transforms import make_transform, transform_points


def test_pnp_recovers_pose_with_and_without_init(rng):
    K = SHOWME_INTRINSICS.K
    X = rng.uniform(-0.08, 0.08, size=(21, 3))
    T = make_transform(rotation_about_axis([1, 2, 0.5], 0.7), [0.02, -0.01, 0.5])
    uv, _ = project(K, transform_points(T, X))
    est = solve_pnp(X, uv, K)
    assert est is not None and np.abs(est - T).max() < 1e-6
    warm = solve_pnp(X, uv, K, init_cam_from_obj=make_transform(rotation_about_axis([1, 2, 0.5], 0.65),
                                                                [0.0, 0.0, 0.45]))
    assert np.abs(warm - T).max() < 1e-6


def test_pnp_ransac_rejects_outliers(rng):
    K = SHOWME_INTRINSICS.K
    X = rng.uniform(-0.08, 0.08, size=(30, 3))
    T = make_transform(rotation_about_axis([0, 1, 0], 0.3), [0.0, 0.0, 0.6])
    uv, _ = project(K, transform_points(T, X))
    uv[:4] += 80.0
    est = solve_pnp(X, uv, K, ransac=True)
    assert est is not None and np.abs(est[:3, 3] - T[:3, 3]).max() < 1e-4


def test_pnp_too_few_points():
    assert solve_pnp(np.zeros((3, 3)), np.zeros((3, 2)), np.eye(3)) is None
