"""SfM models that share frames placed into the largest one (showme.poses.model_merge)."""

import numpy as np
import pytest

from showme.geometry.rotations import geodesic_distance, rotation_about_axis, rotvec_to_matrix
from showme.geometry.transforms import camera_center, invert, make_sim3, make_transform
from showme.geometry.trajectory import apply_alignment_to_poses
from showme.poses.model_merge import MergeConfig, merge_into_largest, model_poses

pycolmap = pytest.importorskip("pycolmap")

K = (500.0, 500.0, 320.0, 240.0)


def _truth(frames: int = 40, points: int = 300):
    """Points on a 5-cm ball at the origin and cameras 0.4 m away turning 3° a frame about it."""
    rng = np.random.default_rng(1)
    d = rng.normal(size=(points, 3))
    X = 0.05 * d / np.linalg.norm(d, axis=1, keepdims=True)
    axis = np.array([0.2, 1.0, 0.1]) / np.linalg.norm([0.2, 1.0, 0.1])
    poses = {f"{i:010d}": make_transform(rotation_about_axis(axis, np.radians(3.0 * i)), [0.0, 0.0, 0.4])
             for i in range(frames)}
    return X, poses


def _model(X, poses, frames, world_from_true: np.ndarray, wrong_points: int = 0):
    """A COLMAP reconstruction of ``frames`` whose world is ``world_from_true`` (a similarity) of the truth;
    every image's keypoint k is the projection of point k (as one database gives both models the same
    keypoints); ``wrong_points`` of the points displaced (bad triangulations)."""
    rec = pycolmap.Reconstruction()
    rec.add_camera_with_trivial_rig(pycolmap.Camera(model="PINHOLE", width=640, height=480, params=list(K),
                                                    camera_id=1))
    s = float(np.cbrt(np.linalg.det(world_from_true[:3, :3])))
    Xw = X @ world_from_true[:3, :3].T + world_from_true[:3, 3]
    if wrong_points:
        Xw[:wrong_points] += np.random.default_rng(2).normal(scale=0.02 * s, size=(wrong_points, 3))
    true_from_world = invert(world_from_true)
    for f in frames:
        T = poses[f]
        Xc = X @ T[:3, :3].T + T[:3, 3]
        uv = Xc[:, :2] / Xc[:, 2:] * K[0] + np.array(K[2:])
        image = pycolmap.Image(name=f"{f}.png", keypoints=uv, camera_id=1, image_id=int(f) + 1)
        # cam_from_world: the camera frame scaled with the world's units
        M = T @ true_from_world
        R = M[:3, :3] * s
        rec.add_image_with_trivial_frame(image, pycolmap.Rigid3d(pycolmap.Rotation3d(R), s * M[:3, 3]))
    for k in range(len(X)):
        track = pycolmap.Track([pycolmap.TrackElement(int(f) + 1, k) for f in frames])
        rec.add_point3D(Xw[k], track)
    return rec


def _errors(est: dict, truth: dict) -> tuple[float, float]:
    """Largest rotation (degrees) and camera-centre (metres) error of ``est`` against ``truth``."""
    fs = sorted(est)
    A, B = np.stack([est[f] for f in fs]), np.stack([truth[f] for f in fs])
    rot = np.degrees(geodesic_distance(A[:, :3, :3], B[:, :3, :3])).max()
    return float(rot), float(np.linalg.norm(camera_center(A) - camera_center(B), axis=1).max())


def test_a_similarity_carries_poses_into_the_target_frame():
    X, poses = _truth(5)
    S = make_sim3(2.5, rotvec_to_matrix(np.array([0.3, -0.2, 0.9])), np.array([0.1, -0.4, 2.0]))
    # the same cameras in a world S^-1 of the truth's (x_src = S^-1 x), in its units: the camera
    # coordinates 1/s of the truth's: cam_from_src = [R_T R | (R_T t + t_T) / s]
    R, t = S[:3, :3] / 2.5, S[:3, 3]
    src = {f: make_transform(T[:3, :3] @ R, (T[:3, :3] @ t + T[:3, 3]) / 2.5) for f, T in poses.items()}
    back = apply_alignment_to_poses(src, S)  # how the merge carries a placed model's poses
    rot, centre = _errors(back, poses)
    assert rot < 1e-9 and centre < 1e-9


def test_a_later_model_sharing_frames_is_placed_into_the_largest():
    X, poses = _truth()
    fs = sorted(poses)
    a = _model(X, poses, fs[:24], np.eye(4))
    # the second model: other units, turned and moved, a fifth of its points badly triangulated
    S = make_sim3(3.7, rotvec_to_matrix(np.array([0.5, 1.1, -0.4])), np.array([2.0, -1.0, 0.5]))
    b = _model(X, poses, fs[20:], S, wrong_points=60)
    merged, used, tried, _ = merge_into_largest([a, b], MergeConfig())
    assert used == [0, 1]
    assert sorted(merged) == fs
    assert tried[0]["merged"] and tried[0]["shared_frames"] == 4 and tried[0]["added"] == 16
    assert tried[0]["inliers"] >= 200  # the 240 good points of the shared frames, not the 60 wrong ones
    rot, centre = _errors(merged, poses)  # model a's world is the truth's
    assert rot < 1e-6 and centre < 1e-8
    assert model_poses(a).keys() <= merged.keys()


def test_a_model_whose_shared_frames_disagree_is_left_out():
    X, poses = _truth()
    fs = sorted(poses)
    a = _model(X, poses, fs[:24], np.eye(4))
    # the second model's cameras turned by 20° against its points: its frames would land 20° off
    bent = {f: make_transform(rotation_about_axis(np.array([1.0, 0, 0]), np.radians(20.0)), np.zeros(3)) @ T
            for f, T in poses.items()}
    b = _model(X, bent, fs[20:], np.eye(4))
    c = _model(X, poses, fs[30:], np.eye(4))  # shares no frame with a
    merged, used, tried, _ = merge_into_largest([a, b, c], MergeConfig())
    assert used == [0] and sorted(merged) == fs[:24]
    reasons = {t["model"]: t.get("reason", "") for t in tried}
    assert "rotations disagree by 20.0°" in reasons[1]
    assert reasons[2] == "0 frame(s) shared"
    # one shared frame is not enough to place a model
    d = _model(X, poses, fs[23:], np.eye(4))
    _, used, tried, _ = merge_into_largest([a, d], MergeConfig())
    assert used == [0] and tried[0]["reason"] == "1 frame(s) shared"
    _, used, _, _ = merge_into_largest([a, d], MergeConfig(min_shared_frames=1))
    assert used == [0, 1]


def test_models_are_chained_through_one_merged_before():
    X, poses = _truth(60)
    fs = sorted(poses)
    a = _model(X, poses, fs[:24], np.eye(4))
    b = _model(X, poses, fs[20:44], make_sim3(0.5, rotvec_to_matrix(np.array([0.0, 0.7, 0.0])), np.ones(3)))
    c = _model(X, poses, fs[40:], make_sim3(2.0, rotvec_to_matrix(np.array([0.4, 0.0, 0.2])), -np.ones(3)))
    merged, used, _, _ = merge_into_largest([a, c, b], MergeConfig())  # c shares frames only with b
    assert sorted(used) == [0, 1, 2] and sorted(merged) == fs
    rot, centre = _errors(merged, poses)
    assert rot < 1e-6 and centre < 1e-8


def test_bad_merge_settings_are_refused():
    with pytest.raises(ValueError, match="max_rot_deg"):
        MergeConfig(max_rot_deg=0)
    with pytest.raises(ValueError, match="min_inlier_ratio"):
        MergeConfig(min_inlier_ratio=2)


def test_sfm_merges_its_models_and_says_so(tmp_path):
    """``sfm._merged`` over real reconstructions, its settings checked, and ``showme info``'s line."""
    from types import SimpleNamespace

    from showme.data.poses_file import PosesFile, write_poses
    from showme.data.summary import format_poses_file_summary, poses_file_summary
    from showme.errors import ShowmeError
    from showme.poses.base import get_method

    X, poses = _truth()
    fs = sorted(poses)
    a = _model(X, poses, fs[:24], np.eye(4))
    b = _model(X, poses, fs[20:], make_sim3(3.7, rotvec_to_matrix(np.array([0.5, 1.1, -0.4])), np.ones(3)))
    seq = SimpleNamespace(seq_id="s")
    merged = get_method("sfm")._merged(seq, [a, b])
    assert merged["models"] == [0, 1] and sorted(merged["poses"]) == fs
    assert get_method("sfm", {"merge.min_shared_frames": 5})._merged(seq, [a, b]) is None  # 4 shared
    with pytest.raises(ShowmeError, match=r"sfm: setting 'merge' must be a dict of MergeConfig settings "
                                          r"\(max_rot_deg=-1.0 must be > 0"):
        get_method("sfm", {"merge.max_rot_deg": -1.0})

    pf = PosesFile("s", "sfm", merged["poses"], False, info={"features": "sift", "merged_models": merged["tried"]})
    line = format_poses_file_summary(poses_file_summary(write_poses(tmp_path / "p.json", pf)))
    assert "models merged: 1 later model(s) placed into the largest (+16 frames)" in line
    pf = PosesFile("s", "sfm", merged["poses"], False, info={"features": "sift", "merged_models": None})
    assert "merged" not in format_poses_file_summary(poses_file_summary(write_poses(tmp_path / "q.json", pf)))
