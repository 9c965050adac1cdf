"""The reader on a release-layout fixture written by the tests (mm meshes, a missing pose,
a pose without a frame, indices from 3, depth in the SHOWMe_depth tree, no intrinsics file)."""

import json
import shutil

import numpy as np
import pytest

from showme.data import open_dataset, open_sequence
from showme.data.intrinsics import SHOWME_INTRINSICS
from showme.data.layout import frame_id
from showme.data.fixture import fixture_shapes, fixture_trajectory
from showme.errors import ShowmeError


def test_frames_and_poses_matched_by_index(release_root):
    seq = open_sequence(release_root / "20220705173214")
    assert seq.frame_ids == [frame_id(i) for i in range(3, 9)]
    assert seq.frames_without_pose == [frame_id(5)]
    assert seq.poses_without_frame == [frame_id(3 + 6 + 5)]
    poses = seq.gt_poses()
    assert sorted(poses) == [frame_id(i) for i in (3, 4, 6, 7, 8)]
    # the pose of frame 6 is the 4th of the trajectory (position 3), not the 3rd pose file
    traj = fixture_trajectory(6, 300.0, 0)
    assert np.allclose(poses[frame_id(6)], traj[3], atol=1e-9)
    assert seq.gt_pose(frame_id(5)) is None


def test_release_convention_f_trans_is_camera_in_scan_frame(release_root):
    seq = open_sequence(release_root / "20220705173214")
    fid = frame_id(3)
    f_trans = np.loadtxt(seq.path / "icp_res" / fid / "f_trans.txt")
    # a scan point X goes to the camera with inv(f_trans) @ [X, 1]
    assert np.allclose(seq.gt_pose(fid), np.linalg.inv(f_trans), atol=1e-9)
    # the camera centre (origin) is f_trans's translation
    assert np.allclose(f_trans[:3, 3], -seq.gt_pose(fid)[:3, :3].T @ seq.gt_pose(fid)[:3, 3])


def test_mm_meshes_are_read_in_metres(release_root):
    seq = open_sequence(release_root / "20220705173214")
    ho = seq.ho_mesh()
    assert ho.units == "mm"
    obj, hand, _, _ = fixture_shapes()
    assert np.isclose(ho.extent, max(np.ptp(np.vstack([obj.vertices, hand.vertices]), axis=0)), atol=1e-6)
    # the object scan is stored in its own frame; registration.json (in mm) places it in the scan frame
    placed = seq.obj_mesh()
    assert np.allclose(np.sort(placed.vertices, axis=0), np.sort(obj.vertices, axis=0), atol=1e-6)
    raw = seq.obj_mesh(in_scan_frame=False)
    assert not np.allclose(np.sort(raw.vertices, axis=0), np.sort(obj.vertices, axis=0), atol=1e-4)


def test_depth_in_separate_tree_and_default_intrinsics(release_root):
    seq = open_sequence(release_root / "20220705173214")
    assert seq.has_depth and seq.depth_dir.parts[-3] == "SHOWMe_depth"
    d = seq.depth(frame_id(3))
    assert d.shape == (90, 160) and d.dtype == np.float32
    # metres, channel 2 of the xyz point map: equal to a fresh ray cast of the GT shapes
    from showme.geometry.raycast import render_depth_labels

    obj, hand, arm, _ = fixture_shapes()
    ref, _ = render_depth_labels([(obj, 2), (hand, 1), (arm, 3)], seq.intrinsics(), seq.gt_pose(frame_id(3)))
    assert np.allclose(d, ref, atol=1e-5) and (d > 0).sum() > 100
    intr = seq.intrinsics()
    assert seq.intrinsics_source.startswith("SHOWMe default")
    assert np.isclose(intr.fx, SHOWME_INTRINSICS.fx * 160 / 1280)
    assert not seq.has_masks and seq.mask(frame_id(3)) is None and seq.joints(frame_id(3)) is None
    assert seq.meta == {}


def test_full_sequence_extras(full_seq):
    seq = open_sequence(full_seq)
    fid = seq.frame_ids[0]
    m = seq.mask(fid)
    assert m.shape == (90, 160) and set(np.unique(m)) <= {0, 1, 2, 3} and (m == 2).any()
    assert seq.depth(fid).shape == (90, 160)
    J = seq.joints(fid)
    assert J.shape == (21, 3) and 0.3 < J[:, 2].mean() < 0.6
    assert seq.meta["grasp_type"] == "power" and seq.ho_mesh().units == "m"


def test_lazy_open_of_a_1000_frame_sequence(tmp_path):
    seq_dir = tmp_path / "20220101000000"
    (seq_dir / "rgb").mkdir(parents=True)
    for i in range(1000):  # garbage bytes: reading any image would fail
        (seq_dir / "rgb" / f"{frame_id(i)}.png").write_bytes(b"not a png")
        (seq_dir / "icp_res" / frame_id(i)).mkdir(parents=True)
    seq = open_sequence(seq_dir)
    assert len(seq) == 1000 and len(seq.pose_ids) == 1000 and seq.frames_without_pose == []
    with pytest.raises(ShowmeError, match="corrupt or unreadable image"):
        seq.rgb(frame_id(0))


def test_corrupt_pose_is_one_line_error_naming_the_file(release_root, tmp_path):
    seq_dir = tmp_path / "copy"
    shutil.copytree(release_root / "20220705173214", seq_dir)
    bad = seq_dir / "icp_res" / frame_id(4) / "f_trans.txt"
    bad.write_text("1 0 0 nan\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    seq = open_sequence(seq_dir)
    with pytest.raises(ShowmeError) as e:
        seq.gt_pose(frame_id(4))
    assert str(bad) in str(e.value) and "\n" not in str(e.value)
    # the rest is kept
    poses = seq.gt_poses()
    assert frame_id(4) not in poses and frame_id(3) in poses and len(seq.problems) == 1


def test_dataset_and_errors(release_root, tmp_path):
    seqs = open_dataset(release_root)
    assert [s.seq_id for s in seqs] == ["20220705173214"]
    with pytest.raises(ShowmeError, match="not found"):
        open_sequence(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ShowmeError, match="no sequence folders"):
        open_dataset(tmp_path / "empty")


def test_intrinsics_json_forms(tmp_path, release_root):
    seq_dir = tmp_path / "s"
    shutil.copytree(release_root / "20220705173214", seq_dir)
    (seq_dir / "intrinsics.json").write_text(json.dumps({"width": 160, "height": 90,
                                                         "K": [[100, 0, 80], [0, 101, 45], [0, 0, 1]]}))
    seq = open_sequence(seq_dir)
    assert seq.intrinsics().fx == 100 and seq.intrinsics_source == "intrinsics.json"
    (seq_dir / "intrinsics.json").write_text(json.dumps({"per_frame": {
        frame_id(3): {"K": [[90, 0, 80], [0, 90, 45], [0, 0, 1]], "width": 160, "height": 90}}}))
    seq = open_sequence(seq_dir)
    assert seq.intrinsics(frame_id(3)).fx == 90
    with pytest.raises(ShowmeError, match="no intrinsics for frame"):
        seq.intrinsics(frame_id(4))
    (seq_dir / "intrinsics.json").write_text("{broken")
    with pytest.raises(ShowmeError, match="intrinsics.json"):
        open_sequence(seq_dir).intrinsics()
