import numpy as np

from showme.geometry.rotations import rotation_about_axis
from showme.geometry.trajectory import align_trajectory, apply_alignment_to_poses
from showme.geometry.transforms import camera_center, invert, make_sim3, make_transform
from tests.conftest import random_rotation


def _trajectory(rng, n=20):
    return {f"{k:010d}": make_transform(random_rotation(rng), rng.normal(0, 0.1, 3) + [0, 0, 0.5]) for k in range(n)}


def _to_other_frame(gt, S):
    """Express cam_from_obj poses in a frame related by Sim(3) S (gt_obj = S est_obj), scaled units."""
    s = np.cbrt(np.linalg.det(S[:3, :3]))
    out = {}
    for f, T in gt.items():
        M = T @ S  # cam_from_est with a scaled linear part
        out[f] = make_transform(M[:3, :3] / s, M[:3, 3] / s)
    return out


def test_similarity_alignment_recovers_frame(rng):
    gt = _trajectory(rng)
    S = make_sim3(0.25, rotation_about_axis([1, 1, 0], 0.8), [0.1, 0.2, -0.3])
    est = _to_other_frame(gt, S)
    al = align_trajectory(est, gt, with_scale=True)
    assert al.method == "umeyama-centres" and np.isclose(al.scale, 0.25)
    aligned = apply_alignment_to_poses(est, al.matrix)
    for f in gt:
        assert np.allclose(aligned[f], gt[f], atol=1e-9)


def test_rigid_alignment_keeps_scale(rng):
    gt = _trajectory(rng)
    S = make_sim3(1.0, rotation_about_axis([0, 0, 1], 0.4), [0.05, 0, 0])
    est = _to_other_frame(gt, S)
    al = align_trajectory(est, gt, with_scale=False)
    assert al.scale == 1.0
    aligned = apply_alignment_to_poses(est, al.matrix)
    assert all(np.allclose(aligned[f], gt[f], atol=1e-9) for f in gt)


def test_fallback_for_two_frames(rng):
    gt = dict(list(_trajectory(rng).items())[:2])
    S = make_sim3(1.0, rotation_about_axis([0, 1, 0], 0.3), [0.0, 0.1, 0])
    est = _to_other_frame(gt, S)
    al = align_trajectory(est, gt, with_scale=False)
    assert al.method == "rotations"
    aligned = apply_alignment_to_poses(est, al.matrix)
    for f in gt:
        assert np.allclose(camera_center(aligned[f]), camera_center(gt[f]), atol=1e-9)


def test_no_shared_frame_is_identity():
    al = align_trajectory({"0000000001": np.eye(4)}, {"0000000002": invert(np.eye(4))}, with_scale=True)
    assert al.method == "identity" and np.allclose(al.matrix, np.eye(4))
