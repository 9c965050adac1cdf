import numpy as np
import pytest

from showme.geometry.sampling import sample_triangles, subsample_points


def test_area_weighted_and_on_surface():
    # two triangles in z=0 (area 0.5) and z=1 (area 4.5): 1:9 of the samples
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [3, 0, 1], [0, 3, 1]], float)
    F = np.array([[0, 1, 2], [3, 4, 5]])
    pts, normals = sample_triangles(V, F, 100_000, seed=0)
    frac_top = np.mean(pts[:, 2] > 0.5)
    assert abs(frac_top - 0.9) < 0.01
    assert np.all(pts[:, 0] >= -1e-12) and np.all(pts[:, 1] >= -1e-12)
    top = pts[pts[:, 2] > 0.5]
    assert np.all(top[:, 0] + top[:, 1] <= 3 + 1e-9)
    assert np.allclose(np.abs(normals[:, 2]), 1)
    # uniform within a triangle: the mean is the centroid
    assert np.allclose(top[:, :2].mean(0), [1.0, 1.0], atol=0.02)


def test_seeded():
    V = np.random.default_rng(0).normal(size=(30, 3))
    F = np.array([[i, i + 1, i + 2] for i in range(27)])
    a, _ = sample_triangles(V, F, 1000, seed=5)
    b, _ = sample_triangles(V, F, 1000, seed=5)
    c, _ = sample_triangles(V, F, 1000, seed=6)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_zero_area_raises():
    with pytest.raises(ValueError):
        sample_triangles(np.zeros((3, 3)), np.array([[0, 1, 2]]), 10)


def test_subsample():
    P = np.arange(30.0).reshape(10, 3)
    sub, _ = subsample_points(P, None, 4, seed=0)
    assert sub.shape == (4, 3) and len({tuple(r) for r in sub}) == 4
    same, _ = subsample_points(P, None, 40)
    assert same is P
