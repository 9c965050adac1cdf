"""Frames an SfM model left out, registered against its 3-D points (showme.poses.frame_register)."""

import numpy as np
import pytest

from showme.geometry.rotations import geodesic_distance, rotation_about_axis
from showme.geometry.transforms import camera_center, make_sim3, make_transform
from showme.poses.frame_register import RegisterConfig, register_left_out_frames
from tests.poses.test_model_merge import K, _model, _truth

pycolmap = pytest.importorskip("pycolmap")


def _database(path, poses, X, links, off=None):
    """A COLMAP database of every frame of ``poses``: keypoint k of a frame is point k's projection (at the
    pose ``off[f]`` instead, where given), and ``links`` (frame -> frames) its verified pairs, every
    keypoint matched to the same one."""
    db = pycolmap.Database.open(str(path))
    camera = pycolmap.Camera(model="PINHOLE", width=640, height=480, params=list(K), camera_id=1)
    db.write_camera(camera, use_camera_id=True)
    ids = {}
    for f in sorted(poses):
        T = (off or {}).get(f, poses[f])
        Xc = X @ T[:3, :3].T + T[:3, 3]
        uv = Xc[:, :2] / Xc[:, 2:] * K[0] + np.array(K[2:])
        ids[f] = db.write_image(pycolmap.Image(name=f"{f}.png", camera_id=1, image_id=int(f) + 1), use_image_id=True)
        db.write_keypoints(ids[f], uv.astype(np.float32))
    m = np.stack([np.arange(len(X))] * 2, axis=1).astype(np.uint32)
    for f, others in links.items():
        for g in others:
            db.write_two_view_geometry(ids[f], ids[g], pycolmap.TwoViewGeometry(config=2, inlier_matches=m))
    db.close()


def _errors(est, truth):
    fs = sorted(est)
    A, B = np.stack([est[f] for f in fs]), np.stack([truth[f] for f in fs])
    return (np.degrees(geodesic_distance(A[:, :3, :3], B[:, :3, :3])).max(),
            np.linalg.norm(camera_center(A) - camera_center(B), axis=1).max())


def test_left_out_frames_are_registered_from_the_models_points_gap_ends_first(tmp_path):
    X, poses = _truth()
    fs = sorted(poses)
    base = _model(X, poses, fs[:30], np.eye(4))
    # each left-out frame matched only to the two before it: frame 30 has the model's points, 31 only
    # through 30 once that is registered, and so on
    links = {fs[i]: [fs[i - 1], fs[i - 2]] for i in range(30, 40)}
    _database(tmp_path / "db.db", poses, X, links)
    from showme.poses.model_merge import model_poses

    added, info = register_left_out_frames(tmp_path / "db.db", [(base, np.eye(4))], model_poses(base), fs,
                                           RegisterConfig())
    assert sorted(added) == fs[30:]
    assert info["registered"] == 10 and info["tried"] == 10 and info["rounds"] == 6  # 2 a round, a last empty
    rot, centre = _errors(added, poses)
    assert rot < 1e-4 and centre < 1e-5


def test_a_merged_pieces_points_are_mapped_into_the_base_frame(tmp_path):
    X, poses = _truth()
    fs = sorted(poses)
    base = _model(X, poses, fs[:20], np.eye(4))
    # a second piece in other units, its frames already merged into the base's frame by S
    S = make_sim3(2.5, rotation_about_axis(np.array([0.0, 1.0, 0.0]), 0.7), np.array([1.0, 0.0, -2.0]))
    piece = _model(X, poses, fs[24:30], S)
    merged = {f: poses[f] for f in fs[:20] + fs[24:30]}
    links = {fs[30]: [fs[28], fs[29]]}  # frame 30 sees only the piece's frames
    _database(tmp_path / "db.db", poses, X, links)
    added, _ = register_left_out_frames(tmp_path / "db.db", [(base, np.eye(4)), (piece, np.linalg.inv(S))],
                                        merged, fs, RegisterConfig())
    assert sorted(added) == [fs[30]]
    rot, centre = _errors(added, poses)
    assert rot < 1e-4 and centre < 1e-5


def test_a_pose_that_jumps_from_its_neighbours_is_refused(tmp_path):
    X, poses = _truth()
    fs = sorted(poses)
    base = _model(X, poses, fs[:30] + fs[32:], np.eye(4))
    # frame 30's keypoints are what a camera turned 40° would see: its pose fits them, and jumps 40°
    off = {fs[30]: make_transform(rotation_about_axis(np.array([1.0, 0.0, 0.0]), np.radians(40.0)), np.zeros(3))
           @ poses[fs[30]]}
    links = {fs[30]: [fs[29], fs[32]], fs[31]: [fs[29], fs[32]]}
    _database(tmp_path / "db.db", poses, X, links, off=off)
    from showme.poses.model_merge import model_poses

    added, info = register_left_out_frames(tmp_path / "db.db", [(base, np.eye(4))], model_poses(base), fs,
                                           RegisterConfig())
    assert sorted(added) == [fs[31]]
    assert info["refused"] == {"rotation jumps": 1}


def test_register_config_rejects_impossible_values():
    with pytest.raises(ValueError, match="min_inliers"):
        RegisterConfig(min_inliers=3)
    with pytest.raises(ValueError, match="max_jump_deg"):
        RegisterConfig(max_jump_deg=0)


def test_sfm_registers_left_out_frames_and_says_so(tmp_path):
    """``sfm._left_out_registered`` over a real reconstruction and database, its settings checked, and
    ``showme info``'s line."""
    from types import SimpleNamespace

    from showme.data.poses_file import PosesFile, write_poses
    from showme.data.summary import format_poses_file_summary, poses_file_summary
    from showme.errors import ShowmeError
    from showme.poses.base import get_method

    X, poses = _truth()
    fs = sorted(poses)
    base = _model(X, poses, fs[:30], np.eye(4))
    _database(tmp_path / "db.db", poses, X, {fs[i]: [fs[i - 1], fs[i - 2]] for i in range(30, 40)})
    seq = SimpleNamespace(seq_id="s", frame_ids=fs)
    merged, info = get_method("sfm")._left_out_registered(seq, tmp_path / "db.db", [base], None)
    assert sorted(merged["poses"]) == fs and info["registered"] == 10
    # with 400 pairs asked, none of the 300 keypoints a frame has is enough
    assert get_method("sfm", {"register.min_inliers": 400})._left_out_registered(
        seq, tmp_path / "db.db", [base], None)[0] is None
    with pytest.raises(ShowmeError, match=r"sfm: setting 'register' must be a dict of RegisterConfig settings "
                                          r"\(max_jump_deg=-1.0 must be > 0"):
        get_method("sfm", {"register.max_jump_deg": -1.0})

    pf = PosesFile("s", "sfm", merged["poses"], False, info={"features": "sift", "left_out_registered": info})
    line = format_poses_file_summary(poses_file_summary(write_poses(tmp_path / "p.json", pf)))
    assert "left-out frames registered: 10 of 10" in line
