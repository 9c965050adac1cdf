"""Optical-flow point tracks for ``sfm``: correct correspondences on a texture-poor object (against the
flow of the true geometry), the tracks' own invariants, and their matches added to a COLMAP database."""

import numpy as np
import pytest

from showme.data import open_sequence
from showme.poses.features.tracks import TrackSettings, Tracks, track_frames


@pytest.fixture(scope="module")
def plain_cube(tmp_path_factory):
    """A near-uniform (less-textured) cube in a hand, 40 frames at 640x360 (a few pixels of motion a frame,
    as at 30 fps), exact depth (the image noise and motion blur of every synthetic sequence)."""
    from showme.synth.generate import SequenceSpec, SynthConfig, generate_dataset

    cfg = SynthConfig(sequences=1, frames=40, width=640, height=360, seed=5, depth_noise=False,
                      specs=[SequenceSpec("cube", "less-textured", "use", skin_tone=2, sleeve_color=1)])
    return open_sequence(generate_dataset(tmp_path_factory.mktemp("plain_cube"), cfg)[0])


def _tracks(seq, settings=None):
    import cv2

    from showme.poses.sfm import normalise_contrast

    grey = [cv2.cvtColor(normalise_contrast(seq.rgb(f)), cv2.COLOR_RGB2GRAY) for f in seq.frame_ids]
    masks = [np.isin(seq.mask(f), (1, 2)) for f in seq.frame_ids]
    return track_frames(grey, masks, settings), masks


def _true_flow(seq, k, l, pts):
    """Where the points ``pts`` (``Nx2`` pixels of frame ``k``) are in frame ``l``: back-projected with
    frame ``k``'s depth, moved by the GT relative pose, projected. ``nan`` where there is no depth, and
    at a depth edge (over 5 mm within 2 px), where the depth of a point on the outline is ill-defined."""
    fk, fl = seq.frame_ids[k], seq.frame_ids[l]
    K = seq.intrinsics(fk).K
    depth = seq.depth(fk)
    x, y = np.round(pts[:, 0]).astype(int), np.round(pts[:, 1]).astype(int)
    z = depth[y, x].astype(float)
    pad = np.pad(depth, 2, mode="edge")
    spread = np.array([np.ptp(pad[v:v + 5, u:u + 5]) for u, v in zip(x, y)]) if len(x) else np.zeros(0)
    z[spread > 0.005] = 0.0
    rays = np.linalg.inv(K) @ np.c_[pts, np.ones(len(pts))].T
    X = rays * z
    T = seq.gt_pose(fl) @ np.linalg.inv(seq.gt_pose(fk))
    Y = T[:3, :3] @ X + T[:3, 3:4]
    uv = (K @ Y)[:2] / Y[2]
    uv[:, z <= 0] = np.nan
    return uv.T


def test_tracks_on_a_texture_poor_object_follow_the_true_flow(plain_cube):
    """On a near-uniform cube (its edges, its shading and the hand's skin are all there is), the points
    tracked 1 and 4 frames apart are where the true geometry moves them: most within 1 px, nearly all
    within 2 px; after the first frames, where the points of each frame add up, enough to pose a pair."""
    tracks, masks = _tracks(plain_cube)
    assert len(tracks) == len(plain_cube)
    for gap, (within1, within2) in ((1, (0.70, 0.88)), (4, (0.10, 0.45))):
        errs = []
        for k in range(0, len(tracks) - gap):
            m = tracks.matches(k, k + gap)
            assert k < 3 or len(m) >= 15, (k, gap, len(m))
            p0, p1 = tracks.keypoints[k][m[:, 0]], tracks.keypoints[k + gap][m[:, 1]]
            truth = _true_flow(plain_cube, k, k + gap, p0)
            ok = ~np.isnan(truth[:, 0])
            errs.append(np.linalg.norm(truth[ok] - p1[ok], axis=1))
        errs = np.concatenate(errs)
        print(gap, len(errs), np.mean(errs < 1.0), np.mean(errs < 2.0))
        assert np.mean(errs < 1.0) >= within1 and np.mean(errs < 2.0) >= within2, (gap, np.percentile(errs, [50, 90]))
    # every point lies inside its frame's mask
    for kp, m in zip(tracks.keypoints, masks):
        assert m[np.round(kp[:, 1]).astype(int), np.round(kp[:, 0]).astype(int)].all()


def test_the_drift_check_ends_tracks_that_slide(plain_cube):
    """Without the check against the positions 2, 4 and 8 frames back, tracks are longer and more of
    their points drift away from the true flow 4 frames apart."""
    def share_off(tracks):
        errs = []
        for k in range(0, len(tracks) - 4):
            m = tracks.matches(k, k + 4)
            truth = _true_flow(plain_cube, k, k + 4, tracks.keypoints[k][m[:, 0]])
            ok = ~np.isnan(truth[:, 0])
            errs.append(np.linalg.norm(truth[ok] - tracks.keypoints[k + 4][m[ok, 1]], axis=1))
        return float(np.mean(np.concatenate(errs) > 2.0))

    checked, _ = _tracks(plain_cube)
    unchecked, _ = _tracks(plain_cube, TrackSettings(check_gaps=[], max_fb_px=1.0))
    assert np.mean(unchecked.lengths()) > np.mean(checked.lengths())
    assert share_off(checked) < share_off(unchecked)


def test_tracks_invariants_and_round_trip(tmp_path):
    """A moving textured patch: track ids are unique and sorted in each frame, a match joins the same
    track, short tracks are gone, and the file round trip is exact."""
    rng = np.random.default_rng(3)
    base = (rng.uniform(0, 255, (60, 80)).astype(np.uint8))
    import cv2

    base = cv2.GaussianBlur(cv2.resize(base, (320, 240), interpolation=cv2.INTER_CUBIC), (0, 0), 1.0)
    frames = [np.roll(base, shift=(0, 2 * t), axis=(0, 1)) for t in range(6)]  # 2 px a frame to the right
    tracks = track_frames(frames, [None] * 6, TrackSettings(min_length=3))
    for ids in tracks.track_ids:
        assert np.all(np.diff(ids) > 0)
    assert tracks.lengths().min() >= 3
    m = tracks.matches(1, 3)
    assert len(m) > 100
    assert np.array_equal(tracks.track_ids[1][m[:, 0]], tracks.track_ids[3][m[:, 1]])
    moved = tracks.keypoints[3][m[:, 1]] - tracks.keypoints[1][m[:, 0]]
    inner = (tracks.keypoints[1][m[:, 0], 0] > 20) & (tracks.keypoints[1][m[:, 0], 0] < 280)
    assert np.median(np.abs(moved[inner] - [4.0, 0.0]), axis=0).max() < 0.1
    tracks.save(tmp_path / "t.npz")
    back = Tracks.load(tmp_path / "t.npz")
    assert len(back) == len(tracks)
    for a, b, c, d in zip(back.keypoints, tracks.keypoints, back.track_ids, tracks.track_ids):
        assert np.array_equal(a, b) and np.array_equal(c, d)


def test_track_matches_are_added_to_a_colmap_database(tmp_path):
    """Tracks appended to a database that already has SIFT-like six-column keypoints and matches: each
    image keeps its keypoints and gains the track points after them (circular shape, half-pixel shift),
    each pair's old matches stay and the track matches follow with the offsets, and a pair too thin to
    verify gets none."""
    import pycolmap

    from showme.geometry.camera import Intrinsics
    from showme.poses.features.base import Features
    from showme.poses.features.colmap_db import add_tracks, write_database

    rng = np.random.default_rng(0)
    feats = [Features(rng.uniform(0, 300, (n, 2)).astype(np.float32), np.ones(n, np.float32),
                      np.zeros((n, 8), np.float32), (320, 240)) for n in (30, 20, 25)]
    intr = [Intrinsics(300.0, 300.0, 160.0, 120.0, 320, 240)] * 3
    names = ["a.png", "b.png", "c.png"]
    db_path = tmp_path / "db.db"
    ids = write_database(db_path, names, intr, feats, {(0, 1): np.array([[0, 1], [2, 3]])}, shared_camera=True,
                         min_matches=1)
    db = pycolmap.Database.open(str(db_path))
    try:  # SIFT's six columns: x, y and the affine shape
        for name, f in zip(names, feats):
            six = np.zeros((len(f), 6), np.float32)
            six[:, :2], six[:, 2], six[:, 5] = f.keypoints + 0.5, 2.0, 2.0
            db.update_keypoints(ids[name], six)
    finally:
        db.close()
    kp = [rng.uniform(0, 300, (n, 2)).astype(np.float32) for n in (40, 40, 5)]
    tid = [np.arange(40), np.arange(10, 50), np.arange(45, 50)]
    tracks = Tracks(kp, [t.astype(np.int64) for t in tid])
    gained = add_tracks(db_path, names, tracks, [(0, 1), (1, 2), (0, 2)], min_matches=10)
    assert gained == 1  # (0, 1): 30 shared tracks; (1, 2): 5 shared, too few on their own; (0, 2): none
    db = pycolmap.Database.open(str(db_path))
    try:
        for k, name in enumerate(names):
            back = np.asarray(db.read_keypoints(ids[name]))
            assert back.shape == (len(feats[k]) + len(kp[k]), 6)
            assert np.allclose(back[len(feats[k]):, :2] - 0.5, kp[k]) and np.all(back[len(feats[k]):, 2] == 1.0)
            assert np.all(back[:len(feats[k]), 2] == 2.0)
        m = np.asarray(db.read_matches(ids["a.png"], ids["b.png"]))
        assert np.array_equal(m[:2], [[0, 1], [2, 3]]) and len(m) == 2 + 30
        assert np.array_equal(m[2], [30 + 10, 20 + 0])  # track 10: index 10 in a, 0 in b
        assert not db.exists_matches(ids["b.png"], ids["c.png"])
        assert db.num_verified_image_pairs() == 0  # to be verified again, all together
    finally:
        db.close()


def test_bad_tracker_settings_are_clear_errors(hand_seq, tmp_path):
    from showme.errors import ShowmeError
    from showme.poses.run import estimate_poses

    with pytest.raises(ShowmeError, match="sfm: unknown setting 'tracker.window'"):
        estimate_poses(hand_seq, "sfm", tmp_path / "p.json", {"tracker": {"window": 9}})
    with pytest.raises(ShowmeError, match="sfm: setting 'tracker.levels' must be an integer, not 2.5"):
        estimate_poses(hand_seq, "sfm", tmp_path / "p.json", {"tracker.levels": 2.5})
    with pytest.raises(ShowmeError, match="setting 'tracker.check_gaps' must be a list of frame gaps of 2 or more"):
        estimate_poses(hand_seq, "sfm", tmp_path / "p.json", {"tracker.check_gaps": [1, 4]})


def test_the_features_label_names_the_tracks():
    from showme.data.summary import features_label

    assert features_label({"features": "sift", "point_tracks": True}) == "sift + point tracks"
    assert features_label({"features": "aliked+lightglue", "point_tracks": False}) == "aliked+lightglue"


@pytest.mark.slow
def test_sfm_with_point_tracks_poses_a_texture_poor_object_better(plain_cube, tmp_path):
    """On the near-uniform cube (40 frames, every pair matched) the point tracks make SfM's relative
    poses tighter than SIFT's alone (measured: @(2cm & 4°) 59% against 31%, @(5cm & 10°) 99.8% against
    91%, rotation error 2.2° against 3.8°), every frame registers, and the poses file says they ran."""
    from showme.evaluate.rigid import evaluate_rigid
    from showme.poses.run import estimate_poses

    plain, _ = estimate_poses(plain_cube, "sfm", tmp_path / "off.json", {"tracks": "off"})
    tracked, _ = estimate_poses(plain_cube, "sfm", tmp_path / "on.json", {"tracks": "on"})
    assert tracked.info["point_tracks"] is True and plain.info["point_tracks"] is False
    assert "point tracks" in tracked.info["pairing"]
    assert tracked.num_estimated == len(plain_cube) >= plain.num_estimated
    gt = plain_cube.gt_poses()
    res = evaluate_rigid(tracked.poses, gt, metric_scale=False)
    base = evaluate_rigid(plain.poses, gt, metric_scale=False)
    q, q0 = res["rel_pose_quality"], base["rel_pose_quality"]
    assert q["2cm_4deg"] > q0["2cm_4deg"] + 15.0, (q, q0)
    assert q["5cm_10deg"] > 95.0 and res["rot_err_deg"] < 3.0, (q, res["rot_err_deg"])


@pytest.mark.slow
def test_auto_adds_the_tracks_only_when_the_features_leave_frames_out(plain_cube, tmp_path, monkeypatch):
    """``tracks: auto`` maps with the features alone first; when they register under the share it needs
    (here raised above 100%, so that they always fall short) the tracks are added and the mapper runs
    again, and the model that registers more frames is kept."""
    from showme.poses import sfm
    from showme.poses.run import estimate_poses

    first, _ = estimate_poses(plain_cube, "sfm", tmp_path / "auto.json", {"tracks": "auto"})
    assert "mapping_tracks_s" not in first.info["timings"] and first.info["point_tracks"] is False
    monkeypatch.setattr(sfm, "AUTO_TRACKS_SHARE", 1.01)
    again, _ = estimate_poses(plain_cube, "sfm", tmp_path / "auto2.json", {"tracks": "auto"}, force=True)
    assert "mapping_tracks_s" in again.info["timings"] and "track_s" in again.info["timings"]
    # the pairing label names the tracks exactly when the model with them was kept
    assert again.info["point_tracks"] == ("point tracks" in again.info["pairing"])
    assert again.num_estimated >= 0.95 * len(plain_cube)
