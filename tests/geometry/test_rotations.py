import numpy as np

from showme.geometry.rotations import (
    geodesic_distance, matrix_to_quat, matrix_to_rotvec, project_to_rotation, quat_to_matrix, rotation_about_axis,
    rotvec_to_matrix)
from tests.conftest import random_rotation


def test_round_trips(rng):
    R = np.stack([random_rotation(rng) for _ in range(20)])
    assert np.allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R, atol=1e-10)
    assert np.allclose(quat_to_matrix(matrix_to_quat(R)), R, atol=1e-10)


def test_geodesic_distance_known_angle(rng):
    R = random_rotation(rng)
    Q = R @ rotation_about_axis([0.3, -1, 2], np.deg2rad(15))
    assert np.isclose(np.rad2deg(geodesic_distance(R, Q)), 15.0, atol=1e-9)
    assert np.isclose(geodesic_distance(R, R), 0.0, atol=1e-7)


def test_project_to_rotation(rng):
    R = random_rotation(rng)
    P = project_to_rotation(R + 1e-3 * rng.normal(size=(3, 3)))
    assert np.allclose(P.T @ P, np.eye(3), atol=1e-10) and np.linalg.det(P) > 0
    assert np.rad2deg(geodesic_distance(P, R)) < 0.5
