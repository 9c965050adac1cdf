"""RGB-D odometry and its loop closures against the synthetic ground truth."""

import numpy as np
import pytest

from showme.data import open_sequence
from showme.evaluate.rigid import evaluate_rigid
from showme.geometry.rotations import geodesic_distance, rotvec_to_matrix
from showme.geometry.transforms import invert, make_transform
from showme.poses.depth_odometry import OdometryConfig, depth_odometry, loop_closures, rgbd_frame
from showme.masks import MaskSource


@pytest.fixture(scope="module")
def odometry(hand_seq):
    seq = open_sequence(hand_seq)
    masks = MaskSource(seq, "sequence")
    empty = seq.frame_ids[10]

    def with_a_hole(f):  # one frame whose mask is empty: reported, skipped, the rest registered
        m = masks(f)
        return np.zeros_like(m) if f == empty else m

    return seq, empty, depth_odometry(seq, with_a_hole, OdometryConfig())


def test_odometry_follows_the_ground_truth(odometry):
    seq, empty, res = odometry
    gt = seq.gt_poses()
    assert res.links[empty] is None and res.track[empty] is None
    assert res.info["registered"] == len(seq) - 1 and res.info["skipped"] == 1
    errs = []
    for f, link in res.links.items():
        if link is None or link[0] == f:
            continue
        k, M, inliers = link
        assert inliers >= 0.5
        errs.append(np.rad2deg(geodesic_distance(M[:3, :3], (gt[k] @ invert(gt[f]))[:3, :3])))
    assert np.median(errs) < 0.3, np.median(errs)
    q = evaluate_rigid(res.track, gt, metric_scale=True)
    assert q["rel_pose_quality"]["2cm_4deg"] > 90.0, q["rel_pose_quality"]
    for T in res.track.values():  # chained poses stay rigid
        if T is not None:
            assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
    # the object frame's origin is at the hand-object, so its depth is the object's (about 0.3-0.8 m)
    first = next(T for T in res.track.values() if T is not None)
    assert 0.2 < first[2, 3] < 1.0


def test_loop_closure_finds_a_revisited_view(hand_seq):
    seq = open_sequence(hand_seq)
    masks = MaskSource(seq, "sequence")
    cfg = OdometryConfig(loop_min_gap=3)
    ids = seq.frame_ids[:24:4]
    frames = {f: rgbd_frame(seq.rgb(f), seq.depth(f), masks(f), seq.intrinsics(f).K, cfg) for f in ids}
    gt = seq.gt_poses()
    keyframes = [(f, frames[f]) for f in ids] + [("again", frames[ids[0]])]  # the first view seen again
    track = {f: gt[f] for f in ids}
    # the drifted track puts "again" 4 degrees from where it really is (the first keyframe's pose)
    drift = make_transform(rotvec_to_matrix(np.deg2rad([0.0, 4.0, 0.0])), np.zeros(3))
    track["again"] = drift @ gt[ids[0]]
    loops = loop_closures(keyframes, track, cfg)
    found = [(a, b, M) for a, b, M, _ in loops if b == "again"]
    assert found and found[0][0] == ids[0]
    M = found[0][2]  # the same data: the registration is the identity, not the drifted prediction
    assert np.rad2deg(geodesic_distance(M[:3, :3], np.eye(3))) < 0.3
    assert np.linalg.norm(M[:3, 3]) < 0.002


def test_odometry_file_round_trip(odometry, tmp_path):
    from showme.poses.depth_odometry import load_odometry, save_odometry

    _, _, res = odometry
    res.loops.append((next(iter(res.links)), list(res.links)[-1], np.eye(4), 0.9))
    save_odometry(tmp_path / "o.npz", res)
    back = load_odometry(tmp_path / "o.npz")
    res.loops.pop()
    assert back.info == res.info and list(back.links) == list(res.links)
    for f, link in res.links.items():
        assert (link is None) == (back.links[f] is None)
        if link is not None:
            assert back.links[f][0] == link[0] and np.allclose(back.links[f][1], link[1])
            assert np.allclose(back.track[f], res.track[f])
    assert len(back.loops) == 1 and np.allclose(back.loops[0][2], np.eye(4))


def test_odometry_and_tracker_solvers_are_checked_on_construction():
    from showme.annotate.track import TrackConfig

    with pytest.raises(ValueError, match="solver must be own or open3d, not 'Open3D'"):
        OdometryConfig(solver="Open3D")
    with pytest.raises(ValueError, match="solver open3d has no photometric term"):
        OdometryConfig(solver="open3d", photometric=True)
    with pytest.raises(ValueError, match="icp_solver must be own or open3d, not 'o3d'"):
        TrackConfig(icp_solver="o3d")
    assert OdometryConfig(solver="open3d").solver == "open3d" and TrackConfig().icp_solver == "own"
