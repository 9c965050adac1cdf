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


def test_consecutive_turns_give_each_turn_and_the_frames_between():
    from showme.geometry.rotations import consecutive_turns, rotation_about_axis

    z = np.array([0.0, 0.0, 1.0])
    R = np.stack([rotation_about_axis(z, np.radians(a)) for a in (0.0, 3.0, 9.0, 10.0)])
    steps, gaps = consecutive_turns(R, [0, 1, 3, 3])
    assert np.allclose(steps, [3.0, 6.0, 1.0], atol=1e-6) and gaps.tolist() == [1, 2, 1]  # a repeated index: 1
    steps, gaps = consecutive_turns(R[:1], [0])
    assert steps.shape == (0,) and gaps.shape == (0,)
