"""The annotation pipeline on small synthetic RGB-D inputs, against their exact ground truth."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from showme.data.sequence import open_sequence
from showme.errors import ShowmeError
from showme.geometry.rotations import geodesic_distance, rotvec_to_matrix
from showme.geometry.transforms import invert, transform_points


def _iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def _pose_errors(P, G, centre):
    rot = float(np.degrees(geodesic_distance(P[:3, :3], G[:3, :3])))
    trans = float(np.linalg.norm((P[:3, :3] @ centre + P[:3, 3]) - (G[:3, :3] @ centre + G[:3, 3])) * 1e3)
    return rot, trans


def test_depth_band_finds_the_nearest_cluster():
    from showme.masks.depth import SegmentConfig, depth_band

    depth = np.full((60, 80), 1.5, np.float32)
    depth[10:30, 20:50] = 0.50 + 0.001 * np.arange(30)[None, :]  # the hand-object, 0.50-0.53 m
    depth[40:45, 0:10] = 0.0  # holes
    near, far = depth_band(depth, SegmentConfig())
    assert 0.48 <= near <= 0.50 and 0.53 <= far < 1.0


def test_segmentation_matches_the_gt_masks(rgbd_seq, tmp_path):
    from showme.annotate.segment import segment_sequence
    from showme.masks.depth import SEG_ARM, read_segmentation

    seq = open_sequence(rgbd_seq)
    res = segment_sequence(seq, tmp_path)
    assert not res.empty
    ious = [_iou(read_segmentation(tmp_path, f), np.isin(seq.mask(f), (1, 2))) for f in seq.frame_ids]
    # 0.85 at this small size (320x180: a one-pixel boundary is a larger share of the mask); the
    # benchmark (benchmarks/bench_annotate.py) measures the 0.9 target at 640x360
    assert np.mean(ious) >= 0.85 and min(ious) >= 0.6, ious
    # the sleeve colour was estimated near the generator's (blue) sleeve, and the arm labelled
    assert res.sleeve_rgb[2] > res.sleeve_rgb[0]
    from showme.data.images import read_label_mask

    lab = read_label_mask(tmp_path / "seg" / f"{seq.frame_ids[0]}.png")
    gt_arm = seq.mask(seq.frame_ids[0]) == 3
    arm = lab == SEG_ARM  # the sleeve inside the depth band: what was cut off the hand-object
    assert arm.sum() > 50 and (arm & gt_arm).sum() / arm.sum() > 0.8


def test_icp_tracks_from_the_gt_first_pose(rgbd_seq, tmp_path):
    from showme.geometry.clouds import ScanModel
    from showme.annotate.segment import frame_points, segment_sequence
    from showme.annotate.track import TrackConfig, track_sequence

    seq = open_sequence(rgbd_seq)
    segment_sequence(seq, tmp_path)
    model = ScanModel.from_mesh(seq.ho_mesh().mesh, 30000)
    gt = seq.gt_poses()
    frames = seq.frame_ids
    res = track_sequence(model, lambda f: frame_points(seq, tmp_path, f), frames, TrackConfig(), gt[frames[0]])
    errs = np.array([_pose_errors(res.poses[f], gt[f], model.centre) for f in frames if res.poses[f] is not None])
    assert len(errs) == len(frames)
    assert np.median(errs[:, 0]) < 2.0 and np.median(errs[:, 1]) < 5.0, errs


@pytest.mark.slow
def test_global_registration_places_a_view_of_the_scan(rgbd_seq):
    """FPFH + RANSAC (then ICP) with no initial guess, on the scan's depth seen from a GT pose at 640x360."""
    from showme.geometry.clouds import ScanModel
    from showme.annotate.track import TrackConfig, global_register
    from showme.geometry.camera import depth_to_points
    from showme.geometry.raycast import render_depth_labels

    seq = open_sequence(rgbd_seq)
    mesh = seq.ho_mesh().mesh
    intr = seq.intrinsics().scaled(640, 360)
    model = ScanModel.from_mesh(mesh, 40000)
    confident = 0
    for fid in seq.frame_ids[::24]:
        P = seq.gt_poses()[fid]
        depth, _ = render_depth_labels([(mesh, 1)], intr, P)
        X = depth_to_points(depth, intr.K)
        T, st = global_register(model, X, TrackConfig())
        if st.inliers >= TrackConfig().good_inlier_fraction:  # a confident fit is a right one
            confident += 1
            assert _pose_errors(invert(T), P, model.centre)[0] < 2.0
    assert confident >= 1


def test_empty_depth_frame_and_hand_leaving_are_reported_and_skipped(rgbd_seq, tmp_path):
    """Frames 20-22 have no hand-object in the depth (it left the picture), frame 32 an all-zero depth:
    they are reported empty and get no pose; the others are tracked, across the gap too."""
    from showme.annotate.pipeline import AnnotateConfig, annotate
    from showme.data.images import read_depth

    seq_dir = tmp_path / "seq" / rgbd_seq.name
    shutil.copytree(rgbd_seq, seq_dir)
    seq = open_sequence(seq_dir)
    frames = seq.frame_ids
    for f in frames[20:23]:
        d = read_depth(seq.depth_path(f))
        d[:] = 1.4  # only the wall
        np.savez_compressed(seq.depth_path(f), depth=d)
    np.savez_compressed(seq.depth_path(frames[32]), depth=np.zeros_like(read_depth(seq.depth_path(frames[32]))))
    out = tmp_path / "ann"
    init = seq_dir / "icp_res" / frames[0] / "f_trans.txt"
    results = annotate(seq_dir, AnnotateConfig(init=str(init)), ["segment", "track"], out=out)
    assert set(results["segment"]["empty"]) == set(frames[20:23] + [frames[32]])
    track = json.loads((out / "annotation" / "track.json").read_text())
    assert set(results["track"]["skipped"]) == set(frames[20:23] + [frames[32]])
    gt = open_sequence(rgbd_seq).gt_poses()
    for f in frames:
        has = (out / "icp_res" / f / "f_trans.txt").is_file()
        assert has == (f not in frames[20:23] + [frames[32]])
        if has:
            T = invert(np.loadtxt(out / "icp_res" / f / "f_trans.txt"))
            assert _pose_errors(T, gt[f], np.zeros(3))[0] < 2.0
    assert track["method"] == "annotate-track"


@pytest.mark.slow
def test_release_files_are_not_replaced_without_overwrite(rgbd_seq, tmp_path):
    from showme.annotate.pipeline import AnnotateConfig, annotate

    seq_dir = tmp_path / rgbd_seq.name
    shutil.copytree(rgbd_seq, seq_dir)
    before = (seq_dir / "icp_res" / "0000000000" / "f_trans.txt").read_text()
    init = tmp_path / "init.txt"
    init.write_text(before)
    annotate(seq_dir, AnnotateConfig(), ["segment"])
    with pytest.raises(ShowmeError, match="icp_res exists"):
        annotate(seq_dir, AnnotateConfig(init=str(init)), ["track"])
    assert (seq_dir / "icp_res" / "0000000000" / "f_trans.txt").read_text() == before
    annotate(seq_dir, AnnotateConfig(init=str(init), overwrite=True), ["track"])
    annotate(seq_dir, AnnotateConfig(init=str(init)), ["track"])  # ours now: no --overwrite needed


@pytest.mark.slow
def test_refinement_lowers_pose_errors_of_perturbed_poses(rgbd_seq, tmp_path):
    from showme.annotate.refine import RefineConfig, refine_poses
    from showme.annotate.voxel_scan import voxelize_scan

    seq = open_sequence(rgbd_seq)
    mesh = seq.ho_mesh().mesh
    vox = voxelize_scan(mesh, 96)
    frames = seq.frame_ids[:8]
    gt = seq.gt_poses()
    centre = 0.5 * (mesh.vertices.min(0) + mesh.vertices.max(0))
    rng = np.random.default_rng(1)
    pert = {}
    for f in frames:
        a = rng.normal(size=3)
        dR = rotvec_to_matrix(np.radians(3.0) * a / np.linalg.norm(a))
        P = gt[f]
        c = P[:3, :3] @ centre + P[:3, 3]
        R = dR @ P[:3, :3]
        d = rng.normal(size=3)
        Q = np.eye(4)
        Q[:3, :3], Q[:3, 3] = R, c + 0.004 * d / np.linalg.norm(d) - R @ centre
        pert[f] = Q

    def masks(f):
        return np.isin(seq.mask(f), (1, 2))

    res = refine_poses(mesh, vox, frames, pert, seq.rgb, masks, lambda f: seq.intrinsics(f).K,
                       RefineConfig(iterations=80, grid=[[0.0, 1e-4]], pool=2000))
    before = np.array([_pose_errors(pert[f], gt[f], centre) for f in frames])
    after = np.array([_pose_errors(res.poses[f], gt[f], centre) for f in frames])
    assert after[:, 0].mean() < before[:, 0].mean() and after[:, 1].mean() < before[:, 1].mean(), (before, after)
    for f, loss in res.frame_loss.items():  # a frame keeps its input pose unless refinement lowered its loss
        assert (loss["after"] < loss["before"]) == (f not in res.kept_input)


@pytest.mark.slow
def test_anny_hand_registration_recovers_the_gt_hand(rgbd_seq):
    from showme.annotate.hand_fit import HandFitConfig, register_hand

    seq = open_sequence(rgbd_seq)
    f0 = seq.frame_ids[0]
    kp = transform_points(invert(seq.gt_poses()[f0]), seq.joints(f0))
    kp = kp + np.random.default_rng(0).normal(scale=0.004, size=kp.shape)
    fit = register_hand(seq.ho_mesh().mesh, seq.obj_mesh().mesh, kp,
                        HandFitConfig(samples=12000, hand_samples=12000, surface_iterations=150))
    gt_v = np.asarray(seq.hand_mesh().mesh.vertices)
    err = np.linalg.norm(fit.vertices - gt_v, axis=1).mean() * 1e3
    assert err < 3.0, err
    assert fit.surface_loss["after_mm2"] < fit.surface_loss["before_mm2"]


def _toy_mano(path):
    """A MANO-structured pickle (16 joints in MANO's order, boxes around the bones, one marker vertex per
    joint for the joint regressor), with ``v_template`` pickled as a chumpy object, as in the real file."""
    import pickle
    import sys
    import types

    parents = [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14]
    J = np.zeros((16, 3))
    base = {1: -0.02, 4: -0.005, 10: 0.01, 7: 0.025}
    for b, x in base.items():
        for i in range(3):
            J[b + i] = [x, 0.04 + 0.022 * i, 0.0]
    for i in range(3):
        J[13 + i] = [-0.03 - 0.02 * i, 0.012 + 0.012 * i, 0.0]
    verts, faces, weights = [], [], []
    box = np.array([[x, y, z] for x in (0, 1) for y in (-1, 1) for z in (-1, 1)], float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    for k in range(16):
        kids = [c for c, p in enumerate(parents) if p == k]
        ends = [J[c] for c in kids] or [J[k] + 0.018 * (J[k] - J[parents[k]]) / np.linalg.norm(J[k] - J[parents[k]])]
        for end in ends:
            d = end - J[k]
            u = d / np.linalg.norm(d)
            a = np.cross(u, [0, 0, 1.0])
            a /= np.linalg.norm(a)
            b = np.cross(u, a)
            pts = J[k] + box[:, :1] * d + 0.006 * (box[:, 1:2] * a + box[:, 2:3] * b)
            o = len(verts)
            verts += list(pts)
            weights += [k] * 8
            for q in quads:
                faces += [(o + q[0], o + q[1], o + q[2]), (o + q[0], o + q[2], o + q[3])]
    marker0 = len(verts)
    verts += list(J)
    weights += [max(p, 0) for p in parents]
    V = np.asarray(verts)
    W = np.eye(16)[weights]
    Jreg = np.zeros((16, len(V)))
    Jreg[np.arange(16), marker0 + np.arange(16)] = 1.0
    rng = np.random.default_rng(0)
    chumpy, ch = types.ModuleType("chumpy"), types.ModuleType("chumpy.ch")

    class Ch:
        def __init__(self, x):
            self.x = x

    Ch.__module__, Ch.__qualname__ = "chumpy.ch", "Ch"
    ch.Ch = Ch
    sys.modules["chumpy"], sys.modules["chumpy.ch"] = chumpy, ch
    try:
        data = {"v_template": Ch(V), "shapedirs": rng.normal(scale=1e-3, size=(len(V), 3, 10)),
                "posedirs": np.zeros((len(V), 3, 135)), "J_regressor": Jreg, "weights": W,
                "kintree_table": np.array([[4294967295] + parents[1:], list(range(16))]), "f": np.asarray(faces)}
        path.write_bytes(pickle.dumps(data, protocol=2))
    finally:
        del sys.modules["chumpy"], sys.modules["chumpy.ch"]
    return V


def test_mano_file_loads_without_chumpy_and_its_hand_is_recovered(tmp_path):
    import torch
    import trimesh

    from showme.annotate.hand_fit import HandFitConfig, register_hand
    from showme.annotate.hand_models import ManoHandModel

    V0 = _toy_mano(tmp_path / "MANO_RIGHT.pkl")
    model = ManoHandModel(tmp_path / "MANO_RIGHT.pkl")
    z = torch.zeros(45, dtype=torch.float64)
    V, kp = model.forward(z, torch.zeros(10, dtype=torch.float64))
    assert np.allclose(V.numpy(), V0) and kp.shape == (21, 3)
    pose = torch.zeros(45, dtype=torch.float64)
    for j in (0, 3, 6, 9, 12):  # bend each finger's first joint about its x axis
        pose[3 * j] = 0.4
    with torch.no_grad():
        Vp, kpp = model.forward(pose, torch.zeros(10, dtype=torch.float64))
    R = rotvec_to_matrix(np.array([0.3, -0.2, 0.5]))
    t = np.array([0.1, -0.05, 0.4])
    Vs, kps = Vp.numpy() @ R.T + t, kpp.numpy() @ R.T + t
    scan = trimesh.Trimesh(Vs, model.faces, process=False)
    kp_noisy = kps + np.random.default_rng(2).normal(scale=0.003, size=kps.shape)
    fit = register_hand(scan, None, kp_noisy, HandFitConfig(hand_model="mano", mano_path=str(tmp_path / "MANO_RIGHT.pkl"),
                                                           samples=6000, hand_samples=6000))
    err = np.linalg.norm(fit.vertices - Vs, axis=1).mean() * 1e3
    assert err < 3.0, err  # the bound; a wrong pose is off by centimetres


def test_mano_without_a_file_is_a_clear_error(tmp_path):
    from showme.annotate.hand_models import ManoHandModel, hand_model

    with pytest.raises(ShowmeError, match="needs its model file"):
        hand_model("mano")
    with pytest.raises(ShowmeError, match="not found"):
        ManoHandModel(tmp_path / "MANO_RIGHT.pkl")
    (tmp_path / "bad.pkl").write_bytes(b"not a pickle")
    with pytest.raises(ShowmeError, match="MANO pickle"):
        ManoHandModel(tmp_path / "bad.pkl")


def test_cli_runs_one_step_and_reports_a_missing_folder(rgbd_seq, tmp_path):
    from typer.testing import CliRunner

    from showme.cli import app

    r = CliRunner().invoke(app, ["annotate", "segment", str(rgbd_seq), "--out", str(tmp_path / "a"), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout[r.stdout.index("{"):])["segment"]["frames"] == 48
    assert len(list((tmp_path / "a" / "seg").glob("*.png"))) == 48
    r = CliRunner().invoke(app, ["annotate", "segment"])
    assert r.exit_code == 2 and "needs the sequence folder" in r.output


def test_an_object_near_the_sleeves_hue_is_kept_and_the_sleeve_cut():
    """The bench's orange bottle beside its orange sleeve (here the bottle's chromaticity lies 3.8
    deviations of the sleeve model away): the sleeve is cut off the hand-object, the bottle kept whole."""
    from showme.masks.depth import SEG_ARM, SEG_HAND_OBJECT, SegmentConfig, SleeveModel, segment_frame

    rng = np.random.default_rng(0)
    h, w = 120, 160
    depth = np.full((h, w), 1.5, np.float32)
    rgb = np.full((h, w, 3), 90, np.float32)
    depth[20:100, 10:150] = 0.45  # the hand-object and the sleeve, in one depth band
    sleeve_rgb, bottle_rgb = np.array([244, 122, 19.0]), np.array([215, 125, 48.0])
    rgb[20:100, 10:60] = sleeve_rgb  # the sleeve (its piece inside the band)
    rgb[20:100, 60:90] = [190, 140, 120]  # the hand
    rgb[20:100, 90:150] = bottle_rgb
    shade = rng.uniform(0.85, 1.0, (h, w, 1))  # shading scales the colour, not its chromaticity
    rgb = np.clip(rgb * shade + rng.normal(0, 3, (h, w, 3)), 0, 255).astype(np.uint8)
    sleeve = SleeveModel.from_pixels(rgb[20:100, 10:60].reshape(-1, 3).astype(np.float32))
    labels, _, _ = segment_frame(rgb, depth, SegmentConfig(), sleeve)
    assert (labels[22:98, 12:58] == SEG_ARM).mean() > 0.95
    assert (labels[22:98, 92:148] == SEG_HAND_OBJECT).mean() > 0.97
    # with the threshold of before (4 deviations) the bottle went with the sleeve
    old, _, _ = segment_frame(rgb, depth, SegmentConfig(sleeve_threshold=4.0), sleeve)
    assert (old[22:98, 92:148] == SEG_HAND_OBJECT).mean() < 0.5
