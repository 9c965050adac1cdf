"""The feature backends of ``sfm``: offline loading, matches against the true geometry, the COLMAP
database round trip, the caches, and a dark low-contrast sequence with default settings."""

import shutil

import numpy as np
import pytest

from showme.data import open_sequence
from showme.errors import ShowmeError
from showme.poses.features.backends import BACKENDS, build, get_backend
from showme.geometry.epipolar import sampson_distance
from showme.poses.features.base import Features, inside_mask, mutual_nearest

LEARNED = [name for name in BACKENDS if name != "sift"]


@pytest.fixture()
def offline(tmp_path, monkeypatch):
    """No download is possible: the torch hub and cache folders point at an empty folder, and every way
    torch, urllib and sockets reach the network raises."""
    import socket
    import urllib.request

    import torch

    from showme.poses.features import learned

    hub = tmp_path / "hub"
    hub.mkdir()
    for var in ("TORCH_HOME", "XDG_CACHE_HOME", "HF_HOME"):
        monkeypatch.setenv(var, str(hub))
    monkeypatch.setattr(torch.hub, "_hub_dir", str(hub), raising=False)

    def no_network(*args, **kwargs):
        raise AssertionError(f"a download was attempted: {args[:1]}")

    monkeypatch.setattr(torch.hub, "download_url_to_file", no_network)
    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", no_network)
    monkeypatch.setattr(urllib.request, "urlopen", no_network)
    monkeypatch.setattr(socket.socket, "connect", no_network)
    learned._cached.cache_clear()  # load every network again, under these conditions
    yield hub
    learned._cached.cache_clear()
    assert not any(hub.rglob("*")), "something was written into the hub folder"


@pytest.mark.parametrize("name", LEARNED)
def test_backend_loads_offline_and_matches_two_views(name, offline, hand_seq):
    """Two rendered views 4 frames apart of a textured cube in a hand: most matches lie on the true
    epipolar geometry (Sampson error under 2 px), and there are enough of them to pose the pair."""
    from showme.poses.features.run import extract_in_mask

    seq = open_sequence(hand_seq)
    f0, f1 = seq.frame_ids[0], seq.frame_ids[4]
    extractor, matcher = build(get_backend(name))
    masks = [np.isin(seq.mask(f), (1, 2)) for f in (f0, f1)]
    feats = [extract_in_mask(extractor, seq.rgb(f), m, 2048) for f, m in zip((f0, f1), masks)]
    for f, m in zip(feats, masks):
        assert 0 < len(f) <= 2048 and f.descriptors.shape[0] == len(f)
        assert m[np.round(f.keypoints[:, 1]).astype(int), np.round(f.keypoints[:, 0]).astype(int)].all()
    m = matcher.match(*feats)
    assert m.shape[1] == 2 and len(np.unique(m[:, 0])) == len(m) and len(np.unique(m[:, 1])) == len(m)
    K = seq.intrinsics(f0).K
    err = sampson_distance(K, K, seq.gt_pose(f0), seq.gt_pose(f1), feats[0].keypoints[m[:, 0]], feats[1].keypoints[m[:, 1]])
    good = float(np.mean(err < 2.0))
    print(f"{name}: {len(m)} matches, {100 * good:.0f}% within 2 px of the true epipolar lines")
    assert len(m) >= 30 and good > 0.6, (len(m), good)


def test_colmap_database_round_trip(tmp_path):
    """Keypoints and matches written into COLMAP's database read back the same (keypoints in COLMAP's
    half-pixel convention), one camera per frame when asked, with the given intrinsics."""
    import pycolmap

    from showme.geometry.camera import Intrinsics
    from showme.poses.features.colmap_db import write_database

    rng = np.random.default_rng(0)
    feats = [Features(rng.uniform(0, 300, (n, 2)).astype(np.float32), np.ones(n, np.float32),
                      np.zeros((n, 8), np.float32), (320, 240)) for n in (50, 60, 40)]
    matches = {(0, 1): np.array([[0, 5], [3, 7], [49, 59]]), (1, 2): np.array([[1, 2]]), (0, 2): np.zeros((0, 2))}
    intr = [Intrinsics(300.0 + k, 301.0, 160.0, 120.0, 320, 240) for k in range(3)]
    ids = write_database(tmp_path / "db.db", ["a.png", "b.png", "c.png"], intr, feats, matches, shared_camera=False,
                         min_matches=1)
    db = pycolmap.Database.open(str(tmp_path / "db.db"))
    try:
        assert db.num_images() == 3 and db.num_cameras() == 3
        for name, f in zip(["a.png", "b.png", "c.png"], feats):
            kp = np.asarray(db.read_keypoints(ids[name]))[:, :2]
            assert np.allclose(kp - 0.5, f.keypoints, atol=1e-4)
        back = np.asarray(db.read_matches(ids["a.png"], ids["b.png"]))
        assert np.array_equal(back, matches[(0, 1)])
        assert np.array_equal(np.asarray(db.read_matches(ids["b.png"], ids["c.png"])), matches[(1, 2)])
        assert not db.exists_matches(ids["a.png"], ids["c.png"])
        cam = db.read_camera(db.read_image(ids["b.png"]).camera_id)
        assert np.allclose(cam.params, [301.0, 301.0, 160.0, 120.0])
    finally:
        db.close()


def test_matches_written_one_to_one_and_only_when_enough(tmp_path):
    """A keypoint repeated in a pair's matches (COLMAP's solvers abort the process on it) is kept once; a
    pair under ``min_matches`` is left out; ``capped_matches`` keeps a seeded subset in order."""
    import pycolmap

    from showme.geometry.camera import Intrinsics
    from showme.poses.features.colmap_db import capped_matches, unique_matches, write_database

    m = np.array([[0, 1], [0, 2], [3, 1], [4, 4], [5, 4], [6, 6]])
    assert unique_matches(m).tolist() == [[0, 1], [4, 4], [6, 6]]
    rng = np.random.default_rng(1)
    feats = [Features(rng.uniform(0, 300, (30, 2)).astype(np.float32), np.ones(30, np.float32),
                      np.zeros((30, 8), np.float32), (320, 240)) for _ in range(3)]
    many = np.stack([np.arange(20), np.arange(20)], 1)
    matches = {(0, 1): many, (1, 2): many[:10], (0, 2): np.concatenate([many, many])}
    ids = write_database(tmp_path / "db.db", ["a.png", "b.png", "c.png"],
                         [Intrinsics(300.0, 300.0, 160.0, 120.0, 320, 240)] * 3, feats, matches, shared_camera=True,
                         min_matches=15)
    db = pycolmap.Database.open(str(tmp_path / "db.db"))
    try:
        assert db.num_cameras() == 1
        assert np.array_equal(np.asarray(db.read_matches(ids["a.png"], ids["b.png"])), many)
        assert not db.exists_matches(ids["b.png"], ids["c.png"])
        assert np.array_equal(np.asarray(db.read_matches(ids["a.png"], ids["c.png"])), many)
    finally:
        db.close()
    capped = capped_matches(matches, 8, seed=0)
    assert len(capped[(0, 1)]) == 8 and np.all(np.diff(capped[(0, 1)][:, 0]) > 0)
    assert np.array_equal(capped_matches(matches, 8, seed=0)[(0, 1)], capped[(0, 1)])
    assert capped_matches(matches, 0) is matches


def test_verification_keeps_a_true_pair_and_drops_one_mostly_wrong(tmp_path):
    """COLMAP's verification of two synthetic views of 200 points seen by a camera that turned 10
    degrees: with every match true the pair passes as calibrated (the intrinsics are known); with 60
    true and 140 random matches a model still fits the true ones, and ``min_inlier_ratio`` 0.5 is what
    drops the pair."""
    from scipy.spatial.transform import Rotation

    from showme.geometry.camera import Intrinsics
    from showme.poses.features.colmap_db import verify, write_database

    rng = np.random.default_rng(0)
    K = Intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
    X = rng.uniform([-0.3, -0.2, 1.8], [0.3, 0.2, 2.4], (200, 3))
    R = Rotation.from_euler("y", 10, degrees=True).as_matrix()
    t = np.array([-0.35, 0.0, 0.05])

    def proj(P):
        uv = P @ K.K.T
        return (uv[:, :2] / uv[:, 2:]).astype(np.float32)

    f0 = Features(proj(X), np.ones(200, np.float32), np.zeros((200, 8), np.float32), (640, 480))
    f1 = Features(proj(X @ R.T + t), np.ones(200, np.float32), np.zeros((200, 8), np.float32), (640, 480))
    true = np.stack([np.arange(200), np.arange(200)], 1)
    wrong = np.concatenate([true[:60], np.stack([np.arange(60, 200), rng.permutation(np.arange(60, 200))], 1)])
    for matches, ratio, passes in ((true, 0.5, True), (wrong, 0.0, True), (wrong, 0.5, False)):
        db = tmp_path / f"db_{len(matches)}_{ratio}_{passes}.db"
        write_database(db, ["a.png", "b.png"], [K, K], [f0, f1], {(0, 1): matches}, shared_camera=True)
        assert verify(db, 2.0, 30, num_threads=1, min_inlier_ratio=ratio) == int(passes), (ratio, passes)
        if passes and ratio:  # the known intrinsics are used: the calibrated (essential matrix) model
            import pycolmap

            d = pycolmap.Database.open(str(db))
            try:
                (geometry,) = d.read_two_view_geometries()[1]
                assert geometry.config == pycolmap.TwoViewGeometryConfiguration.CALIBRATED
                assert len(geometry.inlier_matches) == 200
            finally:
                d.close()


def test_image_pairs_follow_colmap_sequential_pairing():
    from showme.poses.features.colmap_db import image_pairs

    assert image_pairs(4, 10, 2) == [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    pairs = image_pairs(40, 10, 3)
    assert (0, 1) in pairs and (0, 3) in pairs and (0, 4) in pairs and (0, 5) not in pairs and (0, 8) not in pairs
    assert all(i < j for i, j in pairs) and len(pairs) == len(set(pairs))


def test_mutual_nearest_and_mask_selection():
    rng = np.random.default_rng(3)
    d = rng.normal(size=(30, 16)).astype(np.float32)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    perm = rng.permutation(30)
    m = mutual_nearest(d, d[perm])
    assert len(m) == 30 and np.array_equal(perm[m[:, 1]], m[:, 0])
    assert len(mutual_nearest(d, d[perm], min_similarity=1.01)) == 0
    f = Features(np.float32([[1, 1], [8, 1], [1, 8], [8, 8]]), np.float32([0.1, 0.9, 0.5, 0.7]),
                 np.eye(4, dtype=np.float32), (10, 10))
    mask = np.zeros((10, 10), bool)
    mask[:, 5:] = True
    assert np.array_equal(inside_mask(f, mask).keypoints, f.keypoints[[1, 3]])
    assert np.array_equal(inside_mask(f, None, max_num=2).keypoints, f.keypoints[[1, 3]])


def test_unknown_backend_and_setting_are_clear_errors(hand_seq, tmp_path):
    from showme.poses.run import estimate_poses

    with pytest.raises(ShowmeError, match="sfm: setting 'features' must be one of auto, sift, xfeat"):
        estimate_poses(hand_seq, "sfm", tmp_path / "p.json", {"features": "orb"})
    with pytest.raises(ShowmeError, match="unknown feature backend"):
        get_backend("orb")
    with pytest.raises(ShowmeError, match="unknown setting"):
        build(get_backend("xfeat"), {"top_k": 10})
    # through sfm: refused before any frame is prepared (the output folder is checked, no work folder written)
    with pytest.raises(ShowmeError, match="unknown setting"):
        estimate_poses(hand_seq, "sfm", tmp_path / "q" / "p.json", {"features": "xfeat", "matcher": {"k": 1}})
    with pytest.raises(ShowmeError, match="setting 'verify_min_inlier_ratio' must be within 0-1, not 5"):
        estimate_poses(hand_seq, "sfm", tmp_path / "q" / "p.json", {"features": "xfeat", "verify_min_inlier_ratio": 5})
    assert list((tmp_path / "q").iterdir()) == []


def test_static_multi_camera_scene_uses_no_masks_and_the_rig_backend(tmp_path, full_seq):
    """A sequence with per-frame intrinsics and neither masks nor depth is a static multi-camera scene:
    ``sfm`` uses every pixel by itself, and ``features: auto`` the wide-baseline backend."""
    from showme.poses.sfm import RIG_FEATURES, VIDEO_FEATURES, sfm_features, sfm_mask_source

    seq = open_sequence(full_seq)
    assert sfm_mask_source(seq, "auto") == "auto"  # masks and depth: resolved by the mask source
    assert sfm_features(seq, "auto") == VIDEO_FEATURES and sfm_features(seq, "xfeat") == "xfeat"
    from showme.data.intrinsics import write_intrinsics

    ring = tmp_path / "ring"
    shutil.copytree(full_seq, ring, ignore=shutil.ignore_patterns("masks", "depth"))
    write_intrinsics(ring / "intrinsics.json", per_frame={f: seq.intrinsics(f) for f in seq.frame_ids})
    rseq = open_sequence(ring)
    assert rseq.has_per_frame_intrinsics and not rseq.has_masks and not rseq.has_depth
    assert sfm_mask_source(rseq, "auto") == "none" and sfm_mask_source(rseq, "sequence") == "sequence"
    assert sfm_features(rseq, "auto") == RIG_FEATURES and sfm_features(rseq, "sift") == "sift"


def test_dark_low_contrast_sequence_registers_with_defaults(hand_seq, tmp_path):
    """The frames of the cube sequence at a fifth of their brightness and contrast (a dim room):
    ``sfm`` with default settings still registers most frames with good relative poses, and a rerun
    with another matcher on the same features extracts nothing again."""
    from PIL import Image

    from showme.evaluate.rigid import evaluate_rigid
    from showme.poses.run import estimate_poses

    dark = tmp_path / "dark"
    shutil.copytree(hand_seq, dark)
    seq = open_sequence(dark)
    keep = seq.frame_ids[:16]
    for fid in seq.frame_ids:
        if fid not in keep:
            seq.rgb_path(fid).unlink()
    seq = open_sequence(dark)
    for fid in seq.frame_ids:
        rgb = seq.rgb(fid).astype(np.float32)
        Image.fromarray(np.clip(8 + 0.2 * rgb, 0, 255).astype(np.uint8)).save(seq.rgb_path(fid))
    seq = open_sequence(dark)
    pf, _ = estimate_poses(seq, "sfm", tmp_path / "out" / "p.json", {"num_threads": 2})
    res = evaluate_rigid(pf.poses, seq.gt_poses(), metric_scale=False)
    print(pf.info["features"], pf.num_estimated, res["rot_err_deg"], res["rel_pose_quality"])
    assert pf.settings["features"] == "auto" and pf.info["features"] == "sift"  # auto on a video: SIFT
    assert pf.num_estimated >= 0.8 * len(seq) and res["rel_pose_quality"]["5cm_10deg"] > 60.0, res


def test_info_on_a_poses_file_names_the_backend(tmp_path):
    """`showme info POSES_FILE` says which feature backend and masks the SfM run used (also the SfM run
    inside the hybrid)."""
    from typer.testing import CliRunner

    from showme.cli import app
    from showme.data.poses_file import PosesFile, write_poses

    T = np.eye(4)
    write_poses(tmp_path / "p.json", PosesFile("seqA", "sfm", {"0000000000": T, "0000000001": None}, False,
                                               settings={"features": "xfeat"},
                                               info={"features": "xfeat", "mask_source": "none",
                                                     "pairing": "exhaustive, xfeat"}))
    write_poses(tmp_path / "h.json", PosesFile("seqA", "hybrid", {"0000000000": T}, True, settings={},
                                               info={"sfm_features": "sift"}))
    out = CliRunner().invoke(app, ["info", str(tmp_path / "p.json")])
    assert out.exit_code == 0 and "features xfeat" in out.output and "masks none" in out.output, out.output
    assert "1/2 frames with a pose" in out.output
    out = CliRunner().invoke(app, ["info", str(tmp_path / "h.json"), "--json"])
    assert out.exit_code == 0 and '"features": "sift"' in out.output, out.output


def test_sampson_distance_is_zero_on_the_epipolar_geometry_and_grows_off_it():
    from showme.geometry.transforms import make_transform

    rng = np.random.default_rng(5)
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    T0 = make_transform(np.eye(3), np.array([0, 0, 1.0]))
    c, s_ = np.cos(0.2), np.sin(0.2)
    T1 = make_transform(np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]]), np.array([-0.2, 0.0, 1.1]))
    X = rng.uniform(-0.2, 0.2, (20, 3))

    def project(T):
        x = (T[:3, :3] @ X.T).T + T[:3, 3]
        u = (K @ x.T).T
        return u[:, :2] / u[:, 2:]

    p0, p1 = project(T0), project(T1)
    assert np.allclose(sampson_distance(K, K, T0, T1, p0, p1), 0, atol=1e-6)
    d = sampson_distance(K, K, T0, T1, p0, p1 + np.array([0.0, 3.0]))
    assert np.all(d > 0.1) and np.all(d <= 3.0 + 1e-9)


def test_retrieval_pairs_frames_that_see_the_same_side():
    """Frames 0-9 and 30-39 see one side (words near one set of centres), 10-29 the other: every loop pair
    joins two frames of the same side, and the first side's frames far apart in time are paired."""
    from showme.poses.features.retrieval import loop_pairs

    rng = np.random.default_rng(5)
    words = rng.normal(size=(40, 32)).astype(np.float32) * 10.0
    side = np.array([0] * 10 + [1] * 20 + [0] * 10)
    desc = []
    for k in range(40):
        own = words[:20] if side[k] == 0 else words[20:]
        picked = own[rng.integers(0, 20, size=150)]
        desc.append((picked + rng.normal(scale=0.5, size=picked.shape)).astype(np.float32))
    pairs = loop_pairs(desc, per_frame=3, min_gap=5, num_words=40, seed=0)
    assert pairs and all(j - i > 5 for i, j in pairs)
    assert all(side[i] == side[j] for i, j in pairs), [(i, j) for i, j in pairs if side[i] != side[j]]
    assert any(i < 10 and j >= 30 for i, j in pairs)  # the loop: the first side seen again at the end
    assert loop_pairs(desc, per_frame=0, min_gap=5) == [] and loop_pairs([np.zeros((0, 32))] * 3, 2, 1) == []


def test_loop_pairs_only_between_frames_whose_orientations_agree():
    """The hand's gate: frames turned by more than the bound about any axis never pair, even when they
    look the same (a symmetric object's sides); ``per_frame=-1`` takes every pair the gate allows."""
    from showme.geometry.rotations import rotvec_to_matrix
    from showme.poses.features.retrieval import loop_pairs, orientation_agrees

    angles = np.deg2rad(np.arange(0, 360, 10.0))  # 36 frames, 10° apart about y: two full half-turns apart
    rot = [rotvec_to_matrix(np.array([0.0, a, 0.0])) for a in angles]
    rot[5] = None  # a frame the hand was not seen in
    ok = orientation_agrees(rot, 25.0)
    assert ok[0, 2] and not ok[0, 3] and ok[0, 35] and not ok[5].any() and not ok[:, 5].any()
    same = [np.tile(np.arange(8, dtype=np.float32), (20, 1)) + k % 2 for k in range(36)]  # all look alike
    pairs = loop_pairs(same, per_frame=-1, min_gap=1, allowed=ok)
    assert (0, 2) in pairs and (0, 35) in pairs and (0, 1) not in pairs  # within the gap: sequential pairs
    assert all(ok[i, j] and j - i > 1 for i, j in pairs) and len(pairs) == int(np.triu(ok, 2).sum())
    ranked = loop_pairs(same, per_frame=3, min_gap=1, allowed=ok, num_words=4)
    assert ranked and all(ok[i, j] for i, j in ranked)


def test_contour_erosion_keeps_the_pixels_inside_the_edge_and_not_the_frame_border():
    """``contour_erode_px``: every pixel kept lies at least that far inside the silhouette's edge, every
    pixel further inside is kept, and the frame's own border is no contour."""
    import cv2

    from showme.poses.sfm import eroded_mask

    yy, xx = np.mgrid[:120, :120]
    disc = ((yy - 60) ** 2 + (xx - 60) ** 2 <= 30 ** 2).astype(np.uint8)
    assert np.array_equal(eroded_mask(disc, 0), disc)
    kept = eroded_mask(disc, 6).astype(bool)
    inside = cv2.distanceTransform(disc, cv2.DIST_L2, 5)  # pixels to the nearest pixel outside the disc
    assert kept.any() and inside[kept].min() >= 6.0
    assert kept[inside > 7.5].all()
    assert abs(kept.sum() / (np.pi * 24 ** 2) - 1.0) < 0.08
    # a silhouette cut by the frame (the arm leaving the image): eroded from its own edge only
    half = (xx < 50).astype(np.uint8)
    kept = eroded_mask(half, 6).astype(bool)
    assert kept[:, :44].all() and not kept[:, 44:].any()


def _extract(db, image_dir, names, threads):
    import pycolmap

    ext = pycolmap.FeatureExtractionOptions()
    ext.num_threads, ext.use_gpu = threads, False
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model, reader.camera_params = "PINHOLE", "450,450,320,180"
    pycolmap.extract_features(db, image_dir, image_names=names, camera_mode=pycolmap.CameraMode.SINGLE,
                              reader_options=reader, extraction_options=ext, device=pycolmap.Device.cpu)


def test_renumbered_extraction_is_the_one_thread_database(hand_seq, tmp_path):
    """SIFT on all cores, then renumbered, is a one-thread extraction's database row for row (the same
    image and frame ids, keypoints and descriptors); ids in any other order come back to it, each image
    keeping its own keypoints; a database already in order is left as it is."""
    from showme.poses.features.colmap_db import database_rows, renumber_images

    seq = open_sequence(hand_seq)
    names = [f"{f}.png" for f in seq.frame_ids[:6]]
    images = tmp_path / "images"
    images.mkdir()
    for n in names:
        shutil.copy(seq.rgb_path(n[:-4]), images / n)
    _extract(tmp_path / "one.db", images, names, 1)
    one = database_rows(tmp_path / "one.db")
    _extract(tmp_path / "all.db", images, names, -1)
    renumber_images(tmp_path / "all.db", names)
    assert database_rows(tmp_path / "all.db") == one
    assert not renumber_images(tmp_path / "one.db", names)
    shuffled = [names[i] for i in (3, 0, 5, 4, 2, 1)]
    assert renumber_images(tmp_path / "all.db", shuffled)
    moved = database_rows(tmp_path / "all.db")
    assert [row[2] for row in moved["images"]] == shuffled
    id_of = {row[2]: row[1] for row in one["images"]}  # name -> its image id in the one-thread database
    assert all(moved["keypoints"][k][2:] == one["keypoints"][id_of[n] - 1][2:]
               for k, n in enumerate(shuffled))
    assert renumber_images(tmp_path / "all.db", names)
    assert database_rows(tmp_path / "all.db") == one
    with pytest.raises(ValueError, match="not the 5 named"):
        renumber_images(tmp_path / "one.db", names[:5])
