import numpy as np
import pytest

from showme.geometry.procrustes import umeyama, umeyama_matrix
from showme.geometry.transforms import transform_points
from tests.conftest import random_rotation


def test_known_similarity_recovered_to_1e6(rng):
    R, t, s = random_rotation(rng), rng.normal(size=3), 1.7
    src = rng.normal(size=(50, 3))
    dst = s * src @ R.T + t
    s2, R2, t2 = umeyama(src, dst, with_scale=True)
    assert abs(s2 - s) < 1e-6
    assert np.abs(R2 - R).max() < 1e-6
    assert np.abs(t2 - t).max() < 1e-6


def test_rigid_ignores_scale_and_weights_select(rng):
    R, t = random_rotation(rng), rng.normal(size=3)
    src = rng.normal(size=(40, 3))
    dst = src @ R.T + t
    dst[:5] += 10.0  # outliers, weighted out
    w = np.ones(40)
    w[:5] = 0
    s, R2, t2 = umeyama(src, dst, weights=w, with_scale=False)
    assert s == 1.0 and np.abs(R2 - R).max() < 1e-9 and np.abs(t2 - t).max() < 1e-9
    M = umeyama_matrix(src[5:], dst[5:], with_scale=False)
    assert np.allclose(transform_points(M, src[5:]), dst[5:])


def test_reflection_is_never_returned(rng):
    src = rng.normal(size=(30, 3))
    dst = src * [1, 1, -1]  # a mirror image: the best proper rotation, not a reflection
    _, R, _ = umeyama(src, dst)
    assert np.linalg.det(R) > 0


def test_degenerate_input():
    with pytest.raises(ValueError):
        umeyama(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError):
        umeyama(np.ones((5, 3)), np.ones((5, 3)))
