import numpy as np

from showme.geometry.transforms import (
    camera_center, decompose_sim3, invert, is_finite_transform, make_sim3, make_transform, transform_points)
from tests.conftest import random_rotation


def test_invert_rigid_and_similarity(rng):
    for scale in (1.0, 2.5):
        M = make_sim3(scale, random_rotation(rng), rng.normal(size=3))
        assert np.allclose(invert(M) @ M, np.eye(4), atol=1e-12)
        s, R, t = decompose_sim3(M)
        assert np.isclose(s, scale) and np.allclose(R.T @ R, np.eye(3))


def test_transform_points_and_camera_center(rng):
    R, t = random_rotation(rng), rng.normal(size=3)
    T = make_transform(R, t)
    c = camera_center(T)
    assert np.allclose(transform_points(T, c), 0, atol=1e-12)  # the centre maps to the camera origin
    X = rng.normal(size=(10, 3))
    assert np.allclose(transform_points(T, X), X @ R.T + t)
    batch = np.stack([T, invert(T)])
    out = transform_points(batch, np.stack([X, X]))
    assert np.allclose(out[1], transform_points(invert(T), X))


def test_is_finite_transform():
    assert is_finite_transform(np.eye(4))
    bad = np.eye(4)
    bad[0, 0] = np.nan
    assert not is_finite_transform(bad)
    refl = np.diag([1.0, 1.0, -1.0, 1.0])
    assert not is_finite_transform(refl)
    assert not is_finite_transform(np.eye(3))
