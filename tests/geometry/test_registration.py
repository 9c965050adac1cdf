"""The Open3D registration module: known transforms recovered, the same answer on every call."""

import numpy as np
import pytest
import trimesh

from showme.geometry.clouds import estimate_normals, voxel_downsample
from showme.geometry.registration import (fpfh_features, icp_point_to_plane, icp_point_to_point, point_cloud,
                                          ransac_registration, shrinking_radii)
from showme.geometry.rotations import geodesic_distance, rotvec_to_matrix
from showme.geometry.sampling import sample_triangles
from showme.geometry.transforms import make_sim3, make_transform, transform_points


def _shape():
    """Points and normals on an asymmetric union of boxes (metres, about 10 cm across)."""
    parts = [trimesh.creation.box((0.10, 0.04, 0.03)),
             trimesh.creation.box((0.03, 0.08, 0.03)).apply_translation((0.035, 0.05, 0.0)),
             trimesh.creation.box((0.02, 0.02, 0.06)).apply_translation((-0.04, 0.0, 0.04))]
    mesh = trimesh.util.concatenate(parts)
    return sample_triangles(np.asarray(mesh.vertices), np.asarray(mesh.faces), 30000, seed=0)


def _motion(deg: float, axis, t) -> np.ndarray:
    axis = np.asarray(axis, float)
    return make_transform(rotvec_to_matrix(np.radians(deg) * axis / np.linalg.norm(axis)), np.asarray(t, float))


def test_fpfh_and_ransac_recover_a_large_rigid_motion():
    P, N = _shape()
    T_true = _motion(120.0, (1, 2, 0.5), (0.3, -0.1, 0.5))
    v = 0.004
    dst = voxel_downsample(P, v)
    dst_n = estimate_normals(dst, k=16)
    src = voxel_downsample(transform_points(np.linalg.inv(T_true), P[P[:, 0] < 0.03]), v)  # a part of it, moved
    src_n = estimate_normals(src, k=16)
    fs, fd = fpfh_features(src, src_n, 5 * v, 400), fpfh_features(dst, dst_n, 5 * v, 400)
    assert fs.shape == (len(src), 33) and fd.shape == (len(dst), 33)
    res = ransac_registration(src, fs, dst, fd, inlier_dist=1.5 * v, iterations=1000000)
    fine = icp_point_to_point(src, dst, res.transform, [0.01, 0.004, 0.002])
    assert np.degrees(geodesic_distance(fine.transform[:3, :3], T_true[:3, :3])) < 1.0
    assert np.linalg.norm(fine.transform[:3, 3] - T_true[:3, 3]) < 0.002
    again = ransac_registration(src, fs, dst, fd, inlier_dist=1.5 * v, iterations=1000000)
    np.testing.assert_array_equal(again.transform, res.transform)  # seeded: the same on every call


def test_point_to_plane_icp_with_tukey_ignores_outliers():
    P, N = _shape()
    T_true = _motion(4.0, (0, 1, 1), (0.004, 0.003, -0.002))
    rng = np.random.default_rng(1)
    src = transform_points(np.linalg.inv(T_true), P[rng.choice(len(P), 4000, replace=False)])
    src = np.vstack([src, rng.uniform(-0.08, 0.08, size=(1000, 3))])  # 20% clutter
    target = point_cloud(P, N)
    robust = icp_point_to_plane(src, target, np.eye(4), np.geomspace(0.02, 0.004, 5), tukey_k=0.004, iterations=6)
    assert np.degrees(geodesic_distance(robust.transform[:3, :3], T_true[:3, :3])) < 0.1
    assert np.linalg.norm(robust.transform[:3, 3] - T_true[:3, 3]) < 2e-4


@pytest.mark.parametrize("scale", [1.0, 1.2])
def test_point_to_point_icp_recovers_a_similarity(scale):
    P, _ = _shape()
    S_true = make_sim3(scale, rotvec_to_matrix(np.radians([2.0, -3.0, 1.0])), np.array([0.005, 0.0, 0.003]))
    src = transform_points(np.linalg.inv(S_true), P[::3])
    res = icp_point_to_point(src, P, np.eye(4), [0.02, 0.01, 0.005], with_scale=scale != 1.0, iterations=50)
    np.testing.assert_allclose(res.transform, S_true, atol=2e-4)
    assert res.fitness > 0.99


def test_shrinking_radii_splits_the_steps_over_the_levels():
    radii, steps = shrinking_radii(0.04, 0.01, 30, 5)
    assert steps == 6 and np.allclose(radii, [0.04, 0.04 * 0.25 ** 0.25, 0.02, 0.04 * 0.25 ** 0.75, 0.01])
    radii, steps = shrinking_radii(0.04, 0.01, 3, 5)  # never more radii than steps
    assert steps == 1 and len(radii) == 3
